"""
Path extraction: follow a search's node values from the start to the goal.

From the start, repeatedly move to the point that minimises step cost plus
interpolated value: at a node, the ComputeCost choice (which may end on an edge
``s1-s2`` or run along an edge and then cut to ``s2``); at a point on an edge or
inside a cell, the best point of each edge of the cells it touches (closed form: the
stationary point of ``c |p - q(t)| + g(t)`` on the edge) and the edge's own
endpoints. Whenever the goal lies in a cell the point touches, going straight to it
is a candidate too. A move that ends inside an edge is scored with one step of
lookahead. The vertices lie on cell edges. Where the interpolated values lead
round in a cycle, :func:`extract` falls back to a steepest descent over the nodes
(:func:`descend_path`), which always ends.
"""

import math

import numba
import numpy as np

from .geometry import segment_cost, touching_cells
from .interpolation import CELL_B, CELL_C, compute_cost, DIRS, S1, S2, SQRT2
from .results import BUFFER_FULL, EXTRACTION_FAILED, NO_PATH, OK
from .search import SEED_RADIUS

# Coordinates within this distance of a grid line are put on it.
SNAP = 1e-9


@numba.njit(cache=True, nogil=True)
def snap(v):
    r = round(v)
    return r if abs(v - r) < SNAP else v


@numba.njit(cache=True, nogil=True)
def is_node(x, y):
    return x == math.floor(x) and y == math.floor(y)


@numba.njit(cache=True, nogil=True)
def _near_goal(px, py, gx, gy):
    """Whether p may go straight to the goal (the search's seeded window)."""
    return abs(px - gx) <= SEED_RADIUS and abs(py - gy) <= SEED_RADIUS


@numba.njit(cache=True, nogil=True)
def _add_candidate(cand, n, step, rest, qx, qy):
    """Append the move to (qx, qy) costing ``step``, ``rest`` beyond it."""
    if step + rest < np.inf:
        cand[n, 0] = step + rest
        cand[n, 1] = qx
        cand[n, 2] = qy
        cand[n, 3] = step
        n += 1
    return n


@numba.njit(cache=True, nogil=True)
def _cell_edge(r, c, e):
    """Return edge ``e`` (0 to 3: bottom, top, left, right) of cell (r, c) as (ai, aj, bi, bj)."""
    if e == 0:
        return r, c, r, c + 1
    if e == 1:
        return r + 1, c, r + 1, c + 1
    if e == 2:
        return r, c, r + 1, c
    return r, c + 1, r + 1, c + 1


@numba.njit(cache=True, nogil=True)
def _edge_point(px, py, ax, ay, bx, by, ga, gb, cost):
    """
    Return (t, step): the point A + t (B - A) inside edge A-B best reached from p.

    It minimises ``cost |p - q(t)| + ga + t (gb - ga)``: the stationary point
    ``t = t0 - k d / sqrt(cost^2 - k^2)`` (``t0``, ``d`` the foot and length of
    the perpendicular from p, ``k = gb - ga``), with ``step = cost |p - q(t)|``;
    ``step`` is ``inf`` where there is none strictly inside (p on the edge's line,
    ``|k| >= cost``, or t outside (0, 1)).
    """
    ex = bx - ax
    ey = by - ay
    t0 = (px - ax) * ex + (py - ay) * ey
    d = abs((px - ax) * ey - (py - ay) * ex)
    k = gb - ga
    if d > 0.0 and abs(k) < cost:
        t = t0 - k * d / math.sqrt(cost * cost - k * k)
        if 0.0 < t < 1.0:
            return t, cost * math.sqrt(d * d + (t - t0) * (t - t0))
    return 0.0, np.inf


@numba.njit(cache=True, nogil=True)
def _moves_from_point(padded, values, px, py, gx, gy, cand, corners):
    """
    List the moves from a point p that is not a node, scored by interpolated values.

    For each cell p touches and each of its edges A-B: the endpoints (exact
    segment cost plus their value) and the point ``q(t) = A + t (B - A)``
    minimising ``c |p - q(t)| + g_A + t (g_B - g_A)`` (``c`` the cell's cost):
    its stationary point ``t = t0 - k d / sqrt(c^2 - k^2)``, with ``t0`` and ``d``
    the foot and length of the perpendicular from p and ``k = g_B - g_A``.
    Also the goal, if p lies in its seeded window. Fills ``cand`` [K, 4] with rows
    (score, qx, qy, step cost) and returns K. ``corners`` [3, 3] is scratch: the
    segment cost from p to each corner of the (at most 2 x 2) touched cells, which
    the cells' edges share (6 segments where the edges name 16).
    """
    h = padded.shape[0] - 2
    w = padded.shape[1] - 2
    n = 0
    if _near_goal(px, py, gx, gy):
        n = _add_candidate(cand, n, segment_cost(padded, px, py, gx, gy), 0.0, gx, gy)
    r0, r1, c0, c1 = touching_cells(px, py, h, w)
    for i in range(r1 - r0 + 2):
        for j in range(c1 - c0 + 2):
            corners[i, j] = segment_cost(padded, px, py, float(c0 + j), float(r0 + i))
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            cost = padded[r + 1, c + 1]
            for e in range(4):
                ai, aj, bi, bj = _cell_edge(r, c, e)
                ga = values[ai + 1, aj + 1]
                gb = values[bi + 1, bj + 1]
                ax, ay, bx, by = float(aj), float(ai), float(bj), float(bi)
                n = _add_candidate(cand, n, corners[ai - r0, aj - c0], ga, ax, ay)
                n = _add_candidate(cand, n, corners[bi - r0, bj - c0], gb, bx, by)
                if cost < np.inf and ga < np.inf and gb < np.inf:
                    t, step = _edge_point(px, py, ax, ay, bx, by, ga, gb, cost)
                    if step < np.inf:
                        n = _add_candidate(cand, n, step, ga + t * (gb - ga),
                                           snap(ax + t * (bx - ax)), snap(ay + t * (by - ay)))
    return n


@numba.njit(cache=True, nogil=True)
def _point_value_below(padded, values, qx, qy, gx, gy, step, best):
    """
    Return the value of point q where ``step`` plus it can be below ``best``, else ``inf``.

    A point's value: a node's own, else the least score of the moves
    :func:`_moves_from_point` lists from it. What extraction's lookahead needs: it
    takes a move costing ``step`` to q only if ``step + value(q) < best``. The same
    moves and scores (so the same value, bit for bit, where it counts), but each
    corner once (the cells' edges name it up to four times), no positions, and a
    move is skipped where ``step`` plus a lower bound on its score is not below
    ``best``: a corner's score is its segment's cost plus its value, at least the
    value; a point inside an edge scores its segment plus a value between the edge's
    ends', at least the lesser less rounding. A skipped move cannot be the one that
    wins (float addition is monotone). Most corners' segments are skipped so.
    """
    if qx == gx and qy == gy:
        return 0.0
    if is_node(qx, qy):
        return values[int(qy) + 1, int(qx) + 1]
    h = padded.shape[0] - 2
    w = padded.shape[1] - 2
    low = np.inf
    if _near_goal(qx, qy, gx, gy) and step + 0.0 < best:
        low = segment_cost(padded, qx, qy, gx, gy) + 0.0
    r0, r1, c0, c1 = touching_cells(qx, qy, h, w)
    for i in range(r0, r1 + 2):
        for j in range(c0, c1 + 2):
            g = values[i + 1, j + 1]
            if step + g < best:
                low = min(low, segment_cost(padded, qx, qy, float(j), float(i)) + g)
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            cost = padded[r + 1, c + 1]
            if cost == np.inf:
                continue
            for e in range(4):
                ai, aj, bi, bj = _cell_edge(r, c, e)
                ga = values[ai + 1, aj + 1]
                gb = values[bi + 1, bj + 1]
                # ga + t (gb - ga) rounds to no less than the lesser end by more than
                # 2^-50 of the greater (a relative error of a few units in the last place).
                if not (ga < np.inf and gb < np.inf
                        and step + (min(ga, gb) - 2.0 ** -50 * max(ga, gb)) < best):
                    continue
                t, move = _edge_point(qx, qy, float(aj), float(ai), float(bj), float(bi), ga,
                                      gb, cost)
                low = min(low, move + (ga + t * (gb - ga)))
    return low


@numba.njit(cache=True, nogil=True)
def _was_visited(visited, i, j):
    if 0 <= i < visited.shape[0] and 0 <= j < visited.shape[1]:
        return visited[i, j]
    return False


@numba.njit(cache=True, nogil=True)
def extract_path(padded, values, sx, sy, gx, gy, out):
    """
    Follow the interpolated values from (sx, sy) to the goal.

    A move that ends inside an edge is scored with one step of lookahead (its
    step cost plus the best move from its end point), not by the linear
    interpolation alone: interpolation can promise a value along an edge that
    no move from there achieves. Moves ending on a node or the goal are exact.
    Writes the polyline into ``out`` [cap, 2]; returns (n_points, value at the
    start, status) with status ``OK``, ``NO_PATH``, ``EXTRACTION_FAILED`` or
    ``BUFFER_FULL``.
    """
    h = padded.shape[0] - 2
    w = padded.shape[1] - 2
    cap = out.shape[0]
    cand = np.empty((32, 4))
    corners = np.empty((3, 3))
    # Nodes the path has passed: never moved to again, so the path cannot cycle
    # between nodes whose interpolated values the lookahead does not confirm.
    visited = np.zeros((h + 1, w + 1), dtype=np.bool_)
    px = sx
    py = sy
    out[0, 0] = sx
    out[0, 1] = sy
    n = 1
    start_value = np.inf
    max_steps = 4 * (h + 1) * (w + 1) + 16
    # Brent's cycle check. A move is a function of the point and the nodes passed,
    # and a node is never passed twice, so between two nodes a path that comes back
    # to a point it has left goes round for ever: it fails there, not after
    # max_steps (loss-augmented maps, with their valleys along a demonstration, do
    # lead round so now and then).
    mark_x = px
    mark_y = py
    since_mark = 0
    mark_every = 1
    for step in range(max_steps):
        if px == gx and py == gy:
            return n, (0.0 if step == 0 else start_value), OK
        best = np.inf
        qx = px
        qy = py
        q2x = np.nan
        q2y = np.nan
        if is_node(px, py):
            i = int(py)
            j = int(px)
            if values[i + 1, j + 1] == np.inf:
                return n, np.inf, NO_PATH
            visited[i, j] = True
            mark_x = px         # the nodes passed changed: look for a cycle afresh
            mark_y = py
            since_mark = 0
            mark_every = 1
            if step == 0:
                start_value = values[i + 1, j + 1]
            if _near_goal(px, py, gx, gy):
                best = segment_cost(padded, px, py, gx, gy)
                qx = gx
                qy = gy
            for k in range(8):
                s1i = i + S1[k, 0]
                s1j = j + S1[k, 1]
                s2i = i + S2[k, 0]
                s2j = j + S2[k, 1]
                g1v = values[s1i + 1, s1j + 1]
                g2v = values[s2i + 1, s2j + 1]
                c = padded[i + CELL_C[k, 0] + 1, j + CELL_C[k, 1] + 1]
                b = padded[i + CELL_B[k, 0] + 1, j + CELL_B[k, 1] + 1]
                s1_free = not _was_visited(visited, s1i, s1j)
                s2_free = not _was_visited(visited, s2i, s2j)
                # The plain 8-connected moves, exact.
                v = min(c, b) + g1v
                if v < best and s1_free:
                    best = v
                    qx, qy, q2x, q2y = float(s1j), float(s1i), np.nan, np.nan
                v = c * SQRT2 + g2v
                if v < best and s2_free:
                    best = v
                    qx, qy, q2x, q2y = float(s2j), float(s2i), np.nan, np.nan
                v, kind, t = compute_cost(g1v, g2v, c, b)
                if kind == 3:
                    x = snap(s1j + t * (s2j - s1j))
                    y = snap(s1i + t * (s2i - s1i))
                    step_cost = c * math.sqrt(1.0 + t * t)
                    v = step_cost + _point_value_below(padded, values, x, y, gx, gy, step_cost,
                                                       best)
                    if v < best:
                        best = v
                        qx, qy, q2x, q2y = x, y, np.nan, np.nan
                elif kind == 4 and v < best and s2_free:
                    best = v
                    qx = snap(j + t * (s1j - j))
                    qy = snap(i + t * (s1i - i))
                    q2x, q2y = float(s2j), float(s2i)
        else:
            m_moves = _moves_from_point(padded, values, px, py, gx, gy, cand, corners)
            for m in range(m_moves):
                x = cand[m, 1]
                y = cand[m, 2]
                v = cand[m, 0]
                if x == gx and y == gy:
                    pass
                elif is_node(x, y):
                    if _was_visited(visited, int(y), int(x)):
                        continue
                else:
                    v = cand[m, 3] + _point_value_below(padded, values, x, y, gx, gy, cand[m, 3],
                                                        best)
                if v < best:
                    best = v
                    qx = x
                    qy = y
            if step == 0:
                # A start off the nodes: its value by the same rule as the moves.
                start_value = best
        if best == np.inf:
            return n, start_value, NO_PATH if step == 0 else EXTRACTION_FAILED
        if qx == px and qy == py and not (q2x == q2x):
            return n, start_value, EXTRACTION_FAILED
        if qx != px or qy != py:
            if n >= cap:
                return n, start_value, BUFFER_FULL
            out[n, 0] = qx
            out[n, 1] = qy
            n += 1
        if q2x == q2x:
            if n >= cap:
                return n, start_value, BUFFER_FULL
            out[n, 0] = q2x
            out[n, 1] = q2y
            n += 1
            qx, qy = q2x, q2y
        px, py = qx, qy
        if px == mark_x and py == mark_y:
            return n, start_value, EXTRACTION_FAILED
        since_mark += 1
        if since_mark == mark_every:
            mark_x = px
            mark_y = py
            since_mark = 0
            mark_every *= 2
    return n, start_value, EXTRACTION_FAILED


@numba.njit(cache=True, nogil=True)
def descend_path(padded, values, sx, sy, gx, gy, out):
    """
    Fallback extraction: steepest descent of the node values over 8-connected moves.

    Every node value the search sets comes from a neighbour of strictly lower
    value reached by an axis or diagonal move through a free cell (kinds 1 to 4
    of :func:`compute_cost` all end at such a neighbour), or from the straight
    segment to the goal (a seed). So moving to the neighbour minimising
    ``step + value`` among lower ones always ends, at a seeded node, from which
    the path goes straight to the goal. Used only when :func:`extract_path`
    fails (a cycle of interpolated values the lookahead does not confirm).
    Returns (n_points, status).
    """
    h = padded.shape[0] - 2
    w = padded.shape[1] - 2
    cap = out.shape[0]
    out[0, 0] = sx
    out[0, 1] = sy
    n = 1
    px, py = sx, sy
    if not is_node(px, py):
        # Into the best corner of the cells around the start.
        best = np.inf
        r0, r1, c0, c1 = touching_cells(px, py, h, w)
        for r in range(r0, r1 + 2):
            for c in range(c0, c1 + 2):
                v = segment_cost(padded, px, py, float(c), float(r)) + values[r + 1, c + 1]
                if v < best:
                    best = v
                    qx, qy = float(c), float(r)
        if _near_goal(px, py, gx, gy) and segment_cost(padded, px, py, gx, gy) <= best:
            out[1, 0] = gx
            out[1, 1] = gy
            return 2, OK
        if best == np.inf:
            return n, NO_PATH
        out[n, 0] = qx
        out[n, 1] = qy
        n += 1
        px, py = qx, qy
    for _ in range((h + 1) * (w + 1) + 1):
        i = int(py)
        j = int(px)
        g = values[i + 1, j + 1]
        if g == np.inf:
            return n, NO_PATH
        if n >= cap:
            return n, BUFFER_FULL
        if _near_goal(px, py, gx, gy) and segment_cost(padded, px, py, gx, gy) <= g * (1 + 1e-12):
            if px != gx or py != gy:
                out[n, 0] = gx
                out[n, 1] = gy
                n += 1
            return n, OK
        best = np.inf
        for m in range(8):
            di = DIRS[m, 0]
            dj = DIRS[m, 1]
            gn = values[i + di + 1, j + dj + 1]
            if gn >= g:
                continue
            if di == 0 or dj == 0:
                # Axis move: the cheaper of the two cells beside the edge.
                if di == 0:
                    step = min(padded[i, j + min(dj, 0) + 1], padded[i + 1, j + min(dj, 0) + 1])
                else:
                    step = min(padded[i + min(di, 0) + 1, j], padded[i + min(di, 0) + 1, j + 1])
            else:
                step = SQRT2 * padded[i + min(di, 0) + 1, j + min(dj, 0) + 1]
            if step + gn < best:
                best = step + gn
                qx, qy = float(j + dj), float(i + di)
        if best == np.inf:
            return n, EXTRACTION_FAILED
        out[n, 0] = qx
        out[n, 1] = qy
        n += 1
        px, py = qx, qy
    return n, EXTRACTION_FAILED


@numba.njit(cache=True, nogil=True)
def extract(padded, values, sx, sy, gx, gy, out):
    """Path extraction with its fallback: (n_points, value, status)."""
    n, value, status = extract_path(padded, values, sx, sy, gx, gy, out)
    if status == EXTRACTION_FAILED:
        n, status = descend_path(padded, values, sx, sy, gx, gy, out)
    return n, value, status
