"""
The search's priority queues: a lazy 4-ary min-heap and a bucket queue (Dial's).

Both hold node indices by key. A node improved again is pushed again; its stale
entries are skipped when popped (the search checks ``closed``). The bucket queue's
state lives in the workspace (see :func:`.workspace.new_workspace`); which queue a
search uses, and the buckets' width, :func:`.search.queue_choose` decides.
"""

import numba

# Buckets a bucket queue may have; costs that range more widely use the heap.
BUCKETS_MAX = 1 << 14


# Entries (key, node). Four children an entry make the heap shallower than a binary
# one; an indexed decrease-key heap is slower: its indirect key reads cost more than
# the extra pops of stale entries.
@numba.njit(cache=True, nogil=True)
def heap_push(keys, items, size, key, item):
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
def heap_pop(keys, items, size):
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
            # without a loop's unpredictable branches.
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


@numba.njit(cache=True, nogil=True, inline='always')
def bucket_push(items, links, buckets, used, slot, node):
    """Put ``node`` first in bucket ``slot`` as entry ``used``; returns the entries used."""
    items[used] = node
    links[used] = buckets[slot]
    buckets[slot] = used
    return used + 1


@numba.njit(cache=True, nogil=True, inline='always')
def bucket_next(buckets, current, mask):
    """Return the first bucket at or after ``current`` holding an entry (the queue has one)."""
    while buckets[current & mask] < 0:
        current += 1
    return current


@numba.njit(cache=True, nogil=True, inline='always')
def bucket_pop(items, links, buckets, slot):
    """Take the first entry of bucket ``slot`` out; returns its node."""
    e = buckets[slot]
    buckets[slot] = links[e]
    return items[e]
