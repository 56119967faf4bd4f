"""deep-learch train and evaluate on the command line."""

import json
import subprocess

from deep_learch_ros.learning.checkpoint import load_checkpoint
from deep_learch_ros.learning.projection import bfloat16_is_emulated
from deep_learch_ros.learning.trainer import TrainConfig
from deep_learch_ros.worlds import DemoParams, generate_dataset, save_dataset
from deep_learch_ros.worlds.generate import params_with
from learning_cases import BIN, small_dataset
import pytest
import torch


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


def test_each_kind_trains_its_default_network_and_flags_override_it(tmp_path):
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
