"""
The Field D* search: every node's value for one goal, in Dijkstra's or A*'s order.

A search runs from the goal over the cell corners (the nodes; see
:mod:`.field_dstar` for the grid's conventions). It seeds the nodes within
:data:`SEED_RADIUS` cells of the goal with the exact cost of the straight segment
to it, then closes nodes in order of key; each closing lowers its open neighbours'
keys by the candidates of :mod:`.interpolation` it makes new. Values use only
closed nodes, as in D* Lite. Corners where two obstacle cells touch diagonally start
closed at ``inf``: no value is read through them.

A single plan's search orders its nodes by value plus :data:`FOCUS` times the
smallest cost times the distance to the start (A*'s order) and may stop a margin
past the start (:func:`search_expand`); either way each node closes with the value
Dijkstra's order gives, bit for bit. The queue is the bucket queue where the map's
costs allow, else the heap (:func:`queue_choose`).
"""

import math

import numba
import numpy as np

from .geometry import pinched, segment_cost, touching_cells
from .interpolation import axis_candidates, CELL_B, CELL_C, diagonal_candidates, DIRS, S1, S2, \
    SQRT2
from .queues import bucket_next, bucket_pop, bucket_push, BUCKETS_MAX, heap_pop, heap_push
from .workspace import new_workspace

# Points within this many cells of the goal (each axis) may go straight to it:
# the search seeds those nodes with that segment's exact cost.
SEED_RADIUS = 4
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


@numba.njit(cache=True, nogil=True)
def search_values(padded, gx, gy):
    """
    Field D* values of every node for the goal (gx, gy).

    ``padded`` is the [H + 2, W + 2] cost map of :func:`.geometry.pad_cost`. Returns the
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
    low, top = finite_range(padded)
    size = search_begin(padded, gx, gy, work, 0.0, 0.0, 0.0, low, top)
    search_expand(padded, work, size, 0.0, 0.0, np.inf, np.inf)
    return work[1]


@numba.njit(cache=True, nogil=True)
def search_begin(padded, gx, gy, work, sx, sy, focus, low, top):
    """
    Reset ``work`` and seed the nodes around the goal; returns the queue's size.

    A node's key is its value plus ``focus`` times its distance to the start
    (sx, sy): that term is computed here, once a node, for :func:`search_expand`.
    ``low``, ``top``: the map's smallest and largest finite cost
    (:func:`finite_range`), which size the bucket queue.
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
                size = heap_push(heap_keys, heap_items, size, v + ahead[node], node)
    queue_choose(work, size, focus, low, top)
    return size


@numba.njit(cache=True, nogil=True)
def queue_choose(work, size, focus, low, top):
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


@numba.njit(cache=True, nogil=True)
def neighbour_offsets(nw):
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
        dir_off[d] = DIRS[d, 0] * nw + DIRS[d, 1]
        for q in range(2):
            k = (d + 7) % 8 if q == 0 else d
            far = S2[k] if d % 2 == 0 else S1[k]
            other_off[2 * d + q] = far[0] * nw + far[1]
            c_off[2 * d + q] = CELL_C[k, 0] * nw + CELL_C[k, 1]
            b_off[2 * d + q] = CELL_B[k, 0] * nw + CELL_B[k, 1]
    return dir_off, other_off, c_off, b_off


@numba.njit(cache=True, nogil=True)
def search_expand(padded, work, size, sx, sy, margin, start_key):
    """
    Expand nodes in order of key; returns (queue size left (0: exhausted), start key).

    A node's key is its value plus the focus term :func:`search_begin` set (0:
    Dijkstra's order; :data:`FOCUS` times the smallest cell cost times the
    distance to the start (sx, sy): A*'s, which closes every node with the same
    value, bit for bit). With a finite ``margin``, stop once the next key exceeds
    the first key closed among the corners of the cells around the start by
    more than ``margin`` (the start key: ``start_key`` if a call before closed
    one, else ``inf`` and the first closed here): values closed so far are final,
    and the queue is left as it is, so a later call with the start key it returned
    and a larger margin goes on with the same search (``inf``: to its end). Every
    argument is passed: numba specialises an omitted default argument into slower
    code.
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
    r0, r1, c0, c1 = touching_cells(sx, sy, h, w)
    near_rows = ((r0 + 1) * nw, (r1 + 3) * nw)     # nodes of rows r0 - 1 to r1 + 1
    dir_off, other_off, c_off, b_off = neighbour_offsets(nw)
    while size > 0:
        if mask == 0:
            if heap_keys[0] > limit:
                return size, start_key
            _, node, size = heap_pop(heap_keys, heap_items, size)
        else:
            current = bucket_next(buckets, current, mask)
            if current * width > limit:
                queue[2] = current
                queue[3] = used
                return size, start_key
            node = bucket_pop(heap_items, links, buckets, current & mask)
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
        # twice: numba compiles a helper taking the queue's arrays, or one loop over
        # the 8 directions with a branch for the kind, to slower code.
        for a in range(0, 8, 2):
            s = node - dir_off[a]
            if not closed[s]:
                e = 2 * a
                best = axis_candidates(key[s], g, cells[s + c_off[e]], cells[s + b_off[e]],
                                       value[s + other_off[e]], value[s + other_off[e + 1]])
                if best < key[s]:
                    key[s] = best
                    if mask == 0:
                        size = heap_push(heap_keys, heap_items, size, best + ahead[s], s)
                    else:
                        # Not below the current bucket (the bound keeps it above; should
                        # rounding not, the entry waits in the current bucket, not lost).
                        slot = max(int((best + ahead[s]) / width), current) & mask
                        used = bucket_push(heap_items, links, buckets, used, slot, s)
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
                        size = heap_push(heap_keys, heap_items, size, best + ahead[s], s)
                    else:
                        # Not below the current bucket (the bound keeps it above; should
                        # rounding not, the entry waits in the current bucket, not lost).
                        slot = max(int((best + ahead[s]) / width), current) & mask
                        used = bucket_push(heap_items, links, buckets, used, slot, s)
                        size += 1
    queue[2] = current
    queue[3] = used
    return 0, start_key


@numba.njit(cache=True, nogil=True)
def reads_are_final(padded, closed, points):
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


@numba.njit(cache=True, nogil=True)
def finite_range(padded):
    """Return the smallest and largest finite cost of the map ((0, 0) if there is none)."""
    flat = padded.ravel()
    # Four running minima and maxima, by selects, so that no comparison waits on
    # the one before it.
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
def focus_pays(padded, sx, sy, gx, gy):
    """
    Whether a single plan's search should run in A*'s order rather than Dijkstra's.

    A*'s order (:data:`FOCUS`) spares the nodes that lie beyond the start as seen
    from the goal; where every corner of the map is as near the goal as the start
    is (a plan from corner to corner), there are next to none, and the focus's
    narrower buckets and distance terms only cost. Either order gives the same
    values, bit for bit.
    """
    far_x = max(gx, padded.shape[1] - 2 - gx)      # to the farther side, each axis
    far_y = max(gy, padded.shape[0] - 2 - gy)
    return far_x * far_x + far_y * far_y > (sx - gx) ** 2 + (sy - gy) ** 2
