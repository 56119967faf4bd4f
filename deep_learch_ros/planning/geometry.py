"""
Exact integration of a per-cell cost along polylines on a grid.

Coordinates follow the planner's convention (see :mod:`deep_learch_ros.planning`):
``x`` is the column, ``y`` the row, both continuous; cell ``(r, c)`` covers
``x in [c, c+1]`` and ``y in [r, r+1]``.

A segment is cut where it crosses the grid lines ``x = k`` and ``y = k``. Each
piece lies in one cell, except a piece running *along* a grid line, which
borders two cells: moving along the edge between two cells costs the cheaper of
them (the Field D* convention), and outside the map costs ``inf``.

A diagonal wall is a wall: a corner whose two cells on one diagonal are both
obstacles (:func:`pinched`) is closed to paths, since a path through it would
slip between two obstacle cells that touch only at that corner. Every
rasterised diagonal wall is a staircase of such corners.

The kernels work on a cost map padded with one ring of ``inf`` cells
(:func:`pad_cost`), so cell ``(r, c)`` is ``padded[r + 1, c + 1]`` and no bounds
checks are needed for the cells beside the map's border.
"""

import math

import numba
import numpy as np

from .errors import InvalidCostMapError

_EDGE_TOL = 1e-9


def validate_cost(cost) -> np.ndarray:
    """
    Return ``cost`` as a float64 array [H, W] or [B, H, W], or raise.

    Raises :class:`InvalidCostMapError` unless every entry is positive (finite
    or ``inf`` for an obstacle).
    """
    arr = np.asarray(cost)
    if arr.dtype.kind not in 'fiu' or arr.ndim not in (2, 3) or min(arr.shape, default=0) < 1:
        raise InvalidCostMapError(
            f'a cost map is a non-empty 2D array of numbers, got shape {arr.shape} '
            f'dtype {arr.dtype}')
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if _count_not_positive(arr.reshape(-1)):        # NaN is not positive either
        if np.isnan(arr).any():
            raise InvalidCostMapError('the cost map has NaN entries')
        raise InvalidCostMapError(
            f'costs must be positive (inf for obstacles); the smallest is {arr.min()}')
    return arr


@numba.njit(cache=True, nogil=True)
def _count_not_positive(flat):
    """
    Count the entries of ``flat`` [N] that are not above 0 (NaN among them).

    One pass with no temporary: numpy's ``(arr > 0).all()`` writes a bool array as
    large as the maps, whose pages a large batch faults in anew at every call.
    """
    bad = 0
    for i in range(flat.shape[0]):
        bad += not (flat[i] > 0.0)
    return bad


def pad_cost(cost: np.ndarray) -> np.ndarray:
    """Return ``cost`` [H, W] as float64 [H + 2, W + 2] with an ``inf`` border."""
    h, w = cost.shape
    padded = np.full((h + 2, w + 2), np.inf)
    padded[1:-1, 1:-1] = cost
    return padded


@numba.njit(cache=True, nogil=True)
def pinched(padded, i, j):
    """
    Whether corner node (i, j) (row, column of corners) is closed to paths.

    Its four cells are padded ``[i, j]``, ``[i, j + 1]``, ``[i + 1, j]`` and
    ``[i + 1, j + 1]``; it is closed when both cells of one diagonal are
    obstacles and both of the other are free: two free cells that touch only
    there. (With three or four obstacle cells no path can cross the corner
    anyway, and a map corner, three cells of padding, stays open.)
    """
    a = padded[i, j] == np.inf
    b = padded[i, j + 1] == np.inf
    c = padded[i + 1, j] == np.inf
    d = padded[i + 1, j + 1] == np.inf
    return (a and d and not (b or c)) or (b and c and not (a or d))


def closed_corners(cost: np.ndarray) -> np.ndarray:
    """Return bool [H + 1, W + 1]: the corners of ``cost`` [H, W] that :func:`pinched` closes."""
    wall = np.isinf(pad_cost(np.asarray(cost, dtype=np.float64)))
    a, b, c, d = wall[:-1, :-1], wall[:-1, 1:], wall[1:, :-1], wall[1:, 1:]
    return (a & d & ~b & ~c) | (b & c & ~a & ~d)


@numba.njit(cache=True, nogil=True)
def _at_pinched_corner(padded, x, y):
    """Whether the point (x, y) is a corner node closed by :func:`pinched`."""
    j = round(x)
    i = round(y)
    if abs(x - j) >= _EDGE_TOL or abs(y - i) >= _EDGE_TOL:
        return False
    i = int(i)
    j = int(j)
    if i < 0 or j < 0 or i > padded.shape[0] - 2 or j > padded.shape[1] - 2:
        return False
    return pinched(padded, i, j)


@numba.njit(cache=True, nogil=True)
def _next_crossing(p0, d):
    """Parameter step and first crossing of the grid lines along one axis."""
    if d > 0.0:
        return (math.floor(p0) + 1.0 - p0) / d, 1.0 / d
    if d < 0.0:
        return (p0 - (math.ceil(p0) - 1.0)) / -d, -1.0 / d
    return np.inf, np.inf


@numba.njit(cache=True, nogil=True)
def _piece_cells(x0, y0, dx, dy, xm, ym):
    """
    Cells a piece with midpoint (xm, ym) lies in: (r, c, r2, c2) padded.

    ``r2, c2`` is the second cell of a piece along a grid line, else ``-1``.
    """
    if dx == 0.0 and abs(x0 - round(x0)) < _EDGE_TOL:
        c = int(round(x0))
        r = int(math.floor(ym))
        return r + 1, c, r + 1, c + 1          # left and right of x = c
    if dy == 0.0 and abs(y0 - round(y0)) < _EDGE_TOL:
        r = int(round(y0))
        c = int(math.floor(xm))
        return r, c + 1, r + 1, c + 1          # below and above y = r
    return int(math.floor(ym)) + 1, int(math.floor(xm)) + 1, -1, -1


@numba.njit(cache=True, nogil=True)
def _clip_cell(padded_shape, r, c):
    """Clamp a padded cell index to the padded array (outside is ``inf``)."""
    r = min(max(r, 0), padded_shape[0] - 1)
    c = min(max(c, 0), padded_shape[1] - 1)
    return r, c


@numba.njit(cache=True, nogil=True)
def segment_cost(padded, x0, y0, x1, y1):
    """
    Integral of cell cost along the segment (x0, y0) -> (x1, y1).

    ``padded`` is a cost map from :func:`pad_cost`. Returns ``inf`` if the
    segment crosses an obstacle cell, leaves the map or touches a closed
    corner (:func:`pinched`), its ends included.
    """
    dx = x1 - x0
    dy = y1 - y0
    length = math.sqrt(dx * dx + dy * dy)
    if _at_pinched_corner(padded, x0, y0) or _at_pinched_corner(padded, x1, y1):
        return np.inf
    if length == 0.0:
        return 0.0
    tx, stx = _next_crossing(x0, dx)
    ty, sty = _next_crossing(y0, dy)
    t = 0.0
    total = 0.0
    while t < 1.0:
        t_end = min(tx, ty, 1.0)
        # A corner can only be met where the segment crosses a grid line.
        if t_end < 1.0 and _at_pinched_corner(padded, x0 + t_end * dx, y0 + t_end * dy):
            return np.inf
        if t_end > t:
            tm = 0.5 * (t + t_end)
            r, c, r2, c2 = _piece_cells(x0, y0, dx, dy, x0 + tm * dx, y0 + tm * dy)
            r, c = _clip_cell(padded.shape, r, c)
            cell_cost = padded[r, c]
            if r2 >= 0:
                r2, c2 = _clip_cell(padded.shape, r2, c2)
                cell_cost = min(cell_cost, padded[r2, c2])
            if cell_cost == np.inf:
                return np.inf
            total += (t_end - t) * length * cell_cost
        if tx <= t_end:
            tx += stx
        if ty <= t_end:
            ty += sty
        t = t_end
    return total


@numba.njit(cache=True, nogil=True)
def polyline_cost(padded, path):
    """Integral of cell cost along a polyline ``path`` [n, 2] of (x, y)."""
    total = 0.0
    for k in range(path.shape[0] - 1):
        total += segment_cost(padded, path[k, 0], path[k, 1], path[k + 1, 0], path[k + 1, 1])
    return total


@numba.njit(cache=True, nogil=True)
def accumulate_cell_lengths(padded, path, out):
    """
    Add the length of ``path`` [n, 2] inside each cell to ``out`` [H, W].

    A piece along the edge between two cells goes to the cheaper of them by
    ``padded`` (ties and an all-ones map: split equally), so that
    ``sum(cost * out) == polyline_cost(padded, path)`` holds exactly.
    """
    h, w = out.shape
    for k in range(path.shape[0] - 1):
        x0, y0 = path[k, 0], path[k, 1]
        dx = path[k + 1, 0] - x0
        dy = path[k + 1, 1] - y0
        length = math.sqrt(dx * dx + dy * dy)
        if length == 0.0:
            continue
        tx, stx = _next_crossing(x0, dx)
        ty, sty = _next_crossing(y0, dy)
        t = 0.0
        while t < 1.0:
            t_end = min(tx, ty, 1.0)
            if t_end > t:
                tm = 0.5 * (t + t_end)
                r, c, r2, c2 = _piece_cells(x0, y0, dx, dy, x0 + tm * dx, y0 + tm * dy)
                piece = (t_end - t) * length
                inside = 1 <= r <= h and 1 <= c <= w
                if r2 >= 0:
                    inside2 = 1 <= r2 <= h and 1 <= c2 <= w
                    a = padded[r, c] if inside else np.inf
                    b = padded[r2, c2] if inside2 else np.inf
                    if inside and inside2 and a == b:
                        out[r - 1, c - 1] += 0.5 * piece
                        out[r2 - 1, c2 - 1] += 0.5 * piece
                    elif inside and (a < b or not inside2):
                        out[r - 1, c - 1] += piece
                    elif inside2:
                        out[r2 - 1, c2 - 1] += piece
                elif inside:
                    out[r - 1, c - 1] += piece
            if tx <= t_end:
                tx += stx
            if ty <= t_end:
                ty += sty
            t = t_end


def _as_path(path) -> np.ndarray:
    arr = np.ascontiguousarray(path, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise ValueError(f'a path is an [n, 2] array of (x, y) points, got shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError('a path has a NaN or infinite coordinate')
    return arr


def path_cost(cost: np.ndarray, path) -> float:
    """
    Exact integral of ``cost`` [H, W] along the polyline ``path`` [n, 2].

    Each segment's length inside each cell times that cell's cost; along an
    edge between two cells, the cheaper one. ``inf`` if the path crosses an
    obstacle cell, leaves the map or passes a closed corner (:func:`pinched`).
    """
    return float(polyline_cost(pad_cost(validate_cost(cost)), _as_path(path)))


def cell_lengths(path, shape, cost: np.ndarray = None) -> np.ndarray:
    """
    Length of the polyline ``path`` [n, 2] inside each cell, dense [H, W].

    Parts of the path outside the map are ignored. A part running along the
    edge between two cells is given to the cheaper cell of ``cost`` [H, W] when
    it is passed (so ``(cost * cell_lengths(p, shape, cost)).sum()`` equals
    ``path_cost(cost, p)``), and split equally between the two without it.
    """
    h, w = int(shape[0]), int(shape[1])
    if cost is None:
        padded = np.ones((h + 2, w + 2))
    else:
        if np.shape(cost) != (h, w):
            raise ValueError(f'cost has shape {np.shape(cost)}, expected {(h, w)}')
        padded = pad_cost(np.asarray(cost, dtype=np.float64))
    out = np.zeros((h, w))
    accumulate_cell_lengths(padded, _as_path(path), out)
    return out


@numba.njit(cache=True, nogil=True)
def _lengths_per_map(padded, points, offsets, map_index, sign, out, touched):
    """Add ``sign[b]`` x the cell lengths of path b to ``out[map_index[b]]``."""
    h = out.shape[1]
    w = out.shape[2]
    scratch = np.zeros((h, w))
    for b in range(map_index.shape[0]):
        m = map_index[b]
        path = points[offsets[b]:offsets[b + 1]]
        scratch[:, :] = 0.0
        accumulate_cell_lengths(padded[m], path, scratch)
        for r in range(h):
            for c in range(w):
                if scratch[r, c] > 0.0:
                    out[m, r, c] += sign[b] * scratch[r, c]
                    touched[m, r, c] = True


def signed_cell_lengths(costs: np.ndarray, points: np.ndarray, offsets: np.ndarray,
                        map_index: np.ndarray, sign: np.ndarray):
    """
    Sum ``sign[b] * cell_lengths(path b)`` per map: returns (sums, touched) [M, H, W].

    ``costs`` [M, H, W] decide which cell an edge-running piece belongs to (the
    cheaper, as in :func:`cell_lengths`); path b is
    ``points[offsets[b]:offsets[b + 1]]`` on map ``map_index[b]``; ``touched``
    marks the cells some path passes through.
    """
    costs = np.asarray(costs, dtype=np.float64)
    m, h, w = costs.shape
    padded = np.full((m, h + 2, w + 2), np.inf)
    padded[:, 1:-1, 1:-1] = costs
    out = np.zeros((m, h, w))
    touched = np.zeros((m, h, w), dtype=np.bool_)
    _lengths_per_map(padded, np.ascontiguousarray(points, dtype=np.float64),
                     np.ascontiguousarray(offsets, dtype=np.int64),
                     np.ascontiguousarray(map_index, dtype=np.int64),
                     np.ascontiguousarray(sign, dtype=np.float64), out, touched)
    return out, touched


@numba.njit(cache=True, nogil=True)
def _costs_per_path(padded, points, offsets, map_index, out):
    for b in range(map_index.shape[0]):
        out[b] = polyline_cost(padded[map_index[b]], points[offsets[b]:offsets[b + 1]])


def path_costs(costs: np.ndarray, points: np.ndarray, offsets: np.ndarray,
               map_index: np.ndarray) -> np.ndarray:
    """
    Return the exact cost [B] of each flat-stored path b on ``costs[map_index[b]]``.

    ``costs`` [M, H, W]; path b is ``points[offsets[b]:offsets[b + 1]]``; the
    batched form of :func:`path_cost`.
    """
    costs = validate_cost(costs)
    m, h, w = costs.shape
    padded = np.full((m, h + 2, w + 2), np.inf)
    padded[:, 1:-1, 1:-1] = costs
    out = np.empty(len(offsets) - 1)
    _costs_per_path(padded, np.ascontiguousarray(points, dtype=np.float64),
                    np.ascontiguousarray(offsets, dtype=np.int64),
                    np.ascontiguousarray(map_index, dtype=np.int64), out)
    return out


@numba.njit(cache=True, nogil=True)
def touching_range(v, n):
    """Cells along one axis (n of them) whose closure holds coordinate v."""
    f = int(math.floor(v))
    if v == f:
        return max(f - 1, 0), min(f, n - 1)
    return f, f


@numba.njit(cache=True, nogil=True)
def touching_cells(x, y, h, w):
    """Cells whose closure holds (x, y): (r0, r1, c0, c1), inclusive ranges."""
    r0, r1 = touching_range(y, h)
    c0, c1 = touching_range(x, w)
    return r0, r1, c0, c1
