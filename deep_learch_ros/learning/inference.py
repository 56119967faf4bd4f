"""Networks for a run's settings and their cost maps: building, restoring, placing, predicting."""

import numpy as np
import torch

from .checkpoint import CheckpointError, data_fingerprint
from .config import TrainConfig
from .encoding import CHANNELS, encode_occupancy
from .networks import build_network
from ..worlds.dataset import split_scenes


def resolve_device(name: str) -> torch.device:
    """Map 'auto' to CUDA when present, else CPU; refuse CUDA when there is none."""
    if name == 'auto':
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    if name.startswith('cuda') and not torch.cuda.is_available():
        raise ValueError('--device cuda was asked for, but torch sees no CUDA device')
    return torch.device(name)


def memory_format_for(device: torch.device) -> torch.memory_format:
    """
    Return the networks' memory layout on ``device``: channels-last on CPU, else PyTorch's.

    Channels-last convolutions are the faster on CPU. Every network placed on a
    device takes it (the trainer's, one read from a checkpoint): on some CPUs the
    two layouts' kernels round differently.
    """
    return torch.channels_last if device.type == 'cpu' else torch.contiguous_format


def network_for(config: TrainConfig, size: int):
    """Return a fresh network of ``config``'s architecture for size x size grids."""
    return build_network(config.model, len(CHANNELS), size, config.width, config.cost_floor,
                         head='exp' if config.exponentiated else 'softplus',
                         upsample=config.upsample, dilated=config.dilated,
                         layers=config.layers, padding=config.padding,
                         heading_reach=config.heading_reach,
                         heading_channel=CHANNELS.index('heading'))


def network_from_checkpoint(state: dict, size: int, device: str = 'cpu'):
    """
    Return (network in eval mode, TrainConfig) rebuilt from a checkpoint dict.

    Raises :class:`CheckpointError` if the settings or weights do not make a
    network of their own architecture, or it cannot take ``size`` grids.
    """
    try:
        config = TrainConfig.from_dict(dict(state['config']))
    except (ValueError, TypeError) as exc:
        raise CheckpointError(f'the checkpoint has bad settings ({exc})')
    try:
        net = network_for(config, size)
    except ValueError as exc:
        raise CheckpointError(f'the checkpoint network cannot take {size}x{size} grids ({exc})')
    try:
        net.load_state_dict(state['model_state'])
    except (RuntimeError, KeyError, TypeError) as exc:
        raise CheckpointError(f'the checkpoint weights do not fit a {config.model} network '
                              f'({str(exc).splitlines()[0][:150]})')
    device = resolve_device(device)
    return net.to(device, memory_format=memory_format_for(device)).eval(), config


@torch.no_grad()
def predict_costs(net, inputs: torch.Tensor, batch: int = 256) -> np.ndarray:
    """
    Return costs [N, H, W] (float64, numpy) of ``net`` in eval mode for inputs [N, C, H, W].

    ``inputs`` may also be occupancy int8 [N, H, W]; they are then encoded and
    moved to the network's device.
    """
    net.eval()
    if inputs.ndim == 3:
        inputs = torch.from_numpy(encode_occupancy(np.asarray(inputs)))
    inputs = inputs.to(next(net.parameters()).device)
    return np.concatenate([net(inputs[k:k + batch]).double().cpu().numpy()
                           for k in range(0, len(inputs), batch)])


def held_out_costs(state: dict, dataset, device: str = 'cpu', scenes: str = 'validation'):
    """
    Return (learned costs [N, H, W], the data set they are for, the run's TrainConfig).

    ``state``: a checkpoint dict. ``scenes='validation'`` and a data set that is the
    checkpoint's own (its fingerprint): the held-out scenes of the run's split;
    otherwise every scene. Raises :class:`CheckpointError` as
    :func:`network_from_checkpoint` does.
    """
    net, config = network_from_checkpoint(state, dataset.occupancy.shape[1], device)
    if scenes == 'validation' and state['data'] == data_fingerprint(dataset):
        _, val = split_scenes(dataset.n_scenes, config.validation_fraction, config.split_seed)
        dataset = dataset.subset(val)
    return predict_costs(net, dataset.occupancy), dataset, config
