"""LEARCH training: what it learns beside a constant cost, obstacles, devices, averaging."""

from dataclasses import replace
import subprocess

from deep_learch_ros.learning.checkpoint import load_checkpoint, save_checkpoint
from deep_learch_ros.learning.costmaps import reference_costs
from deep_learch_ros.learning.functional_gradient import MarginLoss
from deep_learch_ros.learning.inference import network_from_checkpoint, resolve_device
from deep_learch_ros.learning.metrics import evaluate
from deep_learch_ros.learning.trainer import LearchTrainer, TrainConfig
from deep_learch_ros.worlds import DemoParams, generate_dataset, save_dataset
from deep_learch_ros.worlds.generate import params_with
from learning_cases import BIN, small_dataset
import numpy as np
import pytest
import torch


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


def test_learning_beats_a_constant_cost_in_rank_and_ratio():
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
