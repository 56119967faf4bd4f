"""What the launch tests share: the shipped launch file, a probe node, its waits."""

import time

from deep_learch_ros.graph.scripting import StatusCache
from deep_learch_ros.install_paths import share_file
from deep_learch_ros.ros.qos import LATCHED
from deep_learch_ros.ros.spin import spin_until
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetPlan
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import parameter_value_to_python
from ros_helpers import next_domain_id


def quick_params_file() -> str:
    """
    Return the shipped parameter file with a learner that starts early and steps fast.

    The file is removed when the test process exits.
    """
    import atexit
    import os
    import tempfile
    import yaml
    with open(share_file('config', 'deep_learch.yaml')) as f:
        blocks = yaml.safe_load(f)
    blocks['/**/learner']['ros__parameters'].update(
        {'min_scenes': 4, 'inner_steps': 30, 'width': 8, 'train_threads': 1})
    fd, path = tempfile.mkstemp(prefix='deep_learch_launch_', suffix='.yaml')
    with open(fd, 'w') as f:
        yaml.safe_dump(blocks, f)
    atexit.register(os.remove, path)
    return path


def launch_file() -> str:
    """Return the shipped launch file (the install's share/ or the source tree)."""
    return share_file('launch', 'deep_learch.launch.py')


class Probe:
    """A node of the test's own, in the launched graph's domain."""

    def __init__(self, domain_id: int):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('launch_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.status = StatusCache(self.node)
        self.maps = {}

    def watch_map(self, topic: str) -> None:
        """Keep the latest message of a latched grid topic."""
        self.node.create_subscription(OccupancyGrid, topic,
                                      lambda m: self.maps.__setitem__(topic, m), LATCHED)

    def wait(self, predicate, timeout: float) -> bool:
        """Spin until ``predicate()`` or ``timeout`` seconds."""
        return spin_until(self.executor, predicate, timeout)

    def plan(self, service: str, start, goal, frame: str, timeout: float = 30.0):
        """Call a GetPlan service with poses in metres; returns the response."""
        client = self.node.create_client(GetPlan, service)
        assert self.wait(client.service_is_ready, timeout), f'{service} never appeared'
        request = GetPlan.Request()
        request.start, request.goal = PoseStamped(), PoseStamped()
        for pose, (x, y) in ((request.start, start), (request.goal, goal)):
            pose.header.frame_id = frame
            pose.pose.position.x, pose.pose.position.y = x, y
        future = client.call_async(request)
        assert self.wait(future.done, timeout), 'no answer in time'
        return future.result()

    def parameter(self, node: str, name: str, timeout: float = 30.0):
        """Return the value of parameter ``name`` of ``node`` (its full name), asked over DDS."""
        client = self.node.create_client(GetParameters, f'{node}/get_parameters')
        assert self.wait(client.service_is_ready, timeout), f'{node} has no parameter service'
        future = client.call_async(GetParameters.Request(names=[name]))
        assert self.wait(future.done, timeout), 'no answer in time'
        return parameter_value_to_python(future.result().values[0])

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def fresh_domain() -> int:
    """Return a domain id for one launch test (the graph and its probe)."""
    return next_domain_id()


def elapsed(since: float) -> float:
    """Return the seconds since the monotonic time ``since``."""
    return time.monotonic() - since
