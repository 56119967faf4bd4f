"""
The 8 symmetries of a square grid (the dihedral group D4), as data augmentation.

Symmetry ``k`` (0..7) flips the columns when ``k >= 4`` and then rotates by
``k % 4`` quarter turns (:func:`torch.rot90` on the last two axes). The true
cost of a scene depends on its geometry alone, so a transformed scene with
transformed targets and mask is as good a training example as the original;
the heading pixels of the moving object are pixels and turn with the grid.
"""

import torch

N_SYMMETRIES = 8


def grid_symmetry(t: torch.Tensor, k: int) -> torch.Tensor:
    """Return ``t`` [..., H, W] (H == W) under symmetry ``k`` of :data:`N_SYMMETRIES`."""
    if not 0 <= k < N_SYMMETRIES:
        raise ValueError(f'symmetry must lie in [0, {N_SYMMETRIES}), got {k}')
    if k >= 4:
        t = t.flip(-1)
    return torch.rot90(t, k % 4, dims=(-2, -1))
