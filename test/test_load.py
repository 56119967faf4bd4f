"""
Load, short versions (the long ones are ``bench/load.py``).

Bursts of GetPlan requests, of demonstrations, and a 50 Hz scene stream, against
node processes started from the console scripts. Nothing is lost without a count,
memory stays within the caps.
"""

import time

from deep_learch_ros.graph.scripting import cpu_seconds, NodeProcesses, rss_mb, StatusCache
from deep_learch_ros.online_training.scene_buffer import SceneBuffer
from deep_learch_ros.planning import plan, PlanningError
from deep_learch_ros.ros.conversions import (cost_to_values, make_grid, make_path, make_pose,
                                             metres_to_grid, values_to_cost)
from deep_learch_ros.ros.qos import DEMONSTRATIONS, LATCHED, SERVICE_QUEUE
from nav_msgs.msg import OccupancyGrid, Path as PathMsg
from nav_msgs.srv import GetPlan
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.time import Time
from ros_helpers import ros_env, RosGraph

# Timed or loaded: run by itself, after make test's parallel part (setup.cfg's markers).
pytestmark = pytest.mark.alone


@pytest.fixture
def setup(tmp_path):
    env = ros_env()
    graph = RosGraph(domain_id=int(env['ROS_DOMAIN_ID']))
    procs = NodeProcesses(env, str(tmp_path))
    yield graph, procs
    graph.close()
    procs.stop()


def test_scene_buffer_caps_hold_and_every_demonstration_is_accounted_for():
    """Random scenes and demonstrations (some for unknown scenes) against the caps."""
    rng = np.random.default_rng(3)
    buf = SceneBuffer(max_scenes=6, max_demos_per_scene=25, max_demos=90, max_pending=40,
                      pending_timeout=1e9)
    msg = make_path(np.array([(0.1, 0.1), (0.5, 0.3)]), 'map', Time().to_msg())
    sent, scenes = 0, []
    for step in range(3000):
        if rng.random() < 0.02 or not scenes:
            key = 10 ** 9 * (len(scenes) + 1)
            scenes.append(key)
            buf.add_scene(key, np.zeros((4, 4), np.int8), None, 'map', b'x' * 16)
        else:
            # Mostly the recent scenes; now and then one not yet published.
            sec = int(rng.integers(max(1, len(scenes) - 8), len(scenes) + 3))
            msg.header.stamp = Time(seconds=sec).to_msg()
            buf.add_demo(serialize_message(msg), 0.0)
            sent += 1
        kept = sum(len(d) for d in buf.demos.values())
        assert kept == buf.n_demos <= 90
        assert len(buf.scenes) <= 6 and len(buf.pending) <= 40
        assert all(len(d) <= 25 for d in buf.demos.values())
        c = buf.counts
        # Every demonstration sent is kept, waiting for its scene, or counted as
        # dropped (refused by a cap, or gone with its scene).
        assert kept + c['dropped_overflow'] + len(buf.pending) \
            + c['dropped_unknown_scene'] == sent
    assert buf.counts['dropped_overflow'] > 0 and buf.counts['dropped_unknown_scene'] > 0


def test_get_plan_burst_from_several_clients_is_answered_whole_and_right(setup):
    """4 clients x 50 requests sent at once (200 waiting): each answer is the core's plan."""
    graph, procs = setup
    procs.start('planner', 'planner', 'cost_topic:=load_map')
    probe = graph.add(Node('load_probe', context=graph.context))
    rng = np.random.default_rng(5)
    cost = rng.uniform(1, 9, (64, 64))
    cost[rng.random((64, 64)) < 0.15] = np.inf
    stamp = Time(seconds=3).to_msg()
    msg = make_grid(cost_to_values(cost), 0.1, (0.0, 0.0), 'map', stamp)
    pub = probe.create_publisher(OccupancyGrid, 'load_map', LATCHED)
    pub.publish(msg)
    # The grid as the planner has it: info.resolution is a float32 on the wire.
    info = deserialize_message(serialize_message(msg), OccupancyGrid).info
    expected_cost = values_to_cost(cost_to_values(cost))
    clients = [graph.add(Node(f'client_{k}', context=graph.context)).create_client(
        GetPlan, '/get_plan', qos_profile=SERVICE_QUEUE) for k in range(4)]
    assert all(c.wait_for_service(timeout_sec=60) for c in clients)
    status = StatusCache(probe)
    assert graph.spin_until(lambda: status.get('/planner', 'maps') == 1, 30)
    sent = []
    for client in clients:
        for _ in range(50):
            req = GetPlan.Request(start=make_pose(*rng.uniform(0, 6.4, 2), stamp=stamp),
                                  goal=make_pose(*rng.uniform(0, 6.4, 2), stamp=stamp))
            sent.append((req, client.call_async(req)))
    assert graph.spin_until(lambda: all(f.done() for _, f in sent), 120), \
        f'{sum(f.done() for _, f in sent)} of {len(sent)} answered'
    answered = 0
    for req, future in sent:
        path = np.array([(p.pose.position.x, p.pose.position.y)
                         for p in future.result().plan.poses]).reshape(-1, 2)
        start = metres_to_grid(info, req.start.pose.position.x, req.start.pose.position.y)
        goal = metres_to_grid(info, req.goal.pose.position.x, req.goal.pose.position.y)
        try:
            core = plan(expected_cost, start, goal).path
        except PlanningError:
            assert len(path) == 0
            continue
        np.testing.assert_allclose(path, info.resolution * core, atol=1e-9)
        answered += 1
    assert answered > 100           # the rest start or end in an obstacle: refused alike


def test_a_burst_of_demonstrations_is_taken_in_capped_and_counted(setup):
    """4,000 demonstrations at once for 8 scenes, 100 kept per scene: 800 kept, 3,200 counted."""
    graph, procs = setup
    learner = procs.start('learner', 'learner', 'model:=conv_only', 'width:=8',
                          'inner_steps:=5', 'min_scenes:=4', 'max_demos_per_scene:=100',
                          'max_demos:=1000')
    probe = graph.add(Node('load_probe', context=graph.context))
    status = StatusCache(probe)
    occ = probe.create_publisher(OccupancyGrid, 'occupancy', LATCHED)
    demos = probe.create_publisher(PathMsg, 'demonstrations', DEMONSTRATIONS)
    assert graph.spin_until(lambda: demos.get_subscription_count() > 0
                            and status.get('/learner', 'scenes') == 0, 90)
    values = np.zeros((16, 16), np.int8)
    stamps = [Time(seconds=100 + k).to_msg() for k in range(8)]
    for k, stamp in enumerate(stamps):
        occ.publish(make_grid(values, 0.1, (0.0, 0.0), 'map', stamp))
        assert graph.spin_until(lambda: status.get('/learner', 'scenes') == k + 1, 20)
    rng = np.random.default_rng(1)
    msgs = [make_path(rng.uniform(0.05, 1.55, (int(rng.integers(2, 40)), 2)), 'map', s)
            for s in stamps for _ in range(500)]
    rng.shuffle(msgs)
    before = rss_mb(learner.pid), rss_mb(learner.pid, children=False)
    t0 = time.perf_counter()
    for m in msgs:
        demos.publish(m)
    assert graph.spin_until(lambda: status.get('/learner', 'received')
                            + status.get('/learner', 'dropped_overflow') >= 4000, 60), \
        status.by_node.get('/learner')
    elapsed = time.perf_counter() - t0
    after = rss_mb(learner.pid), rss_mb(learner.pid, children=False)
    assert status.get('/learner', 'received') == 800
    assert status.get('/learner', 'dropped_overflow') == 3200
    iteration = status.get('/learner', 'iteration')
    assert graph.spin_until(lambda: status.get('/learner', 'iteration') >= iteration + 2, 60)
    print(f'4000 demonstrations in {elapsed:.2f} s; learner RSS {before[0]:.0f} -> '
          f'{after[0]:.0f} MB with its training process, the node alone {before[1]:.0f} -> '
          f'{after[1]:.0f} MB')
    # The node holds 800 serialized paths (~1 MB): its callbacks keep nothing else.
    assert after[1] - before[1] < 40
    assert procs.stop()['learner'] == 0


def test_a_scene_stream_at_50_hz_keeps_memory_within_the_buffers(setup):
    """64x64 scenes at 50 Hz for 16 s: the buffers fill to their caps, then memory is flat."""
    graph, procs = setup
    world = procs.start('world_publisher', 'world_publisher', 'rate:=50.0', 'size:=64')
    learner = procs.start('learner', 'learner', 'max_scenes:=100', 'min_scenes:=100000',
                          'model:=conv_only', 'width:=4')
    planner = procs.start('planner', 'planner', 'cost_topic:=/true_cost', 'cache_size:=40')
    probe = graph.add(Node('load_probe', context=graph.context))
    status = StatusCache(probe)
    assert graph.spin_until(lambda: status.get('/learner', 'scenes') >= 150, 90), \
        status.by_node
    samples = []
    maps_before = status.get('/planner', 'maps')
    t0 = time.monotonic()
    while time.monotonic() - t0 < 16:
        graph.spin_until(lambda: False, 1.0)
        samples.append({name: rss_mb(p.pid) for name, p in
                        (('world', world), ('learner', learner), ('planner', planner))})
    scenes = status.get('/learner', 'scenes')
    assert scenes >= 150 + 0.5 * 50 * 16, scenes          # the stream kept flowing
    assert status.get('/planner', 'cached_maps') == 40
    assert status.get('/learner', 'scenes_kept') == 100
    assert status.get('/learner', 'dropped_overflow') == 0     # no demonstrations here
    # A loaded machine can leave the planner behind its 50-deep keep-last queue (once 907
    # maps to the learner's 998), and the two statuses are sampled up to a second apart:
    # its flow is checked as the learner's is, not against the learner's count.
    assert status.get('/planner', 'maps') - maps_before >= 0.5 * 50 * 16
    # Memory: from 4 s in (caps long reached) to the end, each process grows < 15 MB
    # (scenes arriving meanwhile: > 600, 8 KB each on two topics, were they all kept).
    for name in samples[0]:
        growth = samples[-1][name] - samples[3][name]
        print(f'{name}: {samples[3][name]:.0f} -> {samples[-1][name]:.0f} MB')
        assert growth < 15, (name, [round(s[name]) for s in samples])
    assert procs.stop() == {'world_publisher': 0, 'learner': 0, 'planner': 0}


def test_an_idle_learner_waits_reports_and_spins_no_core(setup):
    """Before any scene, then with scenes but no demonstrations: < 5% of a core."""
    graph, procs = setup
    learner = procs.start('learner', 'learner')
    probe = graph.add(Node('idle_probe', context=graph.context))
    status = StatusCache(probe)
    occ = probe.create_publisher(OccupancyGrid, 'occupancy', LATCHED)
    assert graph.spin_until(lambda: status.get('/learner', 'scenes') == 0, 90)
    for phase in ('no scene', 'scenes, no demonstrations'):
        if phase != 'no scene':
            for k in range(3):
                occ.publish(make_grid(np.zeros((16, 16), np.int8), 0.1, (0.0, 0.0), 'map',
                                      Time(seconds=50 + k).to_msg()))
                assert graph.spin_until(lambda: status.get('/learner', 'scenes') == k + 1, 20)
        # Settle: its training process, spawned at start-up, imports torch for seconds
        # of CPU, later on a loaded machine (once 17% of the 6 s below, beside another
        # suite). Wait until one second costs under 5% of a core, for a minute at most.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            t0, cpu0 = time.monotonic(), cpu_seconds(learner.pid)
            graph.spin_until(lambda: False, 1.0)
            if cpu_seconds(learner.pid) - cpu0 < 0.05 * (time.monotonic() - t0):
                break
        t0, cpu0 = time.monotonic(), cpu_seconds(learner.pid)
        graph.spin_until(lambda: False, 6.0)
        share = (cpu_seconds(learner.pid) - cpu0) / (time.monotonic() - t0)
        print(f'{phase}: {100 * share:.1f}% of a core')
        assert share < 0.05, phase
        state = status.by_node['/learner']['state']
        assert state.startswith('waiting for scenes ('), state
    assert procs.stop()['learner'] == 0
