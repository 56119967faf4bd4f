"""
The ``demonstrator`` node: the expert, asking a planner on the true cost for paths.

For each new scene (``occupancy`` and ``true_cost`` paired by ``info.map_load_time``) it
draws ``demos_per_scene`` start/goal pairs inside free cells, at least ``min_distance``
(a fraction of the grid) apart, and asks ``planner_service`` (nav_msgs/srv/GetPlan, a
``planner`` node on ``true_cost``) for each path, the request stamped with the scene's
``map_load_time`` so the planner uses that very map. Calls are asynchronous: the
executor is never blocked. Each answer is published on ``demonstrations`` (nav_msgs/Path)
stamped with the scene's ``map_load_time``. A pair with no path is drawn again (bounded);
while the planner is unavailable, requests wait and are retried with a growing backoff,
and nothing is skipped without a count and a log line. Demonstrations are volatile, so
requests also wait while fewer than ``min_subscribers`` subscriptions on
``demonstrations`` are matched (a learner still starting, or restarting, loses none);
at most ``max_queued`` wait (beyond, the oldest are dropped and counted: a graph with
nobody listening does not grow without bound).
"""

from collections import deque, OrderedDict

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid, Path
from nav_msgs.srv import GetPlan
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ..ros.conversions import (grid_to_metres, grid_values, GridMessageError, LETHAL, stamp_key)
from ..ros.diagnostics import DEMONSTRATOR_STATUS, make_status
from ..ros.parameters import declare, float_range, int_range
from ..ros.qos import DEMONSTRATIONS, EVERY_SCENE
from ..ros.spin import run_node
from ..worlds.demonstrations import draw_pairs


class Demonstrator(Node):
    """Turn each scene into demonstrations through a planner service."""

    def __init__(self, **kwargs):
        super().__init__('demonstrator', **kwargs)
        declare(self, 'demos_per_scene', 20, ParameterDescriptor(
            description='demonstrations asked for per scene',
            **int_range(1, 1000)))
        declare(self, 'min_distance', 0.25, ParameterDescriptor(
            description='least start-goal distance, a fraction of the grid side',
            **float_range(0.0, 0.9)))
        declare(self, 'min_subscribers', 1, ParameterDescriptor(
            description='ask for paths only while at least this many subscriptions on '
                        'demonstrations are matched (volatile: unheard ones are lost)',
            **int_range(0, 100)))
        declare(self, 'max_queued', 2000, ParameterDescriptor(
            description='requests waiting to be sent, at most (beyond: the oldest are '
                        'dropped, counted as queue_dropped)',
            **int_range(1, 1000000)))
        declare(self, 'max_redraws', 20, ParameterDescriptor(
            description='pairs drawn again per scene when the planner finds no path',
            **int_range(0, 10000)))
        declare(self, 'planner_service', 'expert/get_plan', ParameterDescriptor(
            description='GetPlan service of a planner on true_cost', read_only=True))
        declare(self, 'request_timeout', 10.0, ParameterDescriptor(
            description='seconds before an unanswered request is sent again',
            **float_range(0.1, 600.0)))
        declare(self, 'seed', 0, ParameterDescriptor(
            description='seed of the start/goal draws', read_only=True,
            **int_range(0, 2 ** 31 - 1)))
        self.rng = np.random.default_rng(self.get_parameter('seed').value)
        self.counts = {'scenes': 0, 'requested': 0, 'published': 0, 'no_path': 0,
                       'redrawn': 0, 'given_up': 0, 'retries': 0, 'bad_maps': 0,
                       'unpaired_dropped': 0, 'queue_dropped': 0}
        self._unpaired = OrderedDict()      # stamp -> {'occupancy': msg, 'true_cost': msg}
        self._scenes = OrderedDict()        # stamp -> scene record
        self._queue = deque()               # (stamp, start, goal, tries) waiting to be sent
        self._in_flight = {}                # future -> (request record, time sent)
        self._backoff = 0.5
        self._next_try = 0.0
        self._pub = self.create_publisher(Path, 'demonstrations', DEMONSTRATIONS)
        self.create_subscription(OccupancyGrid, 'occupancy',
                                 lambda m: self._on_grid('occupancy', m), EVERY_SCENE)
        self.create_subscription(OccupancyGrid, 'true_cost',
                                 lambda m: self._on_grid('true_cost', m), EVERY_SCENE)
        self._client = self.create_client(GetPlan, self.get_parameter('planner_service').value)
        self.create_timer(0.05, self._pump)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._publish_diagnostics)

    def _listeners(self):
        """Return (matched subscriptions on demonstrations, whether that is enough)."""
        count = self._pub.get_subscription_count()
        return count, count >= self.get_parameter('min_subscribers').value

    def _publish_diagnostics(self):
        ready = self._client.service_is_ready()
        state = 'working' if ready else f'waiting for {self._client.srv_name}'
        listeners, heard = self._listeners()
        if not heard:
            ready, state = False, f'waiting for subscribers ({listeners} matched)'
        self._diag_pub.publish(make_status(self, DEMONSTRATOR_STATUS, ready, state, {
            'queued': len(self._queue), 'in_flight': len(self._in_flight), **self.counts}))

    # ------------------------------------------------------------- scenes
    def _on_grid(self, kind: str, msg: OccupancyGrid):
        key = stamp_key(msg.info.map_load_time)
        if key in self._scenes:
            return
        entry = self._unpaired.setdefault(key, {})
        entry[kind] = msg
        # A bounded wait for the other half. The two topics' queues are read one after
        # the other, so a burst of scenes leaves up to a queue's depth of one half
        # waiting: the bound is twice that depth, and what it drops is counted.
        while len(self._unpaired) > 2 * EVERY_SCENE.depth:
            self._unpaired.popitem(last=False)
            self.counts['unpaired_dropped'] += 1
            self.get_logger().warning('dropped a scene: its other grid never arrived',
                                      throttle_duration_sec=5.0)
        if len(entry) == 2:
            del self._unpaired[key]
            self._new_scene(key, entry['occupancy'], entry['true_cost'])

    def _new_scene(self, key, occupancy, true_cost):
        try:
            cost_values = grid_values(true_cost)
            grid_values(occupancy)
        except GridMessageError as exc:
            self.counts['bad_maps'] += 1
            self.get_logger().warning(f'refused a scene: {exc}', throttle_duration_sec=5.0)
            return
        free = cost_values != LETHAL
        h, w = free.shape
        record = {'free': free, 'info': true_cost.info, 'header': true_cost.header,
                  'redraws': 0,
                  'min_distance': self.get_parameter('min_distance').value * min(h, w)}
        self._scenes[key] = record
        while len(self._scenes) > 64:
            self._scenes.popitem(last=False)
        pairs = draw_pairs(self.rng, free, self.get_parameter('demos_per_scene').value,
                           record['min_distance'])
        for start, goal in pairs:
            if np.isfinite(start).all():
                self._queue.append((key, start, goal, 0))
            else:
                self.counts['given_up'] += 1
        limit = self.get_parameter('max_queued').value
        if len(self._queue) > limit:
            dropped = len(self._queue) - limit
            for _ in range(dropped):
                self._queue.popleft()
            self.counts['queue_dropped'] += dropped
            self.get_logger().warning(
                f'{dropped} requests dropped: {limit} wait already (is anybody listening on '
                f'{self._pub.topic_name}?)', throttle_duration_sec=10.0)
        # Counted last: whoever reads the counts from another thread (a test's
        # predicate beside a multi-threaded executor) sees a scene only once its
        # requests are queued and the bound applied.
        self.counts['scenes'] += 1

    # ----------------------------------------------------------- requests
    def _pump(self):
        now = self.get_clock().now().nanoseconds * 1e-9
        timeout = self.get_parameter('request_timeout').value
        for future, (item, sent) in list(self._in_flight.items()):
            if future.done():
                del self._in_flight[future]
                self._on_answer(item, future)
            elif now - sent > timeout:
                del self._in_flight[future]
                future.cancel()
                self._client.remove_pending_request(future)
                self.counts['retries'] += 1
                self._queue.appendleft(item)
        if not self._queue or now < self._next_try:
            return
        listeners, heard = self._listeners()
        if not heard:
            # Demonstrations are volatile: hold the requests until the learner (and
            # whoever else must hear them) is matched, rather than publish to no one.
            self.get_logger().info(
                f'{listeners} subscriber(s) on {self._pub.topic_name}; {len(self._queue)} '
                'requests wait for min_subscribers', throttle_duration_sec=5.0)
            return
        if not self._client.service_is_ready():
            self.get_logger().warning(
                f'{self._client.srv_name} unavailable; {len(self._queue)} requests wait, '
                f'retrying in {self._backoff:.1f} s', throttle_duration_sec=5.0)
            self._next_try = now + self._backoff
            self._backoff = min(2 * self._backoff, 5.0)
            return
        self._backoff = 0.5
        while self._queue and len(self._in_flight) < 64:
            item = self._queue.popleft()
            key, start, goal, _ = item
            scene = self._scenes.get(key)
            if scene is None:
                self.counts['given_up'] += 1
                continue
            req = GetPlan.Request()
            for pose, point in ((req.start, start), (req.goal, goal)):
                x, y = grid_to_metres(scene['info'], point[None])[0]
                pose.header.frame_id = scene['header'].frame_id
                pose.header.stamp = scene['info'].map_load_time
                pose.pose.position.x, pose.pose.position.y = float(x), float(y)
                pose.pose.orientation.w = 1.0
            self._in_flight[self._client.call_async(req)] = (item, now)
            self.counts['requested'] += 1

    def _on_answer(self, item, future):
        key, start, goal, tries = item
        scene = self._scenes.get(key)
        result = future.result()
        if scene is None:
            self.counts['given_up'] += 1
            return
        if result is not None and len(result.plan.poses) > 1:
            path = result.plan
            path.header.stamp = scene['info'].map_load_time
            path.header.frame_id = scene['header'].frame_id
            self._pub.publish(path)
            self.counts['published'] += 1
            return
        if tries == 0:
            # The planner may not have had this scene's map yet: ask once more first.
            self.counts['retries'] += 1
            self._queue.append((key, start, goal, 1))
            return
        self.counts['no_path'] += 1
        if scene['redraws'] >= self.get_parameter('max_redraws').value:
            self.counts['given_up'] += 1
            self.get_logger().warning('gave up a demonstration: no path after the redraws',
                                      throttle_duration_sec=5.0)
            return
        scene['redraws'] += 1
        self.counts['redrawn'] += 1
        (new_start, new_goal), = draw_pairs(self.rng, scene['free'], 1, scene['min_distance'])
        if np.isfinite(new_start).all():
            self._queue.append((key, new_start, new_goal, 1))
        else:
            self.counts['given_up'] += 1


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM."""
    run_node(Demonstrator, args, name='demonstrator')


if __name__ == '__main__':
    main()
