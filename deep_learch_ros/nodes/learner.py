"""
The ``learner`` node: Deep-LEARCH on the scenes and demonstrations it receives.

Subscribes to ``occupancy`` (the scenes) and ``demonstrations`` (nav_msgs/Path, each
stamped with its scene's ``map_load_time``). A demonstration is paired strictly by that
stamp: one for a scene not (yet) received waits in a bounded buffer for
``pending_timeout`` seconds, then is dropped and counted. The demonstrations are kept
serialized (the callback reads only the stamp), so the node takes thousands a second.

Training runs in a process of its own (:mod:`.training_process`), so neither the GIL
nor the CPU time of training stands between the node's callbacks and DDS. A thread of
the node hands it the new scenes and demonstrations before each iteration; after each
iteration it publishes ``learned_costmap`` for the newest scene (same geometry as its
occupancy, the shared cost mapping of :mod:`.conversions`) and a ``/diagnostics``
status. A scene that arrives later gets its learned cost map at once, from the last
iteration's weights. A training process that dies is started again (counted) and
resumes from the checkpoint.

With a ``checkpoint`` path, the training process writes it after every iteration, and
``~/save`` once more (after the iteration in progress). Shutdown takes under a second:
an iteration in progress is abandoned, the file holds the last finished one. With a
``checkpoint`` path, every accepted scene and every
demonstration is appended to a journal (``<checkpoint stem>.journal``) as it arrives:
a learner killed at any moment, SIGKILL included, restarts with all of its input and
resumes from its last checkpoint, losing at most the iteration in progress.

Memory is bounded: ``max_scenes`` scenes and ``max_demos`` demonstrations in all (beyond
either, the oldest scenes are dropped with their demonstrations, counted),
``max_demos_per_scene`` demonstrations each, ``max_pending`` waiting for a scene (beyond
that, counted drops).
"""

from dataclasses import asdict, fields
import multiprocessing
import os
import struct
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid, Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.task import Future
from std_srvs.srv import Trigger
import torch

from .conversions import cost_to_values, grid_values, GridMessageError, make_grid, stamp_key
from .diagnostics import LEARNER_STATUS, make_status
from .journal import DEMO, Journal, JournalError, read_journal, SCENE
from .lifecycle import autostart, declare_autostart
from .parameters import declare
from .qos import DEMONSTRATIONS, EVERY_SCENE, LATCHED
from .spin import run_node
from .training_process import SceneRecord, trainer_main
from ..learning.checkpoint import CheckpointError, load_checkpoint
from ..learning.costmaps import planning_costs
from ..learning.trainer import network_from_checkpoint, predict_costs, TrainConfig

# The node's defaults, as in config/deep_learch.yaml: online, training starts on a few
# scenes, where the fully convolutional network generalises and the others overfit.
# Online, scenes keep arriving: fewer projection steps per iteration than offline.
_TRAIN_DEFAULTS = TrainConfig(inner_steps=100)

#: Seconds each step of the shutdown waits (the training process's answer, its exit).
STOP_WAIT_S = 0.5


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
    Scenes and serialized demonstrations received, paired by stamp; bounded; thread-safe.

    It also remembers what the training process has not been handed yet
    (:meth:`take_new`), and writes everything it accepts to the journal first.
    """

    def __init__(self, max_scenes: int, max_demos_per_scene: int, max_demos: int,
                 max_pending: int, pending_timeout: float, journal=None):
        self.lock = threading.Lock()
        self.scenes = {}             # key -> {'values', 'info', 'frame_id', 'raw'}
        self.demos = {}              # key -> list of serialized demonstrations
        self.pending = []            # (arrival time, key, bytes) for unknown scenes
        self.max_scenes = max_scenes
        self.max_demos_per_scene = max_demos_per_scene
        self.max_demos = max_demos
        self.n_demos = 0             # kept, all scenes together
        self.max_pending = max_pending
        self.pending_timeout = pending_timeout
        self.journal = journal
        self.counts = {'scenes': 0, 'received': 0, 'dropped_unknown_scene': 0,
                       'dropped_bad': 0, 'dropped_overflow': 0, 'refused_maps': 0}
        self.newest = None
        self._new_scenes, self._new_demos, self._dropped = [], [], []
        self._live_bytes = 0

    def add_scene(self, key, values, info, frame_id, raw: bytes):
        """Store a scene (``raw``: its serialized OccupancyGrid), then its waiting demos."""
        with self.lock:
            if key in self.scenes:
                return
            self._journal(SCENE, raw)
            self.scenes[key] = {'values': values, 'info': info, 'frame_id': frame_id,
                                'raw': raw}
            self.demos[key] = []
            self._live_bytes += len(raw)
            self._new_scenes.append(key)
            self.newest = key
            self.counts['scenes'] += 1
            while len(self.scenes) > self.max_scenes:
                self._drop_oldest_scene()
            waiting = [p for p in self.pending if p[1] == key]
            self.pending = [p for p in self.pending if p[1] != key]
            for _, _, data in waiting:
                self._keep(key, data)

    def add_demo(self, data: bytes, arrival: float, journal: bool = True):
        """Store a serialized demonstration, or hold it while its scene is unknown."""
        try:
            key = serialized_stamp_key(data)
        except (struct.error, IndexError):
            self.counts['dropped_bad'] += 1
            return
        with self.lock:
            if journal:
                self._journal(DEMO, data)
            if key in self.scenes:
                self._keep(key, data)
                return
            if len(self.pending) >= self.max_pending:
                self.pending.pop(0)
                self.counts['dropped_unknown_scene'] += 1
            self.pending.append((arrival, key, data))

    def _drop_oldest_scene(self):
        oldest = min(self.scenes)
        dropped = self.demos.pop(oldest)
        self._live_bytes -= len(self.scenes.pop(oldest)['raw']) + sum(len(d) for d in dropped)
        self.n_demos -= len(dropped)
        self.counts['dropped_overflow'] += len(dropped)
        self._dropped.append(oldest)

    def _keep(self, key, data):
        # Full: the oldest scenes go, with their demonstrations (the newest data
        # matter most to an online learner), but never the scene this one is for.
        while self.n_demos >= self.max_demos and min(self.scenes) != key:
            self._drop_oldest_scene()
        if len(self.demos[key]) >= self.max_demos_per_scene or self.n_demos >= self.max_demos:
            self.counts['dropped_overflow'] += 1
            return
        self.demos[key].append(data)
        self._new_demos.append((key, data))
        self._live_bytes += len(data)
        self.n_demos += 1
        self.counts['received'] += 1

    def _journal(self, kind, data):
        if self.journal is None:
            return
        self.journal.append(kind, data)
        # Compact once the file holds mostly what was dropped since.
        if self.journal.size > 2 * self._live_bytes + (1 << 20):
            self.journal.rewrite(self.live_records())

    def live_records(self):
        """Return the journal records of what is kept (caller holds the lock)."""
        records = [(SCENE, s['raw']) for s in self.scenes.values()]
        records += [(DEMO, d) for k in self.scenes for d in self.demos[k]]
        return records + [(DEMO, d) for _, _, d in self.pending]

    def expire(self, now: float):
        """Drop the demonstrations that waited too long for their scene."""
        with self.lock:
            keep = [p for p in self.pending if now - p[0] <= self.pending_timeout]
            self.counts['dropped_unknown_scene'] += len(self.pending) - len(keep)
            self.pending = keep

    def take_new(self):
        """Return (new SceneRecords, new (key, bytes) demonstrations, dropped keys)."""
        with self.lock:
            scenes = [SceneRecord(k, self.scenes[k]['values'],
                                  float(self.scenes[k]['info'].resolution),
                                  (self.scenes[k]['info'].origin.position.x,
                                   self.scenes[k]['info'].origin.position.y),
                                  self.scenes[k]['frame_id'])
                      for k in self._new_scenes if k in self.scenes]
            demos = [(k, d) for k, d in self._new_demos if k in self.scenes]
            dropped = self._dropped
            self._new_scenes, self._new_demos, self._dropped = [], [], []
        return scenes, demos, dropped

    def resend_all(self):
        """Mark everything as new (for a training process started again)."""
        with self.lock:
            self._new_scenes = sorted(self.scenes)
            self._new_demos = [(k, d) for k in self._new_scenes for d in self.demos[k]]
            self._dropped = []


class TrainerDied(RuntimeError):
    """The training process ended without answering."""


class LearnerNode(LifecycleNode):
    """
    Deep-LEARCH in a training process; learned cost maps and diagnostics out.

    A managed (lifecycle) node: ``configure`` subscribes, replays the journal and starts
    the training process; ``activate`` starts training and publishing learned cost
    maps; ``deactivate`` stops training after the iteration in progress (which the
    training process checkpoints; input keeps arriving, journaled); ``cleanup`` ends
    the training process and lets go of the data. ``autostart`` (default) configures
    and activates at start-up.
    """

    def __init__(self, **kwargs):
        super().__init__('learner', **kwargs)
        for f in fields(TrainConfig):
            default = getattr(_TRAIN_DEFAULTS, f.name)
            declare(self, f.name, default, ParameterDescriptor(
                description=f'Deep-LEARCH setting: {f.metadata["help"]}', read_only=True))
        ro = {'read_only': True}
        declare(self, 'min_scenes', 8, ParameterDescriptor(
            description='scenes with demonstrations needed before training starts', **ro))
        declare(self, 'max_scenes', 2000, ParameterDescriptor(
            description='scenes kept (the oldest dropped, counted)', **ro))
        declare(self, 'max_demos_per_scene', 200, ParameterDescriptor(
            description='demonstrations kept per scene (more are dropped, counted)', **ro))
        declare(self, 'max_demos', 50000, ParameterDescriptor(
            description='demonstrations kept in all (beyond: the oldest scenes are dropped '
                        'with theirs, counted)', **ro))
        declare(self, 'max_pending', 5000, ParameterDescriptor(
            description='demonstrations held while their scene is unknown', **ro))
        declare(self, 'pending_timeout', 10.0, ParameterDescriptor(
            description='seconds a demonstration waits for its scene', **ro))
        declare(self, 'cost_max', 10.0, ParameterDescriptor(
            description='cost of grid value 99 (the shared linear cost mapping)', **ro))
        declare(self, 'checkpoint', '', ParameterDescriptor(
            description='checkpoint file: resumed from on start, written on ~/save and '
                        'shutdown; its .journal keeps all input (empty: neither)', **ro))
        declare(self, 'device', 'cpu', ParameterDescriptor(
            description='torch device of the training process: cpu, cuda or auto', **ro))
        declare(self, 'train_threads', 0, ParameterDescriptor(
            description='torch threads of the training process (0: torch default)', **ro))
        values = {f.name: self.get_parameter(f.name).value for f in fields(TrainConfig)}
        self.config = TrainConfig.from_dict(values)       # ValueError: refuse to start
        self._check_limits()
        self.checkpoint = self.get_parameter('checkpoint').value
        self.iteration = 0
        self.last_row = {}
        self.trainer_counts = {'demonstrations': 0, 'dropped_bad': 0}   # the trainer's
        self.trainer_restarts = 0
        self.state = 'waiting for scenes'
        self.iteration_end = None       # monotonic time the last iteration ended
        self._inference_lock = threading.Lock()
        self._inference_net = None
        self._rpc_lock = threading.Lock()
        self._stop = threading.Event()
        self._stop.set()                # no training until activated
        self._worker = None
        self._size = None
        self._process = self._conn = None
        self._active = False
        self._entities = []             # what configure made and cleanup destroys
        self.buffer = self._new_buffer()    # empty until configured (diagnostics read it)
        torch.set_num_threads(1)        # inference only here: leave the cores to training
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._tick)
        declare_autostart(self)
        autostart(self)

    # ------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Subscribe, replay the journal, start the training process (not training yet)."""
        self.buffer = self._new_buffer()
        self._cost_pub = self.create_publisher(OccupancyGrid, 'learned_costmap', LATCHED)
        if self.checkpoint:
            self._resume()
        self._entities = [
            (self.destroy_publisher, self._cost_pub),
            (self.destroy_subscription,
             self.create_subscription(OccupancyGrid, 'occupancy', self._on_occupancy,
                                      EVERY_SCENE)),
            (self.destroy_subscription,
             self.create_subscription(Path, 'demonstrations', self._on_demo,
                                      DEMONSTRATIONS, raw=True)),
            (self.destroy_service, self.create_service(Trigger, '~/save', self._on_save))]
        self._start_trainer()
        self.state = 'configured: waiting to be activated'
        return TransitionCallbackReturn.SUCCESS

    def _new_buffer(self) -> SceneBuffer:
        return SceneBuffer(self.get_parameter('max_scenes').value,
                           self.get_parameter('max_demos_per_scene').value,
                           self.get_parameter('max_demos').value,
                           self.get_parameter('max_pending').value,
                           self.get_parameter('pending_timeout').value)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Train, and publish learned cost maps."""
        self._active = True
        self.state = 'waiting for scenes'
        self._stop = threading.Event()          # the worker's own: a new one per activation
        self._worker = threading.Thread(target=self._train_loop, args=(self._stop,),
                                        daemon=True)
        self._worker.start()
        self._publish_learned_cost(self.buffer.newest)
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop training after the iteration in progress (the training process saves it)."""
        self._active = False
        self._stop.set()
        self.state = 'inactive'
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """End the training process, destroy subscriptions and publishers, drop the data."""
        self.shutdown()
        for destroy, entity in self._entities:
            destroy(entity)
        self._entities = []
        self.state = 'unconfigured'             # configure starts a new buffer
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Let go of everything (from any state)."""
        return self.on_cleanup(state)

    def _check_limits(self):
        for name, low in (('min_scenes', 1), ('max_scenes', 1), ('max_demos_per_scene', 1),
                          ('max_demos', 1),
                          ('max_pending', 0), ('train_threads', 0)):
            if self.get_parameter(name).value < low:
                raise ValueError(f'{name} must be >= {low}')
        if not self.get_parameter('pending_timeout').value > 0:
            raise ValueError('pending_timeout must be positive')
        if not self.get_parameter('cost_max').value > 0:
            raise ValueError('cost_max must be positive')
        if self.get_parameter('device').value not in ('cpu', 'cuda', 'auto'):
            raise ValueError('device must be cpu, cuda or auto')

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
        self.buffer.add_scene(key, values, msg.info, msg.header.frame_id,
                              serialize_message(msg))
        self._publish_learned_cost(key)

    def _on_demo(self, data: bytes):
        self.buffer.add_demo(data, time.monotonic())

    def _tick(self):
        self.buffer.expire(time.monotonic())
        self._publish_diagnostics()

    async def _on_save(self, request, response):
        # The save waits for the iteration in progress: await it in a thread of its
        # own, so the (single-threaded) executor keeps taking demonstrations meanwhile.
        done = Future(executor=self.executor)
        threading.Thread(target=lambda: done.set_result(self.save()), daemon=True).start()
        path = await done
        response.success = path is not None
        response.message = (f'saved {path}' if path else
                            'nothing to save (no iteration finished yet)')
        return response

    # --------------------------------------------------- training process
    def _start_trainer(self):
        ctx = multiprocessing.get_context('spawn')     # never fork a process with DDS threads
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(
            target=trainer_main, name='deep_learch_trainer', daemon=True,
            args=(child, asdict(self.config), self.get_parameter('device').value,
                  self.checkpoint, self.get_parameter('train_threads').value))
        self._process.start()
        child.close()

    def _request(self, request):
        """Send one request to the training process and wait for its answer."""
        with self._rpc_lock:
            try:
                self._conn.send(request)
                while not self._conn.poll(0.2):
                    if not self._process.is_alive():
                        raise TrainerDied(f'exit code {self._process.exitcode}')
                return self._conn.recv()
            except (EOFError, OSError) as exc:
                raise TrainerDied(str(exc))

    def _train_loop(self, stop: threading.Event):
        min_scenes = self.get_parameter('min_scenes').value
        while not stop.is_set():
            scenes, demos, dropped = self.buffer.take_new()
            try:
                answer = self._request(('step', scenes, demos, dropped, min_scenes))
            except TrainerDied as exc:
                if stop.is_set():              # killed by shutdown(), on purpose
                    return
                self._restart_trainer(exc)
                continue
            self._note_refusals(answer['counts'])
            if answer['kind'] != 'row':
                self.state = answer['reason']
                stop.wait(0.5)                 # waits, does not spin a core
                continue
            if answer['note']:
                self.get_logger().info(answer['note'])
            self._use_weights(answer['weights'])
            row = answer['row']
            self.state = 'training'
            self.iteration = row['iteration']
            self.last_row = row
            self.iteration_end = time.monotonic()
            self._publish_learned_cost(self.buffer.newest)
            self._publish_diagnostics()
            self.get_logger().info(
                f'iteration {row["iteration"]}: val_loss {row["val_loss"]:.4f} on '
                f'{row["n_scenes"]} scenes, {row["n_demos"]} demonstrations')

    def _note_refusals(self, counts):
        new = {k: v - self.trainer_counts.get(k, 0) for k, v in counts.items()
               if k.startswith('refused_') and v > self.trainer_counts.get(k, 0)}
        if new:
            self.get_logger().warning(
                'refused demonstrations: ' + ', '.join(f'{n} {k[8:]}' for k, n in new.items())
                + ' (see refused_* in /diagnostics)', throttle_duration_sec=5.0)
        self.trainer_counts = counts

    def _restart_trainer(self, exc):
        self.trainer_restarts += 1
        self.state = f'training process died ({exc}); starting it again'
        self.get_logger().error(self.state)
        if self._stop.wait(min(30.0, 2.0 ** self.trainer_restarts)):
            return
        self._start_trainer()
        self.buffer.resend_all()

    def _use_weights(self, weights):
        state = {'config': asdict(self.config),
                 'model_state': {k: torch.from_numpy(v) for k, v in weights.items()}}
        net, _ = network_from_checkpoint(state, self._size)
        with self._inference_lock:
            self._inference_net = net

    def _publish_learned_cost(self, key):
        if not self._active:
            return
        with self.buffer.lock:
            scene = self.buffer.scenes.get(key)
        with self._inference_lock:
            net = self._inference_net
            if scene is None or net is None:
                return
            cost = predict_costs(net, scene['values'][None])[0]
        # Occupied cells are lethal (100) wherever a learned cost is planned on.
        cost = planning_costs(cost, scene['values'], self.config.lethal_occupied)
        values = cost_to_values(cost, self.get_parameter('cost_max').value)
        info = scene['info']
        msg = make_grid(values, info.resolution, (info.origin.position.x,
                                                  info.origin.position.y),
                        scene['frame_id'], info.map_load_time)
        self._cost_pub.publish(msg)

    def _publish_diagnostics(self):
        buffer = self.buffer
        counts = {**self.trainer_counts, **buffer.counts}
        counts['dropped_bad'] += self.trainer_counts['dropped_bad']
        values = {'iteration': self.iteration,
                  'val_loss': self.last_row.get('val_loss', float('nan')),
                  'iteration_finished_unix': self.last_row.get('finished_unix', 0.0),
                  'pending': len(buffer.pending),
                  'scenes_kept': len(buffer.scenes), 'demos_kept': buffer.n_demos,
                  'trainer_restarts': self.trainer_restarts, **counts}
        self._diag_pub.publish(make_status(self, LEARNER_STATUS, self.state == 'training',
                                           self.state, values))

    # -------------------------------------------------------- checkpoints
    def journal_path(self):
        """Return the journal's path: the checkpoint's, with the suffix ``.journal``."""
        return os.path.splitext(self.checkpoint)[0] + '.journal'

    def save_path(self) -> str:
        """
        Return where ``~/save`` writes.

        The ``checkpoint`` parameter, or without one
        ``$ROS_HOME/deep_learch_ros/<node's full name>.pt`` (ROS_HOME: ``~/.ros``).
        """
        if self.checkpoint:
            return self.checkpoint
        home = os.environ.get('ROS_HOME') or os.path.join(os.path.expanduser('~'), '.ros')
        name = self.get_fully_qualified_name().strip('/').replace('/', '__')
        return os.path.join(home, 'deep_learch_ros', f'{name}.pt')

    def save(self):
        """Write the checkpoint (after the iteration in progress); returns the path or None."""
        if self._process is None:
            return None
        path = self.save_path()
        try:
            answer = self._request(('save', path))
        except TrainerDied as exc:
            self.get_logger().error(f'checkpoint not written: training process died ({exc})')
            return None
        if answer['kind'] != 'saved':
            return None
        self.get_logger().info(f'checkpoint written to {path} '
                               f'(iteration {answer["iteration"]})')
        return path

    def _resume(self):
        """Report the checkpoint, replay the journal, then keep appending to it."""
        if os.path.exists(self.checkpoint):
            try:
                iteration = int(load_checkpoint(self.checkpoint)['iteration'])
                self.iteration = iteration
                self.get_logger().info(f'resuming from {self.checkpoint} at iteration '
                                       f'{iteration}')
            except CheckpointError as exc:
                self.get_logger().error(f'not resuming from the checkpoint: {exc}')
        path = self.journal_path()
        if os.path.exists(path):
            try:
                records, torn = read_journal(path)
            except (JournalError, OSError) as exc:
                aside = path + '.refused'
                os.replace(path, aside)
                self.get_logger().error(f'{exc}; moved to {aside}, starting a new journal')
                records, torn = [], 0
            for kind, payload in records:
                if kind == SCENE:
                    self._on_occupancy(deserialize_message(payload, OccupancyGrid))
                else:
                    self.buffer.add_demo(payload, time.monotonic())
            self.get_logger().info(
                f'journal {path}: {self.buffer.counts["scenes"]} scenes, '
                f'{self.buffer.counts["received"]} demonstrations back'
                + (' (a torn last record left out)' if torn else ''))
        # Start the file afresh with what is kept (the replay must not append to it).
        self.buffer.journal = Journal(path)
        with self.buffer.lock:
            self.buffer.journal.rewrite(self.buffer.live_records())

    def stop_training(self, timeout: float = 300.0):
        """Stop the loop after the iteration in progress; the training process stays."""
        self._stop.set()
        if self._worker is not None and self._worker.is_alive():
            self._worker.join(timeout=timeout)

    def shutdown(self):
        """
        End training within about a second, whatever it is doing; nothing is lost.

        An iteration in progress is abandoned (its training process killed): the
        process wrote the checkpoint after the last finished iteration, atomically,
        and the journal holds every input since. An idle process is asked to stop.
        Launch sends SIGTERM 5 s after SIGINT, and one iteration can take longer.
        """
        self._stop.set()
        process = self._process
        if process is not None and process.is_alive():
            if self._rpc_lock.acquire(timeout=0.1):       # idle between requests
                try:
                    self._conn.send(('stop',))
                    self._conn.poll(STOP_WAIT_S)
                except (EOFError, OSError):
                    pass
                finally:
                    self._rpc_lock.release()
                process.join(timeout=STOP_WAIT_S)
            if process.is_alive():
                process.kill()
                process.join(timeout=STOP_WAIT_S)
        self.stop_training(timeout=STOP_WAIT_S)
        if self.buffer.journal is not None:
            self.buffer.journal.close()
        self._process = None

    def destroy_node(self):
        """Stop training first: the worker must not publish through destroyed handles."""
        self.shutdown()
        return super().destroy_node()


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM."""
    run_node(LearnerNode, args, before_destroy=LearnerNode.shutdown)


if __name__ == '__main__':
    main()
