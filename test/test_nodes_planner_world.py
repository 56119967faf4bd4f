"""The planner and world_publisher nodes over real DDS: in-process and as processes."""

import signal
import subprocess
import sys
import time

from deep_learch_ros.install_paths import program
from deep_learch_ros.nodes.planner import PlannerNode
from deep_learch_ros.nodes.world_publisher import WorldPublisher
from deep_learch_ros.planning import plan
from deep_learch_ros.ros.conversions import (cost_to_values, make_grid, make_pose, path_points,
                                             values_to_cost)
from deep_learch_ros.ros.qos import LATCHED
from deep_learch_ros.worlds import make_scene
from deep_learch_ros.worlds.generate import params_with, scene_streams
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetPlan
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from ros_helpers import ros_env, RosGraph
from std_srvs.srv import Trigger

RESOLUTION = 0.5
ORIGIN = (-3.0, 2.0)


@pytest.fixture
def graph():
    g = RosGraph()
    yield g
    g.close()


def _request(start, goal, tolerance=0.0):
    req = GetPlan.Request()
    req.start, req.goal, req.tolerance = start, goal, tolerance
    return req


def _to_metres(x, y):
    return ORIGIN[0] + RESOLUTION * x, ORIGIN[1] + RESOLUTION * y


@pytest.fixture
def cost_values():
    rng = np.random.default_rng(0)
    cost = rng.uniform(1, 9, (20, 24))
    cost[5:15, 10] = np.inf
    return cost_to_values(cost)


def test_planner_answers_like_the_core_planner_on_a_latched_map(graph, cost_values):
    pub_node = graph.add(Node('map_source', context=graph.context))
    pub = pub_node.create_publisher(OccupancyGrid, 'learned_costmap', LATCHED)
    stamp = Time(seconds=100).to_msg()
    pub.publish(make_grid(cost_values, RESOLUTION, ORIGIN, 'map', stamp))
    # The planner starts after the map was published: transient_local delivers it.
    planner = graph.add(PlannerNode(context=graph.context))
    assert graph.spin_until(lambda: planner.counts['maps'] == 1)
    client = pub_node.create_client(GetPlan, 'get_plan')
    cost = values_to_cost(cost_values)
    rng = np.random.default_rng(1)
    # Random pairs, then a long plan and a short one: the planner refills the
    # PoseStamped objects of its last reply, so a reply must hold its own poses alone.
    pairs = [rng.uniform(0, 1, (2, 2)) * (24, 20) for _ in range(5)]
    pairs += [np.array([(0.5, 0.5), (23.5, 19.5)]), np.array([(12.5, 1.5), (13.5, 2.5)])]
    lengths = []
    for start, goal in pairs:
        if not (np.isfinite(cost[int(start[1]), int(start[0])])
                and np.isfinite(cost[int(goal[1]), int(goal[0])])):
            continue
        expected = plan(cost, start, goal)
        answer = graph.call(client, _request(make_pose(*_to_metres(*start)),
                                             make_pose(*_to_metres(*goal))))
        got = path_points(answer.plan)
        np.testing.assert_allclose(got, ORIGIN + RESOLUTION * expected.path, atol=1e-9)
        assert answer.plan.header.frame_id == 'map'
        assert answer.plan.header.stamp == stamp
        # Each pose faces from its neighbour before to its neighbour after.
        n = len(got)
        along = (got[np.minimum(np.arange(1, n + 1), n - 1)]
                 - got[np.maximum(np.arange(-1, n - 1), 0)])
        quat = np.array([(p.pose.orientation.z, p.pose.orientation.w) for p in answer.plan.poses])
        np.testing.assert_allclose(quat, np.c_[np.sin(0.5 * np.arctan2(along[:, 1], along[:, 0])),
                                               np.cos(0.5 * np.arctan2(along[:, 1], along[:, 0]))],
                                   atol=1e-12)
        lengths.append(n)
    assert lengths[-1] < lengths[-2] and len(lengths) >= 4


def _lifecycle(graph, client_node, node_name):
    """Return (transition(label) -> success, state() -> label) over the node's services."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    change = client_node.create_client(ChangeState, f'/{node_name}/change_state')
    get = client_node.create_client(GetState, f'/{node_name}/get_state')
    ids = {'configure': Transition.TRANSITION_CONFIGURE,
           'activate': Transition.TRANSITION_ACTIVATE,
           'deactivate': Transition.TRANSITION_DEACTIVATE,
           'cleanup': Transition.TRANSITION_CLEANUP}

    def transition(label):
        request = ChangeState.Request()
        request.transition.id = ids[label]
        return graph.call(change, request, timeout=30).success

    def state():
        return graph.call(get, GetState.Request()).current_state.label
    return transition, state


def test_planner_is_a_lifecycle_node_a_manager_brings_up_and_down(graph, cost_values):
    source = graph.add(Node('map_source', context=graph.context))
    pub = source.create_publisher(OccupancyGrid, 'learned_costmap', LATCHED)
    pub.publish(make_grid(cost_values, RESOLUTION, ORIGIN, 'map', Time(seconds=100).to_msg()))
    planner = graph.add(PlannerNode(context=graph.context, parameter_overrides=[
        Parameter('autostart', value=False)]))
    transition, state = _lifecycle(graph, source, 'planner')
    client = source.create_client(GetPlan, 'get_plan')
    query = _request(make_pose(*_to_metres(1.5, 1.5)), make_pose(*_to_metres(20.5, 17.5)))
    assert state() == 'unconfigured'
    assert not client.wait_for_service(timeout_sec=1.0)      # nothing served yet
    assert transition('configure') and state() == 'inactive'
    assert graph.spin_until(lambda: planner.counts['maps'] == 1)
    assert graph.call(client, query).plan.poses == []         # inactive: refused
    assert planner.counts['refused_inactive'] == 1
    assert transition('activate') and state() == 'active'
    assert len(graph.call(client, query).plan.poses) > 1
    assert transition('deactivate') and state() == 'inactive'
    assert graph.call(client, query).plan.poses == []
    assert transition('cleanup') and state() == 'unconfigured'
    assert graph.spin_until(lambda: source.count_subscribers('/learned_costmap') == 0)
    assert transition('configure') and transition('activate')  # and back up again
    assert graph.spin_until(lambda: planner.counts['maps'] == 2)
    assert len(graph.call(client, query).plan.poses) > 1


def test_planner_refuses_what_it_cannot_answer_and_keeps_going(graph, cost_values):
    client_node = graph.add(Node('client', context=graph.context))
    planner = graph.add(PlannerNode(context=graph.context))
    client = client_node.create_client(GetPlan, 'get_plan')
    ok_start, ok_goal = make_pose(*_to_metres(1, 1)), make_pose(*_to_metres(20, 18))
    assert graph.call(client, _request(ok_start, ok_goal)).plan.poses == []   # no map yet
    pub = client_node.create_publisher(OccupancyGrid, 'learned_costmap', LATCHED)
    stamp = Time(seconds=7).to_msg()
    pub.publish(make_grid(cost_values, RESOLUTION, ORIGIN, 'map', stamp))
    assert graph.spin_until(lambda: planner.counts['maps'] == 1)
    # The reason reaches /rosout in the API's units, metres (the log is throttled: 2 s).
    from rcl_interfaces.msg import Log
    logs = []
    client_node.create_subscription(Log, '/rosout', logs.append, 100)
    graph.spin_until(lambda: False, 2.1)
    assert graph.call(client, _request(make_pose(*_to_metres(-5, 1)), ok_goal)).plan.poses == []
    said = 'start (-5.500, 2.500) m outside the map [-3.000, 9.000] x [2.000, 12.000] m'
    assert graph.spin_until(lambda: any(said in m.msg for m in logs), 5), \
        [m.msg for m in logs]
    bad = [
        _request(ok_start, make_pose(*_to_metres(10.5, 10.5))),             # in the wall
        _request(make_pose(*_to_metres(1, 1), 'odom'), ok_goal),      # another frame
        _request(make_pose(*_to_metres(1, 1), stamp=Time(seconds=8).to_msg()), ok_goal),
        _request(ok_start, ok_goal, tolerance=-1.0),
        _request(ok_start, ok_goal, tolerance=float('nan')),
    ]
    for req in bad:
        assert graph.call(client, req).plan.poses == []
    assert planner.counts['refused'] == 7
    assert planner.counts['refused_planning'] == 2
    # A stamped request for the cached map, and a plain one, are answered.
    stamped = _request(make_pose(*_to_metres(1, 1), stamp=stamp), ok_goal)
    assert len(graph.call(client, stamped).plan.poses) > 1
    assert len(graph.call(client, _request(ok_start, ok_goal)).plan.poses) > 1
    result = planner.set_parameters([Parameter('cache_size', value=0)])
    assert not result[0].successful and 'cache_size' in result[0].reason
    assert planner.get_parameter('cache_size').value == 16


def test_world_publisher_latches_scenes_with_one_stamp(graph):
    world = graph.add(WorldPublisher(context=graph.context, parameter_overrides=[
        Parameter('rate', value=0.0), Parameter('dataset', value='moving_object'),
        Parameter('size', value=16), Parameter('seed', value=3)]))
    client_node = graph.add(Node('client', context=graph.context))
    trigger = client_node.create_client(Trigger, '/world_publisher/next')
    assert graph.call(trigger, Trigger.Request()).message == 'published scene 0'
    assert graph.call(trigger, Trigger.Request()).message == 'published scene 1'
    got = {}
    # Subscribing late: transient_local hands over the latest scene on each topic.
    for topic in ('occupancy', 'true_cost'):
        client_node.create_subscription(OccupancyGrid, topic,
                                        lambda msg, t=topic: got.__setitem__(t, msg), LATCHED)
    assert graph.spin_until(lambda: len(got) == 2)
    assert got['occupancy'].info.map_load_time == got['true_cost'].info.map_load_time
    scene = make_scene('moving_object', scene_streams(3, 1)[0], params_with(16))
    occupancy = np.array(got['occupancy'].data, dtype=np.int8).reshape(16, 16)
    np.testing.assert_array_equal(occupancy, scene.occupancy)
    cost = np.array(got['true_cost'].data, dtype=np.int8).reshape(16, 16)
    np.testing.assert_array_equal(cost, cost_to_values(scene.true_cost))
    assert world.scene_index == 2
    assert not world.set_parameters([Parameter('rate', value=-1.0)])[0].successful


@pytest.mark.parametrize('sig, repeats, executor', [
    (signal.SIGINT, 1, 'events'), (signal.SIGTERM, 1, 'events'), (signal.SIGINT, 2, 'events'),
    (signal.SIGINT, 1, 'single')])
def test_node_processes_talk_over_dds_and_exit_cleanly(sig, repeats, executor):
    """
    Every node exits 0 on a stop signal; a repeated one (launch re-sends SIGINT) too.

    The planner spins either executor its ``executor`` parameter names.
    """
    env = ros_env()
    commands = [
        [program('world_publisher'), '--ros-args', '-p', 'rate:=5.0', '-p', 'size:=16'],
        [program('planner'), '--ros-args', '-p', 'cost_topic:=true_cost',
         '-p', f'executor:={executor}'],
        [program('demonstrator'), '--ros-args', '-p', 'planner_service:=/get_plan'],
        [program('learner'), '--ros-args', '-p', 'min_scenes:=1000'],
    ]
    procs = [subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT) for cmd in commands]
    try:
        probe = subprocess.run(
            [sys.executable, '-c', PROBE], env=env, capture_output=True, text=True, timeout=150)
        assert probe.returncode == 0, probe.stdout + probe.stderr
        assert int(probe.stdout.strip()) > 1
    finally:
        for _ in range(repeats):
            for proc in procs:
                if proc.poll() is None:
                    proc.send_signal(sig)
            time.sleep(0.05)
        codes = [proc.wait(timeout=30) for proc in procs]
    assert codes == [0, 0, 0, 0], [p.stdout.read().decode()[-2000:] for p in procs]


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_stop_signal_during_a_nodes_imports_ends_it_with_0(sig):
    # 0.3 s in, every node is still importing (the learner torch): no traceback, status 0.
    env = ros_env()
    procs = [subprocess.Popen([program(name)], env=env, start_new_session=True,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
             for name in ('world_publisher', 'planner', 'demonstrator', 'learner')]
    time.sleep(0.3)
    for proc in procs:
        proc.send_signal(sig)
    outputs = [proc.communicate(timeout=30)[0].decode() for proc in procs]
    assert [proc.returncode for proc in procs] == [0, 0, 0, 0], outputs
    assert not any('Traceback' in out for out in outputs), outputs


PROBE = """
import sys, time
import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.srv import GetPlan
rclpy.init()
node = rclpy.create_node('probe')
client = node.create_client(GetPlan, 'get_plan')
assert client.wait_for_service(timeout_sec=60), 'no get_plan service'
deadline = time.monotonic() + 60
while time.monotonic() < deadline:
    req = GetPlan.Request()
    for pose, (x, y) in ((req.start, (0.05, 0.05)), (req.goal, (1.55, 1.55))):
        pose.header.frame_id = 'map'
        pose.pose.position.x, pose.pose.position.y = x, y
    future = client.call_async(req)
    rclpy.spin_until_future_complete(node, future, timeout_sec=10)
    if future.result() is not None and len(future.result().plan.poses) > 1:
        print(len(future.result().plan.poses))
        break
    time.sleep(0.2)
else:
    sys.exit('never got a plan')
# Signals are for running nodes: one killed while still importing torch dies the
# default way, as any Python process does.
names = {'world_publisher', 'planner', 'demonstrator', 'learner'}
while time.monotonic() < deadline + 60 and names - set(node.get_node_names()):
    rclpy.spin_once(node, timeout_sec=0.2)
if names - set(node.get_node_names()):
    sys.exit(f'never saw {names - set(node.get_node_names())}')
node.destroy_node()
rclpy.shutdown()
"""


HANGING_TEARDOWN = """
import time
from rclpy.node import Node
from deep_learch_ros.ros.spin import run_node
run_node(lambda: Node('hangs'), before_destroy=lambda node: time.sleep(30))
"""


@pytest.mark.alone      # timed: by itself, after the parallel part
def test_a_teardown_that_hangs_is_cut_short_within_two_seconds():
    # Once in 20 Ctrl-Cs under ros2 launch a node's teardown hung in the middle layer
    # until launch's SIGKILL; the process ends within TEARDOWN_S of the signal instead.
    proc = subprocess.Popen([sys.executable, '-c', HANGING_TEARDOWN], env=ros_env(),
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(3.0)                       # up and spinning
        assert proc.poll() is None
        started = time.monotonic()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        took = time.monotonic() - started
    finally:
        if proc.poll() is None:
            proc.kill()
    assert took < 2.0, f'{took:.2f} s'
    assert 'teardown not finished' in proc.stderr.read()
