"""
Scratch memory of a search: the arrays one Field D* search on an [H, W] map uses.

A compiled plan takes three flat buffers (float64, int64, bool) and makes its
arrays as views of them (:func:`workspace_views`), so a caller planning again and
again keeps the buffers (:class:`Workspace`) and no page is faulted in anew.
"""

import numba
import numpy as np

from .queues import BUCKETS_MAX


@numba.njit(cache=True, nogil=True)
def workspace_sizes(h, w):
    """Return (floats, ints, flags): the entries of a workspace's three buffers."""
    n_nodes = (h + 3) * (w + 3)
    # Each node is pushed at most once per neighbour's expansion, plus seeds.
    cap = 9 * n_nodes + 16
    return 4 * n_nodes + cap + 4 + (h + 2) * (w + 2), 2 * cap + BUCKETS_MAX, n_nodes


@numba.njit(cache=True, nogil=True)
def workspace_views(floats, ints, flags, h, w):
    """
    Return a search's arrays (see :func:`new_workspace`) as views of three flat buffers.

    ``floats`` float64, ``ints`` int64 and ``flags`` bool, of the lengths
    :func:`workspace_sizes` gives; the padded map's room, last in ``floats``,
    is left out (:func:`padded_view`).
    """
    n = (h + 3) * (w + 3)
    cap = 9 * n + 16
    queue = floats[4 * n + cap:4 * n + cap + 4]
    queue[:] = 0.0
    return (floats[:n], floats[n:2 * n], flags[:n], floats[4 * n:4 * n + cap], ints[:cap],
            floats[2 * n:3 * n], floats[3 * n:4 * n], ints[cap:2 * cap],
            ints[2 * cap:2 * cap + BUCKETS_MAX], queue)


@numba.njit(cache=True, nogil=True)
def padded_view(floats, h, w):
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
    :func:`.search.search_begin`). The queue is the heap (keys, items) or the bucket
    queue: entry e holds node ``items[e]`` and the next entry of its bucket
    ``links[e]``; ``buckets`` the first entry of each bucket (-1: none);
    ``queue`` (bucket width, bucket mask (0: the heap), current bucket, entries
    used).
    """
    n_floats, n_ints, n_flags = workspace_sizes(h, w)
    return workspace_views(np.empty(n_floats), np.empty(n_ints, dtype=np.int64),
                           np.empty(n_flags, dtype=np.bool_), h, w)


class Workspace:
    """
    Scratch memory for :func:`plan`, kept from one plan to the next.

    A plan's search arrays are a few MB on a map of 128x128. Made afresh for each
    plan, their pages fault in again every time; a workspace passed to
    :func:`~.field_dstar.plan` keeps them, and remakes them only when the map's
    shape changes. One per thread: two plans at once must not share one.
    Python holds only the three flat buffers and numba makes the views: numba 0.68
    cannot unbox the tuple :func:`new_workspace` returns once it is loaded from
    numba's cache ("descr is NULL").
    """

    def __init__(self):
        self._shape = None
        self._buffers = ()

    def buffers(self, h: int, w: int) -> tuple:
        """Return (floats, ints, flags) sized for an [H, W] map."""
        if self._shape != (h, w):
            n_floats, n_ints, n_flags = workspace_sizes(h, w)
            self._buffers = (np.empty(n_floats), np.empty(n_ints, dtype=np.int64),
                             np.empty(n_flags, dtype=np.bool_))
            self._shape = (h, w)
        return self._buffers
