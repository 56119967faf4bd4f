"""Problems the planning tests share: random maps, free corners, walled maps, recorded maps."""

from pathlib import Path

from deep_learch_ros.planning.geometry import pad_cost
from deep_learch_ros.planning.search import search_values
from grid_checks import closed_corners
import numpy as np


def random_map(rng, h, w, obstacle_fraction=0.2, low=1.0, high=10.0):
    """Return costs uniform in [low, high] with a fraction of obstacle (inf) cells."""
    cost = rng.uniform(low, high, (h, w))
    cost[rng.uniform(size=(h, w)) < obstacle_fraction] = np.inf
    return cost


def free_nodes(cost):
    """Return corner nodes (x, y) that touch a free cell and are not closed between walls."""
    h, w = cost.shape
    padded = np.full((h + 2, w + 2), np.inf)
    padded[1:-1, 1:-1] = cost
    free = np.isfinite(padded[:-1, :-1]) | np.isfinite(padded[1:, :-1]) \
        | np.isfinite(padded[:-1, 1:]) | np.isfinite(padded[1:, 1:])
    ys, xs = np.nonzero(free & ~closed_corners(cost))
    return np.stack([xs, ys], axis=1).astype(float)


def assert_avoids_obstacles(cost, path, samples=50):
    """Sample every segment: no sample strictly inside an obstacle cell."""
    for p, q in zip(path[:-1], path[1:]):
        for t in (np.arange(samples) + 0.5) / samples:
            x, y = p + t * (q - p)
            if abs(x - round(x)) < 1e-7 or abs(y - round(y)) < 1e-7:
                continue            # on a grid line: bordering an obstacle is allowed
            assert np.isfinite(cost[int(y), int(x)]), f'path enters obstacle cell at {x}, {y}'


def recorded_case(name):
    """Return (cost, start, goal, padded cost, the full search's values) of test/data/NAME."""
    case = np.load(Path(__file__).parent / 'data' / name)
    padded = pad_cost(case['cost'])
    values = search_values(padded, *case['goal'])
    return case['cost'], case['start'], case['goal'], padded, values


def walled_problems(rng, n_maps, per_map, max_size, wall_share):
    """
    Yield (n, padded cost, start, goal): random 1..9 n x n maps with walls, random ends.

    ``n`` in [6, ``max_size``), up to ``wall_share`` of the cells walls; a start on
    a node three times in ten.
    """
    for _ in range(n_maps):
        n = int(rng.integers(6, max_size))
        cost = rng.uniform(1, 9, (n, n))
        cost[rng.random((n, n)) < rng.uniform(0, wall_share)] = np.inf
        padded = pad_cost(cost)
        for _ in range(per_map):
            start, goal = rng.uniform(0, n, 2), rng.uniform(0, n, 2)
            if rng.random() < 0.3:
                start = np.floor(start)
            yield n, padded, start, goal
