"""
The ROS 2 nodes (one module each) and their console scripts.

A node's module imports rclpy, numpy and (the learner) torch before its ``main`` can
install :class:`deep_learch_ros.ros.spin.StopFlag`; a Ctrl-C in those seconds would end
the process with a ``KeyboardInterrupt`` traceback and status -2, which ``ros2 launch``
reports as a died process. The console scripts start here instead: SIGINT and SIGTERM
end the process with status 0 until ``run_node`` takes them over. This ``__init__``
imports nothing heavy.
"""

import importlib
import signal


def _stop_while_importing(signum, frame):
    raise SystemExit(0)


def _run(node: str):
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _stop_while_importing)
    return importlib.import_module(f'.{node}', __name__).main()


def run_world_publisher():
    """Console script ``world_publisher``: :func:`.world_publisher.main`."""
    return _run('world_publisher')


def run_planner():
    """Console script ``planner``: :func:`.planner.main`."""
    return _run('planner')


def run_demonstrator():
    """Console script ``demonstrator``: :func:`.demonstrator.main`."""
    return _run('demonstrator')


def run_learner():
    """Console script ``learner``: :func:`.learner.main`."""
    return _run('learner')
