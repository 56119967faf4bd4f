"""
The 8-connected graph of cell corners, the baseline Field D* is measured against.

Node ``(i, j)`` (row, column of corners; ``(x, y) = (j, i)``) is index
``i * (W + 1) + j``. An axis edge costs the cheaper of the two cells beside it,
a diagonal ``sqrt(2)`` times the cell it crosses; obstacle (``inf``) edges are
left out, and so are the edges of a corner closed between two diagonal
obstacle cells (as in Field D*, :func:`..geometry.pinched`). Used by the tests
and the benchmark with ``scipy.sparse.csgraph``.
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .geometry import closed_corners


#: The 8 neighbours of a corner node: (row step, column step).
_STEPS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def corner_graph(cost: np.ndarray) -> sp.csr_matrix:
    """
    Return the 8-connected corner graph of ``cost`` [H, W]: CSR, every edge both ways.

    Built row by row as CSR directly: node k's neighbours in the order of
    :data:`_STEPS` (sorted columns), so there is nothing to sort or sum. The matrix
    is symmetric: search it with ``dijkstra(..., directed=True)``; ``directed=False``
    would add its transpose again and double the work.
    """
    cost = np.asarray(cost, dtype=np.float64)
    h, w = cost.shape
    padded = np.full((h + 2, w + 2), np.inf)
    padded[1:-1, 1:-1] = cost
    # Corner (i, j) touches cells (i-1, j-1), (i-1, j), (i, j-1), (i, j): padded
    # [i, j], [i, j+1], [i+1, j], [i+1, j+1].
    up_left, up_right = padded[:-1, :-1], padded[:-1, 1:]
    down_left, down_right = padded[1:, :-1], padded[1:, 1:]
    weights = {(-1, -1): np.sqrt(2.0) * up_left, (-1, 1): np.sqrt(2.0) * up_right,
               (1, -1): np.sqrt(2.0) * down_left, (1, 1): np.sqrt(2.0) * down_right,
               (-1, 0): np.minimum(up_left, up_right), (1, 0): np.minimum(down_left, down_right),
               (0, -1): np.minimum(up_left, down_left), (0, 1): np.minimum(up_right, down_right)}
    closed = np.pad(closed_corners(cost), 1, constant_values=True)   # off the map: closed
    weight = np.stack([weights[step] for step in _STEPS], axis=-1)
    keep = np.stack([~closed[1 + di:h + 2 + di, 1 + dj:w + 2 + dj] for di, dj in _STEPS],
                    axis=-1)
    keep &= np.isfinite(weight) & ~closed[1:-1, 1:-1, None]
    n = (h + 1) * (w + 1)
    offsets = np.array([di * (w + 1) + dj for di, dj in _STEPS], dtype=np.int32)
    index = np.arange(n, dtype=np.int32).reshape(h + 1, w + 1, 1) + offsets
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(keep.sum(axis=2).ravel(), out=indptr[1:])
    return sp.csr_matrix((weight[keep], index[keep], indptr), shape=(n, n))


def corner_distances(cost: np.ndarray, goal_node) -> np.ndarray:
    """Dijkstra distances [H + 1, W + 1] from corner ``goal_node`` = (x, y) integers."""
    h, w = cost.shape
    x, y = goal_node
    dist = dijkstra(corner_graph(cost), directed=True, indices=int(y) * (w + 1) + int(x))
    return dist.reshape(h + 1, w + 1)
