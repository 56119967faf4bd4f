"""
Cost maps for planning, derived from learned costs and occupancy, and the references.

A cell the occupancy shows occupied is lethal (``inf``) to every plan made on
a learned cost (:func:`with_lethal_occupied`): the network's value there is
never used. Unknown cells (lidar) keep their learned cost.

The reference cost maps every result is reported beside, on the same scenes
(:func:`reference_costs`):

* ``true``: the hidden true cost itself, the ceiling;
* ``constant``: cost 1 everywhere, occupied cells lethal: no learning, the floor;
* ``sensor``: the true cost's formula applied to the obstacles the occupancy
  shows (for lidar scenes, what a hand-made cost from the sensor gives).
"""

import numpy as np

from ..worlds.occupancy import OCCUPIED
from ..worlds.true_cost import chomp_cost, CostParams

REFERENCES = ('true', 'constant', 'sensor')


def with_lethal_occupied(costs: np.ndarray, occupancy: np.ndarray) -> np.ndarray:
    """Return costs [N, H, W] (float64) with ``inf`` where occupancy [N, H, W] is occupied."""
    return np.where(np.asarray(occupancy) == OCCUPIED, np.inf, np.asarray(costs, np.float64))


def planning_costs(costs: np.ndarray, occupancy: np.ndarray, lethal_occupied: bool) -> np.ndarray:
    """Return the costs [N, H, W] plans are made on: lethal occupied cells when asked."""
    if lethal_occupied:
        return with_lethal_occupied(costs, occupancy)
    return np.asarray(costs, dtype=np.float64)


def reference_costs(name: str, dataset) -> np.ndarray:
    """
    Return the reference cost maps [N, H, W] float64 ``name`` for ``dataset``'s scenes.

    ``name`` is one of :data:`REFERENCES`; ``true`` needs a data set with true
    costs. ``sensor`` uses the data set's own cost parameters.
    """
    occupied = np.asarray(dataset.occupancy) == OCCUPIED
    if name == 'true':
        if not dataset.has_true_cost:
            raise ValueError('this data set carries no true cost')
        return np.asarray(dataset.true_cost, dtype=np.float64)
    if name == 'constant':
        return np.where(occupied, np.inf, 1.0)
    if name == 'sensor':
        params = CostParams(**dataset.params.get('scene', {}).get('cost', {}))
        return np.stack([chomp_cost(o, params) for o in occupied])
    raise ValueError(f'unknown reference {name!r}; expected one of {", ".join(REFERENCES)}')
