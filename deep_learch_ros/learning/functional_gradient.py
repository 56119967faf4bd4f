"""
LEARCH's margin loss and functional-gradient regression targets (eqs. 2 to 4).

The functional gradient of the LEARCH loss with respect to the cost of cell
x is ``len_demo(x) - len_plan(x)``: the length of the demonstrations minus
that of the loss-augmented plans inside x (the exact gradient of the path
integrals). A step of size ``eta`` gives the regression target
``c(x) + eta * (len_plan(x) - len_demo(x))``: up where the planner went, down
where the expert went, summed over a scene's paths (a cell on both gets the
difference). The data set D of eq. 5 is every cell some path touched.

Plans made with the occupied cells lethal never enter one, so that gradient never
prices a known obstacle; :func:`occupied_targets` adds the cells that need it.
"""

import numpy as np
from scipy.ndimage import distance_transform_edt

from ..planning import cell_lengths
from ..planning.geometry import signed_cell_lengths
from ..worlds.occupancy import OCCUPIED


def margin_map(path: np.ndarray, shape, scale: float, sigma: float) -> np.ndarray:
    """
    Return the margin loss l [H, W] of one demonstration (float32).

    ``l(x) = scale * (1 - exp(-d(x)^2 / (2 sigma^2)))``, ``d`` the distance in
    cells from x to the nearest cell the demonstration passes through.
    """
    on_path = cell_lengths(path, shape) > 0
    d = distance_transform_edt(~on_path)
    return (scale * (1.0 - np.exp(-d ** 2 / (2.0 * sigma ** 2)))).astype(np.float32)


def margin_maps(dataset, scale: float, sigma: float) -> np.ndarray:
    """Return the margin loss maps [D, H, W] of every demonstration of ``dataset``."""
    shape = dataset.occupancy.shape[1:]
    if dataset.n_demos == 0:
        return np.empty((0, *shape), dtype=np.float32)
    return np.stack([margin_map(dataset.demo(d), shape, scale, sigma)
                     for d in range(dataset.n_demos)])


def augmented_costs(costs: np.ndarray, margins: np.ndarray, demo_scene: np.ndarray,
                    floor: float) -> np.ndarray:
    """Return loss-augmented costs [D, H, W]: ``max(c[scene] - l_d, floor)`` per demonstration."""
    return np.maximum(costs[demo_scene] - margins, floor)


def regression_targets(costs: np.ndarray, demo_points, demo_offsets, plan_points,
                       plan_offsets, demo_scene: np.ndarray, eta: float, floor: float,
                       exponentiated: bool = False):
    """
    Return (targets float32 [N, H, W], mask bool [N, H, W]) for the projection.

    ``costs`` [N, H, W] the current costs of the N scenes; demonstration d and
    its loss-augmented plan d lie on scene ``demo_scene[d]``. Targets are
    ``c + eta * (len_plan - len_demo)``, clamped at ``floor`` so they stay
    positive; with ``exponentiated``, log-cost targets
    ``log c + eta * (len_plan - len_demo)`` (the exponentiated functional
    gradient: a multiplicative step on c), clamped at ``log(floor)``.
    ``mask`` marks the cells of D.
    """
    n_demo = len(demo_offsets) - 1
    points = np.concatenate([plan_points, demo_points])
    offsets = np.concatenate([plan_offsets[:-1], plan_offsets[-1] + demo_offsets])
    sign = np.concatenate([np.ones(n_demo), -np.ones(n_demo)])
    scenes = np.concatenate([demo_scene, demo_scene])
    lengths, touched = signed_cell_lengths(costs, points, offsets, scenes, sign)
    if exponentiated:
        targets = np.maximum(np.log(costs) + eta * lengths, np.log(floor))
    else:
        targets = np.maximum(costs + eta * lengths, floor)
    # Lethal (inf) cells are never touched by a path; give them a finite 0.
    return np.where(touched, targets, 0.0).astype(np.float32), touched


def occupied_targets(costs: np.ndarray, occupancy: np.ndarray, above: float,
                     exponentiated: bool = False):
    """
    Return (targets float32 [N, H, W], mask bool [N, H, W]) raising known obstacles.

    ``costs`` [N, H, W] the network's costs as learned (nothing lethal),
    ``occupancy`` [N, H, W] the scenes' grids. An occupied cell whose cost is below
    ``above`` times the largest cost of its scene's cells that are not occupied (free
    or unknown) gets that as its target (its log with ``exponentiated``); every other
    cell has none. A one-sided pull: once the obstacles cost more than the scene's
    free space, nothing of it reaches the regression.
    """
    occupied = np.asarray(occupancy) == OCCUPIED
    costs = np.asarray(costs, dtype=np.float64)
    top = np.where(occupied, -np.inf, costs).max(axis=(1, 2), keepdims=True)
    # A scene with no cell but obstacles has nothing to be above.
    need = above * np.where(np.isfinite(top), top, 0.0)
    mask = occupied & (costs < need)
    target = np.log(np.maximum(need, np.finfo(np.float64).tiny)) if exponentiated else need
    return np.where(mask, target, 0.0).astype(np.float32), mask
