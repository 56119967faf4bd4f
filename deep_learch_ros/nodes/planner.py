"""
The ``planner`` node: Field D* on a cost map topic, served as nav_msgs/srv/GetPlan.

Subscribes to ``cost_topic`` (default ``learned_costmap``; reliable, transient_local, so
it gets the latest map however late it starts), serves ``get_plan`` and publishes each
answer on ``plan``. Poses are in metres in the map's frame. A request whose
``start.header.stamp`` is zero plans on the newest map; otherwise on the cached map with
that ``info.map_load_time`` (the last ``cache_size`` maps are kept). Any request it cannot
answer (no map yet, unknown stamp, another frame, a start or goal off the map or in an
obstacle, no path, a bad tolerance, the node not active) gets an empty path and a
logged reason.

A managed (lifecycle) node, as nav2's planner_server: ``configure`` subscribes and
creates the service, ``activate`` starts answering, ``deactivate`` refuses requests
(counted as ``refused_inactive``), ``cleanup`` lets go of the maps. With ``autostart``
(the default, for ``ros2 run``) it configures and activates itself; under a nav2
``lifecycle_manager``, set ``autostart: false``.
"""

from collections import OrderedDict
import math
import threading

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid, Path
from nav_msgs.srv import GetPlan
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from ..planning import plan, PlanningError, Workspace
from ..planning.errors import NoPathError, PointOutsideMapError
from ..ros.conversions import (grid_to_metres, grid_values, GridMessageError, make_path,
                               metres_to_grid, stamp_key, values_to_cost)
from ..ros.diagnostics import make_status, PLANNER_STATUS
from ..ros.lifecycle import autostart, declare_autostart
from ..ros.parameters import declare, float_range, int_range
from ..ros.qos import EVERY_SCENE, SERVICE_QUEUE
from ..ros.spin import events_executor, run_node


#: Why a request got an empty path, each counted as ``refused_<why>``: a bad
#: tolerance, no map yet, no cached map of the start's stamp, a pose in another frame,
#: or the core planner's refusal (off the map, in an obstacle, no path).
REFUSALS = ('inactive', 'tolerance', 'no_map', 'stamp', 'frame', 'planning')
#: The ``executor`` parameter's values.
EXECUTORS = ('events', 'single')


class _PerThread(threading.local):
    """
    What each executor thread keeps from one request to the next.

    ``pool``: the replies' PoseStamped objects, refilled each reply (rclpy has sent a
    thread's last reply before that thread runs another callback, and making new
    PoseStamped objects is most of the cost of a Path). ``workspace``: the search's
    arrays (a :class:`Workspace` is for one thread at a time).
    """

    def __init__(self):
        self.pool = []
        self.workspace = Workspace()


class PlannerNode(LifecycleNode):
    """Field D* over the newest (or a cached) cost map."""

    def __init__(self, **kwargs):
        super().__init__('planner', **kwargs)
        declare(self, 'cost_topic', 'learned_costmap', ParameterDescriptor(
            description='cost map topic (nav_msgs/OccupancyGrid) to plan on', read_only=True))
        # Ranges in the descriptors: rclpy refuses a value outside them, at start-up
        # (the node exits with the reason) and when set later (the old value stays).
        declare(self, 'cost_max', 10.0, ParameterDescriptor(
            description='cost of grid value 99 (the shared linear cost mapping)',
            **float_range(1e-6, 1e6)))
        declare(self, 'unknown_cost', 5.0, ParameterDescriptor(
            description='cost of an unknown (-1) cell; a negative value makes it lethal',
            **float_range(-1.0, 1e6)))
        declare(self, 'cache_size', 16, ParameterDescriptor(
            description='how many past cost maps to keep for stamped requests',
            **int_range(1, 1000)))
        declare(self, 'executor', 'events', ParameterDescriptor(
            description="how the process spins: 'events' (rclpy's EventsExecutor, in C++: "
            "the quicker GetPlan round trip) or 'single' (the SingleThreadedExecutor)",
            read_only=True))
        executor = self.get_parameter('executor').value
        if executor not in EXECUTORS:
            raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
        declare_autostart(self)
        self._lock = threading.Lock()
        self._maps = OrderedDict()          # map_load_time (ns) -> (msg, cost array)
        self._newest = None
        self._active = False
        self._entities = []                 # what configure made and cleanup destroys
        self._per_thread = _PerThread()
        self.counts = {'maps': 0, 'bad_maps': 0, 'requests': 0, 'answered': 0, 'refused': 0,
                       **{f'refused_{why}': 0 for why in REFUSALS}}
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._publish_diagnostics)
        autostart(self)

    # ------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Subscribe to the cost maps, create the plan publisher and the service."""
        group = ReentrantCallbackGroup()
        topic = self.get_parameter('cost_topic').value
        # A 50-deep transient_local reader: a planner (re)started late gets the writer's
        # recent maps, not only the newest, so stamped requests for them still plan.
        self._plan_pub = self.create_publisher(Path, 'plan', 10)
        self._entities = [
            (self.destroy_subscription,
             self.create_subscription(OccupancyGrid, topic, self._on_map, EVERY_SCENE,
                                      callback_group=group)),
            (self.destroy_publisher, self._plan_pub),
            (self.destroy_service,
             self.create_service(GetPlan, 'get_plan', self._on_get_plan,
                                 qos_profile=SERVICE_QUEUE, callback_group=group))]
        self.get_logger().info(f'planning with Field D* on {self.resolve_topic_name(topic)}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Answer requests."""
        self._active = True
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Refuse requests (with a reason) until activated again; maps keep arriving."""
        self._active = False
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy the subscription, publisher and service; forget the maps."""
        self._active = False
        for destroy, entity in self._entities:      # the node's own: out of its wait set
            destroy(entity)
        self._entities = []
        with self._lock:
            self._maps.clear()
            self._newest = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Let go of everything (from any state)."""
        return self.on_cleanup(state)

    def _publish_diagnostics(self):
        if not self._active:
            state = 'inactive'
        else:
            state = 'planning' if self._newest is not None else 'waiting for a cost map'
        self._diag_pub.publish(make_status(self, PLANNER_STATUS, state == 'planning',
                                           state, {'cached_maps': len(self._maps),
                                                   **self.counts}))

    def _on_map(self, msg: OccupancyGrid):
        try:
            values = grid_values(msg)
        except GridMessageError as exc:
            self.counts['bad_maps'] += 1
            self.get_logger().warning(f'refused a cost map: {exc}', throttle_duration_sec=5.0)
            return
        unknown = self.get_parameter('unknown_cost').value
        cost = values_to_cost(values, self.get_parameter('cost_max').value,
                              None if unknown < 0 else unknown)
        key = stamp_key(msg.info.map_load_time)
        with self._lock:
            self._maps[key] = (msg, cost)
            self._maps.move_to_end(key)
            self._newest = key
            while len(self._maps) > self.get_parameter('cache_size').value:
                self._maps.popitem(last=False)
            self.counts['maps'] += 1

    def _refuse(self, response, why: str, reason: str, routine: bool = False):
        self.counts['refused'] += 1
        self.counts[f'refused_{why}'] += 1
        # No path between two free points is a routine answer (the expert gets random
        # pairs): counted in /diagnostics, logged at debug; the rest is the caller's error.
        log = self.get_logger().debug if routine else self.get_logger().warning
        log(f'no plan: {reason}', throttle_duration_sec=2.0)
        response.plan = Path()
        return response

    @staticmethod
    def _in_metres(exc: PlanningError, info, points: dict) -> str:
        """Say what the core planner refused in the API's units: metres, map frame."""
        x0, y0 = info.origin.position.x, info.origin.position.y
        x1, y1 = x0 + info.width * info.resolution, y0 + info.height * info.resolution
        if isinstance(exc, PointOutsideMapError):
            off = {n: p for n, p in points.items()
                   if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1)} or points
            where = ', '.join(f'{n} ({x:.3f}, {y:.3f}) m' for n, (x, y) in off.items())
            return f'{where} outside the map [{x0:.3f}, {x1:.3f}] x [{y0:.3f}, {y1:.3f}] m'
        where = ', '.join(f'{name} ({x:.3f}, {y:.3f}) m' for name, (x, y) in points.items())
        if isinstance(exc, NoPathError):
            return f'{where}: no path between them on this cost map'
        return f'{where}: {exc} (cell units, resolution {info.resolution} m)'

    def _on_get_plan(self, request, response):
        self.counts['requests'] += 1
        if not self._active:
            return self._refuse(response, 'inactive', 'the planner is not active '
                                '(lifecycle: configure and activate it)')
        tolerance = float(request.tolerance)
        if not math.isfinite(tolerance) or tolerance < 0:
            return self._refuse(response, 'tolerance',
                                f'tolerance {tolerance} is not a number >= 0')
        with self._lock:
            if self._newest is None:
                return self._refuse(response, 'no_map', 'no cost map received yet')
            stamp = request.start.header.stamp
            key = self._newest if stamp.sec == 0 and stamp.nanosec == 0 else stamp_key(stamp)
            if key not in self._maps:
                return self._refuse(response, 'stamp',
                                    f'no cached cost map with map_load_time '
                                    f'{stamp.sec}.{stamp.nanosec:09d}')
            msg, cost = self._maps[key]
        frame = msg.header.frame_id
        for name, pose in (('start', request.start), ('goal', request.goal)):
            if pose.header.frame_id not in ('', frame):
                return self._refuse(response, 'frame',
                                    f'{name} is in frame {pose.header.frame_id!r}, '
                                    f'the map in {frame!r}')
        info = msg.info
        points = {name: (pose.pose.position.x, pose.pose.position.y)
                  for name, pose in (('start', request.start), ('goal', request.goal))}
        try:
            result = plan(cost, metres_to_grid(info, *points['start']),
                          metres_to_grid(info, *points['goal']), self._per_thread.workspace)
        except PlanningError as exc:
            return self._refuse(response, 'planning', self._in_metres(exc, info, points),
                                routine=isinstance(exc, NoPathError))
        response.plan = make_path(grid_to_metres(msg.info, result.path), frame,
                                  msg.info.map_load_time, pool=self._per_thread.pool)
        self.counts['answered'] += 1
        if self._plan_pub.get_subscription_count() > 0:   # serializing it is not free
            self._plan_pub.publish(response.plan)
        return response


def planner_executor(node: PlannerNode):
    """
    Return the executor the ``executor`` parameter names (None: the SingleThreadedExecutor).

    'events' by default: a GetPlan request then costs the process less CPU and the
    round trip less time (docs/ros_graph.md); an rclpy without the EventsExecutor
    gets the SingleThreadedExecutor.
    """
    return events_executor() if node.get_parameter('executor').value == 'events' else None


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM."""
    run_node(PlannerNode, args, name='planner', make_executor=planner_executor)


if __name__ == '__main__':
    main()
