"""
Checkpoints: written atomically, read with ``torch.load(weights_only=True)``.

A checkpoint is a dict of plain values and tensors (no pickled objects): the
trainer's configuration, the network's state, the iteration, the random
generator's state, the metrics history and the data set's fingerprint.
"""

import os
import pickle
import tempfile
import zipfile

import numpy as np
import torch

FORMAT = 'deep_learch_checkpoint'
VERSION = 1
_KEYS = ('format', 'version', 'config', 'model_state', 'iteration', 'rng_state', 'history',
         'data')


class CheckpointError(ValueError):
    """A checkpoint file is missing, truncated, of the wrong kind or for another model."""


def save_checkpoint(state: dict, path: str) -> None:
    """Write ``state`` to ``path``: a temporary file in the same folder, then a rename."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, suffix='.tmp')
    os.close(fd)
    try:
        torch.save({'format': FORMAT, 'version': VERSION, **state}, tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_checkpoint(path: str) -> dict:
    """Read and check a checkpoint; raises :class:`CheckpointError` naming the problem."""
    if not os.path.isfile(path):
        raise CheckpointError(f'{path}: no such file')
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f'{path}: truncated or not a checkpoint (not a torch archive)')
    try:
        state = torch.load(path, map_location='cpu', weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else 'refused'
        raise CheckpointError(f'{path}: refused, it holds objects a checkpoint never has '
                              f'({first[:120]})')
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError) as exc:
        raise CheckpointError(f'{path}: truncated or not a checkpoint '
                              f'({str(exc).splitlines()[0][:120] if str(exc) else exc!r})')
    if not isinstance(state, dict) or state.get('format') != FORMAT:
        raise CheckpointError(f'{path}: not a deep_learch checkpoint')
    if state.get('version') != VERSION:
        raise CheckpointError(f'{path}: checkpoint version {state.get("version")}, '
                              f'expected {VERSION}')
    missing = [k for k in _KEYS if k not in state]
    if missing:
        raise CheckpointError(f'{path}: incomplete checkpoint, missing {", ".join(missing)}')
    return state


def data_fingerprint(dataset) -> dict:
    """Return what identifies a data set: kind, sizes, seed and a checksum of its demos."""
    if dataset.is_stream:
        return {'kind': dataset.kind, 'size': list(dataset.occupancy.shape[1:])}
    return {'kind': dataset.kind, 'n_scenes': int(dataset.n_scenes),
            'size': list(dataset.occupancy.shape[1:]), 'seed': int(dataset.params['seed']),
            'n_demos': int(dataset.n_demos),
            'demo_cost_sum': float(np.round(dataset.demo_cost.sum(), 6))}
