"""The projection step: its loss, penalty gradients, precision and compiled form."""

import shutil

from deep_learch_ros.learning.networks import build_network
from deep_learch_ros.learning.projection import add_penalty_gradients
from deep_learch_ros.learning.trainer import LearchTrainer, TrainConfig
from deep_learch_ros.worlds import DemoParams, generate_dataset
from deep_learch_ros.worlds.generate import params_with
from learning_cases import small_dataset
import numpy as np
import pytest
import torch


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


def test_a_projection_steps_only_on_batches_holding_demonstrated_cells():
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


def test_a_bfloat16_projection_computes_in_bfloat16_and_learns_like_float32():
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


def test_the_heading_branch_learns_inside_its_cones_and_is_pulled_down():
    """Zero kernels give 0 yet a gradient (the leaky backward pass), only inside the cones."""
    from deep_learch_ros.learning.projection import masked_regression_loss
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
