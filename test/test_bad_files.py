"""
Bad files given to the console scripts: one clear line, a non-zero status, nothing run.

The loaders are tested in ``test_worlds`` and ``test_learning``; here the same kinds of
file reach ``world_publisher --ros-args -p data_file:=...`` and ``deep-learch
evaluate``, the way users hand them over.
"""

import os
import pickle
import subprocess

from deep_learch_ros.install_paths import program
from deep_learch_ros.learning.checkpoint import save_checkpoint
from deep_learch_ros.learning.trainer import LearchTrainer, TrainConfig
from deep_learch_ros.worlds import generate_dataset, save_dataset
from deep_learch_ros.worlds.generate import params_with
import numpy as np
import pytest
from ros_helpers import ros_env
import torch


class _Exploit:
    """Unpickling this runs a shell command that creates ``marker``."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f'touch {self.marker}',))


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('files')
    data = generate_dataset('fully_observable', 6, 0, params_with(16))
    good = tmp / 'good.npz'
    save_dataset(data, good)
    trainer = LearchTrainer(data, TrainConfig(model='conv_only', width=4, inner_steps=1))
    checkpoint = tmp / 'good.pt'
    save_checkpoint(trainer.state(), checkpoint)
    marker = tmp / 'pwned'
    made = {'good_data': good, 'good_checkpoint': checkpoint, 'marker': marker}
    made['truncated_data'] = tmp / 'truncated.npz'
    made['truncated_data'].write_bytes(good.read_bytes()[:300])
    made['pickled_data'] = tmp / 'pickled.npz'
    with np.load(good) as npz:
        arrays = {k: npz[k] for k in npz.files}
    exploit = np.array([_Exploit(marker)], dtype=object)
    np.savez(made['pickled_data'], **dict(arrays, params=exploit))
    made['truncated_checkpoint'] = tmp / 'truncated.pt'
    made['truncated_checkpoint'].write_bytes(checkpoint.read_bytes()[:200])
    made['pickled_checkpoint'] = tmp / 'evil.pt'
    torch.save({'format': 'deep_learch_checkpoint', 'payload': _Exploit(marker)},
               made['pickled_checkpoint'])
    made['raw_pickle'] = tmp / 'evil.pkl'
    made['raw_pickle'].write_bytes(pickle.dumps(_Exploit(marker)))
    return made


def _one_line(proc):
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr[-3000:]
    return lines[0]


@pytest.mark.parametrize('name', ['truncated_data', 'pickled_data', 'good_checkpoint',
                                  'raw_pickle', 'missing'])
def test_world_publisher_refuses_a_bad_data_file(files, name):
    path = files.get(name, files['marker'].parent / 'no_such.npz')
    proc = subprocess.run([program('world_publisher'), '--ros-args', '-p',
                           f'data_file:={path}'], env=ros_env(), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert 'error: ' in _one_line(proc) and str(path) in proc.stderr
    assert not files['marker'].exists()


@pytest.mark.parametrize('checkpoint, data', [
    ('truncated_checkpoint', 'good_data'), ('pickled_checkpoint', 'good_data'),
    ('raw_pickle', 'good_data'), ('good_data', 'good_data'),
    ('good_checkpoint', 'truncated_data'), ('good_checkpoint', 'pickled_data'),
])
def test_deep_learch_evaluate_refuses_bad_files(files, checkpoint, data):
    proc = subprocess.run([program('deep-learch'), 'evaluate', '--checkpoint',
                           str(files[checkpoint]), '--data', str(files[data])],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ''
    assert _one_line(proc).startswith('deep-learch evaluate: error: ')
    assert not files['marker'].exists()


def test_deep_learch_evaluate_takes_the_good_files(files):
    """The same command on the good pair works: the refusals above are about the files."""
    proc = subprocess.run([program('deep-learch'), 'evaluate', '--checkpoint',
                           str(files['good_checkpoint']), '--data', str(files['good_data'])],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
