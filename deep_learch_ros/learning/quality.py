"""Scene-specific quality measures beyond :mod:`.metrics`."""

import numpy as np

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
