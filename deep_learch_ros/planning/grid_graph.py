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


def corner_graph(cost: np.ndarray) -> sp.csr_matrix:
    """Undirected 8-connected corner graph of ``cost`` [H, W] as a CSR matrix."""
    h, w = cost.shape
    padded = np.full((h + 2, w + 2), np.inf)
    padded[1:-1, 1:-1] = cost
    node = np.arange((h + 1) * (w + 1)).reshape(h + 1, w + 1)
    # Horizontal edges (i, j)-(i, j+1): cells (i-1, j) and (i, j).
    horiz = np.minimum(padded[:-1, 1:-1], padded[1:, 1:-1])
    # Vertical edges (i, j)-(i+1, j): cells (i, j-1) and (i, j).
    vert = np.minimum(padded[1:-1, :-1], padded[1:-1, 1:])
    diag = np.sqrt(2.0) * cost
    closed = closed_corners(cost).ravel()
    parts = [
        (node[:, :-1], node[:, 1:], horiz),
        (node[:-1, :], node[1:, :], vert),
        (node[:-1, :-1], node[1:, 1:], diag),      # (i, j)-(i+1, j+1) crosses cell (i, j)
        (node[:-1, 1:], node[1:, :-1], diag),      # (i, j+1)-(i+1, j) crosses cell (i, j)
    ]
    rows, cols, weights = [], [], []
    for src, dst, wgt in parts:
        keep = np.isfinite(wgt) & ~closed[src] & ~closed[dst]
        rows.append(src[keep])
        cols.append(dst[keep])
        weights.append(wgt[keep])
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    weights = np.concatenate(weights)
    n = (h + 1) * (w + 1)
    return sp.csr_matrix((np.concatenate([weights, weights]),
                          (np.concatenate([rows, cols]), np.concatenate([cols, rows]))),
                         shape=(n, n))


def corner_distances(cost: np.ndarray, goal_node) -> np.ndarray:
    """Dijkstra distances [H + 1, W + 1] from corner ``goal_node`` = (x, y) integers."""
    h, w = cost.shape
    x, y = goal_node
    dist = dijkstra(corner_graph(cost), directed=False, indices=int(y) * (w + 1) + int(x))
    return dist.reshape(h + 1, w + 1)
