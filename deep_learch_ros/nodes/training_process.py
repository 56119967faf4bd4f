"""
The learner's training process: Deep-LEARCH in a process of its own.

Training in a thread of the node held the GIL between torch and numba calls, and the
node's callbacks got a few dozen demonstrations a second in. Here the node keeps only
the ROS side (it stores the serialized demonstrations it receives) and this process
decodes them, trains and answers with the network's weights.

Protocol over a ``multiprocessing`` pipe, one answer per request, in order:

- ``('step', scenes, demos, dropped, min_scenes)``: add ``scenes`` (a list of
  :class:`SceneRecord`) and ``demos`` (``(scene key, serialized nav_msgs/Path)``
  pairs), forget the scene keys in ``dropped``, then run one LEARCH iteration if
  ``min_scenes`` scenes have demonstrations. Answer ``{'kind': 'row', 'row',
  'weights', 'counts', 'note'}`` (``weights``: the network's state as numpy arrays;
  ``note``: what became of the checkpoint on the first iteration), or ``{'kind':
  'waiting', 'reason', 'counts'}``.
- ``('save', path)``: write the checkpoint (atomically). Answer ``{'kind': 'saved',
  'path', 'iteration'}`` or ``{'kind': 'not_saved', 'reason'}``.
- ``('stop',)``: answer ``{'kind': 'stopped'}`` and exit.

With a checkpoint path, the checkpoint is written after every iteration. The first
iteration resumes from the checkpoint file if it fits these settings; one that does
not is moved aside to ``<checkpoint>.refused`` (kept, not overwritten).

It ignores SIGINT and SIGTERM (a Ctrl-C reaches the whole process group; the node
decides when it stops, so that it checkpoints first) and exits on its own when the
node's end of the pipe closes, or within half a second of the node's death (SIGKILL
included), even in the middle of an iteration: an orphan would train on for nothing.
"""

from dataclasses import asdict, dataclass
from functools import cached_property
import os
import signal
import threading
import time

import numpy as np


@dataclass
class SceneRecord:
    """What the trainer needs of a scene: its occupancy and the geometry of its grid."""

    key: int                   # info.map_load_time in ns
    values: np.ndarray         # int8 [H, W] occupancy
    resolution: float
    origin: tuple              # (x, y) of the grid's corner in metres
    frame_id: str

    @cached_property
    def obstacle_cost(self) -> np.ndarray:
        """Return [H, W]: inf on occupied cells, 1 elsewhere (computed once per scene)."""
        from ..worlds.occupancy import OCCUPIED
        return np.where(self.values == OCCUPIED, np.inf, 1.0)


#: Why a demonstration is refused, each counted as ``refused_<why>``.
REFUSALS = ('unreadable', 'too_short', 'not_finite', 'off_map', 'frame', 'obstacle')


def decode_demonstration(data: bytes, scene: SceneRecord):
    """
    Return (polyline [n, 2] in grid coordinates, None), or (None, why it is refused).

    Refused (:data:`REFUSALS`): bytes that are not a nav_msgs/Path, fewer than two
    poses, a NaN or inf coordinate, a pose off the map, a frame other than the
    scene's, or a path through an occupied cell of the scene (an expert does not
    drive through what it sees; its cost there would be infinite). Running along an
    obstacle's edge is kept.
    """
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message
    from .conversions import path_points
    from ..planning import path_cost
    try:
        msg = deserialize_message(data, Path)
    except Exception:             # whatever the bytes: refused, counted by the caller
        return None, 'unreadable'
    if msg.header.frame_id not in ('', scene.frame_id):
        return None, 'frame'
    if len(msg.poses) < 2:
        return None, 'too_short'
    grid = (path_points(msg) - np.asarray(scene.origin, dtype=np.float64)) / scene.resolution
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


class TrainingState:
    """The trainer's copy of the data (decoded) and the LEARCH run on it."""

    def __init__(self, config, device: str, validation_fraction: float, checkpoint: str):
        self.config = config
        self.device = device
        self.validation_fraction = validation_fraction
        self.checkpoint = checkpoint
        self.scenes = {}           # key -> SceneRecord
        self.demos = {}            # key -> list of [n, 2] polylines
        self.trainer = None
        self.counts = {'demonstrations': 0, 'dropped_bad': 0,
                       **{f'refused_{why}': 0 for why in REFUSALS}}

    def add(self, scenes, demos, dropped) -> None:
        """Take in new scenes and demonstrations; forget dropped scenes."""
        for scene in scenes:
            self.scenes[scene.key] = scene
            self.demos.setdefault(scene.key, [])
        for key, data in demos:
            scene = self.scenes.get(key)
            if scene is None:          # its scene was dropped meanwhile (counted there)
                continue
            grid, why = decode_demonstration(data, scene)
            if grid is None:
                self.counts['dropped_bad'] += 1
                self.counts[f'refused_{why}'] += 1
                continue
            self.demos[key].append(grid)
            self.counts['demonstrations'] += 1
        for key in dropped:
            self.scenes.pop(key, None)
            self.counts['demonstrations'] -= len(self.demos.pop(key, []))

    def dataset(self):
        """Return (Dataset of the scenes with demonstrations, their keys), or (None, [])."""
        from ..worlds.dataset import Dataset
        keys = sorted(k for k, d in self.demos.items() if d)
        if not keys:
            return None, []
        paths, scene_of = [], []
        for row, k in enumerate(keys):
            paths += self.demos[k]
            scene_of += [row] * len(self.demos[k])
        offsets = np.zeros(len(paths) + 1, dtype=np.int64)
        np.cumsum([len(p) for p in paths], out=offsets[1:])
        occupancy = np.stack([self.scenes[k].values for k in keys])
        data = Dataset(occupancy, None, np.array(keys, dtype=np.int64),
                       np.zeros((len(keys), 3)), np.concatenate(paths), offsets,
                       np.array(scene_of, dtype=np.int64), None,
                       {'kind': 'fully_observable', 'stream': True, 'seed': 0})
        return data, keys

    def _new_trainer(self, data, split):
        """Make the trainer, resuming from the checkpoint file if it fits; returns a note."""
        from ..learning.checkpoint import CheckpointError, load_checkpoint
        from ..learning.trainer import LearchTrainer
        trainer = LearchTrainer(data, self.config, self.device, split=split)
        note = None
        if self.checkpoint and os.path.exists(self.checkpoint):
            try:
                trainer.load_state(load_checkpoint(self.checkpoint))
                note = f'resumed from {self.checkpoint} at iteration {trainer.iteration}'
            except CheckpointError as exc:
                # Keep the refused file (nothing is lost) and learn from scratch.
                aside = self.checkpoint + '.refused'
                os.replace(self.checkpoint, aside)
                note = f'checkpoint refused ({exc}); moved to {aside}, training from scratch'
        self.trainer = trainer
        return note

    def step(self, min_scenes: int) -> dict:
        """Run one iteration if there is enough data; return the answer."""
        data, keys = self.dataset()
        have = 0 if data is None else data.n_scenes
        if have < min_scenes:
            return {'kind': 'waiting', 'counts': dict(self.counts),
                    'reason': f'waiting for scenes ({have} of {min_scenes} with '
                              f'demonstrations)'}
        split = stable_split(keys, self.validation_fraction)
        note = None
        try:
            if self.trainer is None:
                note = self._new_trainer(data, split)
            else:
                self.trainer.set_data(data, split)
            row = self.trainer.step()
        except ValueError as exc:
            return {'kind': 'waiting', 'counts': dict(self.counts),
                    'reason': f'cannot train: {exc}'}
        # The wall clock, not the monotonic one: a subscriber in another process compares.
        row = dict(row, n_scenes=int(data.n_scenes), n_demos=int(data.n_demos),
                   finished_unix=time.time())
        weights = {k: v.detach().cpu().numpy() for k, v in self.trainer.net.state_dict().items()}
        return {'kind': 'row', 'row': row, 'weights': weights, 'counts': dict(self.counts),
                'note': note}

    def save(self, path: str) -> dict:
        """Write the checkpoint (atomically); return the answer."""
        from ..learning.checkpoint import save_checkpoint
        if not path or self.trainer is None:
            return {'kind': 'not_saved',
                    'reason': 'nothing to save (no checkpoint path or no training yet)'}
        state = self.trainer.state()
        state['config'] = asdict(self.config)
        save_checkpoint(state, path)
        return {'kind': 'saved', 'path': path, 'iteration': int(self.trainer.iteration)}


def stable_split(scene_keys, fraction: float):
    """Return (train rows, validation rows): a scene is held out by a hash of its stamp."""
    keys = np.asarray(scene_keys, dtype=np.uint64)
    score = ((keys * np.uint64(2654435761)) % np.uint64(1 << 32)) / float(1 << 32)
    val = np.flatnonzero(score < fraction)
    train = np.flatnonzero(score >= fraction)
    if len(val) == 0 and len(train) > 1:
        val, train = train[:1], train[1:]
    return train, val


def exit_with_parent(poll_s: float = 0.5) -> threading.Thread:
    """Start a thread that ends this process once its parent is gone (re-parented)."""
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(0)         # the checkpoint on disk is the last finished iteration's
    thread = threading.Thread(target=watch, name='exit_with_parent', daemon=True)
    thread.start()
    return thread


def trainer_main(conn, config_dict: dict, device: str, checkpoint: str, threads: int) -> None:
    """Serve the protocol of this module on ``conn`` until 'stop' or the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    exit_with_parent()
    import torch
    from ..learning.trainer import TrainConfig
    if threads > 0:
        torch.set_num_threads(threads)
    config = TrainConfig.from_dict(config_dict)
    state = TrainingState(config, device, config.validation_fraction, checkpoint)
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return                       # the node is gone
        if request[0] == 'step':
            _, scenes, demos, dropped, min_scenes = request
            state.add(scenes, demos, dropped)
            answer = state.step(min_scenes)
            if answer['kind'] == 'row' and checkpoint:
                # After every iteration: a kill loses at most the one in progress.
                state.save(checkpoint)
        elif request[0] == 'save':
            answer = state.save(request[1])
        elif request[0] == 'stop':
            conn.send({'kind': 'stopped'})
            return
        else:
            answer = {'kind': 'error', 'reason': f'unknown request {request[0]!r}'}
        try:
            conn.send(answer)
        except (BrokenPipeError, OSError):
            return
