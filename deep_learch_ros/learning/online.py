"""
Online Deep-LEARCH: a growing stream of scenes and demonstrations, trained on as it grows.

Nothing here knows ROS: the learner node's training process decodes the messages
it gets into :class:`SceneRecord` scenes and polylines in metres, and hands them to
an :class:`OnlineLearch`. Scenes are held out for validation by a hash of their
stamp (:func:`stable_split`), so a scene stays on its side as the stream grows;
one LEARCH iteration runs on whatever the stream holds at the time.

The answers of :meth:`OnlineLearch.step` and :meth:`OnlineLearch.save` are small
dataclasses (:class:`Trained`, :class:`Waiting`, :class:`Saved`, :class:`NotSaved`)
that the training process sends back to the node as they are.
"""

from dataclasses import dataclass, field
from functools import cached_property
import os
import time

import numpy as np

from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .trainer import LearchTrainer, TrainConfig
from ..planning import path_cost, plan_many
from ..worlds.dataset import stream_dataset
from ..worlds.occupancy import OCCUPIED


@dataclass
class SceneRecord:
    """What the trainer needs of a scene: its occupancy and the geometry of its grid."""

    key: int                   # the scene's stamp (OccupancyGrid info.map_load_time) in ns
    values: np.ndarray         # int8 [H, W] occupancy
    resolution: float          # metres per cell
    origin: tuple              # (x, y) of the grid's corner in metres
    frame_id: str

    @cached_property
    def obstacle_cost(self) -> np.ndarray:
        """Return [H, W]: inf on occupied cells, 1 elsewhere (computed once per scene)."""
        return np.where(self.values == OCCUPIED, np.inf, 1.0)


#: Why a demonstration is refused, each counted as ``refused_<why>``.
REFUSALS = ('unreadable', 'too_short', 'not_finite', 'off_map', 'frame', 'obstacle')


def polyline_in_grid(points: np.ndarray, frame_id: str, scene: SceneRecord):
    """
    Return (polyline [n, 2] in grid cells, None), or (None, why it is refused).

    ``points`` [n, 2] are the demonstration's (x, y) in metres in ``frame_id``
    (empty: the scene's frame). Refused (:data:`REFUSALS`): a frame other than the
    scene's, fewer than two points, a NaN or inf coordinate, a point off the map,
    or a path through an occupied cell of the scene (an expert does not drive
    through what it sees; its cost there would be infinite). Running along an
    obstacle's edge is kept.
    """
    if frame_id not in ('', scene.frame_id):
        return None, 'frame'
    if len(points) < 2:
        return None, 'too_short'
    grid = (np.asarray(points, dtype=np.float64)
            - np.asarray(scene.origin, dtype=np.float64)) / scene.resolution
    # Metres and back move a vertex on a cell edge by an ulp, maybe into an obstacle
    # beside the edge: snap what is that close to a grid line back onto it.
    nearest = np.round(grid)
    grid = np.where(np.abs(grid - nearest) < 1e-6, nearest, grid)
    if not np.isfinite(grid).all():
        return None, 'not_finite'
    h, w = scene.values.shape
    if (grid < 0).any() or (grid[:, 0] > w).any() or (grid[:, 1] > h).any():
        return None, 'off_map'
    if not np.isfinite(path_cost(scene.obstacle_cost, grid)):
        return None, 'obstacle'
    return grid, None


def stable_split(scene_keys, fraction: float):
    """Return (train rows, validation rows): a scene is held out by a hash of its stamp."""
    keys = np.asarray(scene_keys, dtype=np.uint64)
    score = ((keys * np.uint64(2654435761)) % np.uint64(1 << 32)) / float(1 << 32)
    val = np.flatnonzero(score < fraction)
    train = np.flatnonzero(score >= fraction)
    # Two scenes or more: neither side empty, or the learner would never train (or
    # never validate) on a few scenes whose stamps all hash to one side.
    if len(val) == 0 and len(train) > 1:
        val, train = train[:1], train[1:]
    elif len(train) == 0 and len(val) > 1:
        train, val = val[:1], val[1:]
    return train, val


@dataclass
class Trained:
    """One iteration done: its history row, the network's weights (numpy), a note."""

    row: dict
    weights: dict
    note: str = ''             # what became of the checkpoint file on the first iteration


@dataclass
class Waiting:
    """No iteration: why not."""

    reason: str


@dataclass
class Saved:
    """The checkpoint is written."""

    path: str
    iteration: int


@dataclass
class NotSaved:
    """The checkpoint is not written: why not."""

    reason: str


@dataclass
class OnlineLearch:
    """
    The stream's scenes and demonstrations, and the LEARCH run on them.

    ``checkpoint`` (may be empty) is resumed from on the first iteration if it fits
    the network; one that does not is moved aside to ``<checkpoint>.refused``.
    ``counts``: demonstrations kept, and refused by :data:`REFUSALS`.
    """

    config: TrainConfig
    device: str = 'cpu'
    checkpoint: str = ''
    compile_projection: bool = False    # torch.compile the projection (see LearchTrainer)
    ray_address: str = ''       # plan on this Ray cluster (see ray_planner.connect); '': here
    scenes: dict = field(default_factory=dict)      # key -> SceneRecord
    demos: dict = field(default_factory=dict)       # key -> list of [n, 2] polylines
    trainer: LearchTrainer = None
    counts: dict = field(default_factory=lambda: {
        'demonstrations': 0, 'dropped_bad': 0, **{f'refused_{w}': 0 for w in REFUSALS}})

    def add_scene(self, scene: SceneRecord) -> None:
        """Take in a scene (its demonstrations may follow)."""
        self.scenes[scene.key] = scene
        self.demos.setdefault(scene.key, [])

    def add_demo(self, key: int, points, frame_id: str = '', refused: str = None) -> None:
        """
        Take in a demonstration of scene ``key``: [n, 2] points in metres, or refused.

        ``refused`` (one of :data:`REFUSALS`) counts a demonstration the caller could
        not read. One for a scene no longer kept is ignored (counted where it was
        dropped).
        """
        scene = self.scenes.get(key)
        if scene is None:
            return
        grid, why = (None, refused) if refused else polyline_in_grid(points, frame_id, scene)
        if grid is None:
            self.counts['dropped_bad'] += 1
            self.counts[f'refused_{why}'] += 1
            return
        self.demos[key].append(grid)
        self.counts['demonstrations'] += 1

    def drop_scene(self, key: int) -> None:
        """Forget a scene and its demonstrations."""
        self.scenes.pop(key, None)
        self.counts['demonstrations'] -= len(self.demos.pop(key, []))

    def set_config(self, config: TrainConfig) -> None:
        """Train with ``config`` from the next iteration on (the network stays)."""
        self.config = config
        if self.trainer is not None:
            self.trainer.set_config(config)

    def dataset(self):
        """Return (Dataset of the scenes with demonstrations, their keys), or (None, [])."""
        keys = sorted(k for k, d in self.demos.items() if d)
        if not keys:
            return None, []
        return stream_dataset(np.stack([self.scenes[k].values for k in keys]),
                              [self.demos[k] for k in keys], keys), keys

    @cached_property
    def planner(self):
        """Return what plans: plan_many, or a RayPlanner on ``ray_address`` (made once)."""
        if not self.ray_address:
            return plan_many
        from ..planning.ray_planner import RayPlanner
        return RayPlanner(self.ray_address)

    def _new_trainer(self, data, split) -> str:
        """Make the trainer, resuming from the checkpoint file if it fits; returns a note."""
        trainer = LearchTrainer(data, self.config, self.device, split=split,
                                compile_projection=self.compile_projection,
                                planner=self.planner)
        note = ''
        if self.checkpoint and os.path.exists(self.checkpoint):
            try:
                trainer.load_state(load_checkpoint(self.checkpoint), same_run=False)
                note = f'resumed from {self.checkpoint} at iteration {trainer.iteration}'
            except CheckpointError as exc:
                # Keep the refused file (nothing is lost) and learn from scratch.
                aside = self.checkpoint + '.refused'
                os.replace(self.checkpoint, aside)
                note = f'checkpoint refused ({exc}); moved to {aside}, training from scratch'
        self.trainer = trainer
        return note

    def step(self, min_scenes: int):
        """Run one iteration if ``min_scenes`` scenes have demonstrations: Trained or Waiting."""
        data, keys = self.dataset()
        have = 0 if data is None else data.n_scenes
        if have < min_scenes:
            return Waiting(f'waiting for scenes ({have} of {min_scenes} with demonstrations)')
        split = stable_split(keys, self.config.validation_fraction)
        note = ''
        try:
            if self.trainer is None:
                note = self._new_trainer(data, split)
            else:
                self.trainer.set_data(data, split)
            row = self.trainer.step()
        except ValueError as exc:
            return Waiting(f'cannot train: {exc}')
        # The wall clock, not the monotonic one: a subscriber in another process compares.
        row = dict(row, n_scenes=int(data.n_scenes), n_demos=int(data.n_demos),
                   finished_unix=time.time())
        result = self.trainer.result_network()
        weights = {k: v.detach().cpu().numpy() for k, v in result.state_dict().items()}
        return Trained(row, weights, note)

    def save(self, path: str):
        """Write the checkpoint (atomically): Saved or NotSaved."""
        if not path or self.trainer is None:
            return NotSaved('nothing to save (no checkpoint path or no training yet)')
        save_checkpoint(self.trainer.state(), path)
        return Saved(path, int(self.trainer.iteration))
