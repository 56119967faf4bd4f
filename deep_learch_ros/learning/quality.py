"""Scene-specific quality measures beyond :mod:`.metrics`."""

import numpy as np
from scipy.ndimage import maximum_filter

from ..worlds.occupancy import OCCUPIED


def ahead_behind_share(costs: np.ndarray, dataset, width: float = 0.08,
                       reach: float = 0.35) -> float:
    """
    Return the share of moving-object scenes whose cost ahead of the object exceeds behind.

    ``costs`` [N, H, W]; the object's centre and heading are the scenes'
    ``scene_meta`` (x, y, heading). Ahead: the free cells within ``width``
    (a fraction of the grid) of the heading line, up to ``reach`` beyond the
    object's edge in front; behind: the same band behind it. The object's
    radius comes from its occupied disk's area. Scenes with an empty band on
    either side are left out.
    """
    n, h, w = costs.shape
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    wins, counted = 0, 0
    for s in range(n):
        cx, cy, heading = dataset.scene_meta[s]
        occupied = dataset.occupancy[s] == OCCUPIED
        body = occupied & (np.hypot(xs - cx, ys - cy) < 0.2 * h)
        radius = np.sqrt(body.sum() / np.pi)
        along = (xs - cx) * np.cos(heading) + (ys - cy) * np.sin(heading)
        lateral = np.abs((xs - cx) * np.sin(heading) - (ys - cy) * np.cos(heading))
        band = (lateral < width * h) & (np.abs(along) < radius + reach * h) & ~occupied \
            & np.isfinite(costs[s])
        ahead = band & (along > radius)
        behind = band & (along < -radius)
        if ahead.any() and behind.any():
            counted += 1
            wins += costs[s][ahead].mean() > costs[s][behind].mean()
    return float(wins / counted) if counted else float('nan')


def edge_excess(costs: np.ndarray, true_cost: np.ndarray, occupancy: np.ndarray) -> float:
    """
    Return how much dearer, against the truth, cells beside an obstacle are on the map's edge.

    ``costs``, ``true_cost`` [N, H, W], ``occupancy`` int8 [N, H, W]. Per scene the
    ratio ``costs / true_cost`` on free cells (not occupied, both finite) is divided
    by its median there (a learned cost's scale is its own); the result is the mean of
    that ratio over edge cells (the outer ring) with an occupied cell among their 8
    neighbours, over its mean on interior cells (two cells or more from the edge) with
    one, pooled over the scenes. 1: an obstacle on the edge is priced as one inside the
    map; above 1: the edge beside it dearer (what replicate padding does, extending
    an obstacle that touches the edge beyond it). ``nan`` where a side has no cell.
    """
    costs = np.asarray(costs, np.float64)
    truth = np.asarray(true_cost, np.float64)
    occupied = np.asarray(occupancy) == OCCUPIED
    n, h, w = costs.shape
    # An occupied cell among the 8 neighbours (or the cell itself); off the map: none.
    beside = maximum_filter(occupied, size=(1, 3, 3), mode='constant', cval=False)
    free = ~occupied & np.isfinite(costs) & np.isfinite(truth) & (truth > 0)
    ring = np.ones((h, w), dtype=bool)
    ring[1:-1, 1:-1] = False
    inner = np.zeros((h, w), dtype=bool)
    inner[2:-2, 2:-2] = True
    edge_sum = edge_n = inner_sum = inner_n = 0.0
    for s in range(n):
        if not free[s].any():
            continue
        ratio = costs[s] / np.where(free[s], truth[s], 1.0)
        ratio = ratio / np.median(ratio[free[s]])
        near = free[s] & beside[s]
        edge_sum += ratio[near & ring].sum()
        edge_n += (near & ring).sum()
        inner_sum += ratio[near & inner].sum()
        inner_n += (near & inner).sum()
    if not edge_n or not inner_n:
        return float('nan')
    return float((edge_sum / edge_n) / (inner_sum / inner_n))
