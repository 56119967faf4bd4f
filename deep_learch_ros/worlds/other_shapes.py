"""
Fully observable maps of shapes the synthetic scenes never have, kept out of training.

Three families, to test whether a cost learned on circles and rectangles carries
over: ``corridors`` (parallel walls two cells thick, each with a gap),
``maze`` (a random spanning-tree maze of one-cell walls, so every turn of it is a
staircase-free corner and every passage one to three cells wide) and ``clutter``
(many small square obstacles). Each map gets the same true cost as the synthetic
scenes (:func:`.true_cost.chomp_cost`) and Field D* demonstrations on it.
"""

import numpy as np

from .dataset import Dataset
from .demonstrations import demonstrate, DemoParams
from .generate import scene_streams
from .occupancy import FREE, OCCUPIED
from .true_cost import chomp_cost, CostParams

FAMILIES = ('corridors', 'maze', 'clutter')


def corridors(rng: np.random.Generator, size: int) -> np.ndarray:
    """Return obstacles [size, size]: 2 to 4 horizontal or vertical walls, each with a gap."""
    mask = np.zeros((size, size), dtype=bool)
    n = int(rng.integers(2, 5))
    rows = np.linspace(0, size, n + 2)[1:-1].astype(int)
    for r in rows:
        gap = int(rng.integers(2, size - 6))
        width = int(rng.integers(3, 6))
        mask[r:r + 2, :] = True
        mask[r:r + 2, gap:gap + width] = False
    return mask.T.copy() if rng.uniform() < 0.5 else mask


def maze(rng: np.random.Generator, size: int, passage: int = 3) -> np.ndarray:
    """
    Return obstacles [size, size]: a random spanning-tree maze with one-cell walls.

    Rooms of ``passage`` cells on a lattice of pitch ``passage + 1``, joined by a
    randomised depth-first search; the walls between joined rooms are opened.
    """
    pitch = passage + 1
    n = (size - 1) // pitch
    mask = np.ones((size, size), dtype=bool)
    for i in range(n):
        for j in range(n):
            r, c = 1 + i * pitch, 1 + j * pitch
            mask[r:r + passage, c:c + passage] = False
    seen = np.zeros((n, n), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    while stack:
        i, j = stack[-1]
        options = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                   if 0 <= i + di < n and 0 <= j + dj < n and not seen[i + di, j + dj]]
        if not options:
            stack.pop()
            continue
        a, b = options[rng.integers(len(options))]
        seen[a, b] = True
        # Open the wall between room (i, j) and room (a, b).
        r0, c0 = 1 + min(i, a) * pitch, 1 + min(j, b) * pitch
        if a != i:
            mask[r0 + passage, c0:c0 + passage] = False
        else:
            mask[r0:r0 + passage, c0 + passage] = False
        stack.append((a, b))
    return mask


def clutter(rng: np.random.Generator, size: int) -> np.ndarray:
    """Return obstacles [size, size]: 15 to 30 squares of side 1 or 2 at random."""
    mask = np.zeros((size, size), dtype=bool)
    for _ in range(int(rng.integers(15, 31))):
        side = int(rng.integers(1, 3))
        r, c = rng.integers(0, size - side + 1, 2)
        mask[r:r + side, c:c + side] = True
    return mask


_MAKERS = {'corridors': corridors, 'maze': maze, 'clutter': clutter}


def other_shapes_dataset(family: str, n_scenes: int, seed: int, size: int = 32,
                         demo_params: DemoParams = None) -> Dataset:
    """Return a fully observable data set of ``n_scenes`` maps of ``family`` (:data:`FAMILIES`)."""
    if family not in _MAKERS:
        raise ValueError(f'unknown family {family!r}; expected one of {", ".join(FAMILIES)}')
    demo_params = demo_params or DemoParams()
    masks, rngs = [], []
    for k in range(n_scenes):
        scene_rng, demo_rng = scene_streams(seed, k)
        masks.append(_MAKERS[family](scene_rng, size))
        rngs.append(demo_rng)
    obstacles = np.stack(masks)
    true_cost = np.stack([chomp_cost(m, CostParams()) for m in obstacles]).astype(np.float32)
    demos = demonstrate(true_cost, rngs, demo_params)
    params = {'kind': 'fully_observable', 'family': family, 'seed': int(seed),
              'n_scenes': int(n_scenes), 'scene': {'size': size}}
    return Dataset(occupancy=np.where(obstacles, OCCUPIED, FREE).astype(np.int8),
                   true_cost=true_cost, scene_ids=np.arange(n_scenes, dtype=np.int64),
                   scene_meta=np.zeros((n_scenes, 3)), demo_points=demos.points,
                   demo_offsets=demos.offsets, demo_scene=demos.scene, demo_cost=demos.cost,
                   params=params)
