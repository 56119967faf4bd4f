"""Field D* against closed forms, scipy's 8-connected Dijkstra, and its own invariants."""

import math
import time

from deep_learch_ros.planning import (InvalidCostMapError, NoPathError, path_cost, plan,
                                      plan_many, PlanningError, PointInObstacleError,
                                      PointOutsideMapError, value_function, Workspace)
from deep_learch_ros.planning.field_dstar import compute_cost, validate_problems
from deep_learch_ros.planning.grid_graph import corner_distances
from grid_checks import (assert_path_respects_walls, closed_corners, diagonal_wall,
                         touching_free_cells)
import numpy as np
import pytest
from scipy.ndimage import label


def random_map(rng, h, w, obstacle_fraction=0.2, low=1.0, high=10.0):
    """Return costs uniform in [low, high] with a fraction of obstacle (inf) cells."""
    cost = rng.uniform(low, high, (h, w))
    cost[rng.uniform(size=(h, w)) < obstacle_fraction] = np.inf
    return cost


def octile(dx, dy):
    """Return the 8-connected grid distance on a uniform unit-cost map (closed form)."""
    a, b = max(abs(dx), abs(dy)), min(abs(dx), abs(dy))
    return a - b + math.sqrt(2.0) * b


def free_nodes(cost):
    """Return corner nodes (x, y) that touch a free cell and are not closed between walls."""
    h, w = cost.shape
    padded = np.full((h + 2, w + 2), np.inf)
    padded[1:-1, 1:-1] = cost
    free = np.isfinite(padded[:-1, :-1]) | np.isfinite(padded[1:, :-1]) \
        | np.isfinite(padded[:-1, 1:]) | np.isfinite(padded[1:, 1:])
    ys, xs = np.nonzero(free & ~closed_corners(cost))
    return np.stack([xs, ys], axis=1).astype(float)


def assert_avoids_obstacles(cost, path, samples=50):
    """Sample every segment: no sample strictly inside an obstacle cell."""
    for p, q in zip(path[:-1], path[1:]):
        for t in (np.arange(samples) + 0.5) / samples:
            x, y = p + t * (q - p)
            if abs(x - round(x)) < 1e-7 or abs(y - round(y)) < 1e-7:
                continue            # on a grid line: bordering an obstacle is allowed
            assert np.isfinite(cost[int(y), int(x)]), f'path enters obstacle cell at {x}, {y}'


@pytest.mark.parametrize('degrees', [0, 4, 9, 15, 21, 26.565, 33, 38, 42, 45])
def test_uniform_cost_is_euclidean_and_beats_8_connected(degrees):
    cost = np.ones((128, 128))
    gx = 120.0
    gy = float(round(gx * math.tan(math.radians(degrees))))
    result = plan(cost, (0, 0), (gx, gy))
    euclid = math.hypot(gx, gy)
    assert result.cost == pytest.approx(euclid, rel=0.005)
    assert abs(result.cost / result.value - 1) < 0.005
    eight = octile(gx, gy)
    # The closed form agrees with scipy on the same graph.
    assert corner_distances(cost, (0, 0))[int(gy), int(gx)] == pytest.approx(eight)
    if 0 < gy < gx:
        assert result.cost < eight * (1 - 1e-3)
    else:
        assert result.cost == pytest.approx(eight, rel=1e-9)


def test_compute_cost_is_the_best_of_the_four_moves_by_brute_force():
    """The closed forms equal a fine grid search over every move of the pair."""
    rng = np.random.default_rng(11)
    t = np.linspace(0.0, 1.0, 20001)
    kinds = set()
    for _ in range(3000):
        c, b = rng.uniform(0.1, 10.0, 2)
        g1, g2 = rng.uniform(0.0, 20.0, 2)
        if rng.random() < 0.1:
            b = np.inf
        value, kind, t_best = compute_cost(g1, g2, c, b)
        # Along the edge s-s1 to s1; diagonal to s2; straight to the point of s1-s2 at
        # t (its value linear from g1 to g2); along s-s1 for t, then straight to s2.
        moves = [min(c, b) + g1, math.sqrt(2.0) * c + g2,
                 np.min(c * np.sqrt(1.0 + t * t) + g1 + t * (g2 - g1))]
        if np.isfinite(b):
            moves.append(np.min(b * t + c * np.sqrt((1.0 - t) ** 2 + 1.0) + g2))
        assert value == pytest.approx(min(moves), abs=1e-7)
        # The move it names costs what it says.
        if kind == 3:
            assert c * math.hypot(1.0, t_best) + g1 + t_best * (g2 - g1) == pytest.approx(value)
        elif kind == 4:
            assert b * t_best + c * math.hypot(1.0 - t_best, 1.0) + g2 == pytest.approx(value)
        kinds.add(kind)
    assert kinds == {1, 2, 3, 4}


def test_never_worse_than_8_connected_dijkstra_and_same_reachability():
    # The search values never exceed Dijkstra's; the extracted path follows the
    # interpolated values, which on rough maps (costs 1..10, a quarter walls) it
    # cannot always achieve: measured over 1,154 plans, 11 paths were worse than
    # Dijkstra's, by 0.29% at most (the landed planner before closed corners:
    # 12 of 1,199, 0.86% at most).
    rng = np.random.default_rng(7)
    ratios = []
    for trial in range(12):
        h, w = rng.integers(8, 40, 2)
        cost = random_map(rng, h, w, obstacle_fraction=0.25)
        nodes = free_nodes(cost)
        goal = nodes[rng.integers(len(nodes))]
        dist = corner_distances(cost, goal)
        values = value_function(cost, goal)
        np.testing.assert_array_equal(np.isfinite(values), np.isfinite(dist))
        finite = np.isfinite(dist)
        assert (values[finite] <= dist[finite] * (1 + 1e-12)).all()
        for start in nodes[rng.choice(len(nodes), 8, replace=False)]:
            d = dist[int(start[1]), int(start[0])]
            if np.isinf(d):
                with pytest.raises(NoPathError):
                    plan(cost, start, goal)
                continue
            result = plan(cost, start, goal)
            assert result.value <= d * (1 + 1e-12), (trial, start, goal)
            ratios.append(result.cost / d)
    ratios = np.array(ratios)
    assert ratios.max() < 1.01
    assert (ratios > 1 + 1e-9).mean() <= 0.03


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
    # the values achieves on rough maps: measured over 2,000 such plans (before
    # and after closed corners alike), 3% cost more than 1.005 times the value,
    # 1.035 at most, median 0.997.
    ratios = np.array(ratios)
    assert ratios.max() < 1.05
    assert (ratios > 1.005).sum() <= 4
    assert abs(np.median(ratios) - 1) < 0.005


def test_scaling_costs_scales_path_cost_and_keeps_the_path():
    rng = np.random.default_rng(3)
    cost = random_map(rng, 30, 40)
    nodes = free_nodes(cost)
    start, goal = nodes[0], nodes[-1]
    base = plan(cost, start, goal)
    for k in (0.1, 3.0, 250.0):
        scaled = plan(cost * k, start, goal)
        assert scaled.cost == pytest.approx(k * base.cost, rel=1e-9)
        np.testing.assert_allclose(scaled.path, base.path, atol=1e-9)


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


def test_batched_planning_equals_one_by_one():
    rng = np.random.default_rng(13)
    maps = np.stack([random_map(rng, 24, 24, obstacle_fraction=0.1) for _ in range(6)])
    starts, goals, index = [], [], []
    for m in range(6):
        nodes = free_nodes(maps[m])
        rows, cols = np.nonzero(np.isfinite(maps[m]))
        for _ in range(5):
            a = rng.integers(len(rows))       # a point inside a free cell
            starts.append((cols[a] + rng.uniform(), rows[a] + rng.uniform()))
            goals.append(nodes[rng.integers(len(nodes))])
            index.append(m)
    starts = np.array(starts)
    batch = plan_many(maps, starts, np.array(goals), map_index=np.array(index))
    assert len(batch) == 30
    for b in range(30):
        try:
            single = plan(maps[index[b]], starts[b], goals[b])
        except NoPathError:
            assert batch.status[b] != 0 and np.isinf(batch.costs[b])
            with pytest.raises(NoPathError):
                batch.path(b)
            continue
        np.testing.assert_array_equal(batch.path(b), single.path)
        assert batch.costs[b] == single.cost
        assert batch.values[b] == single.value


def test_batched_planning_of_many_problems_on_a_shared_map():
    cost = np.ones((16, 16))
    starts = np.array([(0.0, 0.0)] * 40)
    goals = np.array([(16.0, float(k % 17)) for k in range(40)])
    batch = plan_many(cost, starts, goals)
    expected = np.hypot(16.0, goals[:, 1])
    np.testing.assert_allclose(batch.costs, expected, rtol=0.005)


def test_end_points_are_checked_on_their_own_map_of_a_batch():
    """Each start is refused exactly when a brute-force look at its own map says so."""
    rng = np.random.default_rng(5)
    costs = np.stack([random_map(rng, 6, 7, obstacle_fraction=0.45) for _ in range(3)])
    goal = None
    checked = {'ok': 0, 'obstacle': 0, 'corner': 0}
    for _ in range(600):
        m = int(rng.integers(3))
        # Nodes, edge points and cell interiors, all inside the map.
        x = rng.integers(0, 8) if rng.random() < 0.5 else rng.uniform(0, 7)
        y = rng.integers(0, 7) if rng.random() < 0.5 else rng.uniform(0, 6)
        x, y = float(min(x, 7)), float(y)
        free = touching_free_cells(costs[m], x, y)
        corner = x == int(x) and y == int(y) and closed_corners(costs[m])[int(y), int(x)]
        expected = 'obstacle' if not free else 'corner' if corner else 'ok'
        if goal is None or not touching_free_cells(costs[m], *goal):
            goal = next((c + 0.5, r + 0.5) for r, c in zip(*np.nonzero(np.isfinite(costs[m]))))
        index = np.array([m])
        if expected == 'ok':
            validate_problems(costs, [(x, y)], [goal], index)
        else:
            match = 'in an obstacle' if expected == 'obstacle' else 'on a corner between'
            with pytest.raises(PointInObstacleError, match=match):
                validate_problems(costs, [(x, y)], [goal], index)
        checked[expected] += 1
    assert min(checked.values()) > 10, checked


def test_start_equals_goal():
    result = plan(np.ones((4, 4)), (1.5, 2.5), (1.5, 2.5))
    assert result.cost == 0.0
    assert len(result.path) == 1


@pytest.mark.parametrize('cost, error', [
    (np.array([[1.0, np.nan], [1.0, 1.0]]), InvalidCostMapError),
    (np.array([[1.0, 0.0], [1.0, 1.0]]), InvalidCostMapError),
    (np.array([[1.0, -2.0], [1.0, 1.0]]), InvalidCostMapError),
    (np.ones((0, 3)), InvalidCostMapError),
    (np.ones(5), InvalidCostMapError),
    (np.array([['a', 'b']]), InvalidCostMapError),
])
def test_bad_cost_maps_are_refused(cost, error):
    with pytest.raises(error):
        plan(cost, (0, 0), (1, 1))


@pytest.mark.parametrize('start, goal, error', [
    ((-0.1, 0), (3, 3), PointOutsideMapError),
    ((0, 0), (3, 4.5), PointOutsideMapError),
    ((np.nan, 0), (3, 3), PointOutsideMapError),
    ((0, 0), (np.inf, 3), PointOutsideMapError),
    ((1.5, 1.5), (3, 3), PointInObstacleError),      # inside the obstacle cell (1, 1)
    ((0, 0), (2.0, 2.0), PointInObstacleError),      # corner touching only obstacles
])
def test_bad_points_are_refused(start, goal, error):
    cost = np.ones((4, 4))
    cost[1:3, 1:3] = np.inf
    with pytest.raises(error):
        plan(cost, start, goal)


def test_unreachable_goal_raises_quickly():
    cost = np.ones((200, 200))
    cost[:, 100] = np.inf                             # a wall splits the map
    t0 = time.perf_counter()
    with pytest.raises(NoPathError):
        plan(cost, (0, 0), (200, 200))
    assert time.perf_counter() - t0 < 5.0
    batch = plan_many(np.stack([cost, np.ones((200, 200))]), [(0, 0), (0, 0)],
                      [(200, 200), (200, 200)])
    assert list(batch.status != 0) == [True, False]


def test_path_may_run_along_an_obstacle_edge():
    cost = np.array([[1.0, np.inf], [1.0, np.inf]])
    result = plan(cost, (1, 0), (1, 2))               # the edge x = 1 borders the wall
    assert result.cost == pytest.approx(2.0)


def recorded_case(name):
    """Return (cost, start, goal, padded cost, the full search's values) of test/data/NAME."""
    from pathlib import Path

    from deep_learch_ros.planning.field_dstar import search_values
    from deep_learch_ros.planning.geometry import pad_cost
    case = np.load(Path(__file__).parent / 'data' / name)
    padded = pad_cost(case['cost'])
    values = search_values(padded, *case['goal'])
    return case['cost'], case['start'], case['goal'], padded, values


def test_descent_fallback_when_interpolated_values_form_a_cycle():
    from deep_learch_ros.planning.field_dstar import (descend_path, EXTRACTION_FAILED,
                                                      extract_path)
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


def test_a_path_going_round_through_edge_points_fails_at_its_first_repeat():
    """Extraction stops where a point between nodes comes back, not after 4 (h+1)(w+1) steps."""
    from deep_learch_ros.planning.field_dstar import (_path_capacity, EXTRACTION_FAILED,
                                                      extract_path)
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


def walled_problems(rng, n_maps, per_map, max_size, wall_share):
    """
    Yield (n, padded cost, start, goal): random 1..9 n x n maps with walls, random ends.

    ``n`` in [6, ``max_size``), up to ``wall_share`` of the cells walls; a start on
    a node three times in ten.
    """
    from deep_learch_ros.planning.geometry import pad_cost
    for _ in range(n_maps):
        n = int(rng.integers(6, max_size))
        cost = rng.uniform(1, 9, (n, n))
        cost[rng.random((n, n)) < rng.uniform(0, wall_share)] = np.inf
        padded = pad_cost(cost)
        for _ in range(per_map):
            start, goal = rng.uniform(0, n, 2), rng.uniform(0, n, 2)
            if rng.random() < 0.3:
                start = np.floor(start)
            yield n, padded, start, goal


@pytest.mark.parametrize('stop_margin', [0.0, 0.5, 3.0, 5.0])
def test_a_search_stopped_early_gives_the_full_search_path(stop_margin):
    """
    The single-plan search stops beyond the start's value: the path must be the full one.

    Compared with extraction on the values of a search run to the end, on random
    maps with obstacles; a margin of 0 forces the check-and-finish branch often.
    """
    from deep_learch_ros.planning.field_dstar import _extract, _plan_in, search_values
    compared = 0
    for n, padded, start, goal in walled_problems(np.random.default_rng(7), 25, 12, 40, 0.35):
        out = np.empty((20000, 2))
        k, value, _, status = _plan_in(np.ascontiguousarray(padded[1:-1, 1:-1]), *start,
                                       *goal, out, *Workspace().buffers(n, n), stop_margin)
        full = np.empty((20000, 2))
        k_full, value_full, status_full = _extract(padded, search_values(padded, *goal),
                                                   *start, *goal, full)
        assert status == status_full
        assert value == value_full
        np.testing.assert_array_equal(out[:k], full[:k_full])
        compared += status == 0
    assert compared > 100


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
    from deep_learch_ros.planning.field_dstar import _extract, search_values
    compared = caught = 0
    for n, padded, start, goal in walled_problems(np.random.default_rng(11), 30, 6, 30, 0.3):
        values = search_values(padded, *goal)
        out = np.empty((20000, 2))
        k, value, status = _extract(padded, values, *start, *goal, out)
        if status != 0:
            continue
        path = out[:k].copy()
        for narrower in (False, True):
            keep = _read_window(path, n, n, reach_up=1 if narrower else 2)
            poisoned = values.copy()
            inner = poisoned[1:-1, 1:-1]
            inner[~keep & np.isfinite(inner)] = -1000.0
            again = np.empty((20000, 2))
            k2, value2, status2 = _extract(padded, poisoned, *start, *goal, again)
            same = status2 == 0 and k2 == k and np.array_equal(again[:k2], path)
            if narrower:
                caught += not same
            else:
                assert same
                assert value2 == value
                compared += 1
    assert compared > 80
    assert caught > 10


def test_a_search_resumed_at_a_larger_margin_equals_one_run_to_it():
    """Stopping at margin 1 and going on to 4 closes what a search run to 4 does, bit for bit."""
    from deep_learch_ros.planning.field_dstar import (_finite_range, _search_begin,
                                                      _search_expand, new_workspace)
    from deep_learch_ros.planning.geometry import pad_cost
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
            size = _search_begin(padded, *goal, work, *start, 0.5, *_finite_range(padded))
            start_key = np.inf
            for margin in steps:
                size, start_key = _search_expand(padded, work, size, *start, margin, start_key)
            results.append((work[1].copy(), work[2].copy(), size, start_key))
        (v1, c1, s1, k1), (v2, c2, s2, k2) = results
        np.testing.assert_array_equal(c1, c2)
        np.testing.assert_array_equal(v1, v2)
        assert (s1, k1) == (s2, k2)


def test_a_batch_path_longer_than_its_buffer_is_planned_again_whole():
    """A serpentine path outgrows a batch's path buffer: the rerun gives plan()'s path."""
    from deep_learch_ros.planning.field_dstar import _path_capacity
    n = 24
    rng = np.random.default_rng(0)
    cost = rng.uniform(1, 9, (n, n))
    for r in range(1, n, 2):            # walls across, the gap at alternate ends
        cost[r, :] = np.inf
        cost[r, n - 1 if (r // 2) % 2 == 0 else 0] = rng.uniform(1, 9)
    single = plan(cost, (0.5, 0.5), (0.5, n - 0.5))
    assert len(single.path) > _path_capacity(n, n)
    assert single.cost == pytest.approx(path_cost(cost, single.path))
    batch = plan_many(np.stack([cost, cost]), [(0.5, 0.5)] * 2, [(0.5, n - 0.5)] * 2)
    for b in range(2):
        np.testing.assert_array_equal(batch.path(b), single.path)
        assert (batch.costs[b], batch.values[b]) == (single.cost, single.value)


def test_a_workspace_kept_between_plans_changes_no_plan():
    """
    One Workspace for plans of other sizes, queues and refusals in turn changes no plan.

    Each plan is bit for bit what a fresh workspace gives: a value, key or bucket
    left from the plan before would change one.
    """
    rng = np.random.default_rng(31)
    workspace = Workspace()
    compared = 0
    for k in range(80):
        h, w = ((8, 8), (13, 21), (8, 8), (30, 17))[k % 4]
        cost = random_map(rng, h, w, 0.15)
        if k % 3 == 0:          # costs over 10^6:1: the heap, not the bucket queue
            free = np.isfinite(cost)
            cost[free] = 10.0 ** rng.uniform(0, 6, free.sum())
        start, goal = rng.uniform(0, (w, h)), rng.uniform(0, (w, h))
        try:
            fresh = plan(cost, start, goal)
        except PlanningError as exc:
            with pytest.raises(type(exc)):
                plan(cost, start, goal, workspace)
            continue
        kept = plan(cost, start, goal, workspace)
        np.testing.assert_array_equal(kept.path, fresh.path)
        assert (kept.cost, kept.value) == (fresh.cost, fresh.value)
        compared += 1
    assert compared > 30


def point_value_by_every_move(padded, values, q, goal):
    """
    Return the value of point q as extraction defines it, from every move listed.

    The goal's 0, a node's own value, else the least score among all the moves
    ``_moves_from_point`` lists from q (each corner once per edge naming it).
    """
    from deep_learch_ros.planning.field_dstar import _moves_from_point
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
    from deep_learch_ros.planning.field_dstar import _point_value_below, search_values
    from deep_learch_ros.planning.geometry import pad_cost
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


def _closed_values(padded, start, goal, focus):
    """Run one search to the end in key order value + focus * distance to start."""
    from deep_learch_ros.planning.field_dstar import (_finite_range, _search_begin,
                                                      _search_expand, new_workspace)
    work = new_workspace(padded.shape[0] - 2, padded.shape[1] - 2)
    size = _search_begin(padded, *goal, work, *start, focus, *_finite_range(padded))
    _search_expand(padded, work, size, *start, np.inf, np.inf)
    return work[1].copy(), work[2].copy()


def test_the_focused_search_closes_every_node_with_dijkstras_value():
    """
    A*'s order (FOCUS times the smallest cost) gives Dijkstra's values, bit for bit.

    Random maps with obstacles, costs from near-uniform to a 200:1 range, ends
    on nodes and inside cells; the reference is the search in value order. A
    focus of twice the smallest cost breaks the bound FOCUS keeps (a neighbour
    a value is computed from can then close after the node): some value differs.
    """
    from deep_learch_ros.planning.field_dstar import FOCUS, search_values
    from deep_learch_ros.planning.geometry import pad_cost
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
    from deep_learch_ros.planning.field_dstar import (_finite_range, _search_begin,
                                                      _search_expand, new_workspace)
    work = new_workspace(padded.shape[0] - 2, padded.shape[1] - 2)
    size = _search_begin(padded, *goal, work, *start, focus, *_finite_range(padded))
    chose_buckets = work[9][1] != 0
    if heap:        # the seeds are still the heap's entries: set the queue back to it
        work[9][1] = 0.0
    _search_expand(padded, work, size, *start, np.inf, np.inf)
    return work[1].copy(), chose_buckets


def test_the_bucket_queue_gives_the_heaps_values_bit_for_bit():
    """
    Where the costs let the search keep its queue in buckets, the values are the heap's.

    Random maps with obstacles, costs from 1.2:1 to 200:1, Dijkstra's order and
    A*'s; the reference is the same search with the queue set back to the heap
    after seeding. Costs spanning 10^6:1 would need too many buckets: the heap.
    """
    from deep_learch_ros.planning.field_dstar import FOCUS
    from deep_learch_ros.planning.geometry import pad_cost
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


def field_dstar_fixed_point(cost, goal, values):
    """
    Each node's value recomputed from its neighbours' by the paper's rule, in Python.

    Dijkstra's order closes a node after every neighbour of lower value, so its value
    is the least of the goal's segment (within the seeded window) and, over its 8
    pairs, :func:`compute_cost` (tested above by brute force) with each neighbour's
    value where it is lower than the node's, else ``inf``. ``values``: the search's,
    padded with ``inf`` to [H + 3, W + 3]; returns the node values this rule gives,
    [H + 1, W + 1] (``inf`` at the closed corners).
    """
    from deep_learch_ros.planning.field_dstar import (_CELL_B, _CELL_C, _S1, _S2,
                                                      SEED_RADIUS)
    from deep_learch_ros.planning.geometry import pad_cost, segment_cost
    h, w = cost.shape
    padded = pad_cost(cost)
    pinched = closed_corners(cost)
    gx, gy = goal
    out = np.full((h + 1, w + 1), np.inf)
    for i in range(h + 1):
        for j in range(w + 1):
            if pinched[i, j]:
                continue
            own = values[i + 1, j + 1]
            best = np.inf
            if abs(j - gx) <= SEED_RADIUS and abs(i - gy) <= SEED_RADIUS:
                best = segment_cost(padded, float(j), float(i), gx, gy)
            for k in range(8):
                g1 = values[i + _S1[k, 0] + 1, j + _S1[k, 1] + 1]
                g2 = values[i + _S2[k, 0] + 1, j + _S2[k, 1] + 1]
                c = padded[i + _CELL_C[k, 0] + 1, j + _CELL_C[k, 1] + 1]
                b = padded[i + _CELL_B[k, 0] + 1, j + _CELL_B[k, 1] + 1]
                v, _, _ = compute_cost(g1 if g1 < own else np.inf, g2 if g2 < own else np.inf,
                                       c, b)
                best = min(best, v)
            out[i, j] = best
    return out


def test_every_value_is_the_papers_rule_over_its_lower_neighbours_bit_for_bit():
    """
    The search's values against :func:`field_dstar_fixed_point`, exactly.

    The search evaluates at each node's closing only the candidates it makes new;
    this recomputes every pair whole. Random maps with obstacles and diagonal walls,
    costs from 1.2:1 to 200:1 and integer ones (ties), goals on nodes and off them.
    """
    rng = np.random.default_rng(17)
    reached = 0
    for trial in range(24):
        h, w = (int(v) for v in rng.integers(4, 22, 2))
        if trial % 3 == 2:
            cost = rng.integers(1, 4, (h, w)).astype(float)
        else:
            cost = rng.uniform(1.0, float(rng.choice([1.2, 10.0, 200.0])), (h, w))
        cost[rng.random((h, w)) < rng.choice([0.0, 0.15, 0.3])] = np.inf
        if trial % 4 == 1:
            n = min(h, w)
            cost[np.arange(n), n - 1 - np.arange(n)] = np.inf
        goal = rng.uniform(0, [w, h])
        if trial % 2:
            goal = np.floor(goal)
        if not touching_free_cells(cost, *goal) or (goal == np.round(goal)).all() \
                and closed_corners(cost)[int(goal[1]), int(goal[0])]:
            continue
        values = value_function(cost, goal)
        expected = field_dstar_fixed_point(cost, goal, np.pad(values, 1, constant_values=np.inf))
        np.testing.assert_array_equal(values, expected)
        reached += int(np.isfinite(expected).sum())
    assert reached > 2000


def test_the_cost_range_is_numpys_least_and_greatest_finite_cost():
    """``_finite_range`` (four lanes and a tail) against numpy, sizes not multiples of 4."""
    from deep_learch_ros.planning.field_dstar import _finite_range
    from deep_learch_ros.planning.geometry import pad_cost
    rng = np.random.default_rng(23)
    for shape in [(1, 1), (1, 2), (3, 3), (7, 5), (2, 9), (64, 64)]:
        for fraction in (0.0, 0.3, 0.9, 1.0):
            cost = rng.uniform(0.5, 9.0, shape)
            cost[rng.random(shape) < fraction] = np.inf
            finite = cost[np.isfinite(cost)]
            expected = (finite.min(), finite.max()) if finite.size else (0.0, 0.0)
            assert _finite_range(pad_cost(cost)) == expected


def test_a_plan_runs_in_dijkstras_order_where_no_corner_lies_beyond_its_start():
    """
    A*'s order only where some corner of the map is farther from the goal than the start.

    Corner to corner (the batch benchmark's problems) nothing lies beyond the start and
    the focus would only cost; a start near the goal leaves most of the map beyond it.
    """
    from deep_learch_ros.planning.field_dstar import _focus_pays
    from deep_learch_ros.planning.geometry import pad_cost
    square, wide = pad_cost(np.ones((64, 64))), pad_cost(np.ones((20, 60)))
    assert not _focus_pays(square, 0.0, 0.0, 64.0, 64.0)
    assert not _focus_pays(square, 64.0, 0.0, 0.0, 64.0)
    assert _focus_pays(square, 1.0, 0.0, 64.0, 64.0)         # (0, 0) is farther
    assert _focus_pays(square, 40.0, 40.0, 32.0, 32.0)
    # On a 60x20 map from (60, 20) to (0, 10): the farthest corners are (60, 0) and
    # (60, 20), as far as the start; from (59, 20) one of them is farther.
    assert not _focus_pays(wide, 60.0, 20.0, 0.0, 10.0)
    assert _focus_pays(wide, 59.0, 20.0, 0.0, 10.0)


def test_the_focused_single_plan_closes_fewer_nodes_on_open_ground():
    """On a uniform map a short plan's search stops after a fraction of the nodes."""
    from deep_learch_ros.planning.field_dstar import (_extract, _finite_range, _search_begin,
                                                      _search_expand, new_workspace)
    from deep_learch_ros.planning.geometry import pad_cost
    padded = pad_cost(np.ones((64, 64)))
    closed = {}
    for focus in (0.0, 0.5):
        work = new_workspace(64, 64)
        size = _search_begin(padded, 40.0, 40.0, work, 20.0, 20.0, focus, *_finite_range(padded))
        _search_expand(padded, work, size, 20.0, 20.0, 5 * (1 + focus), np.inf)
        closed[focus] = int(work[2].sum()) - 4 * 66     # less the closed border ring
        out = np.empty((1000, 2))
        n, _, status = _extract(padded, work[1].reshape(67, 67), 20.0, 20.0, 40.0, 40.0, out)
        assert status == 0
        np.testing.assert_allclose(out[[0, n - 1]], [[20, 20], [40, 40]])
    # Dijkstra's order closes the disc of radius |start - goal| + 5 round the goal
    # (pi 33.3^2, about 3,480 nodes, less what lies beyond x, y = 64: about 2,700);
    # A*'s an oval about the segment: well under.
    assert closed[0.0] > 2500
    assert closed[0.5] < 0.6 * closed[0.0]


# ------------------------------------------------------- diagonal walls are walls
WALLS = [{'direction': d, 'steep': s, 'transpose': t} for d in (1, -1) for s in (1, 2)
         for t in (False, True)]


def plan_between_free_cells(rng, cost, n, inset):
    """
    Plan n queries between random free cells of ``cost``, batched.

    Returns (cell pairs [n, 2, 2] as (row, col), starts, goals [n, 2] inside them at
    least ``inset`` from their edges, the BatchPlan).
    """
    cells = np.argwhere(np.isfinite(cost))
    picks = cells[rng.choice(len(cells), (n, 2))]
    starts = picks[:, 0, ::-1] + rng.uniform(inset, 1 - inset, (n, 2))
    goals = picks[:, 1, ::-1] + rng.uniform(inset, 1 - inset, (n, 2))
    return picks, starts, goals, plan_many(cost[None], starts, goals, map_index=np.zeros(n, int))


def test_the_issue_example_no_longer_slips_through_an_anti_diagonal_wall():
    cost = np.ones((16, 16))
    cost[np.arange(16), 15 - np.arange(16)] = np.inf
    with pytest.raises(NoPathError):
        plan(cost, (1.5, 1.5), (14.5, 14.5))
    # The straight line touches the closed corner (8, 8): not a path either.
    assert path_cost(cost, [(1.5, 1.5), (14.5, 14.5)]) == np.inf
    assert path_cost(cost, [(7.5, 7.5), (8, 8)]) == np.inf
    # Along a grid line through the corner (between the two wall cells' sides).
    assert path_cost(cost, [(6.5, 8.0), (9.5, 8.0)]) == np.inf
    with pytest.raises(PointInObstacleError, match='corner between two obstacle cells'):
        plan(cost, (8, 8), (1.5, 1.5))


@pytest.mark.parametrize('thickness', [1, 2])
@pytest.mark.parametrize('wall', WALLS, ids=lambda w: '-'.join(str(v) for v in w.values()))
def test_staircase_walls_of_every_orientation_separate_their_sides(wall, thickness):
    size = 20
    cost = diagonal_wall(size, thickness=thickness, **wall)
    sides, n = label(np.isfinite(cost))         # 4-connected free regions
    assert n == 2
    picks, starts, goals, batch = plan_between_free_cells(np.random.default_rng(3), cost, 40,
                                                          0.05)
    for b, (p, q) in enumerate(picks):
        same = sides[tuple(p)] == sides[tuple(q)]
        if same:
            assert batch.status[b] == 0, (p, q)
            assert_path_respects_walls(cost, batch.path(b))
            assert np.isfinite(path_cost(cost, batch.path(b)))
        else:
            assert batch.status[b] != 0, (p, q)
            with pytest.raises(NoPathError):
                plan(cost, starts[b], goals[b])


def test_random_maps_with_diagonal_walls_reach_exactly_the_4_connected_regions():
    rng = np.random.default_rng(21)
    checked = 0
    for trial in range(30):
        h, w = rng.integers(12, 40, 2)
        cost = random_map(rng, h, w, obstacle_fraction=0.12)
        for _ in range(3):                       # staircase segments at random
            r, c = rng.integers(0, h), rng.integers(0, w)
            dr, dc = rng.choice([-1, 1], 2)
            for k in range(rng.integers(4, 15)):
                if 0 <= r + k * dr < h and 0 <= c + k * dc < w:
                    cost[r + k * dr, c + k * dc] = np.inf
        regions, _ = label(np.isfinite(cost))
        picks, starts, goals, batch = plan_between_free_cells(rng, cost, 10, 0.01)
        for b, (p, q) in enumerate(picks):
            reachable = regions[tuple(p)] == regions[tuple(q)]
            assert (batch.status[b] == 0) == reachable, (trial, p, q)
            if reachable:
                assert_path_respects_walls(cost, batch.path(b))
                checked += 1
    assert checked > 150


def test_the_baseline_graph_is_the_8_connected_corner_graph_built_by_hand():
    # Each edge from the rule itself, corner by corner in Python loops: an axis edge
    # costs the cheaper cell beside it, a diagonal sqrt(2) times the cell it crosses;
    # no edge through an obstacle or at a corner pinched between two diagonal obstacles.
    from deep_learch_ros.planning.grid_graph import corner_graph
    rng = np.random.default_rng(11)
    for _ in range(25):
        h, w = rng.integers(1, 9, 2)
        cost = random_map(rng, h, w, obstacle_fraction=0.3)
        pinch = closed_corners(cost)

        def cell(i, j):
            return cost[i, j] if 0 <= i < h and 0 <= j < w else np.inf
        expected = {}
        for i in range(h + 1):
            for j in range(w + 1):
                for di in (-1, 0, 1):
                    for dj in (-1, 0, 1):
                        a, b = i + di, j + dj
                        if (di, dj) == (0, 0) or not (0 <= a <= h and 0 <= b <= w):
                            continue
                        if pinch[i, j] or pinch[a, b]:
                            continue
                        if di and dj:
                            weight = np.sqrt(2.0) * cell(min(i, a), min(j, b))
                        elif di:
                            weight = min(cell(min(i, a), j - 1), cell(min(i, a), j))
                        else:
                            weight = min(cell(i - 1, min(j, b)), cell(i, min(j, b)))
                        if np.isfinite(weight):
                            expected[(i * (w + 1) + j, a * (w + 1) + b)] = weight
        graph = corner_graph(cost).tocoo()
        got = {(int(r), int(c)): v for r, c, v in zip(graph.row, graph.col, graph.data)}
        assert got.keys() == expected.keys()
        assert all(got[k] == pytest.approx(v, rel=1e-12) for k, v in expected.items())
