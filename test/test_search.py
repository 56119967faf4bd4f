"""The search: monotone values, early stops, A*'s order and the buckets against the heap."""

from deep_learch_ros.planning import value_function, Workspace
from deep_learch_ros.planning.extraction import extract
from deep_learch_ros.planning.field_dstar import _plan_in
from deep_learch_ros.planning.geometry import pad_cost
from deep_learch_ros.planning.search import (finite_range, FOCUS, focus_pays, search_begin,
                                             search_expand, search_values)
from deep_learch_ros.planning.workspace import new_workspace
import numpy as np
from planning_cases import free_nodes, random_map, walled_problems
import pytest


def test_raising_a_cell_never_lowers_any_value():
    rng = np.random.default_rng(5)
    for _ in range(10):
        cost = random_map(rng, 20, 20, obstacle_fraction=0.1)
        nodes = free_nodes(cost)
        goal = nodes[rng.integers(len(nodes))]
        before = value_function(cost, goal)
        r, c = rng.integers(0, 20, 2)
        raised = cost.copy()
        raised[r, c] = raised[r, c] * rng.uniform(1.5, 20) if np.isfinite(raised[r, c]) else 1.0
        if not np.isfinite(cost[r, c]):
            raised, cost = cost, raised      # lowering an obstacle, seen the other way
            before = value_function(cost, goal)
        after = value_function(raised, goal)
        finite = np.isfinite(before)
        assert (after[finite] >= before[finite] - 1e-9).all()


@pytest.mark.parametrize('stop_margin', [0.0, 0.5, 3.0, 5.0])
def test_a_search_stopped_early_gives_the_full_search_path(stop_margin):
    """
    The single-plan search stops beyond the start's value: the path must be the full one.

    Compared with extraction on the values of a search run to the end, on random
    maps with obstacles; a margin of 0 forces the check-and-finish branch often.
    """
    compared = 0
    for n, padded, start, goal in walled_problems(np.random.default_rng(7), 25, 12, 40, 0.35):
        out = np.empty((20000, 2))
        k, value, _, status = _plan_in(np.ascontiguousarray(padded[1:-1, 1:-1]), *start,
                                       *goal, out, *Workspace().buffers(n, n), stop_margin)
        full = np.empty((20000, 2))
        k_full, value_full, status_full = extract(padded, search_values(padded, *goal),
                                                  *start, *goal, full)
        assert status == status_full
        assert value == value_full
        np.testing.assert_array_equal(out[:k], full[:k_full])
        compared += status == 0
    assert compared > 100


def test_a_search_resumed_at_a_larger_margin_equals_one_run():
    """Stopping at margin 1 and going on to 4 closes what a search run to 4 does, bit for bit."""
    rng = np.random.default_rng(12)
    for _ in range(20):
        n = int(rng.integers(8, 40))
        cost = rng.uniform(1, 9, (n, n))
        cost[rng.random((n, n)) < 0.15] = np.inf
        padded = pad_cost(cost)
        start, goal = rng.uniform(0, n, 2), rng.uniform(0, n, 2)
        results = []
        for steps in ((1.0, 4.0), (4.0,)):
            work = new_workspace(n, n)
            size = search_begin(padded, *goal, work, *start, 0.5, *finite_range(padded))
            start_key = np.inf
            for margin in steps:
                size, start_key = search_expand(padded, work, size, *start, margin, start_key)
            results.append((work[1].copy(), work[2].copy(), size, start_key))
        (v1, c1, s1, k1), (v2, c2, s2, k2) = results
        np.testing.assert_array_equal(c1, c2)
        np.testing.assert_array_equal(v1, v2)
        assert (s1, k1) == (s2, k2)


def _closed_values(padded, start, goal, focus):
    """Run one search to the end in key order value + focus * distance to start."""
    work = new_workspace(padded.shape[0] - 2, padded.shape[1] - 2)
    size = search_begin(padded, *goal, work, *start, focus, *finite_range(padded))
    search_expand(padded, work, size, *start, np.inf, np.inf)
    return work[1].copy(), work[2].copy()


def test_the_focused_search_closes_every_node_with_dijkstras_value():
    """
    A*'s order (FOCUS times the smallest cost) gives Dijkstra's values, bit for bit.

    Random maps with obstacles, costs from near-uniform to a 200:1 range, ends
    on nodes and inside cells; the reference is the search in value order. A
    focus of twice the smallest cost breaks the bound FOCUS keeps (a neighbour
    a value is computed from can then close after the node): some value differs.
    """
    rng = np.random.default_rng(11)
    broken = 0
    for trial in range(60):
        h, w = (int(v) for v in rng.integers(5, 36, 2))
        cost = rng.uniform(0.5, float(rng.choice([0.6, 10.0, 100.0])), (h, w))
        cost[rng.random((h, w)) < rng.choice([0.0, 0.15, 0.3])] = np.inf
        padded = pad_cost(cost)
        start, goal = rng.uniform(0, w, 2) * [1, h / w], rng.uniform(0, w, 2) * [1, h / w]
        if trial % 4 == 0:
            start, goal = np.floor(start), np.floor(goal)
        dijkstra = search_values(padded, *goal).ravel()
        low = cost[np.isfinite(cost)].min()
        values, _ = _closed_values(padded, start, goal, FOCUS * low)
        np.testing.assert_array_equal(values, dijkstra)
        too_much, _ = _closed_values(padded, start, goal, 2.0 * low)
        broken += not np.array_equal(too_much, dijkstra)
    assert broken > 10


def _queue_values(padded, start, goal, focus, heap):
    """Values of a whole search and whether it chose buckets; ``heap``: forced back to the heap."""
    work = new_workspace(padded.shape[0] - 2, padded.shape[1] - 2)
    size = search_begin(padded, *goal, work, *start, focus, *finite_range(padded))
    chose_buckets = work[9][1] != 0
    if heap:        # the seeds are still the heap's entries: set the queue back to it
        work[9][1] = 0.0
    search_expand(padded, work, size, *start, np.inf, np.inf)
    return work[1].copy(), chose_buckets


def test_the_bucket_queue_gives_the_heaps_values_bit_for_bit():
    """
    Where the costs let the search keep its queue in buckets, the values are the heap's.

    Random maps with obstacles, costs from 1.2:1 to 200:1, Dijkstra's order and
    A*'s; the reference is the same search with the queue set back to the heap
    after seeding. Costs spanning 10^6:1 would need too many buckets: the heap.
    """
    rng = np.random.default_rng(13)
    in_buckets = 0
    for trial in range(40):
        n = int(rng.integers(5, 40))
        cost = rng.uniform(1.0, float(rng.choice([1.2, 10.0, 200.0])), (n, n))
        cost[rng.random((n, n)) < rng.choice([0.0, 0.15, 0.3])] = np.inf
        padded = pad_cost(cost)
        start, goal = rng.uniform(0, n, 2), rng.uniform(0, n, 2)
        if trial % 4 == 0:
            start, goal = np.floor(start), np.floor(goal)
        for focus in (0.0, FOCUS * cost[np.isfinite(cost)].min()):
            buckets, chose = _queue_values(padded, start, goal, focus, heap=False)
            heap, _ = _queue_values(padded, start, goal, focus, heap=True)
            np.testing.assert_array_equal(buckets, heap)
            in_buckets += chose
    assert in_buckets > 60
    wide = np.exp(rng.uniform(0.0, np.log(1e6), (20, 20)))
    _, chose = _queue_values(pad_cost(wide), (0.5, 0.5), (19.5, 19.5), 0.0, heap=False)
    assert not chose


def test_the_cost_range_is_numpys_least_and_greatest_finite_cost():
    """``finite_range`` (four lanes and a tail) against numpy, sizes not multiples of 4."""
    rng = np.random.default_rng(23)
    for shape in [(1, 1), (1, 2), (3, 3), (7, 5), (2, 9), (64, 64)]:
        for fraction in (0.0, 0.3, 0.9, 1.0):
            cost = rng.uniform(0.5, 9.0, shape)
            cost[rng.random(shape) < fraction] = np.inf
            finite = cost[np.isfinite(cost)]
            expected = (finite.min(), finite.max()) if finite.size else (0.0, 0.0)
            assert finite_range(pad_cost(cost)) == expected


def test_a_plan_keeps_dijkstras_order_where_no_corner_is_beyond_it():
    """
    A*'s order only where some corner of the map is farther from the goal than the start.

    Corner to corner (the batch benchmark's problems) nothing lies beyond the start and
    the focus would only cost; a start near the goal leaves most of the map beyond it.
    """
    square, wide = pad_cost(np.ones((64, 64))), pad_cost(np.ones((20, 60)))
    assert not focus_pays(square, 0.0, 0.0, 64.0, 64.0)
    assert not focus_pays(square, 64.0, 0.0, 0.0, 64.0)
    assert focus_pays(square, 1.0, 0.0, 64.0, 64.0)         # (0, 0) is farther
    assert focus_pays(square, 40.0, 40.0, 32.0, 32.0)
    # On a 60x20 map from (60, 20) to (0, 10): the farthest corners are (60, 0) and
    # (60, 20), as far as the start; from (59, 20) one of them is farther.
    assert not focus_pays(wide, 60.0, 20.0, 0.0, 10.0)
    assert focus_pays(wide, 59.0, 20.0, 0.0, 10.0)


def test_the_focused_single_plan_closes_fewer_nodes_on_open_ground():
    """On a uniform map a short plan's search stops after a fraction of the nodes."""
    padded = pad_cost(np.ones((64, 64)))
    closed = {}
    for focus in (0.0, 0.5):
        work = new_workspace(64, 64)
        size = search_begin(padded, 40.0, 40.0, work, 20.0, 20.0, focus, *finite_range(padded))
        search_expand(padded, work, size, 20.0, 20.0, 5 * (1 + focus), np.inf)
        closed[focus] = int(work[2].sum()) - 4 * 66     # less the closed border ring
        out = np.empty((1000, 2))
        n, _, status = extract(padded, work[1].reshape(67, 67), 20.0, 20.0, 40.0, 40.0, out)
        assert status == 0
        np.testing.assert_allclose(out[[0, n - 1]], [[20, 20], [40, 40]])
    # Dijkstra's order closes the disc of radius |start - goal| + 5 round the goal
    # (pi 33.3^2, about 3,480 nodes, less what lies beyond x, y = 64: about 2,700);
    # A*'s an oval about the segment: well under.
    assert closed[0.0] > 2500
    assert closed[0.5] < 0.6 * closed[0.0]
