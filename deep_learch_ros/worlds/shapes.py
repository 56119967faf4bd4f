"""Random obstacle shapes rasterised onto a grid (a cell is covered if its centre is)."""

import numpy as np


def cell_centres(size: int):
    """Return (x, y) [size, size] of the cell centres, x = column, y = row."""
    rows, cols = np.mgrid[0:size, 0:size]
    return cols + 0.5, rows + 0.5


def disk(size: int, cx: float, cy: float, radius: float) -> np.ndarray:
    """Return a bool mask [size, size] of the cells whose centre lies within ``radius``."""
    x, y = cell_centres(size)
    return np.hypot(x - cx, y - cy) <= radius


def rectangle(size: int, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Return a bool mask [size, size] of the cells whose centre lies in the box."""
    x, y = cell_centres(size)
    return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)


def random_obstacles(rng: np.random.Generator, size: int, circles=(1, 3),
                     radius=(0.05, 0.3), rectangles=(0, 2), side=(0.1, 0.3)):
    """
    Draw the authors' random circles plus axis-aligned rectangles.

    ``circles`` and ``rectangles`` are inclusive count ranges; ``radius`` and
    ``side`` are fractions of the grid size. Returns (mask [size, size] bool,
    shapes: a list of ('circle', cx, cy, r) and ('rectangle', x0, y0, x1, y1)).
    """
    mask = np.zeros((size, size), dtype=bool)
    shapes = []
    for _ in range(rng.integers(circles[0], circles[1] + 1)):
        cx, cy = rng.uniform(0, size, 2)
        r = rng.uniform(*radius) * size
        mask |= disk(size, cx, cy, r)
        shapes.append(('circle', cx, cy, r))
    for _ in range(rng.integers(rectangles[0], rectangles[1] + 1)):
        w, h = rng.uniform(*side, 2) * size
        x0 = rng.uniform(0, size - w)
        y0 = rng.uniform(0, size - h)
        mask |= rectangle(size, x0, y0, x0 + w, y0 + h)
        shapes.append(('rectangle', x0, y0, x0 + w, y0 + h))
    return mask, shapes
