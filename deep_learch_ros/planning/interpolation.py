"""
Field D*'s interpolated node values: ComputeCost and the neighbour tables.

A node s's value comes from each of its 8 consecutive neighbour pairs ``(s1, s2)``
(``s1`` along an axis, ``s2`` diagonal, ``c`` the cell they span, ``b`` the cell
across the edge ``s-s1``): the path may cross ``c`` to any point of the edge
``s1-s2``, whose value is linear between ``g(s1)`` and ``g(s2)``, or run along
``s-s1`` for a while before cutting to ``s2`` (Ferguson & Stentz, 2006). Beyond
the paper the plain 8-connected moves (``min(c, b) + g(s1)`` and
``sqrt(2) c + g(s2)``) are candidates too, so a value is never worse than the
8-connected grid's: the paper's case analysis can miss the axis move when
``b < g(s1) - g(s2) < c``.

:func:`compute_cost` is the whole rule for one pair (extraction uses it);
:func:`axis_candidates` and :func:`diagonal_candidates` are the parts of it that a
neighbour's closing makes new (the search uses them).
"""

import math

import numba
import numpy as np

SQRT2 = math.sqrt(2.0)

# Neighbour directions (di, dj) = (row step, column step), counter-clockwise
# from +x: E, NE, N, NW, W, SW, S, SE.
DIRS = np.array([(0, 1), (1, 1), (1, 0), (1, -1),
                 (0, -1), (-1, -1), (-1, 0), (-1, 1)], dtype=np.int64)
# Pair k: axis neighbour DIRS[PAIR_AXIS[k]], diagonal DIRS[PAIR_DIAG[k]].
# Direction m belongs to pairs (m - 1) % 8 and m.
PAIR_AXIS = np.array([0, 2, 2, 4, 4, 6, 6, 0], dtype=np.int64)
PAIR_DIAG = np.array([1, 1, 3, 3, 5, 5, 7, 7], dtype=np.int64)


def _pair_tables():
    """
    Offsets of each pair's nodes and cells, relative to node (i, j).

    Returns [8, 2] arrays of (di, dj) for s1, s2, and of (dr, dc) for the cell
    ``c`` spanned by s, s1, s2 and the cell ``b`` across the edge s-s1.
    """
    s1 = DIRS[PAIR_AXIS]
    s2 = DIRS[PAIR_DIAG]
    cell_c = np.minimum(s2, 0)
    cell_b = cell_c.copy()
    horizontal = s1[:, 0] == 0
    cell_b[horizontal, 0] = np.minimum(-s2[horizontal, 0], 0)
    cell_b[~horizontal, 1] = np.minimum(-s2[~horizontal, 1], 0)
    return s1, s2, cell_c, cell_b


S1, S2, CELL_C, CELL_B = _pair_tables()


@numba.njit(cache=True, nogil=True)
def compute_cost(g1, g2, c, b):
    """
    Best value of node s through the pair (s1, s2).

    ``g1``, ``g2``: values of the axis and diagonal neighbours; ``c``: cost of
    the cell spanned by s, s1, s2; ``b``: the cell across the edge s-s1.
    Returns ``(value, kind, t)``: kind 1 along s-s1 to s1; 2 diagonal to s2;
    3 straight to the point ``s1 + t (s2 - s1)``; 4 along s-s1 for length
    ``t`` then straight to s2. ``kind`` 0 and ``inf`` when nothing is reachable.
    """
    best = np.inf
    kind = 0
    t = 0.0
    edge = min(c, b)
    if edge < np.inf and g1 < np.inf:
        best = edge + g1
        kind = 1
    if c < np.inf and g2 < np.inf:
        v = c * SQRT2 + g2
        if v < best:
            best = v
            kind = 2
        if g1 > g2:
            # Crossing c to the point of s1-s2 at y (value g1 - f y, f = g1 - g2) is
            # best at y = f / r, r = sqrt(c^2 - f^2), where c sqrt(1 + y^2) - f y = r;
            # if f > b, running along s-s1 for 1 - b / r first and then straight to
            # s2 is better, and costs r + b with r = sqrt(c^2 - b^2). One form, e =
            # min(f, b): r + e beyond g2, when e < r (past that the diagonal is best).
            f = g1 - g2
            e = min(f, b)
            if 2.0 * e * e < c * c:
                r = math.sqrt(c * c - e * e)
                v = r + e + g2
                if v < best:
                    best = v
                    if f <= b:
                        kind = 3
                        t = e / r
                    else:
                        kind = 4
                        t = 1.0 - e / r
    return best, kind, t


@numba.njit(cache=True, nogil=True)
def crossing(best, g1, g2, c, b):
    """Return the lesser of ``best`` and compute_cost's crossing of c (kinds 3, 4; g1 > g2)."""
    e = min(g1 - g2, b)
    if 2.0 * e * e < c * c:
        v = math.sqrt(c * c - e * e) + e + g2
        if v < best:
            return v
    return best


# A neighbour s's key is the least of every candidate of :func:`compute_cost` over its
# pairs, each evaluated as the pair's nodes close. When a node closes, only the
# candidates that involve it are new, so the search evaluates those alone (the key,
# the least of the same values, is the same bit for bit, with fewer loads and branches):
# * the node is s's axis neighbour s1 (both pairs share the edge s-s1, their cells c
#   and b swapped): the axis move, and in each pair whose diagonal node s2 closed
#   before with g2 < g1, the crossing with f = g1 - g2 < b. With f >= b the crossing
#   runs along the edge by b (kind 4) and does not involve g1: it was counted when
#   s2 closed;
# * the node is s's diagonal neighbour s2 (both pairs cross the same cell c): the
#   diagonal move, and each pair's crossing where g1 > g2, with s1 not closed yet
#   too (g1 = inf: the run along the edge, kind 4).
# Every crossing costs at least c + g2 (r + e >= c), which skips most of them.
@numba.njit(cache=True, nogil=True)
def axis_candidates(best, g1, c, b, g2, g2_other):
    """
    Return ``best`` lowered by the candidates s's axis neighbour closing at ``g1`` makes.

    ``c``, ``b``: the cells beside the edge s-s1 (pair k's c and b, pair k's other
    pair's b and c); ``g2``, ``g2_other``: the two pairs' diagonal values (``inf``
    where not closed). Scalars only: numba compiles a helper taking the search's
    arrays to slower code, inlined or not.
    """
    best = min(best, min(c, b) + g1)
    if g2 < g1 and g1 - g2 < b and c + g2 < best:
        best = crossing(best, g1, g2, c, b)
    if g2_other < g1 and g1 - g2_other < c and b + g2_other < best:
        best = crossing(best, g1, g2_other, b, c)
    return best


@numba.njit(cache=True, nogil=True)
def diagonal_candidates(best, g2, c, g1, b, g1_other, b_other):
    """
    Return ``best`` lowered by the candidates s's diagonal neighbour closing at ``g2`` makes.

    ``c``: the cell both pairs cross; ``g1``, ``b`` and ``g1_other``, ``b_other``:
    each pair's axis value (``inf`` where not closed) and its cell b. The caller
    skips the call where ``c + g2 >= best`` (nothing here can win then).
    """
    best = min(best, c * SQRT2 + g2)
    if c + g2 < best:
        if g1 > g2:
            best = crossing(best, g1, g2, c, b)
        if g1_other > g2:
            best = crossing(best, g1_other, g2, c, b_other)
    return best
