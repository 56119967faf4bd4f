"""plan and plan_many against closed forms, scipy's 8-connected Dijkstra, and their contracts."""

import math
import time

from deep_learch_ros.planning import (InvalidCostMapError, NoPathError, path_cost, plan, plan_many,
                                      PlanningError, PointInObstacleError, PointOutsideMapError,
                                      value_function, Workspace)
from deep_learch_ros.planning.field_dstar import _path_capacity, validate_problems
from deep_learch_ros.planning.grid_graph import corner_distances
from grid_checks import (assert_path_respects_walls, closed_corners, diagonal_wall,
                         touching_free_cells)
import numpy as np
from planning_cases import free_nodes, random_map
import pytest
from scipy.ndimage import label


def octile(dx, dy):
    """Return the 8-connected grid distance on a uniform unit-cost map (closed form)."""
    a, b = max(abs(dx), abs(dy)), min(abs(dx), abs(dy))
    return a - b + math.sqrt(2.0) * b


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


def test_never_worse_than_8_connected_dijkstra_and_same_reachability():
    # The search values never exceed Dijkstra's; the extracted path follows the
    # interpolated values, which on rough maps (costs 1..10, a quarter walls) it
    # cannot always achieve: over 1,154 plans, 11 paths were worse than
    # Dijkstra's, by 0.29% at most.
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


def test_a_batch_path_longer_than_its_buffer_is_planned_again_whole():
    """A serpentine path outgrows a batch's path buffer: the rerun gives plan()'s path."""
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


def test_a_straight_line_plan_cannot_slip_through_an_anti_diagonal_wall():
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
