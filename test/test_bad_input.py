"""
Bad input at every subscription and service of the graph, over real DDS.

Each case sends one malformed message to a running node, then a good one: the node
counts the bad one under a name of its own (in its counts and in ``/diagnostics``),
keeps running, and handles the good one as usual. One graph per module (the nodes
and the learner's training process start once); each case uses fresh stamps.
"""

import itertools
import math

from deep_learch_ros.graph.scripting import StatusCache
from deep_learch_ros.nodes.demonstrator import Demonstrator
from deep_learch_ros.nodes.learner import LearnerNode
from deep_learch_ros.nodes.planner import PlannerNode
from deep_learch_ros.planning import plan
from deep_learch_ros.ros.conversions import make_grid, make_path, make_pose, stamp_key
from deep_learch_ros.ros.qos import DEMONSTRATIONS, EVERY_SCENE
from nav_msgs.msg import OccupancyGrid, Path
from nav_msgs.srv import GetPlan
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rclpy.time import Time
from ros_helpers import RosGraph

SIZE = 16
RES = 0.5
_STAMPS = itertools.count(1000)


def _stamp():
    return Time(seconds=next(_STAMPS)).to_msg()


def _occupancy():
    """Return a 16x16 scene: free, with a 4x4 obstacle block at cells 6..9."""
    values = np.zeros((SIZE, SIZE), dtype=np.int8)
    values[6:10, 6:10] = 100
    return values


def _cost_values():
    values = np.full((SIZE, SIZE), 10, dtype=np.int8)
    values[6:10, 6:10] = 100
    return values


class Probe:
    """Publishers, clients and the /diagnostics reader the cases share."""

    def __init__(self, graph):
        self.node = graph.add(Node('probe', context=graph.context))
        self.pubs = {t: self.node.create_publisher(OccupancyGrid, t, EVERY_SCENE)
                     for t in ('occupancy', 'true_cost', 'rb_map')}
        self.demos = self.node.create_publisher(Path, 'demonstrations', DEMONSTRATIONS)
        self.get_plan = self.node.create_client(GetPlan, 'get_plan')
        self.status = StatusCache(self.node)


@pytest.fixture(scope='module')
def world():
    graph = RosGraph()
    probe = Probe(graph)
    planner = graph.add(PlannerNode(context=graph.context, parameter_overrides=[
        Parameter('cost_topic', value='rb_map')]))
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=[
        Parameter('model', value='conv_only'), Parameter('width', value=4),
        Parameter('min_scenes', value=10000), Parameter('pending_timeout', value=0.5)]))
    demonstrator = graph.add(Demonstrator(context=graph.context, parameter_overrides=[
        Parameter('demos_per_scene', value=1), Parameter('planner_service', value='/none')]))
    assert graph.spin_until(lambda: all(p.get_subscription_count() >= 1
                                        for p in probe.pubs.values())
                            and probe.demos.get_subscription_count() >= 1, 30)
    yield graph, probe, planner, learner, demonstrator
    graph.close()


def _bad_grid(kind, values, stamp):
    msg = make_grid(values, RES, (0.0, 0.0), 'map', stamp)
    if kind == 'data_length':
        msg.data = msg.data[:-1]
    elif kind == 'zero_width':
        msg.info.width = 0
    elif kind == 'zero_height':
        msg.info.height = 0
    elif kind == 'too_large':                 # 10^10 cells declared, 256 sent
        msg.info.width = msg.info.height = 100000
    elif kind.startswith('resolution_'):
        msg.info.resolution = {'zero': 0.0, 'negative': -0.5, 'nan': math.nan,
                               'inf': math.inf}[kind[11:]]
    elif kind == 'origin_nan':
        msg.info.origin.position.x = math.nan
    elif kind == 'rotated':
        msg.info.origin.orientation.z = math.sin(0.4)
        msg.info.origin.orientation.w = math.cos(0.4)
    elif kind == 'value_above_100':
        msg.data[3] = 101
    elif kind == 'value_below_minus_1':
        msg.data[3] = -7
    return msg


GRID_CASES = ['data_length', 'zero_width', 'zero_height', 'too_large', 'resolution_zero',
              'resolution_negative', 'resolution_nan', 'resolution_inf', 'origin_nan',
              'rotated', 'value_above_100', 'value_below_minus_1']


@pytest.mark.parametrize('kind', GRID_CASES)
def test_planner_refuses_a_bad_cost_map_and_plans_on_the_next(world, kind):
    graph, probe, planner, _, _ = world
    bad_before, maps_before = planner.counts['bad_maps'], planner.counts['maps']
    probe.pubs['rb_map'].publish(_bad_grid(kind, _cost_values(), _stamp()))
    assert graph.spin_until(lambda: planner.counts['bad_maps'] == bad_before + 1)
    stamp = _stamp()
    probe.pubs['rb_map'].publish(make_grid(_cost_values(), RES, (0.0, 0.0), 'map', stamp))
    assert graph.spin_until(lambda: planner.counts['maps'] == maps_before + 1)
    answer = graph.call(probe.get_plan, _request((1.0, 1.0), (7.0, 7.0), stamp))
    assert len(answer.plan.poses) > 1 and answer.plan.header.stamp == stamp


@pytest.mark.parametrize('kind', GRID_CASES)
def test_learner_refuses_a_bad_scene_and_takes_the_next(world, kind):
    graph, probe, _, learner, _ = world
    refused, scenes = learner.buffer.counts['refused_maps'], learner.buffer.counts['scenes']
    probe.pubs['occupancy'].publish(_bad_grid(kind, _occupancy(), _stamp()))
    assert graph.spin_until(lambda: learner.buffer.counts['refused_maps'] == refused + 1)
    stamp = _stamp()
    probe.pubs['occupancy'].publish(make_grid(_occupancy(), RES, (0.0, 0.0), 'map', stamp))
    assert graph.spin_until(lambda: learner.buffer.counts['scenes'] == scenes + 1)
    assert stamp_key(stamp) in learner.buffer.scenes


@pytest.mark.parametrize('kind', GRID_CASES)
def test_demonstrator_refuses_a_bad_scene_and_takes_the_next(world, kind):
    graph, probe, _, _, demonstrator = world
    bad, scenes = demonstrator.counts['bad_maps'], demonstrator.counts['scenes']
    stamp = _stamp()
    probe.pubs['occupancy'].publish(make_grid(_occupancy(), RES, (0.0, 0.0), 'map', stamp))
    probe.pubs['true_cost'].publish(_bad_grid(kind, _cost_values(), stamp))
    assert graph.spin_until(lambda: demonstrator.counts['bad_maps'] == bad + 1)
    stamp = _stamp()
    for topic, values in (('occupancy', _occupancy()), ('true_cost', _cost_values())):
        probe.pubs[topic].publish(make_grid(values, RES, (0.0, 0.0), 'map', stamp))
    assert graph.spin_until(lambda: demonstrator.counts['scenes'] == scenes + 1)


def _learner_scene(graph, probe, learner):
    """Publish a good scene to the learner; return its stamp once it has it."""
    stamp = _stamp()
    probe.pubs['occupancy'].publish(make_grid(_occupancy(), RES, (0.0, 0.0), 'map', stamp))
    assert graph.spin_until(lambda: stamp_key(stamp) in learner.buffer.scenes)
    return stamp


def _path(points_cells, stamp, frame='map'):
    return make_path(RES * np.asarray(points_cells, dtype=np.float64).reshape(-1, 2),
                     frame, stamp)


PATH_CASES = {
    # case: (the Path, or the raw bytes, to send; the counter it must raise)
    'empty': (lambda s: _path([], s), 'refused_too_short'),
    'one_pose': (lambda s: _path([(1, 1)], s), 'refused_too_short'),
    'nan': (lambda s: _path([(1, 1), (math.nan, 3)], s), 'refused_not_finite'),
    'inf': (lambda s: _path([(1, 1), (2, math.inf)], s), 'refused_not_finite'),
    'off_map': (lambda s: _path([(1, 1), (SIZE + 3, 2)], s), 'refused_off_map'),
    'other_frame': (lambda s: _path([(1, 1), (4, 2)], s, frame='odom'), 'refused_frame'),
    'through_obstacle': (lambda s: _path([(2, 8), (14, 8)], s), 'refused_obstacle'),
    'unreadable': (lambda s: serialize_message(_path([], s))[:12] + b'\xff' * 7,
                   'refused_unreadable'),
}


@pytest.mark.parametrize('kind', sorted(PATH_CASES))
def test_learner_refuses_a_bad_demonstration_and_keeps_the_next(world, kind):
    graph, probe, _, learner, _ = world
    stamp = _learner_scene(graph, probe, learner)
    make, counter = PATH_CASES[kind]
    before = dict(learner.trainer_counts)
    probe.demos.publish(make(stamp))
    assert graph.spin_until(lambda: learner.trainer_counts.get(counter, 0)
                            == before.get(counter, 0) + 1), learner.trainer_counts
    # Along the obstacle's edge (x = 6) is not through it: kept, with the good one.
    probe.demos.publish(_path([(6, 2), (6, 12), (3, 14)], stamp))
    assert graph.spin_until(lambda: learner.trainer_counts['demonstrations']
                            == before['demonstrations'] + 1), learner.trainer_counts
    assert learner.trainer_counts['dropped_bad'] == before['dropped_bad'] + 1


def test_learner_holds_then_drops_a_demonstration_for_an_unknown_scene(world):
    graph, probe, _, learner, _ = world
    dropped = learner.buffer.counts['dropped_unknown_scene']
    demos = learner.trainer_counts['demonstrations']
    probe.demos.publish(_path([(1, 1), (4, 2)], Time(seconds=999999).to_msg()))
    assert graph.spin_until(lambda: learner.buffer.counts['dropped_unknown_scene']
                            == dropped + 1, 10)
    assert 999999 * 10 ** 9 not in learner.buffer.demos
    stamp = _learner_scene(graph, probe, learner)
    probe.demos.publish(_path([(1, 1), (4, 2)], stamp))
    assert graph.spin_until(lambda: learner.trainer_counts['demonstrations'] == demos + 1)


def _request(start, goal, stamp=None, tolerance=0.0, frame='map'):
    req = GetPlan.Request()
    req.start = make_pose(*start, frame, stamp)
    req.goal = make_pose(*goal, 'map', stamp)
    req.tolerance = tolerance
    return req


GET_PLAN_CASES = {
    # case: (request on the map of `stamp`, the refusal counter, or None: answered)
    'goal_in_obstacle': (lambda s: _request((1, 1), (4.0, 4.0), s), 'refused_planning'),
    'start_off_map': (lambda s: _request((-1, 1), (7, 7), s), 'refused_planning'),
    'tolerance_negative': (lambda s: _request((1, 1), (7, 7), s, -0.5), 'refused_tolerance'),
    'tolerance_nan': (lambda s: _request((1, 1), (7, 7), s, math.nan), 'refused_tolerance'),
    'other_frame': (lambda s: _request((1, 1), (7, 7), s, frame='odom'), 'refused_frame'),
    'unknown_stamp': (lambda s: _request((1, 1), (7, 7), Time(seconds=5).to_msg()),
                      'refused_stamp'),
    'start_equals_goal': (lambda s: _request((1.2, 1.2), (1.2, 1.2), s), None),
}


@pytest.mark.parametrize('kind', sorted(GET_PLAN_CASES))
def test_planner_refuses_a_bad_request_and_answers_the_next(world, kind):
    graph, probe, planner, _, _ = world
    stamp = _stamp()
    probe.pubs['rb_map'].publish(make_grid(_cost_values(), RES, (0.0, 0.0), 'map', stamp))
    assert graph.spin_until(lambda: stamp_key(stamp) in planner._maps)
    make, counter = GET_PLAN_CASES[kind]
    before = dict(planner.counts)
    answer = graph.call(probe.get_plan, make(stamp))
    if counter is None:         # start == goal: a one-pose path, at that point
        assert [(p.pose.position.x, p.pose.position.y) for p in answer.plan.poses] \
            == [(1.2, 1.2)]
        assert planner.counts['answered'] == before['answered'] + 1
    else:
        assert answer.plan.poses == []
        assert planner.counts[counter] == before[counter] + 1
        assert planner.counts['refused'] == before['refused'] + 1
    # The next good request: the core planner's path, in metres.
    answer = graph.call(probe.get_plan, _request((1.0, 1.0), (7.0, 7.0), stamp))
    expected = plan(np.where(_cost_values() == 100, np.inf, 10 * 10 / 99), (2, 2), (14, 14))
    got = np.array([(p.pose.position.x, p.pose.position.y) for p in answer.plan.poses])
    np.testing.assert_allclose(got, RES * expected.path, atol=1e-9)


def test_a_request_before_any_cost_map_is_refused_and_counted():
    graph = RosGraph()
    try:
        planner = graph.add(PlannerNode(context=graph.context))
        client = graph.add(Node('client', context=graph.context)).create_client(
            GetPlan, 'get_plan')
        assert graph.call(client, _request((1, 1), (7, 7))).plan.poses == []
        assert planner.counts['refused_no_map'] == 1
    finally:
        graph.close()


def test_every_refusal_is_in_diagnostics(world):
    """What the cases above counted reaches /diagnostics, node by node."""
    graph, probe, planner, learner, demonstrator = world
    checks = [('/planner', planner.counts, ('bad_maps', 'refused_planning',
                                            'refused_tolerance', 'refused_frame')),
              ('/demonstrator', demonstrator.counts, ('bad_maps',)),
              ('/learner', {**learner.trainer_counts, **learner.buffer.counts},
               ('refused_maps', 'refused_obstacle', 'refused_frame'))]

    def published():
        return all(probe.status.get(node, key) == counts[key]
                   for node, counts, keys in checks for key in keys)
    assert graph.spin_until(published, 5), probe.status.by_node
    assert probe.status.get('/learner', 'state').startswith('waiting for scenes')


@pytest.mark.parametrize('kind', ['fully_observable', 'lidar', 'moving_object'])
def test_expert_demonstrations_sent_in_metres_are_all_kept(kind):
    """
    The obstacle check refuses no true expert path, though metres move edge vertices.

    (Without snapping back onto grid lines, a path of the moving-object set ran an
    ulp into the obstacle beside the edge it follows.)
    """
    from deep_learch_ros.learning.online import polyline_in_grid, SceneRecord
    from deep_learch_ros.online_training.process import decode_demonstration
    from deep_learch_ros.worlds import generate_dataset
    from deep_learch_ros.worlds.generate import params_with
    data = generate_dataset(kind, 40, 0, params_with(32))
    refused = []
    for d in range(data.n_demos):
        scene = SceneRecord(0, data.occupancy[data.demo_scene[d]], 0.1, (-2.0, 3.0), 'map')
        msg = make_path(0.1 * data.demo(d) + (-2.0, 3.0), 'map', Time().to_msg())
        points, frame_id, unreadable = decode_demonstration(serialize_message(msg))
        assert unreadable is None
        grid, why = polyline_in_grid(points, frame_id, scene)
        if grid is None:
            refused.append((d, why))
        else:
            assert np.abs(grid - data.demo(d)).max() < 1e-6
    assert refused == []
