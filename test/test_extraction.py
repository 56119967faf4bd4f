"""Path extraction: valid paths at the search's value, the descent, cycles, the lookahead."""

from deep_learch_ros.planning import NoPathError, path_cost, plan, plan_many, PointInObstacleError
from deep_learch_ros.planning.extraction import (_moves_from_point, _point_value_below,
                                                 descend_path, extract, extract_path)
from deep_learch_ros.planning.field_dstar import _path_capacity
from deep_learch_ros.planning.geometry import pad_cost
from deep_learch_ros.planning.grid_graph import corner_distances
from deep_learch_ros.planning.results import EXTRACTION_FAILED
from deep_learch_ros.planning.search import search_values
from grid_checks import assert_path_respects_walls
import numpy as np
from planning_cases import (assert_avoids_obstacles, free_nodes, random_map, recorded_case,
                            walled_problems)
import pytest


def test_extracted_path_is_valid_and_matches_the_search_value():
    rng = np.random.default_rng(11)
    checked = 0
    ratios = []
    while checked < 40:
        h, w = rng.integers(16, 48, 2)
        cost = random_map(rng, h, w, obstacle_fraction=0.15)
        start = rng.uniform(0, 1, 2) * (w, h)
        goal = rng.uniform(0, 1, 2) * (w, h)
        try:
            result = plan(cost, start, goal)
        except (NoPathError, PointInObstacleError):
            continue
        checked += 1
        path = result.path
        np.testing.assert_allclose(path[0], start, atol=1e-9)
        np.testing.assert_allclose(path[-1], goal, atol=1e-9)
        assert_avoids_obstacles(cost, path)
        assert_path_respects_walls(cost, path)
        # Vertices other than the ends lie on cell edges.
        inner = path[1:-1]
        on_line = (np.abs(inner - np.round(inner)) < 1e-9).any(axis=1)
        assert on_line.all()
        assert result.cost == pytest.approx(path_cost(cost, path), rel=1e-12)
        ratios.append(result.cost / result.value)
    # The search's linear interpolation can promise a value that no path along
    # the values achieves on rough maps: over 2,000 such plans, 3% cost more than
    # 1.005 times the value, 1.035 at most, median 0.997.
    ratios = np.array(ratios)
    assert ratios.max() < 1.05
    assert (ratios > 1.005).sum() <= 4
    assert abs(np.median(ratios) - 1) < 0.005


def corner_distances_upper_bound(cost, start, goal):
    """Return a feasible path's cost: start to its cell's corner, 8-connected, corner to goal."""
    best = np.inf
    gx, gy = int(np.floor(goal[0])), int(np.floor(goal[1]))
    dist = corner_distances(cost, (gx, gy))
    for cx in (np.floor(start[0]), np.floor(start[0]) + 1):
        for cy in (np.floor(start[1]), np.floor(start[1]) + 1):
            best = min(best, path_cost(cost, [start, (cx, cy)]) + dist[int(cy), int(cx)]
                       + path_cost(cost, [(gx, gy), goal]))
    return best


def test_descent_fallback_when_interpolated_values_form_a_cycle():
    # A loss-augmented cost map from a LEARCH run on which following the
    # interpolated values cycles between nodes (found in training, kept here).
    cost, start, goal, padded, values = recorded_case('extraction_cycle.npz')
    out = np.empty((20000, 2))
    assert extract_path(padded, values, *start, *goal, out)[2] == EXTRACTION_FAILED
    n, status = descend_path(padded, values, *start, *goal, out)
    assert status == 0
    path = out[:n]
    # Node to node, the values strictly fall: the descent cannot cycle.
    nodes = [values[int(y) + 1, int(x) + 1] for x, y in path[1:-1]]
    assert all(b < a for a, b in zip(nodes, nodes[1:]))
    result = plan(cost, start, goal)
    np.testing.assert_allclose(result.path[0], start)
    np.testing.assert_allclose(result.path[-1], goal)
    assert np.isfinite(result.cost) and result.cost == pytest.approx(path_cost(cost, result.path))
    # A fallback, not optimal: within 1% of an 8-connected path through the same ends.
    assert result.cost <= 1.01 * corner_distances_upper_bound(cost, start, goal)


def test_a_path_circling_through_edge_points_fails_at_its_first_repeat():
    """Extraction stops where a point between nodes comes back, not after 4 (h+1)(w+1) steps."""
    # A loss-augmented 64x64 map of bench/scale.py's kind (margins along 20 paths
    # on random 1..10 costs, floor 0.05) on which following the values goes round
    # through points on cell edges; it ran 16,918 steps, and a batch re-planned it alone.
    cost, start, goal, padded, values = recorded_case('extraction_edge_cycle.npz')
    out = np.empty((4 * 65 * 65 + 16, 2))
    n, _, status = extract_path(padded, values, *start, *goal, out)
    assert status == EXTRACTION_FAILED and n < _path_capacity(64, 64)
    # It stopped at a real repeat: its last point came before, with no node since.
    points = [tuple(p) for p in out[:n]]
    last = len(points) - 1 - points[::-1].index(points[-1], 1)
    assert all(x % 1 or y % 1 for x, y in points[last:])
    # The descent finds the path, in a batch as alone.
    single = plan(cost, start, goal)
    assert single.cost == pytest.approx(path_cost(cost, single.path))
    batch = plan_many(cost[None], start[None], goal[None])
    np.testing.assert_array_equal(batch.path(0), single.path)


def _read_window(points, h, w, reach_up=2):
    """
    Nodes [H + 1, W + 1] that extraction at ``points`` may read, by the rule written out.

    On each axis from ``f - 2`` (a whole coordinate ``f``) or ``floor(v) - 1`` up
    to ``floor(v) + reach_up``.
    """
    inside = np.zeros((h + 1, w + 1), dtype=bool)
    for x, y in points:
        fx, fy = int(np.floor(x)), int(np.floor(y))
        i0 = fy - 2 if y == fy else fy - 1
        j0 = fx - 2 if x == fx else fx - 1
        inside[max(i0, 0):fy + reach_up + 1, max(j0, 0):fx + reach_up + 1] = True
    return inside


def test_extraction_reads_no_node_outside_the_window_the_early_stop_checks():
    """
    Nodes outside the window around the path's points are never read by extraction.

    Every node outside the window (:func:`_read_window`, the rule the early
    stop's check relies on) is given the value -1000: a node read there would
    be the best move at once and change the path. The path must come out the
    same. The window one node narrower on its high side must not pass (it is
    caught on more than 10 of the problems).
    """
    compared = caught = 0
    for n, padded, start, goal in walled_problems(np.random.default_rng(11), 30, 6, 30, 0.3):
        values = search_values(padded, *goal)
        out = np.empty((20000, 2))
        k, value, status = extract(padded, values, *start, *goal, out)
        if status != 0:
            continue
        path = out[:k].copy()
        for narrower in (False, True):
            keep = _read_window(path, n, n, reach_up=1 if narrower else 2)
            poisoned = values.copy()
            inner = poisoned[1:-1, 1:-1]
            inner[~keep & np.isfinite(inner)] = -1000.0
            again = np.empty((20000, 2))
            k2, value2, status2 = extract(padded, poisoned, *start, *goal, again)
            same = status2 == 0 and k2 == k and np.array_equal(again[:k2], path)
            if narrower:
                caught += not same
            else:
                assert same
                assert value2 == value
                compared += 1
    assert compared > 80
    assert caught > 10


def point_value_by_every_move(padded, values, q, goal):
    """
    Return the value of point q as extraction defines it, from every move listed.

    The goal's 0, a node's own value, else the least score among all the moves
    ``_moves_from_point`` lists from q (each corner once per edge naming it).
    """
    if tuple(q) == tuple(goal):
        return 0.0
    if (q == np.floor(q)).all():
        return values[int(q[1]) + 1, int(q[0]) + 1]
    cand = np.empty((32, 4))
    n = _moves_from_point(padded, values, *q, *goal, cand, np.empty((3, 3)))
    return cand[:n, 0].min(initial=np.inf)


def test_the_pruned_lookahead_decides_as_the_whole_one_bit_for_bit():
    """
    ``_point_value_below`` gives the move the lookahead takes exactly where it wins.

    Against :func:`point_value_by_every_move` at random points on 30 random maps (a
    third on a vertical edge, a third on a horizontal one, a third inside cells),
    with steps and thresholds about the sum: below the threshold the two sums are
    equal, bit for bit; elsewhere the pruned one is not below it either.
    """
    rng = np.random.default_rng(9)
    wins = losses = 0
    for _ in range(30):
        n = int(rng.integers(6, 20))
        cost = random_map(rng, n, n, 0.2, high=float(rng.choice([2.0, 10.0, 100.0])))
        padded = pad_cost(cost)
        goal = free_nodes(cost)[0] + rng.uniform(0, 1, 2) * (rng.random() < 0.5)
        goal = np.minimum(goal, n)
        values = search_values(padded, *goal)
        for _ in range(200):
            q = rng.uniform(0, n, 2)
            axis = rng.integers(0, 3)            # on a vertical or horizontal edge, or not
            if axis < 2:
                q[axis] = np.floor(q[axis])
            whole = point_value_by_every_move(padded, values, q, goal)
            if whole == np.inf:
                continue
            step = rng.uniform(0.0, 3.0)
            best = (step + whole) * rng.uniform(0.9, 1.1)
            pruned = _point_value_below(padded, values, *q, *goal, step, best)
            if step + whole < best:
                assert step + pruned == step + whole
                wins += 1
            else:
                assert step + pruned >= best
                losses += 1
    assert wins > 1000 and losses > 1000
