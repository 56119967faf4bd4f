"""Build a whole data set: scenes, true costs and demonstrations, deterministic per seed."""

from dataclasses import asdict, replace

import numpy as np

from .dataset import Dataset
from .demonstrations import demonstrate, DemoParams
from .scenes import make_scene, SceneParams
from ..planning import plan_many


def generate_dataset(kind: str, n_scenes: int, seed: int, scene_params: SceneParams = None,
                     demo_params: DemoParams = None, progress=None,
                     planner=plan_many) -> Dataset:
    """
    Generate ``n_scenes`` scenes of type ``kind`` with their demonstrations.

    Scene k is drawn from its own stream (:func:`scene_streams`), so the
    same seed gives the same data whatever else changes. ``progress``, if given,
    is called as ``progress(stage, n)`` with stage ``'scenes'`` or ``'plans'``.
    The returned ``params`` record everything, including how many demonstration
    pairs had no path and were redrawn. ``planner`` plans the demonstrations
    (default :func:`~deep_learch_ros.planning.plan_many`; a
    :class:`~deep_learch_ros.planning.ray_planner.RayPlanner` gives the same data).
    """
    scene_params = scene_params or SceneParams()
    demo_params = demo_params or DemoParams()
    if n_scenes < 1:
        raise ValueError(f'n_scenes must be at least 1, got {n_scenes}')
    if scene_params.size < 4:
        raise ValueError(f'size must be at least 4 cells, got {scene_params.size}')
    scenes = []
    demo_rngs = []
    for k in range(n_scenes):
        scene_rng, demo_rng = scene_streams(seed, k)
        scenes.append(make_scene(kind, scene_rng, scene_params))
        demo_rngs.append(demo_rng)
        if progress is not None:
            progress('scenes', 1)
    true_cost = np.stack([s.true_cost for s in scenes])
    demos = demonstrate(true_cost, demo_rngs, demo_params,
                        progress=None if progress is None else lambda n: progress('plans', n),
                        planner=planner)
    params = {'kind': kind, 'seed': int(seed), 'n_scenes': int(n_scenes),
              'scene': _jsonable(asdict(scene_params)), 'demos': asdict(demo_params),
              'redrawn_pairs': int(demos.redrawn), 'missing_demos': int(demos.missing)}
    return Dataset(occupancy=np.stack([s.occupancy for s in scenes]), true_cost=true_cost,
                   scene_ids=np.arange(n_scenes, dtype=np.int64),
                   scene_meta=np.stack([s.meta for s in scenes]),
                   demo_points=demos.points, demo_offsets=demos.offsets,
                   demo_scene=demos.scene, demo_cost=demos.cost, params=params)


def scene_streams(seed: int, k: int):
    """
    Return the (scene, demonstrations) random generators of scene k of ``seed``.

    The same as the k-th child of ``SeedSequence(seed).spawn``, found directly.
    """
    scene_seed, demo_seed = np.random.SeedSequence(seed, spawn_key=(k,)).spawn(2)
    return np.random.default_rng(scene_seed), np.random.default_rng(demo_seed)


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_jsonable(v) for v in value]
    return value


def params_with(size: int, **overrides) -> SceneParams:
    """Return the default :class:`SceneParams` for grids of ``size``, with overrides."""
    return replace(SceneParams(size=size), **overrides)
