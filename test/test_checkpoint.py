"""Checkpoints: round trips, resuming, settings that may and may not change, bad files."""

from dataclasses import replace
import os
import pickle

from deep_learch_ros.learning.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from deep_learch_ros.learning.inference import network_from_checkpoint
from deep_learch_ros.learning.trainer import LearchTrainer, TrainConfig
from deep_learch_ros.worlds import save_dataset
from learning_cases import small_dataset
import numpy as np
import pytest
import torch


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


def test_an_older_checkpoint_resumes_with_the_settings_it_was_trained_with():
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


def test_a_free_padding_checkpoint_resumes_under_auto_not_replicate():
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
