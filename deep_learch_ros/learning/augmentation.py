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


def symmetry_cells(size: int) -> torch.Tensor:
    """
    Return [N_SYMMETRIES, size * size] int64: row k, the source cell of each cell under k.

    Cells are numbered row-major; ``grid_symmetry(t, k).flatten(-2)`` is
    ``t.flatten(-2)[..., cells[k]]``.
    """
    grid = torch.arange(size * size).view(size, size)
    return torch.stack([grid_symmetry(grid, k).reshape(-1) for k in range(N_SYMMETRIES)])


def turned_batch(tensors, idx: torch.Tensor, k: int, cells: torch.Tensor = None) -> list:
    """
    Return ``[grid_symmetry(t[idx], k) for t in tensors]``, each dense in ``t``'s layout.

    The tensors share one grid. Each ``t`` [N, S, S] contiguous or [N, C, S, S]
    channels-last is read as rows of its S * S cells (a cell's C values lie together
    in channels-last), so one index, ``idx[b] * S * S + cells[k]``, gathers every
    tensor's batch already turned, in one copy (not three: indexing, turning and
    laying out each copy). Any other
    ``t`` is indexed, turned and made contiguous; a rectangular grid takes ``k`` 0
    only. ``idx`` [B] int64; ``cells``, :func:`symmetry_cells` of S on the tensors'
    device (made here if not given).
    """
    if not 0 <= k < N_SYMMETRIES:
        raise ValueError(f'symmetry must lie in [0, {N_SYMMETRIES}), got {k}')
    grids = {tuple(t.shape[-2:]) for t in tensors}
    if len(grids) != 1:
        raise ValueError(f'the tensors must share one grid, got {sorted(grids)}')
    rows_of, size = grids.pop()
    if rows_of != size:
        if k:
            raise ValueError(f'a {(rows_of, size)} grid has no symmetry {k}')
        return [t[idx].contiguous() for t in tensors]
    if cells is None:
        cells = symmetry_cells(size).to(idx.device)
    flat = (idx[:, None] * (size * size) + cells[k]).reshape(-1)
    out = []
    for t in tensors:
        if t.dim() == 3 and t.is_contiguous():
            out.append(t.view(-1).index_select(0, flat).view(len(idx), size, size))
        elif t.dim() == 4 and t.is_contiguous(memory_format=torch.channels_last):
            rows = t.permute(0, 2, 3, 1).reshape(-1, t.shape[1])
            out.append(rows.index_select(0, flat).view(len(idx), size, size, -1)
                       .permute(0, 3, 1, 2))
        else:
            out.append(grid_symmetry(t[idx], k).contiguous())
    return out
