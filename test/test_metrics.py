"""Quality metrics and reference costs against closed forms and direct computations."""

import itertools
import math

from deep_learch_ros.learning.costmaps import reference_costs
from deep_learch_ros.learning.functional_gradient import MarginLoss
from deep_learch_ros.learning.metrics import (evaluate, path_distances, rank_correlation,
                                              untied_rank_ceiling, untied_rank_ceilings)
from deep_learch_ros.learning.trainer import LearchTrainer, TrainConfig
from deep_learch_ros.planning import plan_many
from deep_learch_ros.planning.geometry import path_costs
from deep_learch_ros.worlds import DemoParams
from deep_learch_ros.worlds.occupancy import OCCUPIED
from deep_learch_ros.worlds.true_cost import CostParams
from grid_checks import assert_path_respects_walls
from learning_cases import small_dataset
import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt


@pytest.mark.parametrize('kind', ['fully_observable', 'lidar'])
def test_no_plan_on_a_learned_cost_enters_an_occupied_cell(kind):
    data = small_dataset(n=16, seed=9, kind=kind)
    trainer = LearchTrainer(data, TrainConfig(model='conv_only', width=8, inner_steps=2,
                                              batch_scenes=4, seed=3))
    costs, plans = trainer.loss_augmented_plans()
    occupied = trainer.train.data.occupancy == OCCUPIED
    assert np.isinf(costs[occupied]).all() and np.isfinite(costs[~occupied]).all()
    walls = np.where(occupied, np.inf, 1.0)
    for d in range(len(plans)):
        assert_path_respects_walls(walls[trainer.train.data.demo_scene[d]], plans.path(d))
    # The paper's setting plans on the learned cost everywhere.
    everywhere = LearchTrainer(data, TrainConfig(model='conv_only', width=8, inner_steps=2,
                                                 batch_scenes=4, seed=3, lethal_occupied=False))
    assert np.isfinite(everywhere.loss_augmented_plans()[0]).all()


def test_the_scaled_loss_ignores_cost_scale_unlike_the_papers_loss():
    data = small_dataset(n=6, seed=5)
    margins = MarginLoss.of(data, 1.0, 2.0)
    rng = np.random.default_rng(4)
    costs = rng.uniform(0.5, 3.0, data.true_cost.shape)
    one = evaluate(costs, margins, data, 0.05)
    other = evaluate(3.7 * costs, margins, data, 0.05)
    assert other['val_loss_scaled'] == pytest.approx(one['val_loss_scaled'], rel=1e-9)
    assert abs(other['val_loss'] - one['val_loss']) > 0.5 * one['val_loss']
    for key in ('cost_ratio', 'success_rate', 'rank_correlation'):
        assert other[key] == pytest.approx(one[key], rel=1e-9)


def test_reference_rows_are_what_a_direct_computation_gives():
    data = small_dataset(n=8, seed=5)
    margins = MarginLoss.of(data, 1.0, 2.0)
    true = evaluate(reference_costs('true', data), margins, data, 0.05)
    # The demonstrations are the planner's own paths on the truth.
    assert true['cost_ratio'] == pytest.approx(1.0, abs=1e-12)
    assert true['success_rate'] == 1.0 and true['rank_correlation'] == pytest.approx(1.0)
    assert true['val_loss'] == pytest.approx(true['val_loss_scaled'], rel=1e-6)
    constant = reference_costs('constant', data)
    assert (np.isinf(constant) == (data.occupancy == OCCUPIED)).all()
    assert set(np.unique(constant[np.isfinite(constant)])) == {1.0}
    row = evaluate(constant, margins, data, 0.05)
    starts = data.demo_points[data.demo_offsets[:-1]]
    goals = data.demo_points[data.demo_offsets[1:] - 1]
    plans = plan_many(constant, starts, goals, map_index=data.demo_scene)
    ratio = path_costs(data.true_cost, plans.points, plans.offsets, data.demo_scene) \
        / data.demo_cost
    assert row['cost_ratio'] == pytest.approx(ratio.mean(), rel=1e-12)
    assert row['rank_correlation'] == 0.0
    # All obstacles are seen in a fully observable scene: the sensor cost is the truth.
    np.testing.assert_allclose(reference_costs('sensor', data), data.true_cost, rtol=1e-6)


def test_the_untied_rank_ceiling_is_the_best_any_untied_order_scores():
    rng = np.random.default_rng(3)
    # Brute force over every order of 7 cells with two tied groups (4 and 2 cells).
    truth = np.array([1.0, 1.0, 1.0, 1.0, 2.5, 2.5, 4.0])
    scores = [rank_correlation(np.array(p), truth) for p in itertools.permutations(range(7))]
    assert max(scores) == pytest.approx(untied_rank_ceiling(truth), rel=1e-12)
    assert untied_rank_ceiling(truth) < 1.0
    assert untied_rank_ceiling(np.arange(7.0)) == pytest.approx(1.0)
    # A true cost with a tied far field: every way of breaking its ties scores the same.
    data = small_dataset(n=4, seed=5)
    for t in data.true_cost:
        free = t[np.isfinite(t)].astype(np.float64)
        ceiling = untied_rank_ceiling(free)
        for _ in range(3):
            broken = free + rng.uniform(0.0, 1e-9, free.shape)
            assert rank_correlation(broken, free) == pytest.approx(ceiling, rel=1e-12)
    assert untied_rank_ceilings(data.true_cost) == pytest.approx(np.mean(
        [untied_rank_ceiling(t[np.isfinite(t)]) for t in data.true_cost]))


def test_the_sensor_reference_is_the_chomp_formula_on_the_seen_obstacles():
    data = small_dataset(n=4, size=24, seed=5, kind='lidar')
    sensor = reference_costs('sensor', data)
    p = CostParams()
    for s in range(data.n_scenes):
        seen = data.occupancy[s] == OCCUPIED
        d = np.maximum(distance_transform_edt(~seen) - 0.5, 0.0)
        eps = p.influence * 24
        direct = p.base + (2 * p.peak / eps) * np.where(d < eps, (d - eps) ** 2 / (2 * eps), 0)
        np.testing.assert_allclose(sensor[s][~seen], direct[~seen])
        assert np.isinf(sensor[s][seen]).all()


def test_other_shape_maps_are_what_they_say():
    from deep_learch_ros.worlds.other_shapes import other_shapes_dataset
    from scipy.ndimage import label
    for family in ('corridors', 'maze', 'clutter'):
        data = other_shapes_dataset(family, 3, 11, demo_params=DemoParams(per_scene=4))
        free = data.occupancy != OCCUPIED
        for s in range(3 if family != 'clutter' else 0):
            _, regions = label(free[s])
            assert regions == 1, (family, s)      # a spanning tree, walls with gaps
        walls = np.where(free, 1.0, np.inf)
        for d in range(data.n_demos):
            assert_path_respects_walls(walls[data.demo_scene[d]], data.demo(d))
    maze = other_shapes_dataset('maze', 1, 2, demo_params=DemoParams(per_scene=1))
    wall = maze.occupancy[0, :29, :29] == OCCUPIED
    # One-cell walls: no 2x2 block of wall cells inside the maze.
    blocks = wall[:-1, :-1] & wall[1:, :-1] & wall[:-1, 1:] & wall[1:, 1:]
    assert not blocks.any()


def test_the_edge_excess_compares_edge_and_inner_cells_beside_obstacles():
    """
    1 for the truth at any scale; a known factor where only the edge cells are dearer.

    Two 12x12 scenes with obstacles on the edge and inside, the true cost from the
    distance transform; the reference values are computed by hand from the masks.
    """
    from deep_learch_ros.learning.quality import edge_excess
    occupancy = np.zeros((2, 12, 12), dtype=np.int8)
    occupancy[0, 0:3, 4:6] = OCCUPIED           # touches the top edge
    occupancy[0, 6:8, 6:8] = OCCUPIED           # inside
    occupancy[1, 5:7, 0:2] = OCCUPIED           # touches the left edge
    occupancy[1, 3:5, 7:9] = OCCUPIED
    truth = 1.0 + 3.0 * np.exp(-distance_transform_edt(occupancy != OCCUPIED))
    truth[occupancy == OCCUPIED] = np.inf
    assert edge_excess(truth, truth, occupancy) == pytest.approx(1.0)
    assert edge_excess(7.0 * truth, truth, occupancy) == pytest.approx(1.0)
    # The free cells of the outer ring with an occupied neighbour, by hand: scene 0
    # row 0, columns 3 and 6; scene 1 column 0, rows 4 and 7.
    edge = np.zeros(occupancy.shape, dtype=bool)
    edge[0, 0, [3, 6]] = True
    edge[1, [4, 7], 0] = True
    learned = np.where(edge, 2.0, 1.0) * truth
    # Each scene's median ratio stays 1 (2 doubled cells of 134 and 136 free): the edge
    # cells' mean is 2, the inner ones' 1.
    assert edge_excess(learned, truth, occupancy) == pytest.approx(2.0)
    # Without an edge cell beside an obstacle there is nothing to compare.
    inside = np.zeros((1, 12, 12), dtype=np.int8)
    inside[0, 5:7, 5:7] = OCCUPIED
    assert np.isnan(edge_excess(np.ones((1, 12, 12)), np.ones((1, 12, 12)), inside))


def test_path_distances_equal_a_dense_numpy_computation():
    """The compiled distances against numpy's: the paths resampled, every pair of points."""
    rng = np.random.default_rng(5)

    def dense(path):
        seg = np.hypot(*np.diff(path, axis=0).T)
        along = np.concatenate([[0.0], np.cumsum(seg)])
        t = np.linspace(0.0, along[-1], max(int(np.ceil(along[-1] / 0.25)) + 1, 2))
        return np.stack([np.interp(t, along, path[:, 0]), np.interp(t, along, path[:, 1])], 1)

    for _ in range(200):
        a = rng.uniform(0, 32, (int(rng.integers(2, 30)), 2))
        b = rng.uniform(0, 32, (int(rng.integers(2, 30)), 2))
        pa, pb = dense(a), dense(b)
        d = np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
        mean, hausdorff = path_distances(a, b)
        assert mean == pytest.approx(0.5 * (d.min(1).mean() + d.min(0).mean()), rel=1e-12)
        assert hausdorff == pytest.approx(max(d.min(1).max(), d.min(0).max()), rel=1e-12)
    # A point 3 cells beside the middle of a segment 8 long: Hausdorff 5 (to the ends);
    # the segment's mean distance to it (1/8) integral sqrt(9 + u^2), u in [-4, 4].
    mean, hausdorff = path_distances(np.array([[3.0, 4.0]]), np.array([[0.0, 0.0], [0.0, 8.0]]))
    assert hausdorff == pytest.approx(5.0)
    assert mean == pytest.approx(0.5 * (3.0 + (20.0 + 4.5 * math.log(9.0)) / 8.0), abs=0.03)
    with pytest.raises(ValueError, match='at least one point'):
        path_distances(np.empty((0, 2)), np.array([[0.0, 0.0], [1.0, 1.0]]))
