"""Expert demonstrations: Field D* paths on the true cost between random free points."""

from dataclasses import dataclass

import numpy as np

from ..planning import plan_many
from ..planning.results import OK


@dataclass(frozen=True)
class DemoParams:
    """Demonstration parameters."""

    per_scene: int = 20
    #: Start and goal at least this far apart, as a fraction of the grid size.
    min_distance: float = 0.25
    #: Rounds of redrawing the pairs that had no path, before giving up on them.
    max_redraws: int = 20


@dataclass(frozen=True)
class Demonstrations:
    """
    Demonstrated paths, flat: path d is ``points[offsets[d]:offsets[d + 1]]``.

    ``scene`` [D] the scene index of each path, ``cost`` [D] its exact true
    cost; ``redrawn`` how many pairs had no path and were drawn again,
    ``missing`` how many could not be replaced within the redraw bound.
    """

    points: np.ndarray
    offsets: np.ndarray
    scene: np.ndarray
    cost: np.ndarray
    redrawn: int
    missing: int


def draw_pairs(rng: np.random.Generator, free: np.ndarray, n: int, min_distance: float,
               tries: int = 200) -> np.ndarray:
    """
    Draw ``n`` (start, goal) pairs [n, 2, 2] of points inside free cells.

    ``free`` bool [H, W]. A goal closer than ``min_distance`` to its start is
    drawn again (``tries`` times; a pair that never fits is NaN).
    """
    rows, cols = np.nonzero(free)
    pairs = np.full((n, 2, 2), np.nan)
    if len(rows) == 0:
        return pairs
    for k in range(n):
        a = rng.integers(len(rows))
        start = (cols[a] + rng.uniform(), rows[a] + rng.uniform())
        for _ in range(tries):
            b = rng.integers(len(rows))
            goal = (cols[b] + rng.uniform(), rows[b] + rng.uniform())
            if np.hypot(goal[0] - start[0], goal[1] - start[1]) >= min_distance:
                pairs[k] = (start, goal)
                break
    return pairs


def demonstrate(true_costs: np.ndarray, rngs, params: DemoParams, progress=None,
                planner=plan_many) -> Demonstrations:
    """
    Plan ``params.per_scene`` demonstrations on each true cost map [N, H, W].

    ``rngs`` is one random generator per scene. All scenes' plans run in one
    batch across all cores; the pairs with no path are drawn again and
    re-planned, ``params.max_redraws`` rounds at most. ``progress`` (optional)
    is called with the number of plans finished, as they finish. ``planner``:
    :func:`plan_many` or one of its signature (a Ray planner).
    """
    n_scenes, h, w = true_costs.shape
    costs = true_costs.astype(np.float64)
    free = np.isfinite(costs)
    min_distance = params.min_distance * min(h, w)
    pairs = np.stack([draw_pairs(rngs[s], free[s], params.per_scene, min_distance)
                      for s in range(n_scenes)])           # [N, per_scene, 2, 2]
    paths = [[None] * params.per_scene for _ in range(n_scenes)]
    path_costs = np.full((n_scenes, params.per_scene), np.inf)
    todo = [(s, k) for s in range(n_scenes) for k in range(params.per_scene)
            if np.isfinite(pairs[s, k]).all()]
    redrawn = 0
    for round_ in range(params.max_redraws + 1):
        if not todo:
            break
        index, slot = (np.array(v) for v in zip(*todo))
        batch = planner(costs, pairs[index, slot, 0], pairs[index, slot, 1],
                        map_index=index, progress=progress)
        failed = []
        for b, (s, k) in enumerate(todo):
            if batch.status[b] == OK:
                paths[s][k] = batch.path(b)
                path_costs[s, k] = batch.costs[b]
            else:
                failed.append((s, k))
        if round_ == params.max_redraws:
            break
        redrawn += len(failed)
        for s, k in failed:
            pairs[s, k] = draw_pairs(rngs[s], free[s], 1, min_distance)[0]
        todo = [(s, k) for s, k in failed if np.isfinite(pairs[s, k]).all()]
    kept = [(s, k) for s in range(n_scenes) for k in range(params.per_scene)
            if paths[s][k] is not None]
    lengths = np.array([len(paths[s][k]) for s, k in kept], dtype=np.int64)
    offsets = np.zeros(len(kept) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    points = np.concatenate([paths[s][k] for s, k in kept]) if kept else np.empty((0, 2))
    return Demonstrations(points=points, offsets=offsets,
                          scene=np.array([s for s, _ in kept], dtype=np.int64),
                          cost=np.array([path_costs[s, k] for s, k in kept]),
                          redrawn=redrawn, missing=n_scenes * params.per_scene - len(kept))
