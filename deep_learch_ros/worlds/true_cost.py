"""
The hidden true cost of a scene, computed from its geometry.

``cost(x) = base + rho * chomp(d(x)) [+ heading term]``, ``inf`` inside obstacles.
``d`` is the distance (in cells) from a cell's centre to the nearest obstacle
cell's edge, from a Euclidean distance transform. ``chomp`` is the CHOMP
obstacle potential outside obstacles, ``(d - eps)^2 / (2 eps)`` for
``d < eps`` and 0 beyond; ``rho = 2 peak / eps`` so a cell touching an
obstacle costs ``base + peak``. Free space is never free (``base > 0``).
"""

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from .shapes import cell_centres


@dataclass(frozen=True)
class CostParams:
    """Parameters of the true cost; lengths are fractions of the grid size."""

    base: float = 1.0
    peak: float = 4.0
    influence: float = 0.15
    heading_amplitude: float = 6.0
    heading_length: float = 0.35
    heading_width: float = 0.08


def obstacle_distance(obstacles: np.ndarray) -> np.ndarray:
    """
    Distance [H, W] in cells from each cell centre to the nearest obstacle cell's edge.

    0 on obstacle cells; ``inf`` everywhere when there is no obstacle.
    """
    if not obstacles.any():
        return np.full(obstacles.shape, np.inf)
    return np.maximum(distance_transform_edt(~obstacles) - 0.5, 0.0)


def chomp_cost(obstacles: np.ndarray, params: CostParams) -> np.ndarray:
    """Return base + CHOMP term [H, W] float64, ``inf`` on obstacle cells."""
    eps = params.influence * obstacles.shape[0]
    d = obstacle_distance(obstacles)
    near = np.where(d < eps, (d - eps) ** 2 / (2 * eps), 0.0)
    cost = params.base + (2 * params.peak / eps) * near
    cost[obstacles] = np.inf
    return cost


def heading_term(size: int, cx: float, cy: float, radius: float, heading: float,
                 params: CostParams) -> np.ndarray:
    """
    Extra cost [size, size] ahead of a moving object, 0 behind it.

    Ahead (``along > 0`` on the heading):
    ``A exp(-lateral^2 / 2 w^2) exp(-max(along - r, 0) / L)``.
    """
    x, y = cell_centres(size)
    hx, hy = np.cos(heading), np.sin(heading)
    along = (x - cx) * hx + (y - cy) * hy
    lateral = np.abs((x - cx) * hy - (y - cy) * hx)
    width = params.heading_width * size
    length = params.heading_length * size
    term = params.heading_amplitude * np.exp(-0.5 * (lateral / width) ** 2) \
        * np.exp(-np.maximum(along - radius, 0.0) / length)
    return np.where(along > 0, term, 0.0)
