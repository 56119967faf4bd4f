"""The demonstrator and learner nodes with the rest of the graph, over real DDS."""

import contextlib
import os
import signal
import subprocess
import sys
import time

from deep_learch_ros.graph.scripting import StatusCache
from deep_learch_ros.install_paths import program
from deep_learch_ros.learning.checkpoint import load_checkpoint
from deep_learch_ros.nodes.demonstrator import Demonstrator
from deep_learch_ros.nodes.learner import LearnerNode
from deep_learch_ros.nodes.planner import PlannerNode
from deep_learch_ros.nodes.world_publisher import WorldPublisher
from deep_learch_ros.planning import path_cost
from deep_learch_ros.ros.conversions import make_grid, make_path
from deep_learch_ros.ros.qos import DEMONSTRATIONS, LATCHED
from deep_learch_ros.worlds import generate_dataset
from deep_learch_ros.worlds.generate import params_with
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
import numpy as np
import pytest
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from ros_helpers import ros_env, RosGraph
from std_srvs.srv import Trigger

LEARNER = [Parameter('model', value='conv_only'), Parameter('width', value=8),
           Parameter('inner_steps', value=5), Parameter('min_scenes', value=3),
           Parameter('validation_fraction', value=0.3), Parameter('pending_timeout', value=1.0)]


@pytest.fixture
def graph():
    g = RosGraph()
    yield g
    g.close()


def _world(graph, **extra):
    params = [Parameter('rate', value=0.0), Parameter('size', value=16),
              Parameter('seed', value=9)] + [Parameter(k, value=v) for k, v in extra.items()]
    return graph.add(WorldPublisher(context=graph.context, parameter_overrides=params))


def _expert(graph):
    return graph.add(PlannerNode(context=graph.context, namespace='/expert',
                                 parameter_overrides=[Parameter('cost_topic', value='/true_cost'),
                                                      Parameter('cache_size', value=64)]))


def test_demonstrator_asks_the_expert_and_stamps_paths_with_the_scene(graph):
    _world(graph)
    expert = _expert(graph)
    demonstrator = graph.add(Demonstrator(context=graph.context, parameter_overrides=[
        Parameter('demos_per_scene', value=5)]))
    probe = graph.add(Node('probe', context=graph.context))
    grids, demos = {}, []
    probe.create_subscription(OccupancyGrid, 'true_cost',
                              lambda m: grids.__setitem__(m.info.map_load_time.sec * 10 ** 9
                                                          + m.info.map_load_time.nanosec, m),
                              LATCHED)
    probe.create_subscription(PathMsg, 'demonstrations', demos.append, DEMONSTRATIONS)
    trigger = probe.create_client(Trigger, '/world_publisher/next')
    for _ in range(2):
        graph.call(trigger, Trigger.Request())
    assert graph.spin_until(lambda: len(demos) >= 10, timeout=30)
    from deep_learch_ros.ros.conversions import grid_values, path_points, values_to_cost
    for msg in demos:
        key = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
        assert key in grids, 'a demonstration names no scene'
        info = grids[key].info
        pts = (path_points(msg) - (info.origin.position.x, info.origin.position.y)) \
            / info.resolution
        cost = values_to_cost(grid_values(grids[key]))
        assert np.isfinite(path_cost(cost, pts))
        assert np.hypot(*(pts[-1] - pts[0])) >= 0.25 * 16
    assert demonstrator.counts['published'] == len(demos)
    assert expert.counts['answered'] >= 10
    assert not demonstrator.set_parameters([Parameter('demos_per_scene', value=0)])[0].successful


def _learning_graph(graph, checkpoint, *learner_params):
    """World, expert, demonstrator (6 demos a scene), learner and a probe; returns them."""
    world = _world(graph)
    _expert(graph)
    graph.add(Demonstrator(context=graph.context, parameter_overrides=[
        Parameter('demos_per_scene', value=6)]))
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=LEARNER + [
        Parameter('checkpoint', value=str(checkpoint)), *learner_params]))
    return world, learner, graph.add(Node('probe', context=graph.context))


def test_learner_trains_publishes_and_pairs_strictly_by_stamp(graph, tmp_path):
    checkpoint = tmp_path / 'learner.pt'
    world, learner, probe = _learning_graph(graph, checkpoint)
    learned, occupancy, diagnostics = {}, {}, []
    probe.create_subscription(OccupancyGrid, 'learned_costmap',
                              lambda m: learned.__setitem__('last', m), LATCHED)
    probe.create_subscription(OccupancyGrid, 'occupancy',
                              lambda m: occupancy.__setitem__(m.info.map_load_time.sec, m),
                              LATCHED)
    probe.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    stray = probe.create_publisher(PathMsg, 'demonstrations', DEMONSTRATIONS)
    trigger = probe.create_client(Trigger, '/world_publisher/next')
    for _ in range(5):
        graph.call(trigger, Trigger.Request())
    # A demonstration for a scene nobody published: held, then dropped, never trained on.
    bogus = PathMsg()
    bogus.header.frame_id = 'map'
    bogus.header.stamp = Time(seconds=12345).to_msg()
    for x in (0.2, 0.9):
        pose = PoseStamped()
        pose.pose.position.x = pose.pose.position.y = x
        bogus.poses.append(pose)
    stray.publish(bogus)
    assert graph.spin_until(lambda: learner.iteration >= 2, timeout=120), learner.state
    assert graph.spin_until(lambda: learner.buffer.counts['dropped_unknown_scene'] == 1, 10)
    assert 12345 * 10 ** 9 not in learner.buffer.demos
    assert graph.spin_until(lambda: 'last' in learned and any(
        s.hardware_id == '/learner' for d in diagnostics for s in d.status), 10)
    msg = learned['last']
    newest = max(occupancy)
    ref = occupancy[newest].info
    assert msg.info.map_load_time.sec == newest
    assert (msg.info.width, msg.info.height, msg.info.resolution) == (ref.width, ref.height,
                                                                      ref.resolution)
    assert msg.header.frame_id == 'map'
    values = np.array(msg.data)
    occupied = np.array(occupancy[newest].data) == 100
    assert occupied.any()
    assert (values[occupied] == 100).all()                # known obstacles stay lethal
    free = values[~occupied]
    assert free.min() >= 0 and free.max() <= 99          # learned costs: never lethal/unknown
    # Every node publishes on /diagnostics: read the learner's own status.
    status = [s for d in diagnostics for s in d.status if s.hardware_id == '/learner'][-1]
    keys = {kv.key: kv.value for kv in status.values}
    assert int(keys['scenes']) == world.scene_index == 5
    assert int(keys['demonstrations']) > 0
    save = probe.create_client(Trigger, '/learner/save')
    assert graph.call(save, Trigger.Request(), timeout=60).success
    assert load_checkpoint(str(checkpoint))['iteration'] >= 2


def test_learner_is_a_lifecycle_node_that_checkpoints_when_deactivated(graph, tmp_path):
    from test_nodes_planner_world import _lifecycle
    checkpoint = tmp_path / 'learner.pt'
    _, learner, probe = _learning_graph(graph, checkpoint, Parameter('autostart', value=False))
    learned = []
    probe.create_subscription(OccupancyGrid, 'learned_costmap', learned.append, LATCHED)
    trigger = probe.create_client(Trigger, '/world_publisher/next')
    transition, state = _lifecycle(graph, probe, 'learner')
    assert state() == 'unconfigured' and not learner._trainer.running
    assert transition('configure') and state() == 'inactive'
    for _ in range(4):
        graph.call(trigger, Trigger.Request())
    # Inactive: the input is kept, nothing is trained or published.
    assert graph.spin_until(lambda: learner.buffer.counts['received'] >= 20, 60)
    graph.spin_until(lambda: False, 2.0)
    assert learner.iteration == 0 and not learned and not checkpoint.exists()
    assert transition('activate') and state() == 'active'
    assert graph.spin_until(lambda: learner.iteration >= 2 and learned, 120), learner.state
    assert transition('deactivate') and state() == 'inactive'
    # The iteration in progress, if any, still finishes and is checkpointed; then none.
    graph.spin_until(lambda: False, 8.0)
    stopped = learner.iteration
    assert load_checkpoint(str(checkpoint))['iteration'] == stopped
    graph.spin_until(lambda: False, 4.0)
    assert learner.iteration == stopped
    process = learner._trainer._process
    assert transition('cleanup') and state() == 'unconfigured'
    assert not process.is_alive() and not learner._trainer.running
    assert transition('configure') and transition('activate')   # resumes from the file
    assert graph.spin_until(lambda: learner.iteration > stopped, 120), learner.state


def _set(graph, probe, node, **values):
    """Set parameters through the node's real ~/set_parameters; return the results."""
    from rcl_interfaces.srv import SetParameters
    client = probe.create_client(SetParameters, f'/{node}/set_parameters')
    request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
    return graph.call(client, request).results


def test_learner_settings_change_at_run_time_and_resume_keeps_the_network(graph, tmp_path):
    checkpoint = tmp_path / 'learner.pt'
    _, learner, probe = _learning_graph(graph, checkpoint)
    trigger = probe.create_client(Trigger, '/world_publisher/next')
    for _ in range(5):
        graph.call(trigger, Trigger.Request())
    assert graph.spin_until(lambda: learner.iteration >= 1, 120), learner.state
    assert load_checkpoint(str(checkpoint))['config']['inner_steps'] == 5
    # Optimisation settings: accepted, and the training process trains with them.
    assert all(r.successful for r in _set(graph, probe, 'learner', inner_steps=7,
                                          margin_scale=0.3))
    changed_at = learner.iteration
    assert graph.spin_until(lambda: learner.iteration >= changed_at + 2, 120), learner.state
    config = load_checkpoint(str(checkpoint))['config']
    assert (config['inner_steps'], config['margin_scale']) == (7, 0.3)
    # What makes the network is read-only; what TrainConfig refuses is refused, kept.
    width, = _set(graph, probe, 'learner', width=16)
    schedule, = _set(graph, probe, 'learner', eta_schedule='cosine')
    assert not width.successful and not schedule.successful and 'eta_schedule' in schedule.reason
    assert learner.get_parameter('eta_schedule').value == 'constant'
    # A lowered buffer limit holds at once, and what it drops is counted.
    dropped = learner.buffer.counts['dropped_overflow']
    assert all(r.successful for r in _set(graph, probe, 'learner', max_scenes=2))
    assert len(learner.buffer.scenes) == 2
    assert learner.buffer.counts['dropped_overflow'] > dropped
    # Restarted with other optimisation settings, the learner resumes its network.
    graph.remove(learner)
    stopped = load_checkpoint(str(checkpoint))['iteration']
    again = graph.add(LearnerNode(context=graph.context, parameter_overrides=LEARNER + [
        Parameter('checkpoint', value=str(checkpoint)), Parameter('inner_steps', value=9)]))
    assert graph.spin_until(lambda: again.iteration > stopped, 120), again.state
    assert not (tmp_path / 'learner.pt.refused').exists()
    assert load_checkpoint(str(checkpoint))['config']['inner_steps'] == 9


def test_learner_saves_on_request_without_a_checkpoint_parameter(graph, tmp_path,
                                                                 monkeypatch):
    monkeypatch.setenv('ROS_HOME', str(tmp_path / 'ros_home'))
    _world(graph)
    _expert(graph)
    graph.add(Demonstrator(context=graph.context, parameter_overrides=[
        Parameter('demos_per_scene', value=6)]))
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=LEARNER))
    probe = graph.add(Node('probe', context=graph.context))
    save = probe.create_client(Trigger, '/learner/save')
    answer = graph.call(save, Trigger.Request(), timeout=60)
    assert not answer.success and 'no iteration' in answer.message
    trigger = probe.create_client(Trigger, '/world_publisher/next')
    for _ in range(4):
        graph.call(trigger, Trigger.Request())
    assert graph.spin_until(lambda: learner.iteration >= 1, 120), learner.state
    answer = graph.call(save, Trigger.Request(), timeout=60)
    expected = tmp_path / 'ros_home' / 'deep_learch_ros' / 'learner.pt'
    assert answer.success and str(expected) in answer.message
    assert load_checkpoint(str(expected))['iteration'] >= 1


@pytest.mark.parametrize('name, value, reason', [
    ('eta', 0.0, 'eta'),                                 # below its range
    ('eta_schedule', 'cosine', "eta_schedule must be 'constant' or 'inverse'"),
    ('max_scenes', 0, 'max_scenes'),
    ('max_demos_per_scene', -3, 'max_demos_per_scene'),
    ('pending_timeout', 0.0, 'pending_timeout'),
    ('device', 'tpu', 'device must be cpu, cuda or auto'),
])
def test_learner_refuses_bad_settings(name, value, reason):
    graph = RosGraph()
    try:
        with pytest.raises((ValueError, ParameterException), match=reason):
            LearnerNode(context=graph.context, parameter_overrides=[Parameter(name, value=value)])
    finally:
        graph.close()


def _diagnostic_iteration(env, timeout):
    """Wait (in a child process) for the learner's diagnostics; return its iteration."""
    code = (
        'import rclpy, sys, time\n'
        'from diagnostic_msgs.msg import DiagnosticArray\n'
        'rclpy.init(); node = rclpy.create_node("probe"); seen = []\n'
        'node.create_subscription(DiagnosticArray, "/diagnostics", seen.append, 10)\n'
        f'deadline = time.monotonic() + {timeout}\n'
        'while time.monotonic() < deadline:\n'
        '    rclpy.spin_once(node, timeout_sec=0.2)\n'
        '    its = [int(kv.value) for m in seen for s in m.status for kv in s.values\n'
        '           if kv.key == "iteration"]\n'
        f'    if its and max(its) >= {{need}}:\n'
        '        print(max(its)); break\n'
        'else:\n'
        '    sys.exit("no iteration")\n')
    return code


def _run_probe(env, need, timeout=150):
    code = _diagnostic_iteration(env, timeout).replace('{need}', str(need))
    proc = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, timeout=timeout + 30)
    assert proc.returncode == 0, proc.stderr
    return int(proc.stdout.strip())


def test_learner_process_checkpoints_on_sigint_and_resumes(tmp_path):
    env = ros_env()
    checkpoint = tmp_path / 'learner.pt'
    learner_args = [program('learner'), '--ros-args', '-p', 'model:=conv_only',
                    '-p', 'width:=8', '-p', 'inner_steps:=5', '-p', 'min_scenes:=3',
                    '-p', f'checkpoint:={checkpoint}']
    others = [
        [program('world_publisher'), '--ros-args', '-p', 'size:=16', '-p', 'rate:=4.0'],
        [program('planner'), '--ros-args', '-r', '__ns:=/expert', '-p',
         'cost_topic:=/true_cost'],
        [program('demonstrator'), '--ros-args', '-p', 'demos_per_scene:=5'],
    ]
    start = lambda cmd: subprocess.Popen(cmd, env=env, start_new_session=True,  # noqa: E731
                                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    procs = [start(cmd) for cmd in others]
    learner = start(learner_args)
    try:
        first = _run_probe(env, 2)
        os.killpg(learner.pid, signal.SIGINT)
        assert learner.wait(timeout=120) == 0, learner.stdout.read().decode()[-3000:]
        saved = load_checkpoint(str(checkpoint))['iteration']
        assert saved >= first
        learner = start(learner_args)
        resumed = _run_probe(env, saved + 1)
        assert resumed >= saved + 1
    finally:
        for proc in procs + [learner]:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        for proc in procs + [learner]:
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
    assert b'resuming from' in learner.stdout.read()


def _feed_learner(graph):
    """Send a learner process 4 scenes of 16x16, then their 20 demonstrations."""
    node = graph.add(Node('source', context=graph.context))
    status = StatusCache(node)
    occ_pub = node.create_publisher(OccupancyGrid, 'occupancy', LATCHED)
    demo_pub = node.create_publisher(PathMsg, 'demonstrations', DEMONSTRATIONS)
    assert graph.spin_until(lambda: demo_pub.get_subscription_count() > 0, 90)
    data = generate_dataset('fully_observable', 4, 5, params_with(16))
    for k in range(data.n_scenes):
        occ_pub.publish(make_grid(data.occupancy[k], 0.1, (0.0, 0.0), 'map',
                                  Time(seconds=100 + k).to_msg()))
        # Bounded, not timed: under a loaded suite the learner's status came after 20 s once.
        assert graph.spin_until(lambda: status.get('/learner', 'scenes') == k + 1, 60)
    for d in range(data.n_demos):
        demo_pub.publish(make_path(0.1 * data.demo(d), 'map',
                                   Time(seconds=100 + int(data.demo_scene[d])).to_msg()))
    return status, data


def test_learner_killed_mid_iteration_comes_back_with_all_its_input(tmp_path):
    env = ros_env()
    graph = RosGraph(domain_id=int(env['ROS_DOMAIN_ID']))
    checkpoint = tmp_path / 'learner.pt'
    args = [program('learner'), '--ros-args', '-p', 'model:=conv_only', '-p', 'width:=8',
            '-p', 'inner_steps:=20', '-p', 'min_scenes:=3', '-p', f'checkpoint:={checkpoint}']
    log = open(tmp_path / 'learner.log', 'wb')
    start = lambda: subprocess.Popen(args, env=env, start_new_session=True,  # noqa: E731
                                     stdout=log, stderr=subprocess.STDOUT)
    learner = start()
    try:
        status, data = _feed_learner(graph)
        assert graph.spin_until(lambda: status.get('/learner', 'iteration') >= 2, 120), \
            status.by_node
        assert status.get('/learner', 'received') == data.n_demos
        os.killpg(learner.pid, signal.SIGKILL)       # the training process with it
        learner.wait(timeout=30)
        seen = status.get('/learner', 'iteration')
        status.by_node.clear()
        # Nothing is sent again: the restarted learner has it all from its journal. Its
        # checkpoint is written after every iteration, before the status that reports
        # it, so it resumes at the iteration the status said or one past it (a kill
        # between the two): that first status has no trainer counts yet.
        learner = start()
        assert graph.spin_until(lambda: status.get('/learner', 'scenes') >= 0, 90)
        assert status.get('/learner', 'scenes') == data.n_scenes
        assert status.get('/learner', 'received') == data.n_demos
        resumed = status.get('/learner', 'iteration')
        assert resumed >= seen
        # An iteration trained after the restart: on all the journal's demonstrations.
        assert graph.spin_until(lambda: status.get('/learner', 'iteration') > resumed, 120)
        assert status.get('/learner', 'demonstrations') == data.n_demos
    finally:
        if learner.poll() is None:
            os.killpg(learner.pid, signal.SIGINT)
        assert learner.wait(timeout=60) == 0
        graph.close()
        log.close()
    assert b'resuming from' in (tmp_path / 'learner.log').read_bytes()


def _group_alive(pgid: int, wait: float = 2.0) -> bool:
    # multiprocessing's resource tracker leaves once its last client is gone.
    deadline = time.monotonic() + wait
    while True:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return False
        if time.monotonic() > deadline:
            return True
        time.sleep(0.1)


def _alive(pid: int) -> bool:
    # A zombie (nobody reaped it yet) is dead too.
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


@contextlib.contextmanager
def _learner_mid_iteration(tmp_path):
    """
    Start a learner process, feed it 4 scenes; yield it when in its second iteration.

    Yields (learner process, status cache, checkpoint path); afterwards nothing of the
    learner's process group is left.
    """
    env = ros_env()
    graph = RosGraph(domain_id=int(env['ROS_DOMAIN_ID']))
    checkpoint = tmp_path / 'learner.pt'
    args = [program('learner'), '--ros-args', '-p', 'model:=conv_only', '-p', 'width:=8',
            '-p', 'inner_steps:=200', '-p', 'min_scenes:=3', '-p', 'train_threads:=1',
            '-p', f'checkpoint:={checkpoint}']
    with open(tmp_path / 'learner.log', 'wb') as log:
        learner = subprocess.Popen(args, env=env, start_new_session=True, stdout=log,
                                   stderr=subprocess.STDOUT)
        try:
            status, _ = _feed_learner(graph)
            assert graph.spin_until(lambda: status.get('/learner', 'iteration') >= 1, 150), \
                str(status.by_node)
            # The next iteration starts at once and lasts as long as the first did.
            graph.spin_until(lambda: False, 1.0)
            yield learner, status, checkpoint
        finally:
            for sig in (signal.SIGINT, signal.SIGKILL):      # whatever is left of the group
                try:
                    os.killpg(learner.pid, sig)
                    learner.wait(timeout=30)
                except (ProcessLookupError, subprocess.TimeoutExpired):
                    pass
            graph.close()


@pytest.mark.alone      # timed: by itself, after the parallel part
def test_learner_stops_within_two_seconds_in_the_middle_of_an_iteration(tmp_path):
    # Iterations of several seconds (launch escalates to SIGTERM 5 s after SIGINT): the
    # learner abandons the one in progress, exits 0 with its training process gone, and
    # the checkpoint holds the last finished iteration.
    with _learner_mid_iteration(tmp_path) as (learner, status, checkpoint):
        first = status.get('/learner', 'iteration')
        started = time.monotonic()
        os.killpg(learner.pid, signal.SIGINT)        # SIGTERM takes the same path
        code = learner.wait(timeout=30)
        took = time.monotonic() - started
        assert code == 0
        assert took < 2.0, f'{took:.2f} s to stop'
        assert not _group_alive(learner.pid), 'the training process outlived the node'
        assert load_checkpoint(str(checkpoint))['iteration'] >= first
        assert status.get('/learner', 'iteration') == first, 'the test needs longer iterations'
    assert b'training process died' not in (tmp_path / 'learner.log').read_bytes()


@pytest.mark.alone      # timed: by itself, after the parallel part
def test_the_training_process_ends_with_a_learner_killed_mid_iteration(tmp_path):
    # SIGKILL to the learner alone (not its group): its training process, in the middle
    # of an iteration, must not train on as an orphan.
    with _learner_mid_iteration(tmp_path) as (learner, status, checkpoint):
        children = subprocess.run(['pgrep', '-P', str(learner.pid), '-f', 'spawn_main'],
                                  capture_output=True, text=True).stdout.split()
        assert len(children) == 1, children
        # train_threads 1 holds past the first iteration: with torch's count set alone the
        # trainer would compute with 2 threads from then on (threads.limit_threads).
        assert status.get('/learner', 'train_threads') == 1
        trainer = int(children[0])
        os.kill(learner.pid, signal.SIGKILL)
        learner.wait(timeout=10)
        deadline = time.monotonic() + 2.0
        while _alive(trainer) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(trainer), 'the training process outlived its learner by 2 s'
        assert load_checkpoint(str(checkpoint))['iteration'] >= 1


def test_learner_keeps_a_corrupt_journal_and_checkpoint_aside(tmp_path):
    graph = RosGraph()
    checkpoint = tmp_path / 'learner.pt'
    checkpoint.write_bytes(b'not a checkpoint at all')
    journal = tmp_path / 'learner.journal'
    journal.write_bytes(b'garbage that is no journal')
    try:
        learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=LEARNER + [
            Parameter('checkpoint', value=str(checkpoint))]))
        assert learner.iteration == 0                        # not resumed from garbage
        assert (tmp_path / 'learner.journal.refused').read_bytes() == \
            b'garbage that is no journal'                    # kept, not overwritten
        assert journal.read_bytes().startswith(b'DLJRNL01')  # a new, empty journal
        assert learner.buffer.counts['scenes'] == 0
    finally:
        graph.close()


def test_demonstrator_waits_out_a_planner_restart_and_skips_no_scene(graph):
    _world(graph)
    demonstrator = graph.add(Demonstrator(context=graph.context, parameter_overrides=[
        Parameter('demos_per_scene', value=4)]))
    probe = graph.add(Node('probe', context=graph.context))
    probe.create_subscription(PathMsg, 'demonstrations', lambda m: None, DEMONSTRATIONS)
    trigger = probe.create_client(Trigger, '/world_publisher/next')
    expert = _expert(graph)
    graph.call(trigger, Trigger.Request())
    assert graph.spin_until(lambda: demonstrator.counts['published'] == 4, 30)
    # The expert goes away; two scenes come while it is down, then a new one starts.
    graph.executor.remove_node(expert)
    graph.nodes.remove(expert)
    expert.destroy_node()
    for _ in range(2):
        graph.call(trigger, Trigger.Request())
    assert graph.spin_until(lambda: demonstrator.counts['scenes'] == 3, 10)
    graph.spin_until(lambda: False, 2.0)
    assert demonstrator.counts['published'] == 4
    _expert(graph)                # it gets the scenes' maps it never saw (50-deep history)
    assert graph.spin_until(lambda: demonstrator.counts['published'] == 12, 60), \
        demonstrator.counts
    assert demonstrator.counts['given_up'] == 0


def test_demonstrator_queue_is_bounded_while_nobody_listens(graph):
    world = _world(graph)
    demonstrator = graph.add(Demonstrator(context=graph.context, parameter_overrides=[
        Parameter('demos_per_scene', value=20), Parameter('max_queued', value=30)]))
    probe = graph.add(Node('probe', context=graph.context))
    trigger = probe.create_client(Trigger, '/world_publisher/next')
    for _ in range(5):
        graph.call(trigger, Trigger.Request())
    assert graph.spin_until(lambda: demonstrator.counts['scenes'] == 5, 20)
    assert world.scene_index == 5
    # No learner: nothing is sent; 100 pairs drawn (some maybe given up), 30 kept.
    drawn = 100 - demonstrator.counts['given_up']
    assert len(demonstrator._queue) == 30
    assert demonstrator.counts['queue_dropped'] == drawn - 30
    assert demonstrator.counts['requested'] == 0


def test_demonstrator_counts_a_scene_once_its_requests_are_queued(graph, monkeypatch):
    """A reader on another thread never sees a scene counted before its pairs are queued."""
    import deep_learch_ros.nodes.demonstrator as demonstrator_module
    real_draw = demonstrator_module.draw_pairs

    def slow_draw(*args, **kwargs):
        time.sleep(0.3)        # widen the window a reader could fall into
        return real_draw(*args, **kwargs)
    monkeypatch.setattr(demonstrator_module, 'draw_pairs', slow_draw)
    _world(graph)
    demonstrator = graph.add(Demonstrator(context=graph.context, parameter_overrides=[
        Parameter('demos_per_scene', value=20), Parameter('max_queued', value=30)]))
    probe = graph.add(Node('probe', context=graph.context))
    trigger = probe.create_client(Trigger, '/world_publisher/next')
    seen = []

    def record():
        # Every scene counted has its 20 pairs accounted for: queued, dropped or given up.
        counts = dict(demonstrator.counts)
        seen.append((counts['scenes'], len(demonstrator._queue) + counts['queue_dropped']
                     + counts['given_up']))
        return counts['scenes'] == 3
    for _ in range(3):
        graph.call(trigger, Trigger.Request())
    assert graph.spin_until(record, 20)
    assert seen and all(accounted >= 20 * scenes for scenes, accounted in seen), seen


def test_whole_graph_learns_validation_loss_falls_over_iterations(tmp_path):
    """
    The five node processes of ``deep-learch-graph`` with the shipped config, scripted.

    24 scenes on request, 10 demonstrations each through the expert planner, the
    learner (config defaults; training waits for all 24 scenes) for 5 iterations: the
    validation loss of the 5th is below the 1st's. (With the shipped margin a = 0.1 the
    loss is about a tenth of the paper margin's; passed 4 of 4 runs alone, about 36 s
    each. On a machine loaded by two training runs it reached 4 iterations in 240 s,
    and it failed so in a clean clone's suite run beside one: the wait is 480 s.)
    """
    from deep_learch_ros.graph.runner import default_config, start_graph, stop_graph
    from deep_learch_ros.graph.runner import Watcher
    env = ros_env()
    n_scenes = 24
    procs = start_graph(default_config(), env, str(tmp_path), extra={
        'world_publisher': ['-p', 'rate:=0.0', '-p', 'seed:=5'],
        'demonstrator': ['-p', 'demos_per_scene:=10'],
        'learner': ['-p', f'min_scenes:={n_scenes}']})
    graph = RosGraph(domain_id=int(env['ROS_DOMAIN_ID']))
    try:
        watcher = graph.add(Watcher(context=graph.context))
        assert graph.spin_until(lambda: watcher.diagnostics, 60), 'no learner diagnostics'
        for _ in range(n_scenes):
            graph.call(watcher.next_scene, Trigger.Request(), timeout=30)
        assert graph.spin_until(lambda: max(watcher.val_loss, default=0) >= 5, 480), \
            watcher.diagnostics
        assert graph.spin_until(lambda: watcher.diagnostics.get('received') == 10 * n_scenes,
                                10), watcher.diagnostics
    finally:
        graph.close()
        codes = stop_graph(procs)
    losses = watcher.val_loss
    assert sorted(losses)[:5] == [1, 2, 3, 4, 5], losses
    assert losses[5] < losses[1], losses
    assert watcher.diagnostics['dropped_unknown_scene'] == 0
    assert codes == [0] * 5, codes


def test_demonstrator_holds_its_requests_until_a_learner_listens(graph):
    """Demonstrations are volatile: none is made while nobody subscribes to them."""
    _world(graph)
    _expert(graph)
    demonstrator = graph.add(Demonstrator(context=graph.context, parameter_overrides=[
        Parameter('demos_per_scene', value=3)]))
    probe = graph.add(Node('probe', context=graph.context))
    trigger = probe.create_client(Trigger, '/world_publisher/next')
    for _ in range(2):
        graph.call(trigger, Trigger.Request())
    assert graph.spin_until(lambda: demonstrator.counts['scenes'] == 2, 10)
    graph.spin_until(lambda: False, 1.5)
    assert demonstrator.counts['requested'] == 0 and demonstrator.counts['published'] == 0
    heard = []
    probe.create_subscription(PathMsg, 'demonstrations', heard.append, DEMONSTRATIONS)
    assert graph.spin_until(lambda: len(heard) == 6, 30), demonstrator.counts
    assert demonstrator.counts['published'] == 6 and demonstrator.counts['given_up'] == 0
