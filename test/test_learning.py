"""Deep-LEARCH: networks, functional-gradient targets, projection, learning, checkpoints."""

from dataclasses import replace
import json
import math
import os
import pickle
import shutil
import subprocess
import time

from deep_learch_ros.install_paths import program
from deep_learch_ros.learning.checkpoint import (CheckpointError, load_checkpoint,
                                                 save_checkpoint)
from deep_learch_ros.learning.costmaps import planning_costs, reference_costs
from deep_learch_ros.learning.functional_gradient import (_plan_augmented_chunk,
                                                          augmented_costs, margin_map,
                                                          margin_table, MarginLoss,
                                                          occupied_targets,
                                                          plan_loss_augmented,
                                                          regression_targets, squared_distances,
                                                          TASK_MAPS)
from deep_learch_ros.learning.metrics import evaluate, path_distances, rank_correlation
from deep_learch_ros.learning.networks import (build_network, cone_masks, correlate_fft,
                                               GridSizeError, NETWORKS, replicate_pad)
from deep_learch_ros.learning.trainer import (add_penalty_gradients, bfloat16_is_emulated,
                                              LearchTrainer, network_from_checkpoint,
                                              resolve_device, TrainConfig)
from deep_learch_ros.planning import plan_many
from deep_learch_ros.worlds import DemoParams, generate_dataset, save_dataset
from deep_learch_ros.worlds.dataset import stream_dataset
from deep_learch_ros.worlds.generate import params_with
from deep_learch_ros.worlds.occupancy import OCCUPIED
import numpy as np
import pytest
import torch
import torch.nn.functional as F

BIN = program('deep-learch')


def small_dataset(n=24, size=16, demos=6, seed=3):
    return generate_dataset('fully_observable', n, seed, params_with(size),
                            DemoParams(per_scene=demos))


@pytest.mark.parametrize('name', NETWORKS)
def test_networks_give_positive_costs_of_the_grid_shape(name):
    for size in (16, 32):
        torch.manual_seed(0)
        net = build_network(name, 3, size, width=8).eval()
        x = torch.rand(2, 3, size, size)
        with torch.no_grad():
            out = net(x)
        assert out.shape == (2, size, size)
        assert (out > 0).all()
        exp_net = build_network(name, 3, size, width=8, head='exp').eval()
        with torch.no_grad():
            assert torch.allclose(exp_net.log_cost(x).exp(), exp_net(x))


def test_networks_refuse_sizes_they_cannot_take():
    with pytest.raises(GridSizeError, match='divisible by 16'):
        build_network('conv_deconv', 3, 24)
    with pytest.raises(GridSizeError, match='divisible by 8'):
        build_network('conv_deconv_linear', 3, 20)
    net = build_network('conv_deconv_linear', 3, 32, width=8)
    with pytest.raises(GridSizeError, match='built for 32x32'):
        net(torch.rand(2, 3, 16, 16))
    net = build_network('conv_only', 3, 13, width=8).eval()     # any size
    assert net(torch.rand(1, 3, 13, 13)).shape == (1, 13, 13)


def test_targets_are_c_plus_minus_eta_times_cell_lengths_on_exactly_those_cells():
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


def test_a_margin_looked_up_in_the_table_is_the_margin_evaluated_bit_for_bit():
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


def test_a_growing_stream_makes_each_margin_map_once_and_forgets_dropped_ones():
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


def test_loss_augmented_plans_made_a_few_maps_at_a_time_are_the_batch_plans():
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


def test_projection_lowers_the_masked_loss_and_the_proximal_term_holds_weights():
    data = small_dataset()
    moved = {}
    for proximal in (0.0, 1e4):
        # Random targets have no symmetry: no augmentation here.
        trainer = LearchTrainer(data, TrainConfig(model='conv_only', width=8, inner_steps=40,
                                                  proximal=proximal, seed=1, augment=False))
        costs = trainer.costs(trainer.train.inputs)
        rng = np.random.default_rng(0)
        mask = rng.uniform(size=costs.shape) < 0.3
        targets = (np.log(costs) + rng.normal(0, 0.5, costs.shape)).astype(np.float32)
        before = [p.detach().clone() for p in trainer.net.parameters()]
        loss_before = trainer.masked_loss(targets, mask)
        trainer.project(targets, mask)
        if proximal == 0.0:
            assert trainer.masked_loss(targets, mask) < loss_before
        moved[proximal] = sum(float(((p.detach() - b) ** 2).sum())
                              for p, b in zip(trainer.net.parameters(), before))
    assert moved[1e4] < 0.05 * moved[0.0]


def test_a_projection_steps_only_on_batches_that_hold_cells_of_the_demonstrations():
    data = small_dataset()
    trainer = LearchTrainer(data, TrainConfig(model='conv_only', width=8, inner_steps=30,
                                              batch_scenes=4, seed=1))
    costs = trainer.costs(trainer.train.inputs)
    targets = np.log(costs).astype(np.float32) + 1.0
    before = [p.detach().clone() for p in trainer.net.parameters()]
    assert np.isnan(trainer.project(targets, np.zeros(costs.shape, bool)))
    assert all(torch.equal(p, b) for p, b in zip(trainer.net.parameters(), before))
    # One scene of 24 with cells: a draw of 4 holds it one time in 6; 30 draws step.
    mask = np.zeros(costs.shape, bool)
    mask[5, 3:6, 4] = True
    assert np.isfinite(trainer.project(targets, mask))
    assert not all(torch.equal(p, b) for p, b in zip(trainer.net.parameters(), before))


def test_a_bfloat16_projection_runs_its_passes_in_bfloat16_and_learns_as_float32_does():
    """The convolutions see bfloat16 in training; weights and predictions stay float32."""
    data = small_dataset()
    drops = {}
    for precision in ('float32', 'bfloat16'):
        trainer = LearchTrainer(data, TrainConfig(width=8, inner_steps=40, seed=1,
                                                  augment=False, precision=precision))
        seen = set()
        first_conv = next(m for m in trainer.net.modules() if isinstance(m, torch.nn.Conv2d))
        first_conv.register_forward_hook(lambda module, args, out: seen.add(out.dtype))
        costs = trainer.costs(trainer.train.inputs)
        rng = np.random.default_rng(0)
        mask = rng.uniform(size=costs.shape) < 0.3
        targets = (np.log(costs) + rng.normal(0, 0.5, costs.shape)).astype(np.float32)
        loss_before = trainer.masked_loss(targets, mask)
        seen.clear()
        trainer.project(targets, mask)
        assert seen == {getattr(torch, precision)}
        assert all(p.dtype == torch.float32 for p in trainer.net.parameters())
        seen.clear()
        drops[precision] = loss_before - trainer.masked_loss(targets, mask)
        assert seen == {torch.float32} and costs.dtype == np.float64
    assert drops['float32'] > 0
    assert drops['bfloat16'] == pytest.approx(drops['float32'], rel=0.2)
    with pytest.raises(ValueError, match='precision must be one of float32, bfloat16'):
        TrainConfig(precision='float16')


def test_penalty_gradients_are_the_gradients_of_the_penalty_terms():
    torch.manual_seed(0)
    params = [torch.randn(5, 3, requires_grad=True), torch.randn(7, requires_grad=True)]
    anchor = [torch.randn(5, 3), torch.randn(7)]
    lam1, lam2 = 0.3, 0.07
    penalty = sum(0.5 * lam1 * ((p - a) ** 2).sum() + 0.5 * lam2 * (p ** 2).sum()
                  for p, a in zip(params, anchor))
    expected = torch.autograd.grad(penalty, params)
    for p in params:
        p.grad = torch.ones_like(p)          # the data term's gradient, added to
    add_penalty_gradients(params, anchor, lam1, lam2)
    for p, e in zip(params, expected):
        assert torch.allclose(p.grad, e + 1.0, atol=1e-6)


def test_replicate_pad_is_torch_replicate_padding():
    x = torch.randn(2, 3, 5, 7)
    for pad in (1, 2, 4, 8):
        expected = torch.nn.functional.pad(x, (pad,) * 4, mode='replicate')
        assert torch.equal(replicate_pad(x, pad), expected)


@pytest.mark.parametrize('dilated', [False, True])
def test_free_padding_sees_the_map_on_an_endless_free_plane(dilated):
    """
    ``padding='free'``: each cell's cost is what the network gives it on a wider map.

    The reference embeds the map in a larger grid of free space (zeros in every
    channel) and crops; with replicate padding an obstacle on the edge is extended
    beyond it, so a free cell beside it costs what it would beside a longer wall.
    """
    torch.manual_seed(3)
    layers = 6 if dilated else 4
    reach = 18 if dilated else 4
    net = build_network('conv_only', 3, 32, 8, dilated=dilated, layers=layers,
                        padding='free').eval()
    x = torch.zeros(3, 3, 32, 32)
    x[0, 0, 0:3, 10:13] = 1                 # an obstacle on the edge
    x[1, 0, 14:18, 14:18] = 1               # one in the middle
    x[2, 1, :, 20:] = 1                     # unknown cells to the edge
    big = torch.zeros(3, 3, 32 + 2 * reach + 6, 32 + 2 * reach + 6)
    big[..., reach + 3:reach + 35, reach + 3:reach + 35] = x
    with torch.no_grad():
        costs = net(x)
        expected = net(big)[:, reach + 3:reach + 35, reach + 3:reach + 35]
        assert costs.shape == (3, 32, 32)
        torch.testing.assert_close(costs, expected, rtol=1e-5, atol=1e-6)
        if not dilated:     # nothing but free space within 4 cells of a corner: the far field
            assert float(costs[1, 0, 0]) == pytest.approx(float(costs[1, 31, 31]), abs=1e-6)
        replicate = build_network('conv_only', 3, 32, 8, dilated=dilated, layers=layers,
                                  padding='replicate')
        replicate.load_state_dict(net.state_dict())
        assert not torch.allclose(replicate.eval()(x)[0], expected[0], atol=1e-3)
        default = build_network('conv_only', 3, 32, 8, dilated=dilated, layers=layers)
        default.load_state_dict(net.state_dict())        # padding 'auto': free, for conv_only
        assert torch.equal(default.eval()(x), costs)
    with pytest.raises(ValueError, match="conv_only's alone"):
        build_network('conv_deconv', 3, 32, 8, padding='free')
    with pytest.raises(ValueError, match="padding free is conv_only's alone"):
        TrainConfig(model='conv_deconv_linear', padding='free')


@pytest.mark.parametrize('name', ['conv_deconv', 'conv_deconv_linear'])
def test_the_default_padding_of_an_encoder_decoder_is_replicate(name):
    """Padding 'auto' (TrainConfig's default) builds an encoder-decoder with replicate padding."""
    assert TrainConfig(model=name).padding == 'auto'
    torch.manual_seed(5)
    nets = {p: build_network(name, 3, 32, 8, padding=p).eval()
            for p in ('auto', 'replicate', 'zeros')}
    for net in nets.values():
        net.load_state_dict(nets['auto'].state_dict())
    x = torch.zeros(2, 3, 32, 32)
    x[0, 0, 0:3, 10:13] = 1                 # an obstacle on the edge
    x[1, 1, :, 20:] = 1                     # unknown cells to the edge
    with torch.no_grad():
        assert torch.equal(nets['auto'](x), nets['replicate'](x))
        assert not torch.allclose(nets['auto'](x), nets['zeros'](x), atol=1e-4)


@pytest.mark.skipif(shutil.which('g++') is None and shutil.which('c++') is None,
                    reason='torch.compile on CPU needs a C++ compiler')
@pytest.mark.parametrize('network', ['dilated', 'heading'])
def test_a_compiled_projection_follows_the_eager_one(network):
    # dilated: the replicate padding of 1, 2, 4 and 8 cells, built by concatenation
    # when compiled (replicate_pad), by PyTorch's own padding when eager. heading: the
    # heading branch (its FFT, its detector's replicate padding, its L1 term) raised.
    if network == 'dilated':
        data = small_dataset(n=12, demos=4)
        config = TrainConfig(model='conv_only', width=4, inner_steps=8, dilated=True,
                             layers=6, padding='replicate', batch_scenes=4, seed=2)
    else:
        data = generate_dataset('moving_object', 12, 3, params_with(16),
                                DemoParams(per_scene=4))
        config = TrainConfig(model='conv_only', width=4, inner_steps=8, layers=4,
                             heading_reach=8, padding='replicate', batch_scenes=4, seed=2)
    eager = LearchTrainer(data, config)
    compiled = LearchTrainer(data, config, compile_projection=True)
    if network == 'heading':
        for trainer in (eager, compiled):
            with torch.no_grad():
                trainer.net.heading.kernel.copy_(trainer.net.heading.cone * 0.05)
        with torch.no_grad():
            assert float(eager.net.eval().body_terms(eager.train.inputs)[1].max()) > 0
    costs = eager.costs(eager.train.inputs)
    rng = np.random.default_rng(1)
    mask = rng.uniform(size=costs.shape) < 0.3
    targets = (np.log(costs) + rng.normal(0, 0.5, costs.shape)).astype(np.float32)
    # One step's loss, gradients and BatchNorm statistics from the same weights.
    x, y, m = eager.train.inputs[:4], torch.from_numpy(targets[:4]), torch.from_numpy(mask[:4])
    results = []
    for trainer in (eager, compiled):
        trainer.net.train()
        loss = trainer.regression_loss(trainer.net, x, y, m, sparsity=config.heading_sparsity)
        loss.backward()
        results.append((float(loss), [p.grad.clone() for p in trainer.net.parameters()],
                        [b.clone() for b in trainer.net.buffers()]))
        trainer.net.zero_grad(set_to_none=True)
    assert results[0][0] == pytest.approx(results[1][0], rel=1e-5)
    for i in (1, 2):        # all gradients together (a bias before BatchNorm has ~0), buffers
        a, b = (torch.cat([t.double().flatten() for t in r[i]]) for r in results)
        assert float((a - b).norm() / a.norm()) < 1e-4
    # The whole projection: the same batches, the loss it ends with (Adam's
    # normalised steps let single weights differ by about a step, 1e-3).
    losses = [t.project(targets, mask) for t in (eager, compiled)]
    assert losses[0] == pytest.approx(losses[1], rel=1e-2)


def test_device_selection_and_placement(monkeypatch, tmp_path):
    # The selection logic, on CPU: auto is CUDA exactly when torch sees one.
    monkeypatch.setattr(torch.cuda, 'is_available', lambda: True)
    assert resolve_device('auto') == torch.device('cuda')
    monkeypatch.setattr(torch.cuda, 'is_available', lambda: False)
    assert resolve_device('auto') == torch.device('cpu')
    with pytest.raises(ValueError, match='torch sees no CUDA device'):
        resolve_device('cuda')
    monkeypatch.undo()
    # Placement: every tensor the trainer makes lives on its device.
    device = 'cuda' if torch.cuda.is_available() else 'cpu'
    data = small_dataset(n=12, demos=4)
    trainer = LearchTrainer(data, TrainConfig(model='conv_only', width=4, inner_steps=2),
                            device=device)
    trainer.step()
    want = torch.device(device).type
    tensors = [trainer.train.inputs, trainer.val.inputs, *trainer.net.parameters(),
               *trainer.net.buffers()]
    assert {t.device.type for t in tensors} == {want}
    assert np.isfinite(trainer.history[-1]['val_loss'])
    if not torch.cuda.is_available():       # the command line says so, in one line
        save_dataset(data, tmp_path / 'data.npz')
        out = subprocess.run([BIN, 'train', '--data', str(tmp_path / 'data.npz'), '--out',
                              str(tmp_path / 'run'), '--device', 'cuda'],
                             capture_output=True, text=True)
        assert out.returncode == 2
        assert out.stderr.strip().splitlines()[-1].endswith('torch sees no CUDA device')


def test_learning_reaches_a_rank_and_ratio_that_a_constant_cost_does_not():
    """64 fixed scenes, 4 iterations of the defaults at width 8: seeded, quick."""
    data = generate_dataset('fully_observable', 64, 7, params_with(32), DemoParams(per_scene=10))
    trainer = LearchTrainer(data, TrainConfig(width=8, inner_steps=100, seed=0))
    val = trainer.val
    margins = MarginLoss.of(val.data, 1.0, 2.0)
    constant = evaluate(reference_costs('constant', val.data), margins, val.data, 0.05)
    before = evaluate(trainer.costs(val.inputs), margins, val.data, 0.05)
    trainer.run(4)
    after = evaluate(trainer.costs(val.inputs), margins, val.data, 0.05)
    assert after['rank_correlation'] > 0.3 > constant['rank_correlation']
    assert after['cost_ratio'] < constant['cost_ratio'] - 0.1
    assert after['cost_ratio'] < before['cost_ratio'] - 0.05
    assert after['success_rate'] == 1.0          # occupied cells are lethal
    # Taught to price the obstacles it plans round: planned on as learned everywhere,
    # no plan crosses one (0.82 of them succeed with occupied_above=0, by the test below).
    everywhere = evaluate(trainer.costs(val.inputs), margins, val.data, 0.05, False)
    assert everywhere['success_rate'] >= 0.97
    history = trainer.history
    assert len(history) == 5 and history[-1]['planner_calls'] == 4 * trainer.train.data.n_demos


def test_without_occupied_targets_lethal_training_leaves_obstacles_unpriced():
    """The same run as above with occupied_above=0: plans on the cost as learned cross walls."""
    data = generate_dataset('fully_observable', 64, 7, params_with(32), DemoParams(per_scene=10))
    trainer = LearchTrainer(data, TrainConfig(width=8, inner_steps=100, seed=0,
                                              occupied_above=0.0))
    trainer.run(4)
    val = trainer.val
    margins = MarginLoss.of(val.data, 1.0, 2.0)
    everywhere = evaluate(trainer.costs(val.inputs), margins, val.data, 0.05, False)
    assert everywhere['success_rate'] < 0.9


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


def test_checkpoint_round_trip_and_resume_equals_an_uninterrupted_run(tmp_path):
    data = small_dataset()
    config = TrainConfig(model='conv_deconv_linear', width=8, inner_steps=15, seed=4)
    straight = LearchTrainer(data, config)
    straight.run(3)

    first = LearchTrainer(data, config)
    first.run(1)
    path = tmp_path / 'ckpt.pt'
    save_checkpoint(first.state(), path)
    resumed = LearchTrainer(data, config)
    resumed.load_state(load_checkpoint(path))
    assert np.array_equal(resumed.costs(resumed.val.inputs), first.costs(first.val.inputs))
    resumed.run(3)
    for a, b in zip(straight.history, resumed.history):
        for key in ('val_loss', 'train_loss', 'regression_loss', 'cost_ratio',
                    'planner_calls', 'rank_correlation'):
            assert a[key] == pytest.approx(b[key], rel=1e-5, nan_ok=True), key
    for p, q in zip(straight.net.state_dict().values(), resumed.net.state_dict().values()):
        assert torch.allclose(p.float(), q.float(), atol=1e-6)
    net, _ = network_from_checkpoint(load_checkpoint(path), 16)
    with torch.no_grad():
        assert torch.equal(net(first.val.inputs), first.net.eval()(first.val.inputs))


def test_a_checkpoint_from_before_a_later_setting_resumes_as_it_was_trained():
    """
    A checkpoint without a later setting: as the code was, zero padding and deconvolutions too.

    Without occupied_above, layers, precision, padding, upsample or the heading
    branch's settings: 0, 6 layers, float32, PyTorch's zero padding, the paper's
    transposed convolutions, no heading branch (no pull on it, the full step size).
    """
    data = small_dataset()
    old = TrainConfig(width=8, inner_steps=2, seed=4, occupied_above=0.0, layers=6,
                      padding='zeros', upsample='deconv', heading_sparsity=0.0,
                      heading_lr_scale=1.0)
    trainer = LearchTrainer(data, old)
    trainer.run(1)
    state = trainer.state()
    for name in ('occupied_above', 'layers', 'precision', 'padding', 'upsample',
                 'heading_reach', 'heading_sparsity', 'heading_lr_scale'):
        del state['config'][name]
    assert TrainConfig.from_dict(state['config']) == old
    resumed = LearchTrainer(data, old)
    resumed.load_state(state)
    assert np.array_equal(resumed.costs(resumed.val.inputs), trainer.costs(trainer.val.inputs))
    with pytest.raises(CheckpointError, match='padding'):
        LearchTrainer(data, replace(old, padding='auto')).load_state(state)
    with pytest.raises(CheckpointError, match='occupied_above'):
        LearchTrainer(data, replace(old, occupied_above=2.0)).load_state(state)
    with pytest.raises(CheckpointError, match='layers'):
        LearchTrainer(data, replace(old, layers=5)).load_state(state)
    with pytest.raises(CheckpointError, match='heading_reach'):
        LearchTrainer(data, replace(old, heading_reach=32)).load_state(state)
    with pytest.raises(CheckpointError, match='precision'):
        LearchTrainer(data, replace(old, precision='bfloat16')).load_state(state)


def test_a_checkpoint_of_padding_free_resumes_under_auto_and_replicate_is_refused():
    # conv_only's 'auto' builds what 'free' builds: the same network, so the same run.
    data = small_dataset()
    free = TrainConfig(width=8, inner_steps=2, seed=4, padding='free')
    trainer = LearchTrainer(data, free)
    trainer.run(1)
    state = trainer.state()
    resumed = LearchTrainer(data, replace(free, padding='auto'))
    resumed.load_state(state)
    assert np.array_equal(resumed.costs(resumed.val.inputs), trainer.costs(trainer.val.inputs))
    with pytest.raises(CheckpointError, match='padding'):
        LearchTrainer(data, replace(free, padding='replicate')).load_state(state)


@pytest.mark.parametrize('layers', [2, 4, 5, 6])
def test_conv_only_sees_exactly_layers_cells_each_way(layers):
    """Changing one input cell changes the outputs within ``layers`` cells of it, no others."""
    torch.manual_seed(layers)
    net = build_network('conv_only', 3, 32, width=4, head='exp', layers=layers).eval()
    x = torch.rand(1, 3, 32, 32)
    poked = x.clone()
    poked[0, :, 15, 12] += 1.0
    with torch.no_grad():
        changed = (net(poked) != net(x))[0].numpy()
    rows, cols = np.nonzero(changed)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == \
        (15 - layers, 15 + layers, 12 - layers, 12 + layers)


@pytest.mark.parametrize('size,reach', [(16, 4), (16, 16), (9, 6), (32, 16)])
def test_correlate_fft_is_the_depthwise_convolution(size, reach):
    """Against torch's direct convolution, kernels wider than the map included."""
    torch.manual_seed(size + reach)
    x = torch.rand(2, 3, size, size + 3, dtype=torch.float64)
    kernel = torch.randn(3, 2 * reach + 1, 2 * reach + 1, dtype=torch.float64)
    direct = F.conv2d(x, kernel[:, None], padding=reach, groups=3)
    assert torch.allclose(correlate_fft(x, kernel), direct, atol=1e-10)


def test_each_cone_spreads_a_cell_to_one_side_only_and_the_grid_turns_them_into_each_other():
    half, spread = 8, 0.5
    masks = cone_masks(half, 8, spread)
    source = torch.zeros(8, 2 * half + 1, 2 * half + 1, dtype=torch.float64)
    source[:, half, half] = 1.0
    reached = correlate_fft(source, masks.double()) > 0.5
    for k in range(8):
        rows, cols = np.nonzero(reached[k].numpy())
        dy, dx = rows - half, cols - half          # output minus source, in cells
        away = (dx != 0) | (dy != 0)
        # Every cell reached lies ahead along direction k within the spread, and every
        # cell of the field in that cone is reached.
        theta = 2 * np.pi * k / 8
        along = dx * np.cos(theta) + dy * np.sin(theta)
        across = -dx * np.sin(theta) + dy * np.cos(theta)
        assert (along[away] > 0).all()
        assert (np.abs(np.arctan2(across[away], along[away])) <= spread + 1e-9).all()
        in_cone = [(i, j) for i in range(2 * half + 1) for j in range(2 * half + 1)
                   if (i, j) != (half, half) and abs(np.angle(
                       ((j - half) + 1j * (i - half)) * np.exp(-1j * theta))) <= spread + 1e-9]
        assert len(in_cone) == int(away.sum())
    # The transpose and the two flips map the set of masks onto itself.
    for turned in (masks.transpose(1, 2), masks.flip(1), masks.flip(2)):
        assert sorted(map(bytes, turned.numpy().astype(np.uint8))) == \
            sorted(map(bytes, masks.numpy().astype(np.uint8)))


def test_the_heading_branch_is_exactly_zero_away_from_heading_pixels():
    """No heading pixel: the network is its local part, bit for bit; one: zero beyond reach."""
    torch.manual_seed(5)
    net = build_network('conv_only', 3, 32, width=4, head='exp', layers=4, padding='free',
                        heading_reach=8, heading_channel=2).eval()
    with torch.no_grad():
        net.heading.kernel.uniform_(0.0, 1.0)
        x = torch.zeros(1, 3, 32, 32)
        x[0, 0, 14:18, 14:18] = 1.0               # an obstacle, no heading pixel
        z, term = net.body_terms(x)
        assert torch.equal(term, torch.zeros_like(term))
        assert torch.equal(z, net.net(F.pad(x, (net.outside,) * 4)))
        x[0, 2, 16, 18:21] = 1.0                  # three heading pixels
        _, term = net.body_terms(x)
        rows, cols = np.nonzero(term[0, 0].numpy())
        assert len(rows) > 0 and (term >= 0).all()
        # Within 2 cells of a pixel, a 2x2 pooled cell, the reach, and the resize back.
        assert rows.min() >= 16 - 2 - 1 - 8 - 2 and rows.max() <= 16 + 2 + 1 + 8 + 2
        assert cols.min() >= 18 - 2 - 1 - 8 - 2 and cols.max() <= 20 + 2 + 1 + 8 + 2


def test_the_projection_steps_the_heading_branch_at_its_own_rate():
    """Adam's first step moves each weight by its rate (|m / sqrt(v)| = 1): the branch 0.1x."""
    data = generate_dataset('moving_object', 8, 2, params_with(16), DemoParams(per_scene=3))
    config = TrainConfig(width=4, layers=4, heading_reach=8, heading_lr_scale=0.1,
                         learning_rate=1e-2, inner_steps=1, batch_scenes=8, augment=False)
    trainer = LearchTrainer(data, config)
    with torch.no_grad():
        trainer.net.heading.kernel.copy_(trainer.net.heading.cone * 0.05)
    costs = trainer.costs(trainer.train.inputs)
    rng = np.random.default_rng(0)
    targets = (np.log(costs) + rng.normal(0, 0.5, costs.shape)).astype(np.float32)
    mask = rng.uniform(size=costs.shape) < 0.5
    before = {k: v.detach().clone() for k, v in trainer.net.named_parameters()}
    trainer.project(targets, mask)
    moved = {k: float((v.detach() - before[k]).abs().max())
             for k, v in trainer.net.named_parameters()}
    assert moved['net.0.0.weight'] == pytest.approx(1e-2, rel=1e-3)
    assert moved['heading.kernel'] == pytest.approx(1e-3, rel=1e-3)
    assert moved['heading.detect.0.weight'] == pytest.approx(1e-3, rel=1e-3)
    assert max(v for k, v in moved.items() if k.startswith('heading.')) <= 1e-3 * 1.001


def test_the_heading_branch_learns_from_zero_inside_its_cones_and_is_pulled_down():
    """Zero kernels give 0 yet a gradient (the leaky backward pass), only inside the cones."""
    from deep_learch_ros.learning.trainer import masked_regression_loss
    torch.manual_seed(6)
    net = build_network('conv_only', 3, 32, width=4, head='exp', layers=4,
                        heading_reach=8, heading_channel=2)
    x = torch.zeros(4, 3, 32, 32)
    x[:, 0, 14:18, 12:16] = 1.0
    x[:, 2, 16, 16:19] = 1.0
    y = torch.full((4, 32, 32), 3.0)              # the cells want a cost far above
    m = torch.zeros(4, 32, 32, dtype=torch.bool)
    m[:, 10:22, 19:28] = True
    loss = masked_regression_loss(net, x, y, m)
    loss.backward()
    grad = net.heading.kernel.grad
    assert grad.abs().sum() > 0
    assert torch.equal(grad * (1 - net.heading.cone), torch.zeros_like(grad))
    # With a raised branch and nothing to hold it up, the sparsity term pulls it down.
    with torch.no_grad():
        net.heading.kernel.copy_(net.heading.cone * 0.05)
    before = float(net.body_terms(x)[1].mean().detach())
    optimiser = torch.optim.Adam(net.heading.parameters(), lr=1e-2)
    nothing = torch.zeros_like(m)
    nothing[:, 0, 0] = True
    for _ in range(20):
        optimiser.zero_grad()
        masked_regression_loss(net, x, y, nothing, sparsity=0.1).backward()
        optimiser.step()
    assert before > 0 and float(net.body_terms(x)[1].mean().detach()) < 0.5 * before


def test_conv_only_layers_are_checked():
    with pytest.raises(ValueError, match='layers must be at least 2'):
        TrainConfig(layers=1)
    with pytest.raises(ValueError, match='dilated conv_only has 6 layers'):
        TrainConfig(layers=5, dilated=True)


def test_a_run_takes_new_optimisation_settings_but_never_a_new_network(tmp_path):
    data = small_dataset()
    config = TrainConfig(model='conv_only', width=8, inner_steps=3, seed=2)
    trainer = LearchTrainer(data, config)
    trainer.run(1)
    with pytest.raises(ValueError, match='width'):
        trainer.set_config(replace(config, width=16))
    with pytest.raises(ValueError, match='model'):
        trainer.set_config(replace(config, model='conv_deconv'))
    # A new margin remakes the margin maps: 0 on the path, up to a = 0.5 (was 0.1) away.
    assert trainer.train.margins.maps.max() <= 0.1 + 1e-6
    trainer.set_config(replace(config, margin_scale=0.5, margin_sigma=1.0))
    for margins in (trainer.train.margins.maps, trainer.val.margins.maps):
        assert margins.min(axis=(1, 2)).max() == 0.0
        assert 0.45 < margins.max() <= 0.5 + 1e-6
    trainer.run(2)
    assert trainer.iteration == 2 and trainer.state()['config']['margin_scale'] == 0.5
    path = tmp_path / 'run.pt'
    save_checkpoint(trainer.state(), path)
    # The same run resumes only with every setting equal; the node's with the network's.
    other = LearchTrainer(data, replace(config, inner_steps=7))
    with pytest.raises(CheckpointError, match='inner_steps'):
        other.load_state(load_checkpoint(path))
    other.load_state(load_checkpoint(path), same_run=False)
    assert other.iteration == 2 and other.config.inner_steps == 7
    assert np.array_equal(other.costs(other.val.inputs), trainer.costs(trainer.val.inputs))
    narrower = LearchTrainer(data, replace(config, width=4))
    with pytest.raises(CheckpointError, match='width'):
        narrower.load_state(load_checkpoint(path), same_run=False)


def test_the_averaged_result_is_the_moving_average_of_the_iterations_weights(tmp_path):
    data = small_dataset()
    plain = TrainConfig(model='conv_only', width=8, inner_steps=4, seed=5)
    # Averaging leaves training alone: the plain run's weights after each iteration.
    reference = LearchTrainer(data, plain)
    weights = []
    for _ in range(3):
        reference.step()
        weights.append({k: v.clone() for k, v in reference.net.state_dict().items()})
    averaged = LearchTrainer(data, replace(plain, average=0.5))
    averaged.run(3)
    expected = {k: 0.25 * weights[0][k] + 0.25 * weights[1][k] + 0.5 * weights[2][k]
                for k in weights[0]}
    for key, value in averaged.result_network().state_dict().items():
        if value.dtype.is_floating_point:
            assert torch.allclose(value, expected[key], atol=1e-6), key
            assert torch.allclose(averaged.net.state_dict()[key], weights[2][key], atol=1e-6)
    # What is evaluated, published and checkpointed is the average; a resumed run goes
    # on from the last weights and the average alike.
    path = tmp_path / 'averaged.pt'
    first = LearchTrainer(data, replace(plain, average=0.5))
    first.run(2)
    save_checkpoint(first.state(), path)
    net, _ = network_from_checkpoint(load_checkpoint(path), 16)
    with torch.no_grad():
        assert torch.equal(net(first.val.inputs), first.result_network().eval()(first.val.inputs))
    resumed = LearchTrainer(data, replace(plain, average=0.5))
    resumed.load_state(load_checkpoint(path))
    resumed.run(3)
    assert np.allclose(resumed.costs(resumed.val.inputs), averaged.costs(averaged.val.inputs),
                       rtol=1e-5)
    assert resumed.history[-1]['rank_correlation'] == pytest.approx(
        averaged.history[-1]['rank_correlation'], rel=1e-5)


class _Exploit:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f'touch {self.marker}',))


def test_bad_checkpoints_are_refused_and_run_no_code(tmp_path):
    data = small_dataset()
    trainer = LearchTrainer(data, TrainConfig(model='conv_only', width=8, inner_steps=2))
    good = tmp_path / 'good.pt'
    save_checkpoint(trainer.state(), good)

    truncated = tmp_path / 'truncated.pt'
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(CheckpointError, match='truncated or not a checkpoint'):
        load_checkpoint(truncated)

    dataset_file = tmp_path / 'data.npz'
    save_dataset(data, dataset_file)
    with pytest.raises(CheckpointError):
        load_checkpoint(dataset_file)

    marker = tmp_path / 'pwned'
    evil = tmp_path / 'evil.pt'
    torch.save({'format': 'deep_learch_checkpoint', 'payload': _Exploit(marker)}, evil)
    with pytest.raises(CheckpointError, match='refused'):
        load_checkpoint(evil)
    raw = tmp_path / 'evil.pkl'
    raw.write_bytes(pickle.dumps(_Exploit(marker)))
    with pytest.raises(CheckpointError):
        load_checkpoint(raw)
    assert not marker.exists()

    other = LearchTrainer(data, TrainConfig(model='conv_deconv', width=8, inner_steps=2))
    with pytest.raises(CheckpointError, match='other settings'):
        other.load_state(load_checkpoint(good))
    state = load_checkpoint(good)
    state['config'] = dict(state['config'], model='conv_deconv')
    with pytest.raises(CheckpointError, match='do not fit'):
        network_from_checkpoint(state, 16)


def test_metrics_against_closed_forms():
    a = np.array([(0.0, 0.0), (10.0, 0.0)])
    b = np.array([(0.0, 2.0), (10.0, 2.0)])
    mean, hausdorff = path_distances(a, b)
    assert mean == pytest.approx(2.0) and hausdorff == pytest.approx(2.0)
    assert rank_correlation(np.arange(10.0), np.arange(10.0) ** 3) == pytest.approx(1.0)
    assert rank_correlation(np.arange(10.0), -np.arange(10.0)) == pytest.approx(-1.0)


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


def test_invalid_settings_are_refused():
    with pytest.raises(ValueError, match='eta must be positive'):
        TrainConfig(eta=0)
    with pytest.raises(ValueError, match='model must be one of'):
        TrainConfig(model='resnet')
    with pytest.raises(ValueError, match='heading_reach must be non-negative'):
        TrainConfig(heading_reach=-1)
    with pytest.raises(ValueError, match='heading_sparsity must be non-negative'):
        TrainConfig(heading_sparsity=-0.1)
    with pytest.raises(ValueError, match='heading_lr_scale must be positive'):
        TrainConfig(heading_lr_scale=0)
    with pytest.raises(ValueError, match='unknown training settings'):
        TrainConfig.from_dict({'etaa': 1})


def test_bfloat16_on_a_cpu_without_it_is_said_to_be_emulated(tmp_path):
    """
    Where the CPU lacks bfloat16 arithmetic, asking for it trains, with one warning line.

    The CPU's own flags (Linux's /proc/cpuinfo: avx512_bf16, amx_bf16) are the
    reference; without the file the test stops there.
    """
    try:
        with open('/proc/cpuinfo') as f:
            flags = {w for line in f if line.startswith('flags') for w in line.split()}
    except OSError:
        pytest.skip('no /proc/cpuinfo to read the CPU flags from')
    native = bool(flags & {'avx512_bf16', 'amx_bf16'})
    assert bfloat16_is_emulated(torch.device('cpu')) == (not native)
    assert not bfloat16_is_emulated(torch.device('cuda'))
    data = tmp_path / 'set.npz'
    save_dataset(small_dataset(n=8, demos=3), data)
    proc = subprocess.run([str(BIN), 'train', '--data', str(data), '--model', 'conv_only',
                           '--inner-steps', '2', '--iterations', '1', '--width', '4',
                           '--precision', 'bfloat16', '--out', str(tmp_path / 'run')],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    warned = [line for line in proc.stderr.splitlines() if 'bfloat16 is emulated' in line]
    assert len(warned) == (0 if native else 1)


def test_train_and_evaluate_on_the_command_line(tmp_path):
    data = tmp_path / 'set.npz'
    save_dataset(small_dataset(), data)
    out = tmp_path / 'run'
    proc = subprocess.run([str(BIN), 'train', '--data', str(data), '--model', 'conv_only',
                           '--inner-steps', '5,10', '--iterations', '2', '--width', '8',
                           '--baseline', 'single_step', '--out', str(out), '--device', 'cpu'],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert 'bfloat16' not in proc.stderr
    lines = (out / 'metrics.csv').read_text().splitlines()
    assert lines[0].startswith('run,inner_steps,iteration')
    assert len(lines) == 1 + 3 * 3
    for name in ('figure1.png', 'figure1_planner_calls.png', 'figure1_wall_clock.png',
                 'costmaps.png'):
        assert (out / name).read_bytes()[:4] == b'\x89PNG'
    proc = subprocess.run([str(BIN), 'evaluate', '--checkpoint', str(out / 'K10' /
                           'checkpoint.pt'), '--data', str(data)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout.strip().splitlines()[-1])
    assert metrics['iteration'] == 2 and 0 <= metrics['success_rate'] <= 1
    # Running again without --resume refuses to overwrite; with it, nothing is left to do.
    again = subprocess.run([str(BIN), 'train', '--data', str(data), '--model', 'conv_only',
                            '--inner-steps', '5', '--iterations', '2', '--width', '8',
                            '--out', str(out)], capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and '--resume' in again.stderr
    bad = tmp_path / 'bad.pt'
    bad.write_bytes(b'garbage')
    proc = subprocess.run([str(BIN), 'evaluate', '--checkpoint', str(bad), '--data', str(data)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and 'not a checkpoint' in proc.stderr


def test_each_data_set_kind_trains_its_default_network_and_flags_override_it(tmp_path):
    assert TrainConfig.for_kind('lidar') == TrainConfig(layers=6)
    assert TrainConfig.for_kind('moving_object') == TrainConfig(layers=4, heading_reach=32)
    for kind in ('fully_observable', 'stream'):
        assert TrainConfig.for_kind(kind) == TrainConfig()
    assert TrainConfig.for_kind('moving_object', layers=5).layers == 5
    data = tmp_path / 'moving.npz'
    save_dataset(generate_dataset('moving_object', 6, 2, params_with(16),
                                  DemoParams(per_scene=3)), data)
    networks = {}
    for name, flags in (('default', []), ('flag', ['--layers', '3', '--heading-reach', '0']),
                        ('paper', ['--paper-settings', '--model', 'conv_only'])):
        out = tmp_path / name
        proc = subprocess.run([str(BIN), 'train', '--data', str(data), '--inner-steps', '2',
                               '--iterations', '1', '--width', '4', '--batch-scenes', '2',
                               '--out', str(out), '--device', 'cpu', *flags],
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        state = load_checkpoint(str(next(out.glob('K*/checkpoint.pt'))))
        config = state['config']
        networks[name] = (config['layers'], config['heading_reach'])
        # The network in the file is that: so many convolutions, a heading branch or none.
        weights = state['model_state']
        convs = [k for k in weights if k.startswith('net.') and k.endswith('.weight')
                 and weights[k].dim() == 4]
        assert len(convs) == config['layers']
        assert ('heading.kernel' in weights) == bool(config['heading_reach'])
    assert networks == {'default': (4, 32), 'flag': (3, 0), 'paper': (6, 0)}
    assert load_checkpoint(str(next((tmp_path / 'default').glob('K*/checkpoint.pt'))))[
        'model_state']['heading.kernel'].shape == (8, 33, 33)


TIMING_COLUMNS = ('wall_seconds', 'plan_seconds', 'target_seconds', 'projection_seconds',
                  'eval_seconds')


@pytest.mark.alone      # two training processes on the two cores, timed: by itself
def test_runs_trained_in_parallel_processes_match_runs_one_after_the_other(tmp_path):
    """jobs=2: the same histories (each a process of one thread), resumed alike, errors raised."""
    from deep_learch_ros.learning.experiment import run_experiment
    data = small_dataset(n=16, demos=4)
    base = TrainConfig(width=8, seed=5)
    seen = []
    one = run_experiment(data, base, [3, 6], 2, str(tmp_path / 'one'), baseline=True,
                         progress=lambda name, row: seen.append(name))
    assert sorted(seen) == ['K3', 'K3', 'K6', 'K6', 'single_step', 'single_step']
    seen.clear()
    run_experiment(data, base, [3, 6], 1, str(tmp_path / 'two'), baseline=True, jobs=2)
    two = run_experiment(data, base, [3, 6], 2, str(tmp_path / 'two'), baseline=True, jobs=2,
                         resume=True, progress=lambda name, row: seen.append(name))
    assert sorted(seen) == ['K3', 'K6', 'single_step']      # the second iterations only
    assert list(two) == list(one) == ['K3', 'K6', 'single_step']
    for name in one:
        assert two[name][0] == one[name][0]
        assert len(two[name][1]) == len(one[name][1]) == 3     # iterations 0, 1, 2
        for a, b in zip(one[name][1], two[name][1]):
            for key, value in a.items():
                if key not in TIMING_COLUMNS:
                    assert b[key] == pytest.approx(value, rel=1e-4, nan_ok=True), (name, key)
    csv_one = (tmp_path / 'one' / 'metrics.csv').read_text().splitlines()
    csv_two = (tmp_path / 'two' / 'metrics.csv').read_text().splitlines()
    assert [r.split(',')[:4] for r in csv_two] == [r.split(',')[:4] for r in csv_one]
    # A run's error in its process is the caller's, at once: the long run beside it ends.
    (tmp_path / 'two' / 'K3' / 'checkpoint.pt').write_bytes(b'garbage')
    started = time.monotonic()
    with pytest.raises(CheckpointError):
        run_experiment(data, base, [3, 5000], 50, str(tmp_path / 'two'), jobs=2, resume=True)
    assert time.monotonic() - started < 60      # K = 5,000 for 50 iterations: many minutes
    with pytest.raises(ValueError, match='jobs must be at least 1'):
        run_experiment(data, base, [3], 1, str(tmp_path / 'three'), jobs=0)


def test_training_flags_are_the_config_fields_and_paper_settings_start_from_the_paper():
    from dataclasses import fields

    from deep_learch_ros.cli import _train_config, build_parser
    parser = build_parser()
    base = ['train', '--data', 'x.npz', '--out', 'o']
    assert _train_config(parser.parse_args(base), 'fully_observable') == TrainConfig()
    assert _train_config(parser.parse_args(base), 'moving_object') == TrainConfig(
        heading_reach=32)
    paper = _train_config(parser.parse_args(base + ['--paper-settings', '--width', '16']),
                          'moving_object')
    assert paper == TrainConfig.paper(width=16)
    assert (paper.model, paper.upsample, paper.margin_scale, paper.augment,
            paper.lethal_occupied) == ('conv_deconv_linear', 'deconv', 1.0, False, False)
    config = _train_config(parser.parse_args(base + ['--no-augment', '--seed', '4',
                                                     '--margin-scale', '0.3']), 'fully_observable')
    assert (config.augment, config.seed, config.split_seed, config.margin_scale) == \
        (False, 4, 4, 0.3)
    help_text = parser._subparsers._group_actions[0].choices['train'].format_help()
    for f in fields(TrainConfig):
        assert '--' + f.name.replace('_', '-') in help_text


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
