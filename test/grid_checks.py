"""
Independent checks of a path against its grid, written apart from the planner's code.

A path is valid when every point of it touches at least one free cell and the
free cells it touches are connected through a shared edge: it never enters an
obstacle cell, never runs along an edge between two obstacle cells, and never
passes a corner where two free cells touch only diagonally (a rasterised
diagonal wall). The check is exact: each segment is cut at every grid line it
crosses, and the cut points and the middles of the pieces are examined.
"""

import numpy as np


def touching_free_cells(cost, x, y, tol=1e-9):
    """Return the set of free cells (r, c) whose closed square holds (x, y)."""
    h, w = cost.shape
    cols = [int(np.floor(x))]
    rows = [int(np.floor(y))]
    if abs(x - round(x)) < tol:
        cols = [int(round(x)) - 1, int(round(x))]
    if abs(y - round(y)) < tol:
        rows = [int(round(y)) - 1, int(round(y))]
    return {(r, c) for r in rows for c in cols
            if 0 <= r < h and 0 <= c < w and np.isfinite(cost[r, c])}


def _edge_connected(cells):
    """Whether a set of at most four cells of one 2x2 block is connected by edges."""
    cells = list(cells)
    if len(cells) <= 1:
        return True
    seen, todo = {cells[0]}, [cells[0]]
    while todo:
        r, c = todo.pop()
        for n in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if n in cells and n not in seen:
                seen.add(n)
                todo.append(n)
    return len(seen) == len(cells)


def path_violations(cost, path):
    """Return the points [(x, y), ...] where ``path`` [n, 2] breaks a wall of ``cost`` [H, W]."""
    path = np.asarray(path, dtype=float)
    bad = []
    for p, q in zip(path[:-1], path[1:]):
        d = q - p
        ts = {0.0, 1.0}
        for axis in (0, 1):
            if d[axis] != 0:
                lo, hi = sorted((p[axis], q[axis]))
                for k in range(int(np.ceil(lo)), int(np.floor(hi)) + 1):
                    t = (k - p[axis]) / d[axis]
                    if 0 <= t <= 1:
                        ts.add(t)
        ts = sorted(ts)
        checks = ts + [0.5 * (a + b) for a, b in zip(ts[:-1], ts[1:])]
        for t in checks:
            x, y = p + t * d
            cells = touching_free_cells(cost, x, y)
            if not cells or not _edge_connected(cells):
                bad.append((float(x), float(y)))
    return bad


def assert_path_respects_walls(cost, path):
    """Fail if ``path`` enters an obstacle, runs between two, or slips through a diagonal wall."""
    bad = path_violations(cost, path)
    assert not bad, f'the path breaks a wall at {bad[:5]}'


def closed_corners(cost):
    """Bool [H + 1, W + 1]: corners where two free cells touch only diagonally."""
    h, w = cost.shape
    wall = np.ones((h + 2, w + 2), dtype=bool)
    wall[1:-1, 1:-1] = ~np.isfinite(cost)
    a, b, c, d = wall[:-1, :-1], wall[:-1, 1:], wall[1:, :-1], wall[1:, 1:]
    return (a & d & ~b & ~c) | (b & c & ~a & ~d)


def diagonal_wall(size, direction=1, steep=1, transpose=False, thickness=1):
    """
    Return a cost map of ones [size, size] cut from side to side by a staircase wall.

    Row i holds wall cells from column ``j(i)`` on, ``thickness`` of them, with
    ``j(i) = i // steep`` (``direction`` 1) or ``size - 1 - i // steep`` (-1):
    with thickness 1, consecutive steps touch only at a corner. ``transpose``
    gives the shallow wall of the same slope.
    """
    cost = np.ones((size, size))
    for i in range(size):
        j = i // steep if direction == 1 else size - 1 - i // steep
        cost[i, j:j + thickness] = np.inf
    return cost.T.copy() if transpose else cost
