"""The grid's 8 symmetries: targets, paths and gathered batches turn together."""

from deep_learch_ros.learning.augmentation import (grid_symmetry, N_SYMMETRIES, symmetry_cells,
                                                   turned_batch)
from deep_learch_ros.learning.functional_gradient import regression_targets
from deep_learch_ros.planning import plan_many
from learning_cases import small_dataset
import numpy as np
import pytest
import torch


def transform_points(points, k, n):
    """Apply symmetry k of grid_symmetry to (x, y) points of an n x n grid, by hand."""
    x, y = points[:, 0].copy(), points[:, 1].copy()
    if k >= 4:                       # flip the columns: x -> n - x
        x = n - x
    for _ in range(k % 4):           # one quarter turn: cell (r, c) -> (n - 1 - c, r)
        x, y = y, n - x
    return np.stack([x, y], axis=1)


def test_the_8_symmetries_transform_targets_as_the_paths_turn():
    data = small_dataset(n=3, seed=5)
    n = data.occupancy.shape[1]
    rng = np.random.default_rng(2)
    costs = np.where(np.isfinite(data.true_cost), rng.uniform(1, 5, data.true_cost.shape), np.inf)
    starts = data.demo_points[data.demo_offsets[:-1]]
    goals = data.demo_points[data.demo_offsets[1:] - 1]
    plans = plan_many(costs, starts, goals, map_index=data.demo_scene)
    args = (data.demo_points, data.demo_offsets, plans.points, plans.offsets, data.demo_scene)
    targets, mask = regression_targets(costs, *args, 0.1, 0.05, True)
    seen = set()
    for k in range(N_SYMMETRIES):
        turned = grid_symmetry(torch.from_numpy(costs), k).numpy()
        t_k, m_k = regression_targets(
            np.ascontiguousarray(turned), transform_points(data.demo_points, k, n),
            data.demo_offsets, transform_points(plans.points, k, n), plans.offsets,
            data.demo_scene, 0.1, 0.05, True)
        np.testing.assert_allclose(t_k, grid_symmetry(torch.from_numpy(targets), k).numpy(),
                                   atol=1e-5)
        np.testing.assert_array_equal(m_k, grid_symmetry(torch.from_numpy(mask), k).numpy())
        seen.add(turned.tobytes())
    assert len(seen) == 8            # eight different transforms of a generic map
    with pytest.raises(ValueError):
        grid_symmetry(torch.zeros(2, 2), 8)


def numpy_symmetry(a, k):
    """Symmetry k by numpy alone: flip the columns when k >= 4, then k % 4 quarter turns."""
    return np.rot90(a[..., ::-1] if k >= 4 else a, k % 4, axes=(-2, -1))


@pytest.mark.parametrize('shape, layout', [
    ((9, 3, 6, 6), torch.channels_last),        # the trainer's inputs on CPU
    ((9, 1, 6, 6), torch.channels_last),
    ((9, 3, 6, 6), torch.contiguous_format),    # its inputs on CUDA: the long way round
    ((9, 6, 6), torch.contiguous_format),       # targets, masks
    ((9, 6, 6), 'transposed'),                  # not dense in a layout: the long way round
])
def test_a_batch_gathered_turned_is_numpys_turn_of_the_indexed_batch(shape, layout):
    rng = np.random.default_rng(4)
    values = rng.normal(size=shape).astype(np.float32)
    t = torch.from_numpy(values)
    if layout == 'transposed':
        values = values.swapaxes(-1, -2)
        t, layout = t.transpose(-1, -2), torch.contiguous_format
    else:
        t = t.contiguous(memory_format=layout)
    masks = torch.from_numpy(rng.random((9, 6, 6)) < 0.5)
    idx = torch.from_numpy(rng.permutation(9)[:5])
    cells = symmetry_cells(6)
    for k in range(N_SYMMETRIES):
        batch, mask = turned_batch((t, masks), idx, k, cells)
        np.testing.assert_array_equal(batch.numpy(), numpy_symmetry(values[idx.numpy()], k))
        np.testing.assert_array_equal(mask.numpy(), numpy_symmetry(masks.numpy()[idx.numpy()], k))
        assert batch.is_contiguous(memory_format=layout) and mask.is_contiguous()
    with pytest.raises(ValueError):
        turned_batch((t,), idx, 8, cells)


def test_a_rectangular_batch_is_gathered_unturned_and_refuses_a_turn():
    t = torch.arange(4 * 3 * 5, dtype=torch.float32).view(4, 3, 5)
    idx = torch.tensor([2, 0])
    np.testing.assert_array_equal(turned_batch((t,), idx, 0)[0].numpy(), t.numpy()[[2, 0]])
    with pytest.raises(ValueError):
        turned_batch((t,), idx, 1)
