"""
The ``learner`` node: Deep-LEARCH on the scenes and demonstrations it receives.

Subscribes to ``occupancy`` (the scenes) and ``demonstrations`` (nav_msgs/Path, each
stamped with its scene's ``map_load_time``). A demonstration is paired strictly by that
stamp: one for a scene not (yet) received waits in a bounded buffer for
``pending_timeout`` seconds, then is dropped and counted. Training runs in a worker
thread, so callbacks are never blocked by it: once ``min_scenes`` scenes have
demonstrations, each LEARCH iteration trains on everything received so far (a stable
split by scene stamp keeps ``validation_fraction`` of the scenes held out) and then
publishes ``learned_costmap`` for the newest scene (same geometry as its occupancy, the
shared cost mapping of :mod:`.conversions`) and a ``/diagnostics`` status; a scene that
arrives later gets its learned cost map at once, from the last iteration's network (a
copy, so publishing never waits for training). ``~/save``
writes a checkpoint; the node also checkpoints on shutdown and resumes from the
checkpoint (and the scenes and demonstrations saved with it) when started again.
"""

import copy
from dataclasses import asdict, fields
import os
import struct
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid, Path
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_srvs.srv import Trigger

from .conversions import (cost_to_values, grid_values, GridMessageError, make_grid,
                          metres_to_grid, path_points, stamp_key)
from .qos import DEMONSTRATIONS, EVERY_SCENE, LATCHED
from .spin import run_node
from ..learning.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from ..learning.trainer import LearchTrainer, predict_costs, TrainConfig
from ..worlds.dataset import Dataset

_TRAIN_DEFAULTS = TrainConfig(width=16)


def stable_split(scene_keys, fraction: float):
    """Return (train rows, validation rows): a scene is held out by a hash of its stamp."""
    keys = np.asarray(scene_keys, dtype=np.uint64)
    score = ((keys * np.uint64(2654435761)) % np.uint64(1 << 32)) / float(1 << 32)
    val = np.flatnonzero(score < fraction)
    train = np.flatnonzero(score >= fraction)
    if len(val) == 0 and len(train) > 1:
        val, train = train[:1], train[1:]
    return train, val


def serialized_stamp_key(data: bytes) -> int:
    """
    Return the header stamp (ns) of a serialized std_msgs/Header-first message.

    CDR puts a 4-byte encapsulation header first (its second byte 1 for little
    endian), then ``header.stamp.sec`` (int32) and ``nanosec`` (uint32).
    """
    order = '<' if data[1] == 1 else '>'
    sec, nanosec = struct.unpack(order + 'iI', data[4:12])
    return sec * 1_000_000_000 + nanosec


class SceneBuffer:
    """
    Scenes and demonstrations received, paired by stamp; bounded; thread-safe.

    Demonstrations arrive serialized: the subscription callback only reads the
    stamp and stores the bytes (so it keeps up with thousands per second); the
    worker decodes them into grid-coordinate polylines when it takes a
    snapshot, refusing (and counting) a malformed one.
    """

    def __init__(self, max_scenes: int, max_pending: int, pending_timeout: float):
        self.lock = threading.Lock()
        self.scenes = {}             # key -> {'values': int8 [H, W], 'info': MapMetaData, ...}
        self.demos = {}              # key -> list of [n, 2] grid-coordinate polylines
        self.raw = {}                # key -> serialized demonstrations not decoded yet
        self.pending = []            # (arrival time, key, bytes) for unknown scenes
        self.max_scenes = max_scenes
        self.max_pending = max_pending
        self.pending_timeout = pending_timeout
        self.counts = {'scenes': 0, 'received': 0, 'demonstrations': 0,
                       'dropped_unknown_scene': 0, 'dropped_bad': 0, 'dropped_overflow': 0,
                       'refused_maps': 0}
        self.newest = None

    def add_scene(self, key, values, info, frame_id):
        """Store a scene, then the demonstrations that were waiting for it."""
        with self.lock:
            if key in self.scenes:
                return
            self.scenes[key] = {'values': values, 'info': info, 'frame_id': frame_id}
            self.demos.setdefault(key, [])
            self.raw.setdefault(key, [])
            self.newest = key
            self.counts['scenes'] += 1
            while len(self.scenes) > self.max_scenes:
                oldest = min(self.scenes)
                del self.scenes[oldest]
                self.counts['dropped_overflow'] += len(self.demos.pop(oldest, [])) \
                    + len(self.raw.pop(oldest, []))
            waiting = [p for p in self.pending if p[1] == key]
            self.pending = [p for p in self.pending if p[1] != key]
            self.raw[key] += [data for _, _, data in waiting]
            self.counts['received'] += len(waiting)

    def add_demo(self, data: bytes, arrival: float):
        """Store a serialized demonstration, or hold it while its scene is unknown."""
        try:
            key = serialized_stamp_key(data)
        except (struct.error, IndexError):
            self.counts['dropped_bad'] += 1
            return
        with self.lock:
            if key in self.scenes:
                self.raw[key].append(data)
                self.counts['received'] += 1
                return
            if len(self.pending) >= self.max_pending:
                self.pending.pop(0)
                self.counts['dropped_unknown_scene'] += 1
            self.pending.append((arrival, key, data))

    def expire(self, now: float):
        """Drop the demonstrations that waited too long for their scene."""
        with self.lock:
            keep = [p for p in self.pending if now - p[0] <= self.pending_timeout]
            self.counts['dropped_unknown_scene'] += len(self.pending) - len(keep)
            self.pending = keep

    def decode(self):
        """Decode the stored demonstrations into grid coordinates (the worker's job)."""
        with self.lock:
            work = {k: (v, self.scenes[k]) for k, v in self.raw.items() if v}
            for k in work:
                self.raw[k] = []
        decoded = {}
        bad = 0
        for key, (items, scene) in work.items():
            info = scene['info']
            h, w = scene['values'].shape
            for data in items:
                try:
                    msg = deserialize_message(data, Path)
                except Exception:             # whatever the bytes, count and go on
                    bad += 1
                    continue
                points = path_points(msg)
                grid = np.stack(metres_to_grid(info, points[:, 0], points[:, 1]), axis=1) \
                    if len(points) else points
                if len(grid) < 2 or not np.isfinite(grid).all() or (grid < 0).any() \
                        or (grid[:, 0] > w).any() or (grid[:, 1] > h).any() \
                        or msg.header.frame_id not in ('', scene['frame_id']):
                    bad += 1
                    continue
                decoded.setdefault(key, []).append(grid)
        with self.lock:
            for key, paths in decoded.items():
                if key in self.demos:
                    self.demos[key] += paths
                    self.counts['demonstrations'] += len(paths)
            self.counts['dropped_bad'] += bad

    def snapshot(self):
        """Return (Dataset of the scenes with demonstrations, their keys), or (None, [])."""
        self.decode()
        with self.lock:
            keys = sorted(k for k, d in self.demos.items() if d and k in self.scenes)
            if not keys:
                return None, []
            occupancy = np.stack([self.scenes[k]['values'] for k in keys])
            paths, scene_of = [], []
            for row, k in enumerate(keys):
                paths += self.demos[k]
                scene_of += [row] * len(self.demos[k])
        offsets = np.zeros(len(paths) + 1, dtype=np.int64)
        np.cumsum([len(p) for p in paths], out=offsets[1:])
        data = Dataset(occupancy, None, np.array(keys, dtype=np.int64),
                       np.zeros((len(keys), 3)), np.concatenate(paths), offsets,
                       np.array(scene_of, dtype=np.int64), None,
                       {'kind': 'fully_observable', 'stream': True, 'seed': 0})
        return data, keys


class LearnerNode(Node):
    """Deep-LEARCH in a worker thread; learned cost maps and diagnostics out."""

    def __init__(self, **kwargs):
        super().__init__('learner', **kwargs)
        for f in fields(TrainConfig):
            default = getattr(_TRAIN_DEFAULTS, f.name)
            self.declare_parameter(f.name, default, ParameterDescriptor(
                description=f'Deep-LEARCH setting {f.name} (see TrainConfig)', read_only=True))
        ro = {'read_only': True}
        self.declare_parameter('min_scenes', 8, ParameterDescriptor(
            description='scenes with demonstrations needed before training starts', **ro))
        self.declare_parameter('max_scenes', 2000, ParameterDescriptor(
            description='scenes kept (the oldest dropped, counted)', **ro))
        self.declare_parameter('max_pending', 5000, ParameterDescriptor(
            description='demonstrations held while their scene is unknown', **ro))
        self.declare_parameter('pending_timeout', 10.0, ParameterDescriptor(
            description='seconds a demonstration waits for its scene', **ro))
        self.declare_parameter('cost_max', 10.0, ParameterDescriptor(
            description='cost of grid value 99 (the shared linear cost mapping)', **ro))
        self.declare_parameter('checkpoint', '', ParameterDescriptor(
            description='checkpoint file: resumed from on start, written on ~/save and '
                        'shutdown (empty: none)', **ro))
        self.declare_parameter('device', 'cpu', ParameterDescriptor(
            description='torch device: cpu, cuda or auto', **ro))
        values = {f.name: self.get_parameter(f.name).value for f in fields(TrainConfig)}
        self.config = TrainConfig.from_dict(values)       # ValueError: refuse to start
        self.buffer = SceneBuffer(self.get_parameter('max_scenes').value,
                                  self.get_parameter('max_pending').value,
                                  self.get_parameter('pending_timeout').value)
        self.trainer = None
        self.iteration = 0
        self.last_row = {}
        self.state = 'waiting for scenes'
        self._trainer_lock = threading.Lock()
        self._inference_lock = threading.Lock()
        self._inference_net = None
        self._stop = threading.Event()
        self._resume_state = None
        self._size = None
        self.iteration_end = None       # monotonic time the last iteration ended
        self._cost_pub = self.create_publisher(OccupancyGrid, 'learned_costmap', LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(OccupancyGrid, 'occupancy', self._on_occupancy,
                                 EVERY_SCENE)
        self.create_subscription(Path, 'demonstrations', self._on_demo, DEMONSTRATIONS,
                                 raw=True)
        self.create_service(Trigger, '~/save', self._on_save)
        self.create_timer(1.0, self._tick)
        self._load_checkpoint()
        self._worker = threading.Thread(target=self._train_loop, daemon=True)
        self._worker.start()

    # ---------------------------------------------------------- callbacks
    def _on_occupancy(self, msg: OccupancyGrid):
        try:
            values = grid_values(msg)
        except GridMessageError as exc:
            self.buffer.counts['refused_maps'] += 1
            self.get_logger().warning(f'refused a scene: {exc}', throttle_duration_sec=5.0)
            return
        if values.shape[0] != values.shape[1] or (self._size and values.shape[0] != self._size):
            self.buffer.counts['refused_maps'] += 1
            self.get_logger().warning(f'refused a {values.shape} scene: the network takes '
                                      f'square grids of one size', throttle_duration_sec=5.0)
            return
        self._size = values.shape[0]
        key = stamp_key(msg.info.map_load_time)
        self.buffer.add_scene(key, values, msg.info, msg.header.frame_id)
        self._publish_learned_cost(key)

    def _on_demo(self, data: bytes):
        self.buffer.add_demo(data, time.monotonic())

    def _tick(self):
        self.buffer.expire(time.monotonic())
        self._publish_diagnostics()

    def _on_save(self, request, response):
        path = self.save()
        response.success = path is not None
        response.message = (f'saved {path}' if path else
                            'nothing to save (no checkpoint path or no training yet)')
        return response

    # ----------------------------------------------------------- training
    def _train_loop(self):
        min_scenes = self.get_parameter('min_scenes').value
        while not self._stop.is_set():
            data, keys = self.buffer.snapshot()
            if data is None or data.n_scenes < min_scenes:
                self.state = 'waiting for scenes'
                self._stop.wait(0.5)           # waits, does not spin a core
                continue
            split = stable_split(keys, self.config.validation_fraction)
            try:
                with self._trainer_lock:
                    if self.trainer is None:
                        self.trainer = LearchTrainer(data, self.config, self.get_parameter(
                            'device').value, split=split)
                        if self._resume_state is not None:
                            self.trainer.load_state(self._resume_state)
                            self._resume_state = None
                    else:
                        self.trainer.set_data(data, split)
                    self.state = 'training'
                    row = self.trainer.step()
                    net = copy.deepcopy(self.trainer.net).eval()
                with self._inference_lock:
                    self._inference_net = net
            except (ValueError, CheckpointError) as exc:
                self.state = f'waiting: {exc}'
                self.get_logger().warning(f'cannot train yet: {exc}', throttle_duration_sec=10)
                self._stop.wait(1.0)
                continue
            self.iteration = row['iteration']
            self.last_row = row
            self.iteration_end = time.monotonic()
            self._publish_learned_cost(self.buffer.newest)
            self._publish_diagnostics()
            self.get_logger().info(
                f'iteration {row["iteration"]}: val_loss {row["val_loss"]:.4f} on '
                f'{data.n_scenes} scenes, {data.n_demos} demonstrations')

    def _publish_learned_cost(self, key):
        with self.buffer.lock:
            scene = self.buffer.scenes.get(key)
        with self._inference_lock:
            net = self._inference_net
            if scene is None or net is None:
                return
            cost = predict_costs(net, scene['values'][None])[0]
        values = cost_to_values(cost, self.get_parameter('cost_max').value)
        info = scene['info']
        msg = make_grid(values, info.resolution, (info.origin.position.x,
                                                  info.origin.position.y),
                        scene['frame_id'], info.map_load_time)
        self._cost_pub.publish(msg)

    def _publish_diagnostics(self):
        status = DiagnosticStatus()
        status.name = 'deep_learch_ros: learner'
        status.hardware_id = self.get_fully_qualified_name()
        status.level = DiagnosticStatus.OK if self.state == 'training' else DiagnosticStatus.WARN
        status.message = self.state
        values = {'iteration': self.iteration,
                  'val_loss': self.last_row.get('val_loss', float('nan')),
                  'pending': len(self.buffer.pending), **self.buffer.counts}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._diag_pub.publish(msg)

    # -------------------------------------------------------- checkpoints
    def _buffer_path(self, path):
        return os.path.splitext(path)[0] + '_buffer.npz'

    def save(self):
        """Write the checkpoint and the received data; returns the path or None."""
        path = self.get_parameter('checkpoint').value
        if not path or self.trainer is None:
            return None
        with self._trainer_lock:
            state = self.trainer.state()
            state['config'] = asdict(self.config)
            save_checkpoint(state, path)
        data, keys = self.buffer.snapshot()
        if data is not None:
            tmp = self._buffer_path(path) + '.tmp.npz'
            infos = [self.buffer.scenes[k]['info'] for k in keys]
            np.savez(tmp, occupancy=data.occupancy, keys=np.array(keys, dtype=np.int64),
                     geometry=np.array([(i.resolution, i.origin.position.x,
                                         i.origin.position.y) for i in infos]),
                     demo_points=data.demo_points, demo_offsets=data.demo_offsets,
                     demo_scene=data.demo_scene)
            os.replace(tmp, self._buffer_path(path))
        self.get_logger().info(f'checkpoint written to {path} (iteration {self.iteration})')
        return path

    def _load_checkpoint(self):
        path = self.get_parameter('checkpoint').value
        if not path or not os.path.exists(path):
            return
        try:
            self._resume_state = load_checkpoint(path)
        except CheckpointError as exc:
            self.get_logger().error(f'not resuming: {exc}')
            return
        self.iteration = int(self._resume_state['iteration'])
        buffer_path = self._buffer_path(path)
        if os.path.exists(buffer_path):
            self._restore_buffer(buffer_path)
        self.get_logger().info(f'resuming from {path} at iteration {self.iteration}')

    def _restore_buffer(self, path):
        from nav_msgs.msg import MapMetaData
        from rclpy.time import Time
        with np.load(path, allow_pickle=False) as saved:
            occupancy, keys, geometry = saved['occupancy'], saved['keys'], saved['geometry']
            points, offsets, scene_of = (saved['demo_points'], saved['demo_offsets'],
                                         saved['demo_scene'])
        for row, key in enumerate(keys):
            info = MapMetaData()
            info.resolution = float(geometry[row, 0])
            info.origin.position.x = float(geometry[row, 1])
            info.origin.position.y = float(geometry[row, 2])
            info.origin.orientation.w = 1.0
            info.height, info.width = occupancy.shape[1:]
            info.map_load_time = Time(nanoseconds=int(key)).to_msg()
            self._size = occupancy.shape[1]
            self.buffer.add_scene(int(key), occupancy[row], info, 'map')
        with self.buffer.lock:
            for d in range(len(offsets) - 1):
                key = int(keys[scene_of[d]])
                self.buffer.demos[key].append(points[offsets[d]:offsets[d + 1]])
                self.buffer.counts['demonstrations'] += 1

    def stop_training(self):
        """Stop the worker thread after its iteration in progress."""
        self._stop.set()
        if self._worker.is_alive():
            self._worker.join(timeout=120)

    def shutdown(self):
        """Stop the worker after its iteration, then checkpoint."""
        self.stop_training()
        self.save()

    def destroy_node(self):
        """Stop training first: the worker must not publish through destroyed handles."""
        self.stop_training()
        return super().destroy_node()


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM."""
    run_node(LearnerNode, args, threads=2, before_destroy=LearnerNode.shutdown)


if __name__ == '__main__':
    main()
