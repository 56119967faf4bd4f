"""Helpers for tests that run real rclpy nodes over real DDS, each in its own domain."""

import itertools
import os

from deep_learch_ros.ros.spin import spin_until
import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor

# Each test gets a fresh domain id: the ones after the caller's ROS_DOMAIN_ID, within
# 1..101 (ROS's advice on Linux, where higher ids can clash with ephemeral ports). Two
# runs started with ids far apart do not meet. Under pytest-xdist (`make test` runs its
# first part on two workers) worker k of n draws from its own block of 101 // n of those
# ids, so two workers never share a domain, however far apart their counts run.
_CALLER = int(os.environ.get('ROS_DOMAIN_ID') or 0)
_DOMAINS = itertools.count(1)
_WORKERS = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT') or 1)
_WORKER = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0').removeprefix('gw'))
_BLOCK = 101 // _WORKERS


def next_domain_id() -> int:
    """Return the next domain id of this worker's block after the caller's, within 1..101."""
    return 1 + (_CALLER + _WORKER * _BLOCK + (next(_DOMAINS) - 1) % _BLOCK) % 101


class RosGraph:
    """A context of its own, an executor and the nodes of one test."""

    def __init__(self, domain_id=None):
        self.domain_id = next_domain_id() if domain_id is None else domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.nodes = []

    def add(self, node):
        """Add a node to the executor; returns it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def remove(self, node) -> None:
        """Take a node off the executor and destroy it."""
        self.executor.remove_node(node)
        self.nodes.remove(node)
        node.destroy_node()

    def spin_until(self, predicate, timeout: float = 10.0) -> bool:
        """Spin until ``predicate()`` is true or ``timeout`` seconds pass; return it."""
        return spin_until(self.executor, predicate, timeout)

    def call(self, client, request, timeout: float = 10.0):
        """Call a service and spin until its answer; returns the response."""
        assert client.wait_for_service(timeout_sec=timeout), 'service never appeared'
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), 'no answer in time'
        return future.result()

    def close(self):
        """Destroy the nodes and shut the context down."""
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        rclpy.shutdown(context=self.context)


def ros_env() -> dict:
    """Return an environment for a node process: loopback DDS, a domain of its own."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(next_domain_id())
    env['PYTHONUNBUFFERED'] = '1'
    return env
