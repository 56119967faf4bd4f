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
  With ``heading_reach`` > 0 a :class:`HeadingReach` branch adds to its output
  a long-range term ahead of a moving object's heading pixels, exactly 0
  elsewhere.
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

import math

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
        # The sparse branch within the body (conv_only's HeadingReach), or None.
        self.heading = None
        if head not in ('softplus', 'exp'):
            raise ValueError(f"head must be 'softplus' or 'exp', got {head!r}")
        self.floor = float(floor)
        self.head = head

    def check_size(self, height: int, width: int) -> None:
        """Raise :class:`GridSizeError` if the network cannot take an H x W grid."""

    def body(self, x: torch.Tensor) -> torch.Tensor:
        """Return the last layer's output z [B, 1, H, W] for inputs [B, C, H, W]."""
        return self.body_terms(x)[0]

    def body_terms(self, x: torch.Tensor):
        """
        Return (z [B, 1, H, W], the sparse term [B, 1, H, W] within z, or None).

        The sparse term (``conv_only``'s :class:`HeadingReach`) is one the projection
        pulls towards 0 (``heading_sparsity``); networks without one return None.
        A network defines this or :meth:`body`.
        """
        return self.body(x), None

    def outputs(self, x: torch.Tensor, log_space: bool = True):
        """Return (log-costs, or costs unless ``log_space``, [B, H, W]; the sparse term)."""
        self.check_size(x.shape[-2], x.shape[-1])
        z, term = self.body_terms(x)
        if self.head == 'exp':
            z = z[:, 0].clamp(-12.0, 12.0)
            return (z if log_space else torch.exp(z)), term
        cost = F.softplus(z[:, 0]) + self.floor
        return (torch.log(cost) if log_space else cost), term

    def log_cost(self, x: torch.Tensor) -> torch.Tensor:
        """Return log-costs [B, H, W] for inputs [B, C, H, W]."""
        return self.outputs(x, log_space=True)[0]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return costs [B, H, W] for inputs [B, C, H, W]."""
        return self.outputs(x, log_space=False)[0]


def _fft_size(n: int) -> int:
    """Return the least 2^a 3^b at or above n (a length the FFT takes fast)."""
    best = 1 << max(n - 1, 0).bit_length()
    three = 1
    while three < best:
        size = three
        while size < n:
            size *= 2
        best = min(best, size)
        three *= 3
    return best


def correlate_fft(x: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    """
    Return the depthwise cross-correlation of x [B, C, H, W] with kernel [C, 2R+1, 2R+1].

    ``out[b, c, i, j] = sum_{a, d} kernel[c, a, d] x[b, c, i + a - R, j + d - R]``,
    zeros outside the map: what ``F.conv2d(x, kernel[:, None], padding=R, groups=C)``
    gives, by FFT: for kernels as large as the heading branch's, far faster than that
    convolution.
    """
    height, width = x.shape[-2:]
    reach = (kernel.shape[-1] - 1) // 2
    # Taps reaching H or more rows (W columns) away join no two cells of the map.
    down, across = min(reach, height - 1), min(reach, width - 1)
    kernel = kernel[..., reach - down:reach + down + 1, reach - across:reach + across + 1]
    # A circular correlation over rows x cols: at least H + R, so that no tap reaching
    # past the map wraps onto it, and at least 2R + 1, so that the kernel fits.
    rows = _fft_size(max(height + down, 2 * down + 1))
    cols = _fft_size(max(width + across, 2 * across + 1))
    flipped = torch.flip(kernel, (-2, -1))
    # The flipped kernel with its centre at (0, 0), wrapped round.
    placed = F.pad(flipped, (0, cols - flipped.shape[-1], 0, rows - flipped.shape[-2]))
    placed = torch.roll(placed, shifts=(-down, -across), dims=(-2, -1))
    spectrum = torch.fft.rfft2(x, s=(rows, cols)) * torch.fft.rfft2(placed, s=(rows, cols))
    return torch.fft.irfft2(spectrum, s=(rows, cols))[..., :height, :width]


def cone_masks(half: int, directions: int = 8, spread: float = 0.5) -> torch.Tensor:
    """
    Return masks [directions, 2 half + 1, 2 half + 1] for :func:`correlate_fft` kernels.

    Mask k is 1 where the kernel carries a source cell to an output cell that lies
    within ``spread`` radians of direction ``2 pi k / directions`` from it (angles
    from +x, the column, towards +y, the row), and at the source itself; 0 elsewhere.
    The set is closed under the grid's 8 symmetries (for 8 directions), which permute
    its masks.
    """
    offsets = torch.arange(-half, half + 1, dtype=torch.float64)
    # kernel[a, d] carries source (i + a - half, j + d - half) to output (i, j).
    rows = -offsets[:, None].expand(2 * half + 1, 2 * half + 1)
    cols = -offsets[None, :].expand(2 * half + 1, 2 * half + 1)
    angle = torch.atan2(rows, cols)
    centre = (rows == 0) & (cols == 0)
    masks = []
    for k in range(directions):
        off = torch.remainder(angle - 2 * math.pi * k / directions + math.pi,
                              2 * math.pi) - math.pi
        masks.append(((off.abs() <= spread) | centre).float())
    return torch.stack(masks)


class HeadingReach(nn.Module):
    """
    A long-range, non-negative log-cost term ahead of a moving object's heading pixels.

    A local detector (three 3x3 convolutions) gives 8 features through a ReLU, kept
    within 2 cells of a heading pixel (input channel ``heading_channel``) and 0
    elsewhere. At half resolution, feature k is spread by a kernel of reach ``reach``
    cells (by FFT, :func:`correlate_fft`) that is nonzero only inside cone k of
    :func:`cone_masks` (8 directions, :data:`CONE_SPREAD`): each feature can only raise
    the cost on one side of where it fires, the side the detector learns to be ahead.
    The kernels start at 0. The sum ``u``, resized back, gives ``u - t`` where that is
    positive and exactly 0 elsewhere (``t`` :data:`THRESHOLD`, above the FFT's
    round-off), so every cell that no cone reaches keeps the value the local network
    gives it, bit for bit (ties in the far field are what the rank correlation
    rewards, as the true cost has them). The backward pass is a leaky ReLU's (slope
    :data:`LEAK` below ``t``), so cells at 0 still learn (without it the branch dies at
    once); the output is bounded by ``BOUND tanh(. / BOUND)``, above the truth's
    heading term (at most log 7 = 1.95 in log-cost on the moving-object set).
    :func:`.projection.masked_regression_loss` pulls its mean towards 0 (an L1 term,
    ``heading_sparsity``) where the paths do not hold it up.

    Without it, four ``conv_only`` layers see 4 cells past the heading pixels and price
    the cells beyond as the far field; wider fields (more layers, dilations, ungated
    long-range branches) untie the far field and lose more rank than they gain
    (docs/learning_quality.md).
    """

    CONE_SPREAD = 0.4
    THRESHOLD = 1e-4
    LEAK = 0.1
    BOUND = 2.5

    def __init__(self, in_channels: int, reach: int, heading_channel: int,
                 features: int = 8, hidden: int = 16):
        super().__init__()
        self.heading_channel = heading_channel
        # Conv2d: the padding build_network gives, replicate included, compiles
        self.detect = nn.Sequential(Conv2d(in_channels, hidden, 3, padding=1), nn.PReLU(hidden),
                                    Conv2d(hidden, hidden, 3, padding=1), nn.PReLU(hidden),
                                    Conv2d(hidden, features, 3, padding=1))
        half = max(reach // 2, 1)
        self.kernel = nn.Parameter(torch.zeros(features, 2 * half + 1, 2 * half + 1))
        self.register_buffer('cone', cone_masks(half, features, self.CONE_SPREAD))

    def forward(self, x: torch.Tensor):
        """
        Return the term [B, 1, H, W] for inputs x [B, C, H, W], as added and as penalised.

        The two have the same values. The one added to the log-cost has the leaky
        gradient; the one the L1 pull acts on has the ReLU's own, so that the pull stops
        at 0 instead of driving the cells at 0 further down (with the leaky gradient the
        training ran away: docs/learning_quality.md).
        """
        heading = x[:, self.heading_channel:self.heading_channel + 1]
        near = F.max_pool2d(heading, 5, stride=1, padding=2)
        features = F.avg_pool2d(F.relu(self.detect(x)) * near, 2, ceil_mode=True)
        u = correlate_fft(features, self.kernel * self.cone).sum(1, keepdim=True)
        u = F.interpolate(u, size=x.shape[-2:], mode='bilinear', align_corners=False)
        u = u - self.THRESHOLD
        hard = F.relu(u)
        leaky = F.leaky_relu(u, self.LEAK)
        # hard's value with leaky's gradient
        out = leaky + (hard - leaky).detach()
        return (self.BOUND * torch.tanh(out / self.BOUND),
                self.BOUND * torch.tanh(hard / self.BOUND))


class ConvOnly(CostNetwork):
    """``layers`` 3x3 convolutions (six in the paper), resolution constant."""

    def __init__(self, in_channels: int, width: int = 32, floor: float = 0.05,
                 head: str = 'softplus', dilated: bool = False, layers: int = 6,
                 outside_free: bool = False, heading_reach: int = 0,
                 heading_channel: int = 2):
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
        self.heading = (HeadingReach(in_channels, heading_reach, heading_channel)
                        if heading_reach else None)

    def body_terms(self, x):
        # Free space is zero in every input channel (learning.encoding).
        z = self.net(F.pad(x, (self.outside,) * 4) if self.outside else x)
        if self.heading is None:
            return z, None
        term, penalised = self.heading(x)
        return z + term, penalised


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
                  layers: int = 6, heading_reach: int = 0,
                  heading_channel: int = 2) -> CostNetwork:
    """
    Build network ``name`` (one of :data:`NETWORKS`) for size x size grids.

    ``upsample`` applies to the two encoder-decoders, ``dilated``, ``layers`` and
    ``heading_reach`` (input channel ``heading_channel`` the heading pixels) to
    ``conv_only``, ``padding`` (one of :data:`PADDINGS`) to every convolution
    that pads; ``'free'`` (``conv_only`` alone) pads the input instead, with free space.
    """
    if padding not in PADDINGS:
        raise ValueError(f'padding must be one of {", ".join(PADDINGS)}, got {padding!r}')
    padding = network_padding(name, padding)
    if padding == 'free' and name != 'conv_only':
        raise ValueError(f"padding 'free' is conv_only's alone, not {name}'s")
    if name == 'conv_only':
        net = ConvOnly(in_channels, width, floor, head, dilated, layers,
                       outside_free=padding == 'free', heading_reach=heading_reach,
                       heading_channel=heading_channel)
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
            # (free: only the heading branch's detector pads, and free space is zeros)
            module.padding_mode = 'zeros' if padding == 'free' else padding
    return net
