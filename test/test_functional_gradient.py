"""Functional-gradient targets, margins and loss-augmented plans against direct computations."""

from deep_learch_ros.learning.costmaps import planning_costs
from deep_learch_ros.learning.functional_gradient import (_plan_augmented_chunk, augmented_costs,
                                                          margin_map, margin_table, MarginLoss,
                                                          occupied_targets, plan_loss_augmented,
                                                          regression_targets, squared_distances,
                                                          TASK_MAPS)
from deep_learch_ros.learning.trainer import LearchTrainer, TrainConfig
from deep_learch_ros.planning import plan_many
from deep_learch_ros.worlds import DemoParams, generate_dataset
from deep_learch_ros.worlds.dataset import stream_dataset
from deep_learch_ros.worlds.generate import params_with
from deep_learch_ros.worlds.occupancy import OCCUPIED
import numpy as np
import pytest


def test_targets_are_cost_plus_eta_times_signed_cell_lengths_there_alone():
    cost = np.full((1, 5, 5), 2.0)
    cost[0, 2, 2] = 3.0
    # The demonstration runs along row 0; the plan goes up column 0, along row 2, down.
    demo = np.array([(0.5, 0.5), (4.5, 0.5)])
    plan = np.array([(0.5, 0.5), (0.5, 2.5), (4.5, 2.5), (4.5, 0.5)])
    eta = 0.25
    targets, mask = regression_targets(cost, demo, np.array([0, 2]), plan, np.array([0, 4]),
                                       np.array([0]), eta, floor=0.01)
    expected_len = np.zeros((5, 5))                 # len_plan - len_demo, by hand
    expected_len[0, 0] = 0.5 - 0.5                  # both pass half of cell (0, 0)
    expected_len[0, 4] = 0.5 - 0.5
    expected_len[0, 1:4] = -1.0                     # demo only
    expected_len[1, 0] = expected_len[1, 4] = 1.0   # plan only, vertical legs
    expected_len[2, 0] = expected_len[2, 4] = 0.5 + 0.5   # half up, half along the row
    expected_len[2, 1:4] = 1.0
    expected_mask = np.zeros((5, 5), bool)
    expected_mask[0, :] = expected_mask[1, [0, 4]] = expected_mask[2, :] = True
    np.testing.assert_array_equal(mask[0], expected_mask)
    np.testing.assert_allclose(targets[0][expected_mask],
                               (cost[0] + eta * expected_len)[expected_mask], rtol=1e-6)
    log_targets, _ = regression_targets(cost, demo, np.array([0, 2]), plan, np.array([0, 4]),
                                        np.array([0]), eta, 0.01, exponentiated=True)
    np.testing.assert_allclose(log_targets[0][expected_mask],
                               (np.log(cost[0]) + eta * expected_len)[expected_mask],
                               rtol=1e-6)


def test_margin_is_zero_on_the_demonstration_and_grows_away():
    path = np.array([(0.5, 4.5), (9.5, 4.5)])
    margin = margin_map(path, (10, 10), scale=1.0, sigma=2.0)
    assert (margin[4] == 0).all()
    d = np.abs(np.arange(10) - 4.0)
    np.testing.assert_allclose(margin[:, 0], 1 - np.exp(-d ** 2 / 8), rtol=1e-6)


def test_margin_loss_maps_chunks_and_cache_are_each_demonstrations_margin_map():
    data = generate_dataset('fully_observable', 6, 3, params_with(16), DemoParams(per_scene=5))
    shape = data.occupancy.shape[1:]
    expected = np.stack([margin_map(data.demo(d), shape, 0.7, 1.5) for d in range(data.n_demos)])
    cache = {}
    keys = [('demo', d) for d in range(data.n_demos)]
    margins = MarginLoss.of(data, 0.7, 1.5, keys, cache)
    assert len(margins) == data.n_demos == 30 and not cache     # nothing made until asked
    assert margins.maps.tobytes() == expected.tobytes() and len(cache) == 30
    for lo, hi in ((0, 1), (7, 19), (29, 30)):
        assert margins.chunk(lo, hi).maps.tobytes() == expected[lo:hi].tobytes()
    cache[keys[3]] = np.full(shape, 9.0, np.float32)            # a kept map is used as kept
    assert (MarginLoss.of(data, 0.7, 1.5, keys, cache).maps[3] == 9.0).all()


def test_the_margin_table_gives_the_evaluated_margin_bit_for_bit():
    rng = np.random.default_rng(12)
    for shape, scale, sigma in (((128, 128), 1.0, 2.0), ((40, 96), 0.3, 0.7),
                                ((64, 64), 2.5, 9.0), ((7, 5), 1.0, 0.05)):
        table = margin_table(shape, scale, sigma)
        assert table.dtype == np.float32 and len(table) == sum(shape) ** 2 + 1
        for _ in range(12):
            path = rng.uniform(0, 1, (int(rng.integers(1, 30)), 2)) * shape[::-1]
            looked_up = margin_map(path, shape, scale, sigma, table)
            assert looked_up.tobytes() == margin_map(path, shape, scale, sigma).tobytes()
        # Every squared distance a map can hold, the featureless map's (H + W)^2 included.
        s = np.arange(len(table))
        np.testing.assert_allclose(table, scale * (1 - np.exp(-s / (2 * sigma ** 2))),
                                   rtol=1e-6, atol=1e-7)
        assert table[0] == 0


def test_a_growing_stream_makes_each_margin_map_once_and_forgets_dropped():
    data = generate_dataset('fully_observable', 12, 4, params_with(16), DemoParams(per_scene=3))
    scenes = [[data.demo(d) for d in np.flatnonzero(data.demo_scene == s)]
              for s in range(data.n_scenes)]

    def stream(rows):
        return stream_dataset(data.occupancy[rows], [scenes[i] for i in rows], rows)

    trainer = LearchTrainer(stream(np.arange(8)), TrainConfig(model='conv_only', width=4,
                                                              inner_steps=2, seed=0))
    trainer.step()
    cache = trainer._margin_cache
    assert len(cache) == 24         # every demonstration's map, made by the step's plans
    kept = {key: cache[key] for key in trainer.train.cache_keys[:3]}
    trainer.set_data(stream(np.arange(3, 12)))          # 3 scenes dropped, 4 new
    trainer.step()
    assert set(cache) == set(trainer.train.cache_keys + trainer.val.cache_keys)
    assert len(cache) == 27
    for key, margin in kept.items():                    # still there: the same array
        if key in cache:
            assert cache[key] is margin
    for d, key in enumerate(trainer.train.cache_keys):
        assert np.array_equal(cache[key], margin_map(trainer.train.data.demo(d), (16, 16),
                                                     0.1, 2.0))


def test_augmented_costs_are_numpys_maximum_of_the_difference_bit_for_bit():
    """The one-pass kernel against numpy's gather, difference and maximum, in each dtype."""
    rng = np.random.default_rng(3)
    for cost_dtype, margin_dtype in ((np.float64, np.float32), (np.float32, np.float32),
                                     (np.float64, np.float64)):
        costs = rng.uniform(0.05, 3.0, (7, 9, 11)).astype(cost_dtype)
        costs[rng.random(costs.shape) < 0.1] = np.inf
        margins = rng.uniform(0.0, 1.0, (30, 9, 11)).astype(margin_dtype)
        scene = rng.integers(0, 7, 30)
        for floor in (0.1, 1e-3):
            expected = np.maximum(costs[scene] - margins, floor)
            got = augmented_costs(costs, margins, scene, floor)
            assert got.dtype == expected.dtype
            np.testing.assert_array_equal(got, expected)
    with pytest.raises(IndexError, match='demo_scene must lie'):
        augmented_costs(costs, margins, np.full(30, 7), 0.1)
    with pytest.raises(ValueError, match='must be'):
        augmented_costs(costs, margins[:, :8], scene, 0.1)


def test_loss_augmented_plans_in_chunks_equal_the_whole_batch():
    """A Ray task's body, run here: its maps in slices of TASK_MAPS, the same plans."""
    data = generate_dataset('fully_observable', 8, 5, params_with(16),
                            DemoParams(per_scene=TASK_MAPS // 4 + 3))
    assert data.n_demos > 2 * TASK_MAPS
    costs = planning_costs(np.random.default_rng(0).uniform(1, 5, data.occupancy.shape),
                           data.occupancy, True)
    margins = MarginLoss.of(data, 1.0, 2.0)
    whole = plan_loss_augmented(costs, margins, data.demo_scene, 0.05)
    aug = np.maximum(costs[data.demo_scene] - margins.maps, 0.05)
    starts = data.demo_points[data.demo_offsets[:-1]]
    goals = data.demo_points[data.demo_offsets[1:] - 1]
    direct = plan_many(aug, starts, goals)
    sliced = _plan_augmented_chunk(costs, data.demo_scene, MarginLoss.of(data, 1.0, 2.0),
                                   starts, goals, 0.05)
    # A task sent the maps of scenes 2 to 4 alone, its demonstrations' scenes counted from 2.
    lo, hi = np.searchsorted(data.demo_scene, [2, 5])
    part = _plan_augmented_chunk(costs[2:5], data.demo_scene[lo:hi] - 2, margins.chunk(lo, hi),
                                 starts[lo:hi], goals[lo:hi], 0.05)
    direct_part = plan_many(aug[lo:hi], starts[lo:hi], goals[lo:hi])
    for name in ('points', 'offsets', 'costs', 'values', 'status'):
        assert getattr(whole, name).tobytes() == getattr(direct, name).tobytes(), name
        assert getattr(sliced, name).tobytes() == getattr(direct, name).tobytes(), name
        assert getattr(part, name).tobytes() == getattr(direct_part, name).tobytes(), name
    with pytest.raises(ValueError, match='floor must be positive'):
        plan_loss_augmented(costs, margins, data.demo_scene, 0.0)


def test_occupied_targets_are_what_a_direct_computation_gives():
    occupancy = np.zeros((3, 2, 3), dtype=np.int8)
    occupancy[:, 0, 1] = OCCUPIED
    occupancy[1, 1, 2] = OCCUPIED
    occupancy[2] = OCCUPIED                      # nothing but obstacles
    costs = np.array([[[1.0, 0.5, 2.0], [1.5, 1.0, 3.0]],        # free max 3: needs 6
                      [[1.0, 9.0, 2.0], [1.5, 1.0, 4.0]],        # free max 2: 9, 4 both fine
                      [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]]])
    targets, mask = occupied_targets(costs, occupancy, 2.0)
    expected = np.zeros_like(mask)
    expected[0, 0, 1] = True
    assert (mask == expected).all()
    assert targets[0, 0, 1] == pytest.approx(6.0) and (targets[~mask] == 0).all()
    log_targets, log_mask = occupied_targets(costs, occupancy, 2.0, exponentiated=True)
    assert (log_mask == mask).all() and log_targets[0, 0, 1] == pytest.approx(np.log(6.0))
    # Above the bar already: nothing to do; a higher bar catches the second scene's cell 4.
    assert not occupied_targets(costs, occupancy, 1.0)[1][1].any()
    assert occupied_targets(costs, occupancy, 2.5)[1][1, 1, 2]


def test_squared_distances_are_scipys_euclidean_distance_transform_bit_for_bit():
    from scipy.ndimage import distance_transform_edt
    rng = np.random.default_rng(3)
    for _ in range(600):
        h, w = rng.integers(1, 36, 2)
        feature = rng.random((h, w)) < rng.choice([0.003, 0.03, 0.3, 0.7])
        feature[rng.integers(h), rng.integers(w)] = True
        d = np.sqrt(squared_distances(feature).astype(np.float64))
        assert d.tobytes() == distance_transform_edt(~feature).tobytes(), (h, w)
    one = np.zeros((5, 7), bool)
    one[1, 5] = True                            # a closed form: one feature
    yy, xx = np.mgrid[:5, :7]
    assert (squared_distances(one) == (yy - 1) ** 2 + (xx - 5) ** 2).all()
