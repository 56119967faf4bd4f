"""The cost networks: shapes, sizes, padding, receptive fields, the heading branch."""

from deep_learch_ros.learning.networks import (build_network, cone_masks, correlate_fft,
                                               GridSizeError, NETWORKS, replicate_pad)
from deep_learch_ros.learning.trainer import TrainConfig
import numpy as np
import pytest
import torch
import torch.nn.functional as F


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


def test_each_cone_spreads_one_way_and_symmetries_permute_the_cones():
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


def test_conv_only_layers_are_checked():
    with pytest.raises(ValueError, match='layers must be at least 2'):
        TrainConfig(layers=1)
    with pytest.raises(ValueError, match='dilated conv_only has 6 layers'):
        TrainConfig(layers=5, dilated=True)
