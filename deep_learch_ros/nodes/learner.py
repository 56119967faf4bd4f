"""
The ``learner`` node: Deep-LEARCH on the scenes and demonstrations it receives.

Subscribes to ``occupancy`` (the scenes) and ``demonstrations`` (nav_msgs/Path, each
stamped with its scene's ``map_load_time``), kept serialized and paired by stamp in a
bounded :class:`~.scene_buffer.SceneBuffer`. Training runs in a process of its own
(:mod:`.trainer_client`, :mod:`.training_process`), so neither the GIL nor the CPU time
of training stands between the callbacks and DDS: before each iteration a thread of the
node hands it what is new. After each iteration the node publishes ``learned_costmap``
for the newest scene (occupied cells 100, the shared cost mapping of
:mod:`.conversions`) and a ``/diagnostics`` status; a scene that arrives later gets its
learned cost map at once. A training process that dies is started again (counted).

With a ``checkpoint`` path, the training process writes it after every iteration and
every input is journaled as it arrives (``<checkpoint stem>.journal``): a learner
killed at any moment restarts with all of its input and its last iteration. Shutdown
takes under a second: an iteration in progress is abandoned. ``~/save`` writes the
checkpoint (without ``checkpoint``: under ``$ROS_HOME/deep_learch_ros``).

The optimisation settings and the buffer's limits can change while it runs
(``ros2 param set``): they hold from the next iteration on. What makes the network,
the device and the checkpoint path are read-only.
"""

from dataclasses import asdict, fields, replace
import os
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid, Path
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.task import Future
from std_srvs.srv import Trigger
import torch

from ..learning.checkpoint import CheckpointError, load_checkpoint
from ..learning.config import TrainConfig
from ..learning.costmaps import planning_costs
from ..learning.inference import network_from_checkpoint, predict_costs, resolve_device
from ..learning.online import Saved, Trained
from ..learning.projection import bfloat16_is_emulated, EMULATED_BFLOAT16
from ..online_training.client import TrainerClient, TrainerDied
from ..online_training.journal import Journal, JournalError, read_journal, SCENE
from ..online_training.protocol import Step
from ..online_training.scene_buffer import SceneBuffer
from ..planning.ray_planner import check_address
from ..ros.conversions import cost_to_values, grid_values, GridMessageError, make_grid, stamp_key
from ..ros.diagnostics import LEARNER_STATUS, make_status
from ..ros.lifecycle import autostart, declare_autostart
from ..ros.parameters import declare, float_range, int_range
from ..ros.qos import DEMONSTRATIONS, EVERY_SCENE, LATCHED
from ..ros.spin import run_node

# The node's defaults, as in config/deep_learch.yaml: online, scenes keep arriving:
# fewer projection steps per iteration than offline.
_TRAIN_DEFAULTS = TrainConfig(inner_steps=100)

#: The Deep-LEARCH settings that may change while the node runs, with their ranges
#: (TrainConfig's own checks come on top). The others make the network or the run.
LIVE_SETTINGS = {
    'inner_steps': (1, 1_000_000), 'batch_scenes': (2, 100_000),
    'learning_rate': (1e-9, 10.0), 'proximal': (0.0, 1e6), 'weight_decay': (0.0, 1e6),
    'eta': (1e-9, 100.0), 'eta_m': (1e-9, 1e6), 'margin_scale': (0.0, 100.0),
    'margin_sigma': (1e-3, 1e3), 'augmented_floor': (1e-9, 1e3),
    'validation_fraction': (1e-3, 0.999), 'average': (0.0, 0.999), 'eta_schedule': None,
    'augment': None, 'precision': None,
    'lethal_occupied': None, 'occupied_above': (0.0, 1e6), 'heading_sparsity': (0.0, 1e3),
    'heading_lr_scale': (1e-6, 1e3)}

#: The buffer's limits (all may change while the node runs) and the least value of each.
BUFFER_LIMITS = {'max_scenes': (2000, 1, 'scenes kept (the oldest dropped, counted)'),
                 'max_demos_per_scene': (200, 1, 'demonstrations kept per scene (more '
                                         'are dropped, counted)'),
                 'max_demos': (50000, 1, 'demonstrations kept in all (beyond: the oldest '
                               'scenes are dropped with theirs, counted)'),
                 'max_pending': (5000, 0, 'demonstrations held while their scene is '
                                 'unknown'),
                 'pending_timeout': (10.0, 1e-3, 'seconds a demonstration waits for its '
                                     'scene')}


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
        self._declare_parameters()
        values = {f.name: self.get_parameter(f.name).value for f in fields(TrainConfig)}
        self.config = TrainConfig.from_dict(values)       # ValueError: refuse to start
        if self.get_parameter('device').value not in ('cpu', 'cuda', 'auto'):
            raise ValueError('device must be cpu, cuda or auto')
        check_address(self.get_parameter('ray_address').value)
        self.checkpoint = self.get_parameter('checkpoint').value
        self.iteration = 0
        self.last_row = {}
        self.trainer_counts = {'demonstrations': 0, 'dropped_bad': 0}   # the trainer's
        self.trainer_restarts = 0
        self.state = 'waiting for scenes'
        self.iteration_end = None       # monotonic time the last iteration ended
        self._config_changed = False    # to be sent with the next step
        self._inference_lock = threading.Lock()
        self._inference_net = None
        self._stop = threading.Event()
        self._stop.set()                # no training until activated
        self._worker = None
        self._size = None
        self._trainer = TrainerClient(self.get_parameter('device').value, self.checkpoint,
                                      self.get_parameter('train_threads').value,
                                      self.get_parameter('compile_projection').value,
                                      self.get_parameter('ray_address').value)
        self._active = False
        self._entities = []             # what configure made and cleanup destroys
        self.buffer = self._new_buffer()    # empty until configured (diagnostics read it)
        torch.set_num_threads(1)        # inference only here: leave the cores to training
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._tick)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        declare_autostart(self)
        autostart(self)

    def _declare_parameters(self):
        for f in fields(TrainConfig):
            default, bounds = getattr(_TRAIN_DEFAULTS, f.name), LIVE_SETTINGS.get(f.name)
            live = f.name in LIVE_SETTINGS
            ranges = (int_range(*bounds) if isinstance(default, int) else
                      float_range(*bounds)) if bounds else {}
            declare(self, f.name, default, ParameterDescriptor(
                description=f'Deep-LEARCH setting: {f.metadata["help"]}'
                            + ('' if live else ' (makes the network: read-only)'),
                read_only=not live, **ranges))
        declare(self, 'min_scenes', 8, ParameterDescriptor(
            description='scenes with demonstrations needed before training starts',
            **int_range(1, 1_000_000)))
        for name, (default, low, text) in BUFFER_LIMITS.items():
            ranges = (float_range(low, 1e6) if isinstance(default, float) else
                      int_range(low, 1_000_000_000))
            declare(self, name, default, ParameterDescriptor(description=text, **ranges))
        declare(self, 'cost_max', 10.0, ParameterDescriptor(
            description='cost of grid value 99 (the shared linear cost mapping)',
            **float_range(1e-6, 1e6)))
        ro = {'read_only': True}
        declare(self, 'checkpoint', '', ParameterDescriptor(
            description='checkpoint file: resumed from on start, written after every '
                        'iteration and on ~/save; its .journal keeps all input (empty: '
                        'neither)', **ro))
        declare(self, 'device', 'cpu', ParameterDescriptor(
            description='torch device of the training process: cpu, cuda or auto', **ro))
        declare(self, 'train_threads', 0, ParameterDescriptor(
            description='threads of the training process, torch and numba (0: all cores '
                        'but one, at least 1)',
            **int_range(0, 1024), **ro))
        declare(self, 'compile_projection', False, ParameterDescriptor(
            description="torch.compile the projection's steps in the training process "
                        '(faster on CPU; needs a C++ compiler, and time to compile)',
            **ro))
        declare(self, 'ray_address', '', ParameterDescriptor(
            description="plan on a Ray cluster: 'auto', 'local' or HOST:PORT (empty: this "
                        "machine's cores, no Ray)", **ro))

    def _check_parameters(self, params) -> SetParametersResult:
        """Refuse a set of Deep-LEARCH settings that TrainConfig refuses (the old ones stay)."""
        changes = {p.name: p.value for p in params if p.name in LIVE_SETTINGS}
        try:
            replace(self.config, **changes)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        """Apply what rclpy accepted: settings from the next iteration on, limits now."""
        changes = {p.name: p.value for p in params if p.name in LIVE_SETTINGS}
        if changes:
            self.config = replace(self.config, **changes)
            self._config_changed = True
            if changes.get('precision') == 'bfloat16':
                self._warn_if_emulated()
        self.buffer.set_limits(**{p.name: p.value for p in params if p.name in BUFFER_LIMITS})

    def _warn_if_emulated(self) -> None:
        device = self.get_parameter('device').value
        if device != 'cuda' and bfloat16_is_emulated(resolve_device(device)):
            self.get_logger().warning(EMULATED_BFLOAT16)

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
        self._trainer.start(asdict(self.config))
        if self.config.precision == 'bfloat16':
            self._warn_if_emulated()
        self.state = 'configured: waiting to be activated'
        return TransitionCallbackReturn.SUCCESS

    def _new_buffer(self) -> SceneBuffer:
        return SceneBuffer(**{name: self.get_parameter(name).value for name in BUFFER_LIMITS})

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

    # ------------------------------------------------------------ training
    def _train_loop(self, stop: threading.Event):
        while not stop.is_set():
            scenes, demos, dropped = self.buffer.take_new()
            config, self._config_changed = self._config_changed, False
            request = Step(scenes, demos, dropped, asdict(self.config) if config else None,
                           self.get_parameter('min_scenes').value)
            try:
                answer = self._trainer.step(request)
            except TrainerDied as exc:
                if stop.is_set():              # killed by shutdown(), on purpose
                    return
                self._restart_trainer(exc)
                continue
            self._note_refusals(answer.counts)
            result = answer.result
            if not isinstance(result, Trained):
                self.state = result.reason
                stop.wait(0.5)                 # waits, does not spin a core
                continue
            if result.note:
                self.get_logger().info(result.note)
            self._use_weights(result.weights)
            row = result.row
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
        self._trainer.start(asdict(self.config))
        self.buffer.resend_all()

    def _use_weights(self, weights):
        state = {'config': asdict(self.config),
                 'model_state': {k: torch.from_numpy(v) for k, v in weights.items()}}
        net, _ = network_from_checkpoint(state, self._size)
        with self._inference_lock:
            self._inference_net = net

    # ----------------------------------------------------------- publishing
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
        if not self._trainer.running:
            return None
        path = self.save_path()
        try:
            answer = self._trainer.save(path)
        except TrainerDied as exc:
            self.get_logger().error(f'checkpoint not written: training process died ({exc})')
            return None
        if not isinstance(answer, Saved):
            return None
        self.get_logger().info(f'checkpoint written to {path} (iteration {answer.iteration})')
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

    def shutdown(self):
        """
        End training within about a second, whatever it is doing; nothing is lost.

        An iteration in progress is abandoned (its training process killed): the
        process wrote the checkpoint after the last finished iteration, atomically,
        and the journal holds every input since. Launch sends SIGTERM 5 s after
        SIGINT, and one iteration can take longer.
        """
        self._stop.set()
        self._trainer.close()
        if self._worker is not None and self._worker.is_alive():
            self._worker.join(timeout=0.5)
        if self.buffer.journal is not None:
            self.buffer.journal.close()

    def destroy_node(self):
        """Stop training first: the worker must not publish through destroyed handles."""
        self.shutdown()
        return super().destroy_node()


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM."""
    run_node(LearnerNode, args, before_destroy=LearnerNode.shutdown, name='learner')


if __name__ == '__main__':
    main()
