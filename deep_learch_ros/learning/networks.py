"""
The three cost networks of section 4 of the paper.

Each maps an encoded occupancy grid [B, C, H, W] to a positive cost per cell
[B, H, W]. BatchNorm and PReLU follow every layer but the last; the last
layer's output ``z`` becomes ``softplus(z) + floor``, a cost never below
``floor`` (so loss-augmented costs stay plannable).

* ``conv_only``: ``layers`` 3x3 convolutions at full resolution (the paper's
  six: a receptive field of 13 cells, ``2 layers + 1``); with ``dilated``
  the six's dilations are :data:`DILATIONS`, a receptive field of 37 cells
  (the cost ahead of a moving object reaches 0.35 of the grid past it).
* ``conv_deconv``: four 3x3 convolutions, each followed by 2x max-pooling; a
  1x1 convolution at the bottleneck; four 2x upsampling stages back up.
  The grid side must be divisible by 16.
* ``conv_deconv_linear`` (the paper's Figure 1 network): three stride-2 3x3
  convolutions; two fully connected layers at the bottleneck, so information
  crosses the whole image; three 2x upsampling stages. The grid side must
  be divisible by 8, and the fully connected layers are built for one size.

``padding='free'`` (``conv_only`` alone): the map's outside is free space, as
the true cost has it; the input is padded once, by the field's reach, and the
convolutions pad nothing. ``'replicate'``: each convolution replicates its
input's edge, which extends an obstacle that touches the edge beyond it and
prices free cells there above the truth. ``'zeros'`` is PyTorch's default, with
which the hidden layers see a border unlike any free space and the learned map
carries a frame along the map's edge. ``'auto'`` (the default) is ``'free'`` for
``conv_only`` and ``'replicate'`` for the encoder-decoders, whose field is the
whole map (:func:`network_padding`). Under
``torch.compile`` the replicated border is built by concatenating edge rows
and columns (:func:`replicate_pad`): Inductor's lowering of PyTorch's own
replication-pad backward fails on these graphs (torch 2.13, CPU).

An upsampling stage is ``upsample='resize'`` (the default): bilinear 2x
resize, then a 3x3 convolution; or ``'deconv'``, the paper's stride-2
transposed convolution (kernel 4), whose uneven overlap prints a
checkerboard on the learned map.
"""

import torch
from torch import nn
import torch.nn.functional as F

from .config import conv_only_problems, DILATIONS, NETWORKS, PADDINGS, UPSAMPLING


class GridSizeError(ValueError):
    """A network cannot take a grid of this size."""


def replicate_pad(x: torch.Tensor, pad: int) -> torch.Tensor:
    """Return x [..., H, W] padded by ``pad`` cells on every side with its edge values."""
    for _ in range(pad):
        x = torch.cat([x[..., :1, :], x, x[..., -1:, :]], dim=-2)
        x = torch.cat([x[..., :1], x, x[..., -1:]], dim=-1)
    return x


class Conv2d(nn.Conv2d):
    """``nn.Conv2d`` whose replicate padding, when compiled, is :func:`replicate_pad`."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pad = self.padding
        if (self.padding_mode != 'replicate' or not torch.compiler.is_compiling()
                or pad[0] != pad[1] or not pad[0]):
            return super().forward(x)
        return F.conv2d(replicate_pad(x, pad[0]), self.weight, self.bias, self.stride, 0,
                        self.dilation, self.groups)


def _block(layer: nn.Module, channels: int) -> nn.Sequential:
    return nn.Sequential(layer, nn.BatchNorm2d(channels), nn.PReLU(channels))


def _upsampling(c_in: int, c_out: int, upsample: str) -> nn.Module:
    """Return a 2x upsampling layer: resize-then-convolve, or a transposed convolution."""
    if upsample == 'resize':
        return nn.Sequential(nn.Upsample(scale_factor=2, mode='bilinear', align_corners=False),
                             Conv2d(c_in, c_out, 3, padding=1))
    if upsample == 'deconv':
        return nn.ConvTranspose2d(c_in, c_out, 4, stride=2, padding=1)
    raise ValueError(f'upsample must be one of {", ".join(UPSAMPLING)}, got {upsample!r}')


class CostNetwork(nn.Module):
    """
    Base class: a body producing one channel ``z``, then the positive cost head.

    Head ``'softplus'``: ``softplus(z) + floor``; head ``'exp'``: ``exp(z)``
    (``z`` clamped to [-12, 12]), for learning in log space, where ``z`` is the
    log-cost (:meth:`log_cost`).
    """

    def __init__(self, floor: float, head: str = 'softplus'):
        super().__init__()
        if head not in ('softplus', 'exp'):
            raise ValueError(f"head must be 'softplus' or 'exp', got {head!r}")
        self.floor = float(floor)
        self.head = head

    def check_size(self, height: int, width: int) -> None:
        """Raise :class:`GridSizeError` if the network cannot take an H x W grid."""

    def body(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def log_cost(self, x: torch.Tensor) -> torch.Tensor:
        """Return log-costs [B, H, W] for inputs [B, C, H, W]."""
        if self.head == 'exp':
            self.check_size(x.shape[-2], x.shape[-1])
            return self.body(x)[:, 0].clamp(-12.0, 12.0)
        return torch.log(self.forward(x))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return costs [B, H, W] for inputs [B, C, H, W]."""
        self.check_size(x.shape[-2], x.shape[-1])
        if self.head == 'exp':
            return torch.exp(self.body(x)[:, 0].clamp(-12.0, 12.0))
        return F.softplus(self.body(x)[:, 0]) + self.floor


class ConvOnly(CostNetwork):
    """``layers`` 3x3 convolutions (six in the paper), resolution constant."""

    def __init__(self, in_channels: int, width: int = 32, floor: float = 0.05,
                 head: str = 'softplus', dilated: bool = False, layers: int = 6,
                 outside_free: bool = False):
        super().__init__(floor, head)
        problems = conv_only_problems(layers, dilated)
        if problems:
            raise ValueError('; '.join(problems))
        dil = DILATIONS if dilated else (1,) * layers
        # outside_free: the input is padded once by the field's reach with free cells and
        # the convolutions pad nothing, so every cell sees what lies within its field, the
        # map's outside as free space (as the true cost has it), and the output is H x W.
        self.outside = sum(dil) if outside_free else 0

        def conv(c_in, c_out, d):
            return Conv2d(c_in, c_out, 3, padding=0 if outside_free else d, dilation=d)
        convs = [_block(conv(in_channels, width, dil[0]), width)]
        convs += [_block(conv(width, width, d), width) for d in dil[1:-1]]
        convs += [conv(width, 1, dil[-1])]
        self.net = nn.Sequential(*convs)

    def body(self, x):
        if self.outside:
            # Free space is zero in every input channel (learning.encoding).
            x = F.pad(x, (self.outside,) * 4)
        return self.net(x)


class ConvDeconv(CostNetwork):
    """Four conv + 2x max-pool stages, a 1x1 bottleneck, four deconvolutions."""

    def __init__(self, in_channels: int, width: int = 32, floor: float = 0.05,
                 head: str = 'softplus', upsample: str = 'resize'):
        super().__init__(floor, head)
        down, c_in = [], in_channels
        for _ in range(4):
            down += [_block(Conv2d(c_in, width, 3, padding=1), width), nn.MaxPool2d(2)]
            c_in = width
        self.down = nn.Sequential(*down)
        self.bottleneck = _block(Conv2d(width, width, 1), width)
        up = [_block(_upsampling(width, width, upsample), width) for _ in range(3)]
        up += [_upsampling(width, 1, upsample)]
        self.up = nn.Sequential(*up)

    def check_size(self, height, width):
        if height % 16 or width % 16:
            raise GridSizeError(f'conv_deconv needs grid sides divisible by 16 (four 2x '
                                f'poolings), got {height}x{width}')

    def body(self, x):
        return self.up(self.bottleneck(self.down(x)))


class ConvDeconvLinear(CostNetwork):
    """Three stride-2 convolutions, two fully connected layers, three deconvolutions."""

    def __init__(self, in_channels: int, size: int, width: int = 32, hidden: int = 256,
                 floor: float = 0.05, head: str = 'softplus', upsample: str = 'resize'):
        super().__init__(floor, head)
        if size % 8 or size < 8:
            raise GridSizeError(f'conv_deconv_linear needs a grid side divisible by 8 (three '
                                f'stride-2 convolutions), got {size}')
        self.size = size
        self.down = nn.Sequential(
            _block(Conv2d(in_channels, width, 3, stride=2, padding=1), width),
            _block(Conv2d(width, width, 3, stride=2, padding=1), width),
            _block(Conv2d(width, width, 3, stride=2, padding=1), width))
        self.bottom = size // 8
        features = width * self.bottom ** 2
        self.linear = nn.Sequential(
            nn.Linear(features, hidden), nn.BatchNorm1d(hidden), nn.PReLU(hidden),
            nn.Linear(hidden, features), nn.BatchNorm1d(features), nn.PReLU(features))
        self.up = nn.Sequential(
            _block(_upsampling(width, width, upsample), width),
            _block(_upsampling(width, width, upsample), width),
            _upsampling(width, 1, upsample))
        self.width = width

    def check_size(self, height, width):
        if (height, width) != (self.size, self.size):
            raise GridSizeError(f'this conv_deconv_linear network was built for '
                                f'{self.size}x{self.size} grids, got {height}x{width}')

    def body(self, x):
        z = self.down(x)
        z = self.linear(z.flatten(1)).view(-1, self.width, self.bottom, self.bottom)
        return self.up(z)


def network_padding(name: str, padding: str) -> str:
    """Return the padding network ``name`` is built with: ``padding``, 'auto' resolved."""
    if padding != 'auto':
        return padding
    return 'free' if name == 'conv_only' else 'replicate'


def build_network(name: str, in_channels: int, size: int, width: int = 32,
                  floor: float = 0.05, head: str = 'softplus', upsample: str = 'resize',
                  dilated: bool = False, padding: str = 'auto',
                  layers: int = 6) -> CostNetwork:
    """
    Build network ``name`` (one of :data:`NETWORKS`) for size x size grids.

    ``upsample`` applies to the two encoder-decoders, ``dilated`` and
    ``layers`` to ``conv_only``, ``padding`` (one of :data:`PADDINGS`) to every convolution
    that pads; ``'free'`` (``conv_only`` alone) pads the input instead, with free space.
    """
    if padding not in PADDINGS:
        raise ValueError(f'padding must be one of {", ".join(PADDINGS)}, got {padding!r}')
    padding = network_padding(name, padding)
    if padding == 'free' and name != 'conv_only':
        raise ValueError(f"padding 'free' is conv_only's alone, not {name}'s")
    if name == 'conv_only':
        net = ConvOnly(in_channels, width, floor, head, dilated, layers,
                       outside_free=padding == 'free')
    elif name == 'conv_deconv':
        net = ConvDeconv(in_channels, width, floor, head, upsample)
    elif name == 'conv_deconv_linear':
        net = ConvDeconvLinear(in_channels, size, width, floor=floor, head=head,
                               upsample=upsample)
    else:
        raise ValueError(f'unknown network {name!r}; expected one of {", ".join(NETWORKS)}')
    net.check_size(size, size)
    for module in net.modules():
        if isinstance(module, nn.Conv2d) and any(module.padding):
            module.padding_mode = padding
    return net
