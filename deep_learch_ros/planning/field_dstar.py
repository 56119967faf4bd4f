"""
Field D* (Ferguson & Stentz, 2006) on a grid of per-cell costs: the planning API.

Conventions
-----------
* Grid coordinates are continuous: ``x`` is the column, ``y`` the row. Cell
  ``(r, c)`` covers ``x in [c, c+1]``, ``y in [r, r+1]``. The search's nodes
  are the cell corners, node ``(i, j)`` at ``(x, y) = (j, i)``; an ``H x W``
  map has ``(H + 1) x (W + 1)`` nodes.
* Costs are positive floats per unit length; ``inf`` is an obstacle. Moving
  through a cell costs its cost times the length inside it; moving along the
  edge between two cells costs the cheaper of them.
* Start and goal are *connected exactly*, not snapped: any point of
  ``[0, W] x [0, H]`` that touches at least one free cell and is not a corner
  closed between two diagonal obstacle cells. The goal seeds the corners of the
  cells around it with the exact straight-line cost to it; the path leaves the
  start through the edges of the cells around the start.

The parts
---------
:mod:`.interpolation` (ComputeCost), :mod:`.queues`, :mod:`.workspace` and
:mod:`.search` compute the node values; :mod:`.extraction` follows them to a
path; :mod:`.geometry` integrates a path's exact cost. This module checks the
input, runs a search and an extraction per problem (:func:`plan`,
:func:`plan_many`), and returns :mod:`.results`.
"""

import numba
import numpy as np

from .errors import InvalidCostMapError, NoPathError, PointInObstacleError, \
    PointOutsideMapError
from .extraction import extract, is_node, SNAP
from .geometry import pad_cost, pinched, polyline_cost, touching_cells, validate_cost
from .results import BatchPlan, BUFFER_FULL, EXTRACTION_FAILED, NO_PATH, OK, Plan
from .search import finite_range, FOCUS, focus_pays, reads_are_final, search_begin, \
    search_expand, search_values
from .workspace import new_workspace, padded_view, Workspace, workspace_views

# A single plan's search stops this many times the largest cell cost (plus the focus)
# beyond the start's key (see _plan_one): the result does not depend on it, the time
# does; at 3 extraction's check nearly always passes at once (docs/planning.md) ...
STOP_MARGIN = 3.0
# ... and goes on with twice the margin this many times where it did not, then to its end.
RETRIES = 3


@numba.njit(cache=True, nogil=True)
def _plan_one(padded, sx, sy, gx, gy, out, work, stop_margin):
    """
    Search and extraction for one problem: (n_points, value, cost, status).

    The search runs in A*'s order towards the start (``FOCUS``; Dijkstra's
    where that cannot pay, :func:`focus_pays`) and stops a
    margin beyond the start's key (``stop_margin`` times the largest finite
    cost plus the focus); the path is extracted from the values closed so far.
    If extraction may have read a value the search had not finished, the same
    search goes on to twice the margin (and a cell more) and the path is
    extracted again, up to :data:`RETRIES` times, then to the search's end: the
    result is always the full search's.
    """
    low, top = finite_range(padded)
    focus = FOCUS * low if focus_pays(padded, sx, sy, gx, gy) else 0.0
    size = search_begin(padded, gx, gy, work, sx, sy, focus, low, top)
    # Behind the start a key grows by up to the cost plus ``focus`` a cell: the
    # margin covers what extraction reads there as it did in Dijkstra's order.
    margin = stop_margin * (top + focus)
    size, start_key = search_expand(padded, work, size, sx, sy, margin, np.inf)
    values = work[1].reshape(padded.shape[0] + 1, padded.shape[1] + 1)
    n, value, status = extract(padded, values, sx, sy, gx, gy, out)
    for retry in range(RETRIES + 1):
        if size == 0 or (status == OK and reads_are_final(padded, work[2], out[:n])):
            break
        margin = 2.0 * margin + top + focus if retry < RETRIES else np.inf
        size, start_key = search_expand(padded, work, size, sx, sy, margin, start_key)
        n, value, status = extract(padded, values, sx, sy, gx, gy, out)
    cost = polyline_cost(padded, out[:n]) if status == OK else np.inf
    return n, value, cost, status


@numba.njit(cache=True, nogil=True)
def _plan_in(cost, sx, sy, gx, gy, out, floats, ints, flags, stop_margin):
    """
    :func:`_plan_one` on ``cost`` [H, W] in a :class:`Workspace`'s buffers: what Python calls.

    ``cost`` C-contiguous float64; the padded map is made in the workspace.
    """
    h, w = cost.shape
    padded = padded_view(floats, h, w)
    padded[:] = np.inf
    padded[1:-1, 1:-1] = cost
    work = workspace_views(floats, ints, flags, h, w)
    return _plan_one(padded, sx, sy, gx, gy, out, work, stop_margin)


@numba.njit(cache=True, parallel=True, nogil=True)
def _plan_batch(costs, map_index, starts, goals, out, n_points, values, path_costs, status,
                n_chunks):
    """
    Plan every problem b on ``costs[map_index[b]]``, chunks in parallel.

    Each chunk reuses one workspace and padded map for all its problems. The
    GIL is released: a ROS node's callbacks keep running while a batch plans.
    """
    h = costs.shape[1]
    w = costs.shape[2]
    total = map_index.shape[0]
    for chunk in numba.prange(n_chunks):
        work = new_workspace(h, w)
        padded = np.full((h + 2, w + 2), np.inf)
        for b in range(chunk * total // n_chunks, (chunk + 1) * total // n_chunks):
            padded[1:-1, 1:-1] = costs[map_index[b]]
            n, v, c, s = _plan_one(padded, starts[b, 0], starts[b, 1],
                                   goals[b, 0], goals[b, 1], out[b], work, STOP_MARGIN)
            n_points[b] = n
            values[b] = v
            path_costs[b] = c
            status[b] = s


_IN_OBSTACLE = 1
_ON_CLOSED_CORNER = 2


@numba.njit(cache=True, nogil=True)
def _blocked_points(costs, map_index, points):
    """
    Why each point [B, 2] (inside its map ``costs[map_index[b]]``) cannot be an end.

    0: it touches a free cell and is not a closed corner; ``_IN_OBSTACLE``: every
    cell whose closure holds it is an obstacle; ``_ON_CLOSED_CORNER``: a corner
    node that :func:`geometry.pinched` closes (two diagonal obstacle cells).
    Returns int8 [B].
    """
    h = costs.shape[1]
    w = costs.shape[2]
    out = np.zeros(points.shape[0], dtype=np.int8)
    for k in range(points.shape[0]):
        cost = costs[map_index[k]]
        x = points[k, 0]
        y = points[k, 1]
        r0, r1, c0, c1 = touching_cells(x, y, h, w)
        free = False
        for r in range(r0, r1 + 1):
            for c in range(c0, c1 + 1):
                free = free or cost[r, c] < np.inf
        if not free:
            out[k] = _IN_OBSTACLE
        elif is_node(x, y) and 0 < x < w and 0 < y < h \
                and pinched(cost, int(y) - 1, int(x) - 1):
            # pinched reads a padded map at (i, j)..(i + 1, j + 1): here the
            # unpadded cells around node (y, x).
            out[k] = _ON_CLOSED_CORNER
    return out


def _validate_points(points, costs, map_index, name) -> np.ndarray:
    """
    Check points [B, 2] on maps ``costs[map_index]``; return them snapped, float64.

    Coordinates within 1e-9 of a grid line are moved onto it.
    """
    pts = np.array(points, dtype=np.float64, ndmin=2)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise PointOutsideMapError(f'{name} must be (x, y) points, got shape {pts.shape}')
    h, w = costs.shape[1:]
    if not np.isfinite(pts).all():
        raise PointOutsideMapError(f'{name} has a NaN or infinite coordinate')
    outside = (pts[:, 0] < 0) | (pts[:, 0] > w) | (pts[:, 1] < 0) | (pts[:, 1] > h)
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        raise PointOutsideMapError(
            f'{name} ({pts[k, 0]:g}, {pts[k, 1]:g}) lies outside the map [0, {w}] x [0, {h}]')
    # Snap coordinates within rounding error of a grid line onto it.
    near = np.abs(pts - np.round(pts)) < SNAP
    pts[near] = np.round(pts[near])
    blocked = _blocked_points(costs, map_index, pts)
    if blocked.any():
        k = int(np.flatnonzero(blocked)[0])
        where = ('in an obstacle' if blocked[k] == _IN_OBSTACLE
                 else 'on a corner between two obstacle cells')
        raise PointInObstacleError(f'{name} ({pts[k, 0]:g}, {pts[k, 1]:g}) lies {where}')
    return pts


_ONE_MAP = np.zeros(1, dtype=np.int64)


def _path_capacity(h: int, w: int) -> int:
    """Points kept per path in a batch; a longer path is planned again alone."""
    return 4 * (h + w) + 16


def _max_path_points(h: int, w: int) -> int:
    """Points a path can have: extraction stops after this many steps."""
    return 2 * (4 * (h + 1) * (w + 1) + 16) + 1


def plan_many(costs, starts, goals, map_index=None, chunk: int = 1024,
              progress=None) -> BatchPlan:
    """
    Plan many independent problems across all cores.

    ``costs`` [M, H, W] cost maps; ``starts``, ``goals`` [B, 2] (x, y);
    ``map_index`` [B] the map of each problem (default ``arange(B)``, M = B).
    Invalid maps or points raise; an unreachable goal gives status
    ``NO_PATH`` and cost ``inf`` for that problem only. ``progress``, if
    given, is called with the number of problems finished after each chunk.
    """
    problems = validate_problems(costs, starts, goals, map_index)
    return plan_validated(*problems, chunk=chunk, progress=progress)


def validate_problems(costs, starts, goals, map_index=None) -> tuple:
    """
    Check a batch of problems as :func:`plan_many` takes them; return them normalised.

    Returns (costs [M, H, W] float64, starts [B, 2], goals [B, 2] snapped,
    map_index [B] int64); raises what :func:`plan_many` raises for bad input.
    """
    costs = validate_cost(costs)
    if costs.ndim == 2:
        costs = costs[None]
    starts = np.atleast_2d(np.asarray(starts, dtype=np.float64))
    goals = np.atleast_2d(np.asarray(goals, dtype=np.float64))
    if map_index is None:
        map_index = np.arange(len(starts)) if len(costs) > 1 else np.zeros(len(starts), int)
    map_index = np.ascontiguousarray(map_index, dtype=np.int64)
    if starts.shape != goals.shape or starts.shape[1:] != (2,) or len(map_index) != len(starts):
        raise ValueError(f'starts {starts.shape}, goals {goals.shape} and map_index '
                         f'{map_index.shape} must be [B, 2], [B, 2] and [B]')
    if len(map_index) and (map_index.min() < 0 or map_index.max() >= len(costs)):
        raise ValueError(f'map_index must lie in [0, {len(costs)})')
    starts = _validate_points(starts, costs, map_index, 'start')
    goals = _validate_points(goals, costs, map_index, 'goal')
    return costs, starts, goals, map_index


def plan_validated(costs, starts, goals, map_index, chunk: int = 1024,
                   progress=None) -> BatchPlan:
    """:func:`plan_many` on problems :func:`validate_problems` has checked."""
    b_total = len(map_index)
    h, w = costs.shape[1:]
    cap = _path_capacity(h, w)
    paths, values, path_costs, status = [], np.empty(b_total), np.empty(b_total), np.empty(
        b_total, np.int64)
    # One path buffer for every chunk: a fresh one faulted its pages in again each chunk.
    chunk_out = np.empty((min(chunk, b_total), cap, 2))
    for lo in range(0, b_total, chunk):
        hi = min(lo + chunk, b_total)
        out = chunk_out[:hi - lo]
        n_points = np.empty(hi - lo, np.int64)
        _plan_batch(costs, map_index[lo:hi], starts[lo:hi], goals[lo:hi], out, n_points,
                    values[lo:hi], path_costs[lo:hi], status[lo:hi],
                    min(4 * numba.get_num_threads(), hi - lo))
        for k in range(hi - lo):
            b = lo + k
            if status[b] == BUFFER_FULL:
                # A winding path: rerun alone with a buffer that always fits.
                big = np.empty((_max_path_points(h, w), 2))
                n, values[b], path_costs[b], status[b] = _plan_in(
                    costs[map_index[b]], starts[b, 0], starts[b, 1], goals[b, 0],
                    goals[b, 1], big, *Workspace().buffers(h, w), STOP_MARGIN)
                paths.append(big[:n].copy())
            else:
                paths.append(out[k, :n_points[k]].copy())
            if status[b] == EXTRACTION_FAILED:
                raise RuntimeError(f'Field D* path extraction failed on problem {b}: '
                                   'please report this map')
            if status[b] != OK:
                paths[-1] = paths[-1][:0]
        if progress is not None:
            progress(hi - lo)
    lengths = np.array([len(p) for p in paths], dtype=np.int64)
    offsets = np.zeros(b_total + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    points = np.concatenate(paths) if paths else np.empty((0, 2))
    return BatchPlan(points, offsets, path_costs, values, status)


def plan(cost, start, goal, workspace: Workspace | None = None) -> Plan:
    """
    Plan from ``start`` to ``goal`` (x, y) on ``cost`` [H, W] with Field D*.

    ``workspace``: a :class:`Workspace` to plan in (one per thread), kept by a
    caller that plans again and again; without one the search's arrays are made
    for this plan. Raises :class:`InvalidCostMapError`,
    :class:`PointOutsideMapError`, :class:`PointInObstacleError` or
    :class:`NoPathError`.
    """
    cost = validate_cost(cost)
    if cost.ndim != 2:
        raise InvalidCostMapError(f'plan takes one [H, W] cost map, got shape {cost.shape}')
    s = _validate_points([start], cost[None], _ONE_MAP, 'start')[0]
    g = _validate_points([goal], cost[None], _ONE_MAP, 'goal')[0]
    h, w = cost.shape
    floats, ints, flags = (Workspace() if workspace is None else workspace).buffers(h, w)
    out = np.empty((_path_capacity(h, w), 2))
    n, value, path_cost_, status = _plan_in(cost, *s, *g, out, floats, ints, flags,
                                            STOP_MARGIN)
    if status == BUFFER_FULL:
        out = np.empty((_max_path_points(h, w), 2))
        n, value, path_cost_, status = _plan_in(cost, *s, *g, out, floats, ints, flags,
                                                STOP_MARGIN)
    if status == NO_PATH:
        raise NoPathError(f'the goal ({g[0]:g}, {g[1]:g}) cannot be reached from the start '
                          f'({s[0]:g}, {s[1]:g})')
    if status != OK:
        raise RuntimeError('Field D* path extraction failed: please report this map')
    return Plan(out[:n].copy(), float(path_cost_), float(value))


def value_function(cost, goal) -> np.ndarray:
    """Field D* value of every node for ``goal``: [H + 1, W + 1], ``inf`` unreachable."""
    cost = validate_cost(cost)
    if cost.ndim != 2:
        raise InvalidCostMapError(f'value_function takes one [H, W] cost map, got {cost.shape}')
    g = _validate_points([goal], cost[None], _ONE_MAP, 'goal')[0]
    return search_values(pad_cost(cost), g[0], g[1])[1:-1, 1:-1].copy()
