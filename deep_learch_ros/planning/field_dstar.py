"""
Field D* (Ferguson & Stentz, 2006) on a grid of per-cell costs.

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
  ``[0, W] x [0, H]`` that touches at least one free cell. The goal seeds the
  corners of the cells around it with the exact straight-line cost to it; the
  path leaves the start through the edges of the cells around the start.

The search
----------
A Dijkstra search from the goal over the nodes. A node's value comes from the
interpolated ComputeCost of the paper for each of its 8 consecutive neighbour
pairs ``(s1, s2)`` (``s1`` along an axis, ``s2`` diagonal, ``c`` the cell
they span, ``b`` the cell across the edge ``s-s1``): the path may cross ``c``
to any point of the edge ``s1-s2``, whose value is linear between ``g(s1)``
and ``g(s2)``, or run along ``s-s1`` for a while before cutting to ``s2``.
Beyond the paper we also keep the plain 8-connected moves (``min(c, b) +
g(s1)`` and ``sqrt(2) c + g(s2)``) as candidates, so a value is never worse
than the 8-connected grid's; the paper's case analysis can miss the axis move
when ``b < g(s1) - g(s2) < c``. Values use only expanded nodes, as in D* Lite.

Path extraction
---------------
From the start, repeatedly move to the point that minimises step cost plus
interpolated value: at a node, the ComputeCost choice (which may end on an
edge ``s1-s2`` or run along an edge and then cut to ``s2``); at a point on an
edge or inside a cell, the best point of each edge of the cells it touches
(closed form: the stationary point of ``c |p - q(t)| + g(t)`` on the edge)
and the edge's own endpoints. Whenever the goal lies in a cell the point
touches, going straight to it is a candidate too. The vertices lie on cell
edges; the returned cost is the exact :func:`path_cost` of the polyline.
"""

from dataclasses import dataclass
import math

import numba
import numpy as np

from .errors import (InvalidCostMapError, NoPathError, PointInObstacleError,
                     PointOutsideMapError)
from .geometry import (pad_cost, pinched, polyline_cost, segment_cost,
                       validate_cost)

SQRT2 = math.sqrt(2.0)
_SNAP = 1e-9
# Points within this many cells of the goal (each axis) may go straight to it:
# the search seeds those nodes with that segment's exact cost.
SEED_RADIUS = 4
# A single plan's search stops this many times the largest cell cost (plus the focus)
# beyond the start's key (see _plan_one; the result does not depend on it, the time does:
# 3 passed extraction's check at once on 100 of 100 random pairs of a uniform and of a
# random 1..9 map, 2.5 on 87 and 100, docs/results/planner.md) ...
STOP_MARGIN = 3.0
# ... and goes on with twice the margin this many times where it did not, then to its end.
RETRIES = 3
# A single plan's search orders its nodes by value plus FOCUS times the smallest
# cell cost times the distance to the start (A*'s order), so it reaches the start
# having expanded fewer nodes, and closes each node with the value Dijkstra's order
# gives, bit for bit. That holds while every neighbour a node's value is computed
# from closes before it: the value's rise over that neighbour, c_min times at least
# 1 for an axis move, sqrt(2) for a diagonal one, 0.586 for the axis end of a
# crossing (r + e - f in compute_cost) and 1 for its diagonal end, must exceed the
# key's distance term's fall, FOCUS times c_min times 1 or sqrt(2): FOCUS < 0.586.
FOCUS = 0.5
# The search's queue is a bucket queue (Dial's) where the map's costs allow it, else the
# 4-ary heap. Buckets BUCKET_SHARE as wide as the least rise of a key over a neighbour it
# is computed from ((2 - sqrt 2) c_min less the focus's fall, from the bound above) keep
# that neighbour in an earlier bucket, so the order within a bucket does not matter:
# the values are the heap's, bit for bit (tested; twice that width breaks it). The live
# keys span at most the seeds' spread and one move: past BUCKETS_MAX buckets (costs that
# range widely) the heap is used.
BUCKET_SHARE = 0.9
BUCKETS_MAX = 1 << 14

# Status codes of the compiled planner.
OK = 0
NO_PATH = 1
EXTRACTION_FAILED = 2
BUFFER_FULL = 3

# Neighbour directions (di, dj) = (row step, column step), counter-clockwise
# from +x: E, NE, N, NW, W, SW, S, SE.
_DIRS = np.array([(0, 1), (1, 1), (1, 0), (1, -1),
                  (0, -1), (-1, -1), (-1, 0), (-1, 1)], dtype=np.int64)
# Pair k: axis neighbour _DIRS[_PAIR_AXIS[k]], diagonal _DIRS[_PAIR_DIAG[k]].
# Direction m belongs to pairs (m - 1) % 8 and m.
_PAIR_AXIS = np.array([0, 2, 2, 4, 4, 6, 6, 0], dtype=np.int64)
_PAIR_DIAG = np.array([1, 1, 3, 3, 5, 5, 7, 7], dtype=np.int64)


def _pair_tables():
    """
    Offsets of each pair's nodes and cells, relative to node (i, j).

    Returns [8, 2] arrays of (di, dj) for s1, s2, and of (dr, dc) for the cell
    ``c`` spanned by s, s1, s2 and the cell ``b`` across the edge s-s1.
    """
    s1 = _DIRS[_PAIR_AXIS]
    s2 = _DIRS[_PAIR_DIAG]
    cell_c = np.minimum(s2, 0)
    cell_b = cell_c.copy()
    horizontal = s1[:, 0] == 0
    cell_b[horizontal, 0] = np.minimum(-s2[horizontal, 0], 0)
    cell_b[~horizontal, 1] = np.minimum(-s2[~horizontal, 1], 0)
    return s1, s2, cell_c, cell_b


_S1, _S2, _CELL_C, _CELL_B = _pair_tables()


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


# -------------------------------------------------------- lazy 4-ary min-heap
# Entries (key, node); a node improved again is pushed again and its stale
# entries are skipped when popped. Four children per entry make the heap
# shallower than a binary one (measured 18% faster on 64x64 searches); an
# indexed decrease-key heap measured slower: its indirect key reads cost more
# than the extra pops.
@numba.njit(cache=True, nogil=True)
def _heap_push(keys, items, size, key, item):
    i = size
    while i > 0:
        parent = (i - 1) >> 2
        if keys[parent] <= key:
            break
        keys[i] = keys[parent]
        items[i] = items[parent]
        i = parent
    keys[i] = key
    items[i] = item
    return size + 1


@numba.njit(cache=True, nogil=True)
def _heap_pop(keys, items, size):
    """Remove the smallest entry; returns (key, item, new size)."""
    top_key = keys[0]
    top_item = items[0]
    size -= 1
    key = keys[size]
    item = items[size]
    i = 0
    while True:
        first = 4 * i + 1
        if first + 3 < size:
            # Four children: the first smallest of them by two pairwise minima,
            # without a loop's unpredictable branches (18% faster a push and pop).
            k0 = keys[first]
            k1 = keys[first + 1]
            k2 = keys[first + 2]
            k3 = keys[first + 3]
            low = first + 1 if k1 < k0 else first
            k01 = min(k0, k1)
            high = first + 3 if k3 < k2 else first + 2
            k23 = min(k2, k3)
            child = high if k23 < k01 else low
            child_key = min(k01, k23)
        elif first < size:
            child = first
            child_key = keys[first]
            for c in range(first + 1, size):
                if keys[c] < child_key:
                    child_key = keys[c]
                    child = c
        else:
            break
        if child_key >= key:
            break
        keys[i] = child_key
        items[i] = items[child]
        i = child
    keys[i] = key
    items[i] = item
    return top_key, top_item, size


# ---------------------------------------------------------------- the search
@numba.njit(cache=True, nogil=True)
def _touching_range(v, n):
    """Cells along one axis (n of them) whose closure holds coordinate v."""
    f = int(math.floor(v))
    if v == f:
        return max(f - 1, 0), min(f, n - 1)
    return f, f


@numba.njit(cache=True, nogil=True)
def _touching_cells(x, y, h, w):
    """Cells whose closure holds (x, y): (r0, r1, c0, c1), inclusive ranges."""
    r0, r1 = _touching_range(y, h)
    c0, c1 = _touching_range(x, w)
    return r0, r1, c0, c1


@numba.njit(cache=True, nogil=True)
def _workspace_sizes(h, w):
    """Return (floats, ints, flags): the entries of a workspace's three buffers."""
    n_nodes = (h + 3) * (w + 3)
    # Each node is pushed at most once per neighbour's expansion, plus seeds.
    cap = 9 * n_nodes + 16
    return 4 * n_nodes + cap + 4 + (h + 2) * (w + 2), 2 * cap + BUCKETS_MAX, n_nodes


@numba.njit(cache=True, nogil=True)
def _workspace_views(floats, ints, flags, h, w):
    """
    Return a search's arrays (see :func:`new_workspace`) as views of three flat buffers.

    ``floats`` float64, ``ints`` int64 and ``flags`` bool, of the lengths
    :func:`_workspace_sizes` gives; the padded map's room, last in ``floats``,
    is left out (:func:`_padded_view`).
    """
    n = (h + 3) * (w + 3)
    cap = 9 * n + 16
    queue = floats[4 * n + cap:4 * n + cap + 4]
    queue[:] = 0.0
    return (floats[:n], floats[n:2 * n], flags[:n], floats[4 * n:4 * n + cap], ints[:cap],
            floats[2 * n:3 * n], floats[3 * n:4 * n], ints[cap:2 * cap],
            ints[2 * cap:2 * cap + BUCKETS_MAX], queue)


@numba.njit(cache=True, nogil=True)
def _padded_view(floats, h, w):
    """Return the room for the [H + 2, W + 2] padded map at the end of ``floats``."""
    start = floats.shape[0] - (h + 2) * (w + 2)
    return floats[start:].reshape(h + 2, w + 2)


@numba.njit(cache=True, nogil=True)
def new_workspace(h, w):
    """
    Arrays one search on an [H, W] map needs; reuse them across searches.

    (key, value, closed, heap keys, heap items, cells, focus terms, links,
    buckets, queue): ``cells`` holds the padded cost map in the nodes' row
    stride, ``focus terms`` what each node's key adds to its value (see
    :func:`_search_begin`). The queue is the heap (keys, items) or the bucket
    queue: entry e holds node ``items[e]`` and the next entry of its bucket
    ``links[e]``; ``buckets`` the first entry of each bucket (-1: none);
    ``queue`` (bucket width, bucket mask (0: the heap), current bucket, entries
    used).
    """
    n_floats, n_ints, n_flags = _workspace_sizes(h, w)
    return _workspace_views(np.empty(n_floats), np.empty(n_ints, dtype=np.int64),
                            np.empty(n_flags, dtype=np.bool_), h, w)


class Workspace:
    """
    Scratch memory for :func:`plan`, kept from one plan to the next.

    A plan's search arrays are about 4 MB at 128x128. Made afresh for each plan,
    their pages fault in again every time (224 faults a 128x128 plan); a
    workspace passed to :func:`plan` keeps them, and remakes them only when the
    map's shape changes. One per thread: two plans at once must not share one.
    Python holds only the three flat buffers (numba makes the views): the tuple
    :func:`new_workspace` returns, called from Python and loaded from numba's cache
    after a batch had compiled it, failed to unbox ("descr is NULL" in numba 0.68's
    array boxing), and ``deep-learch train`` crashed on its first winding path.
    """

    def __init__(self):
        self._shape = None
        self._buffers = ()

    def buffers(self, h: int, w: int) -> tuple:
        """Return (floats, ints, flags) sized for an [H, W] map."""
        if self._shape != (h, w):
            n_floats, n_ints, n_flags = _workspace_sizes(h, w)
            self._buffers = (np.empty(n_floats), np.empty(n_ints, dtype=np.int64),
                             np.empty(n_flags, dtype=np.bool_))
            self._shape = (h, w)
        return self._buffers


@numba.njit(cache=True, nogil=True)
def search_values(padded, gx, gy):
    """
    Field D* values of every node for the goal (gx, gy).

    ``padded`` is the [H + 2, W + 2] cost map of :func:`pad_cost`. Returns the
    node values as a padded [H + 3, W + 3] array (node (i, j) at [i + 1, j + 1],
    ``inf`` where the goal cannot be reached and on the padding).
    """
    work = new_workspace(padded.shape[0] - 2, padded.shape[1] - 2)
    return search_into(padded, gx, gy, work).reshape(padded.shape[0] + 1, padded.shape[1] + 1)


@numba.njit(cache=True, nogil=True)
def search_into(padded, gx, gy, work):
    """
    :func:`search_values` in the arrays of ``work`` (:func:`new_workspace`).

    Returns the flat values [(H + 3) * (W + 3)], a view of ``work`` that the
    next search overwrites.
    """
    low, top = _finite_range(padded)
    size = _search_begin(padded, gx, gy, work, 0.0, 0.0, 0.0, low, top)
    _search_expand(padded, work, size, 0.0, 0.0, np.inf, np.inf)
    return work[1]


@numba.njit(cache=True, nogil=True)
def _search_begin(padded, gx, gy, work, sx, sy, focus, low, top):
    """
    Reset ``work`` and seed the nodes around the goal; returns the queue's size.

    A node's key is its value plus ``focus`` times its distance to the start
    (sx, sy): that term is computed here, once a node, for :func:`_search_expand`.
    ``low``, ``top``: the map's smallest and largest finite cost
    (:func:`_finite_range`), which size the bucket queue.
    """
    h = padded.shape[0] - 2
    w = padded.shape[1] - 2
    nw = w + 3
    key, value, closed, heap_keys, heap_items, cells, ahead = work[:7]
    ahead[:] = 0.0
    if focus > 0.0:
        for i in range(h + 1):
            dy = i - sy
            for j in range(w + 1):
                dx = j - sx
                ahead[(i + 1) * nw + j + 1] = focus * math.sqrt(dx * dx + dy * dy)
    key[:] = np.inf
    value[:] = np.inf
    closed[:] = False
    # The padded costs in rows of the nodes' stride (W + 3, the last column inf): a
    # node's cells then lie at fixed flat offsets from the node's own index.
    cells[:] = np.inf
    for i in range(h + 2):
        cells[i * nw:i * nw + w + 2] = padded[i]
    for i in range(h + 3):
        closed[i * nw] = True
        closed[i * nw + nw - 1] = True
    for j in range(nw):
        closed[j] = True
        closed[(h + 2) * nw + j] = True
    # Closed corners (a diagonal pair of obstacles) start closed with value inf:
    # never expanded, never read as finite, so no path passes between the pair.
    for i in range(1, h):
        for j in range(1, w):
            if pinched(padded, i, j):
                closed[(i + 1) * nw + j + 1] = True
    size = 0
    # Seed the nodes around the goal with the straight segment's exact cost.
    for i in range(max(int(math.ceil(gy - SEED_RADIUS)), 0), min(int(gy + SEED_RADIUS), h) + 1):
        for j in range(max(int(math.ceil(gx - SEED_RADIUS)), 0),
                       min(int(gx + SEED_RADIUS), w) + 1):
            v = segment_cost(padded, float(j), float(i), gx, gy)
            node = (i + 1) * nw + (j + 1)
            if v < key[node] and not closed[node]:
                key[node] = v
                size = _heap_push(heap_keys, heap_items, size, v + ahead[node], node)
    _queue_choose(work, size, focus, low, top)
    return size


@numba.njit(cache=True, nogil=True)
def _queue_choose(work, size, focus, low, top):
    """
    Move the seeds (``size`` heap entries) into a bucket queue where the costs allow.

    See :data:`BUCKET_SHARE`: the width is that share of the least rise of a key,
    (2 - sqrt 2) c_min - ``focus``; the live keys span at most the seeds' (a
    segment of up to 4 sqrt 2 cells, the focus term over 8 sqrt 2) plus one
    move's rise (sqrt 2 times the largest cost plus the focus).
    """
    heap_keys, links, buckets, queue = work[3], work[7], work[8], work[9]
    width = BUCKET_SHARE * ((2.0 - SQRT2) * low - focus)
    queue[1] = 0.0
    if size == 0 or not width > 0.0:
        return
    span = SQRT2 * (4.0 * top + 8.0 * focus + top + focus)
    need = span / width + 2.0
    if need > BUCKETS_MAX:
        return
    n = 1
    while n < need:
        n *= 2
    buckets[:n] = -1
    queue[0] = width
    queue[1] = n - 1
    queue[2] = int(heap_keys[0] / width)        # the heap's root: the least seed key
    queue[3] = size
    for e in range(size):       # the entries are the heap's, in place
        slot = int(heap_keys[e] / width) & (n - 1)
        links[e] = buckets[slot]
        buckets[slot] = e


@numba.njit(cache=True, nogil=True, inline='always')
def _bucket_push(items, links, buckets, used, slot, node):
    """Put ``node`` first in bucket ``slot`` as entry ``used``; returns the entries used."""
    items[used] = node
    links[used] = buckets[slot]
    buckets[slot] = used
    return used + 1


@numba.njit(cache=True, nogil=True, inline='always')
def _bucket_next(buckets, current, mask):
    """Return the first bucket at or after ``current`` holding an entry (the queue has one)."""
    while buckets[current & mask] < 0:
        current += 1
    return current


@numba.njit(cache=True, nogil=True, inline='always')
def _bucket_pop(items, links, buckets, slot):
    """Take the first entry of bucket ``slot`` out; returns its node."""
    e = buckets[slot]
    buckets[slot] = links[e]
    return items[e]


@numba.njit(cache=True, nogil=True)
def _neighbour_offsets(nw):
    """
    Flat offsets for updating the neighbours of a node just closed (row stride ``nw``).

    The node lies in direction d of its neighbour s at ``node = s + dir_off[d]``;
    d belongs to s's pairs k = d - 1 and d (mod 8). For q = 0, 1 and k the
    q-th of them, entry ``2 d + q`` of the others holds, relative to s, the pair's
    other node (its diagonal one s2 if d is an axis, its axis one s1 if d is a
    diagonal), its cell c and its cell b. Returns (dir_off [8], other [16], c [16],
    b [16]), int64.
    """
    dir_off = np.empty(8, dtype=np.int64)
    other_off = np.empty(16, dtype=np.int64)
    c_off = np.empty(16, dtype=np.int64)
    b_off = np.empty(16, dtype=np.int64)
    for d in range(8):
        dir_off[d] = _DIRS[d, 0] * nw + _DIRS[d, 1]
        for q in range(2):
            k = (d + 7) % 8 if q == 0 else d
            far = _S2[k] if d % 2 == 0 else _S1[k]
            other_off[2 * d + q] = far[0] * nw + far[1]
            c_off[2 * d + q] = _CELL_C[k, 0] * nw + _CELL_C[k, 1]
            b_off[2 * d + q] = _CELL_B[k, 0] * nw + _CELL_B[k, 1]
    return dir_off, other_off, c_off, b_off


@numba.njit(cache=True, nogil=True)
def _crossing(best, g1, g2, c, b):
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
# the least of the same values, is the same bit for bit; fewer loads and branches:
# 0.83 of the search's time at 64x64 evaluating both pairs whole, docs/results/planner.md):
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
    where not closed). Scalars only: the same helper taking the search's arrays
    ran the search 1.6x slower, inlined or not.
    """
    best = min(best, min(c, b) + g1)
    if g2 < g1 and g1 - g2 < b and c + g2 < best:
        best = _crossing(best, g1, g2, c, b)
    if g2_other < g1 and g1 - g2_other < c and b + g2_other < best:
        best = _crossing(best, g1, g2_other, b, c)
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
            best = _crossing(best, g1, g2, c, b)
        if g1_other > g2:
            best = _crossing(best, g1_other, g2, c, b_other)
    return best


@numba.njit(cache=True, nogil=True)
def _search_expand(padded, work, size, sx, sy, margin, start_key):
    """
    Expand nodes in order of key; returns (queue size left (0: exhausted), start key).

    A node's key is its value plus the focus term :func:`_search_begin` set (0:
    Dijkstra's order; :data:`FOCUS` times the smallest cell cost times the
    distance to the start (sx, sy): A*'s, which closes every node with the same
    value, bit for bit). With a finite ``margin``, stop once the next key exceeds
    the first key closed among the corners of the cells around the start by
    more than ``margin`` (the start key: ``start_key`` if a call before closed
    one, else ``inf`` and the first closed here): values closed so far are final,
    and the queue is left as it is, so a later call with the start key it returned
    and a larger margin goes on with the same search (``inf``: to its end). Every
    argument is passed: numba's specialisation for an omitted default argument ran
    a plan 1.4x slower (docs/results/planner.md).
    """
    h = padded.shape[0] - 2
    w = padded.shape[1] - 2
    nw = w + 3
    key, value, closed, heap_keys, heap_items, cells, ahead, links, buckets, queue = work
    limit = start_key + margin
    # The bucket queue's state (see new_workspace), kept in locals while expanding.
    width = queue[0]
    mask = int(queue[1])
    current = int(queue[2])
    used = int(queue[3])
    r0, r1, c0, c1 = _touching_cells(sx, sy, h, w)
    near_rows = ((r0 + 1) * nw, (r1 + 3) * nw)     # nodes of rows r0 - 1 to r1 + 1
    dir_off, other_off, c_off, b_off = _neighbour_offsets(nw)
    while size > 0:
        if mask == 0:
            if heap_keys[0] > limit:
                return size, start_key
            _, node, size = _heap_pop(heap_keys, heap_items, size)
        else:
            current = _bucket_next(buckets, current, mask)
            if current * width > limit:
                queue[2] = current
                queue[3] = used
                return size, start_key
            node = _bucket_pop(heap_items, links, buckets, current & mask)
            size -= 1
        # A node's entries after its first (smallest key, its present one) are
        # stale: skipped here.
        if closed[node]:
            continue
        closed[node] = True
        g = key[node]
        value[node] = g
        # The rows of the corners around the start first: a flat range, where the
        # division for the column is the dearest operation of a node's closing.
        if start_key == np.inf and margin < np.inf and near_rows[0] <= node < near_rows[1]:
            nj = node % nw
            if c0 <= nj - 1 <= c1 + 1:
                start_key = g + ahead[node]         # the node's key
                limit = start_key + margin
        # Each open neighbour s gets the candidates of its two pairs that the node's
        # closing makes new (see axis_candidates): the axis neighbour of direction a,
        # then the diagonal one of a + 1, in the directions' order (the queue's order,
        # and so where a search stops, depends on it). The queueing is written out
        # twice: a helper taking the queue's arrays ran the search 1.6x slower, and
        # one loop over the 8 directions with a branch for the kind 1.05x.
        for a in range(0, 8, 2):
            s = node - dir_off[a]
            if not closed[s]:
                e = 2 * a
                best = axis_candidates(key[s], g, cells[s + c_off[e]], cells[s + b_off[e]],
                                       value[s + other_off[e]], value[s + other_off[e + 1]])
                if best < key[s]:
                    key[s] = best
                    if mask == 0:
                        size = _heap_push(heap_keys, heap_items, size, best + ahead[s], s)
                    else:
                        # Not below the current bucket (the bound keeps it above; should
                        # rounding not, the entry waits in the current bucket, not lost).
                        slot = max(int((best + ahead[s]) / width), current) & mask
                        used = _bucket_push(heap_items, links, buckets, used, slot, s)
                        size += 1
            s = node - dir_off[a + 1]
            e = 2 * a + 2
            if not closed[s] and cells[s + c_off[e]] + g < key[s]:
                best = diagonal_candidates(key[s], g, cells[s + c_off[e]],
                                           value[s + other_off[e]], cells[s + b_off[e]],
                                           value[s + other_off[e + 1]], cells[s + b_off[e + 1]])
                if best < key[s]:
                    key[s] = best
                    if mask == 0:
                        size = _heap_push(heap_keys, heap_items, size, best + ahead[s], s)
                    else:
                        # Not below the current bucket (the bound keeps it above; should
                        # rounding not, the entry waits in the current bucket, not lost).
                        slot = max(int((best + ahead[s]) / width), current) & mask
                        used = _bucket_push(heap_items, links, buckets, used, slot, s)
                        size += 1
    queue[2] = current
    queue[3] = used
    return 0, start_key


@numba.njit(cache=True, nogil=True)
def _reads_are_final(padded, closed, points):
    """
    Whether every node value path extraction may have read around ``points`` is final.

    Extraction at a point reads the nodes of the cells it touches and, for its
    lookahead, of the cells touching those cells' edges: along an axis where the
    point's coordinate v is a whole number f, nodes f - 2 to f + 2; elsewhere
    floor(v) - 1 to floor(v) + 2. A node is final if the search closed it, or if
    all four cells around it are obstacles (its value is ``inf`` however long
    the search runs).
    """
    h = padded.shape[0] - 2
    w = padded.shape[1] - 2
    nw = w + 3
    for p in range(points.shape[0]):
        x = points[p, 0]
        y = points[p, 1]
        fx = int(math.floor(x))
        fy = int(math.floor(y))
        i0 = fy - 2 if y == fy else fy - 1
        j0 = fx - 2 if x == fx else fx - 1
        for i in range(max(i0, 0), min(fy + 2, h) + 1):
            for j in range(max(j0, 0), min(fx + 2, w) + 1):
                if closed[(i + 1) * nw + j + 1]:
                    continue
                if padded[i, j] == np.inf and padded[i, j + 1] == np.inf \
                        and padded[i + 1, j] == np.inf and padded[i + 1, j + 1] == np.inf:
                    continue
                return False
    return True


# ---------------------------------------------------------- path extraction
@numba.njit(cache=True, nogil=True)
def _snap(v):
    r = round(v)
    return r if abs(v - r) < _SNAP else v


@numba.njit(cache=True, nogil=True)
def _is_node(x, y):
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
    r0, r1, c0, c1 = _touching_cells(px, py, h, w)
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
                                           _snap(ax + t * (bx - ax)), _snap(ay + t * (by - ay)))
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
    wins (float addition is monotone). The least of every move's score measured 550
    ns a call on a 64x64 map; this skips most corners' segments, and with them the
    separate floor check extraction made before each call (the least corner value,
    which these bounds include).
    """
    if qx == gx and qy == gy:
        return 0.0
    if _is_node(qx, qy):
        return values[int(qy) + 1, int(qx) + 1]
    h = padded.shape[0] - 2
    w = padded.shape[1] - 2
    low = np.inf
    if _near_goal(qx, qy, gx, gy) and step + 0.0 < best:
        low = segment_cost(padded, qx, qy, gx, gy) + 0.0
    r0, r1, c0, c1 = _touching_cells(qx, qy, h, w)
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
    # max_steps (66,000 steps at 128x128, 70 ms; 1 loss-augmented plan in 110 did).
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
        if _is_node(px, py):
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
                s1i = i + _S1[k, 0]
                s1j = j + _S1[k, 1]
                s2i = i + _S2[k, 0]
                s2j = j + _S2[k, 1]
                g1v = values[s1i + 1, s1j + 1]
                g2v = values[s2i + 1, s2j + 1]
                c = padded[i + _CELL_C[k, 0] + 1, j + _CELL_C[k, 1] + 1]
                b = padded[i + _CELL_B[k, 0] + 1, j + _CELL_B[k, 1] + 1]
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
                    x = _snap(s1j + t * (s2j - s1j))
                    y = _snap(s1i + t * (s2i - s1i))
                    step_cost = c * math.sqrt(1.0 + t * t)
                    v = step_cost + _point_value_below(padded, values, x, y, gx, gy, step_cost,
                                                       best)
                    if v < best:
                        best = v
                        qx, qy, q2x, q2y = x, y, np.nan, np.nan
                elif kind == 4 and v < best and s2_free:
                    best = v
                    qx = _snap(j + t * (s1j - j))
                    qy = _snap(i + t * (s1i - i))
                    q2x, q2y = float(s2j), float(s2i)
        else:
            m_moves = _moves_from_point(padded, values, px, py, gx, gy, cand, corners)
            for m in range(m_moves):
                x = cand[m, 1]
                y = cand[m, 2]
                v = cand[m, 0]
                if x == gx and y == gy:
                    pass
                elif _is_node(x, y):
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
    if not _is_node(px, py):
        # Into the best corner of the cells around the start.
        best = np.inf
        r0, r1, c0, c1 = _touching_cells(px, py, h, w)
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
            di = _DIRS[m, 0]
            dj = _DIRS[m, 1]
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
def _finite_range(padded):
    """Return the smallest and largest finite cost of the map ((0, 0) if there is none)."""
    flat = padded.ravel()
    # Four running minima and maxima, by selects: one pair waited on each other's
    # latency (7.4 us at 64x64 with branches; 3.3 like this).
    low0 = low1 = low2 = low3 = np.inf
    top0 = top1 = top2 = top3 = 0.0
    n = flat.shape[0] // 4 * 4
    for k in range(0, n, 4):
        v0, v1, v2, v3 = flat[k], flat[k + 1], flat[k + 2], flat[k + 3]
        low0, low1, low2, low3 = min(low0, v0), min(low1, v1), min(low2, v2), min(low3, v3)
        top0 = max(top0, v0 if v0 < np.inf else 0.0)
        top1 = max(top1, v1 if v1 < np.inf else 0.0)
        top2 = max(top2, v2 if v2 < np.inf else 0.0)
        top3 = max(top3, v3 if v3 < np.inf else 0.0)
    for k in range(n, flat.shape[0]):
        v0 = flat[k]
        low0 = min(low0, v0)
        top0 = max(top0, v0 if v0 < np.inf else 0.0)
    low = min(min(low0, low1), min(low2, low3))
    top = max(max(top0, top1), max(top2, top3))
    return (low, top) if low < np.inf else (0.0, 0.0)


@numba.njit(cache=True, nogil=True)
def _extract(padded, values, sx, sy, gx, gy, out):
    """Path extraction with its fallback: (n_points, value, status)."""
    n, value, status = extract_path(padded, values, sx, sy, gx, gy, out)
    if status == EXTRACTION_FAILED:
        n, status = descend_path(padded, values, sx, sy, gx, gy, out)
    return n, value, status


@numba.njit(cache=True, nogil=True)
def _focus_pays(padded, sx, sy, gx, gy):
    """
    Whether a single plan's search should run in A*'s order rather than Dijkstra's.

    A*'s order (:data:`FOCUS`) spares the nodes that lie beyond the start as seen
    from the goal; where every corner of the map is as near the goal as the start
    is (a plan from corner to corner), there are next to none, and the focus's
    narrower buckets and distance terms only cost: on 64x64 maps from corner to
    corner it closed 4,477 nodes of 4,489 on a uniform map and all of them on a
    random one, in 1.06 and 1.08 times Dijkstra's time. Either order gives the
    same values, bit for bit.
    """
    far_x = max(gx, padded.shape[1] - 2 - gx)      # to the farther side, each axis
    far_y = max(gy, padded.shape[0] - 2 - gy)
    return far_x * far_x + far_y * far_y > (sx - gx) ** 2 + (sy - gy) ** 2


@numba.njit(cache=True, nogil=True)
def _plan_one(padded, sx, sy, gx, gy, out, work, stop_margin):
    """
    Search and extraction for one problem: (n_points, value, cost, status).

    The search runs in A*'s order towards the start (``FOCUS``; Dijkstra's
    where that cannot pay, :func:`_focus_pays`) and stops a
    margin beyond the start's key (``stop_margin`` times the largest finite
    cost plus the focus); the path is extracted from the values closed so far.
    If extraction may have read a value the search had not finished, the same
    search goes on to twice the margin (and a cell more) and the path is
    extracted again, up to :data:`RETRIES` times, then to the search's end: the
    result is always the full search's.
    """
    low, top = _finite_range(padded)
    focus = FOCUS * low if _focus_pays(padded, sx, sy, gx, gy) else 0.0
    size = _search_begin(padded, gx, gy, work, sx, sy, focus, low, top)
    # Behind the start a key grows by up to the cost plus ``focus`` a cell: the
    # margin covers what extraction reads there as it did in Dijkstra's order.
    margin = stop_margin * (top + focus)
    size, start_key = _search_expand(padded, work, size, sx, sy, margin, np.inf)
    values = work[1].reshape(padded.shape[0] + 1, padded.shape[1] + 1)
    n, value, status = _extract(padded, values, sx, sy, gx, gy, out)
    for retry in range(RETRIES + 1):
        if size == 0 or (status == OK and _reads_are_final(padded, work[2], out[:n])):
            break
        margin = 2.0 * margin + top + focus if retry < RETRIES else np.inf
        size, start_key = _search_expand(padded, work, size, sx, sy, margin, start_key)
        n, value, status = _extract(padded, values, sx, sy, gx, gy, out)
    cost = polyline_cost(padded, out[:n]) if status == OK else np.inf
    return n, value, cost, status


@numba.njit(cache=True, nogil=True)
def _plan_in(cost, sx, sy, gx, gy, out, floats, ints, flags, stop_margin):
    """
    :func:`_plan_one` on ``cost`` [H, W] in a :class:`Workspace`'s buffers: what Python calls.

    ``cost`` C-contiguous float64; the padded map is made in the workspace.
    """
    h, w = cost.shape
    padded = _padded_view(floats, h, w)
    padded[:] = np.inf
    padded[1:-1, 1:-1] = cost
    work = _workspace_views(floats, ints, flags, h, w)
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
        r0, r1, c0, c1 = _touching_cells(x, y, h, w)
        free = False
        for r in range(r0, r1 + 1):
            for c in range(c0, c1 + 1):
                free = free or cost[r, c] < np.inf
        if not free:
            out[k] = _IN_OBSTACLE
        elif _is_node(x, y) and 0 < x < w and 0 < y < h \
                and pinched(cost, int(y) - 1, int(x) - 1):
            # pinched reads a padded map at (i, j)..(i + 1, j + 1): here the
            # unpadded cells around node (y, x).
            out[k] = _ON_CLOSED_CORNER
    return out


# ------------------------------------------------------------- the public API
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
    near = np.abs(pts - np.round(pts)) < _SNAP
    pts[near] = np.round(pts[near])
    blocked = _blocked_points(costs, map_index, pts)
    if blocked.any():
        k = int(np.flatnonzero(blocked)[0])
        where = ('in an obstacle' if blocked[k] == _IN_OBSTACLE
                 else 'on a corner between two obstacle cells')
        raise PointInObstacleError(f'{name} ({pts[k, 0]:g}, {pts[k, 1]:g}) lies {where}')
    return pts


_ONE_MAP = np.zeros(1, dtype=np.int64)


@dataclass(frozen=True)
class Plan:
    """
    One planned path.

    ``path`` [n, 2] (x, y) from start to goal; ``cost`` its exact path cost;
    ``value`` the search's interpolated value at the start.
    """

    path: np.ndarray
    cost: float
    value: float


@dataclass(frozen=True)
class BatchPlan:
    """
    Many planned paths, flat: path b is ``points[offsets[b]:offsets[b + 1]]``.

    ``costs`` [B] exact path costs (``inf`` where there is no path), ``values``
    [B] search values at the starts, ``status`` [B] (``OK`` or ``NO_PATH``).
    """

    points: np.ndarray
    offsets: np.ndarray
    costs: np.ndarray
    values: np.ndarray
    status: np.ndarray

    def __len__(self) -> int:
        return len(self.costs)

    def path(self, b: int) -> np.ndarray:
        """Return path b [n, 2]; raises :class:`NoPathError` if it has none."""
        if self.status[b] != OK:
            raise NoPathError(f'problem {b}: the goal cannot be reached from the start')
        return self.points[self.offsets[b]:self.offsets[b + 1]]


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


def concatenate_plans(parts) -> BatchPlan:
    """Return the batches ``parts`` (in order) as one :class:`BatchPlan`."""
    parts = list(parts)
    if not parts:
        return BatchPlan(np.empty((0, 2)), np.zeros(1, np.int64), np.empty(0), np.empty(0),
                         np.empty(0, np.int64))
    starts = np.cumsum([0] + [len(p.points) for p in parts[:-1]])
    offsets = np.concatenate([[0]] + [p.offsets[1:] + s for p, s in zip(parts, starts)])
    return BatchPlan(np.concatenate([p.points for p in parts]), offsets.astype(np.int64),
                     np.concatenate([p.costs for p in parts]),
                     np.concatenate([p.values for p in parts]),
                     np.concatenate([p.status for p in parts]))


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
