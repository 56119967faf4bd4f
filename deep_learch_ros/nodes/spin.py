"""The one ``main`` every node shares: init, spin, clean shutdown on Ctrl-C and SIGTERM."""

import sys

import rclpy
from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)


def run_node(make_node, args=None, threads: int = 1, before_destroy=None,
             fatal=(ValueError,)) -> None:
    """
    Create the node with ``make_node()``, spin it, and shut down cleanly.

    ``threads`` > 1 spins a MultiThreadedExecutor; ``before_destroy(node)`` runs
    before the node is destroyed (the learner checkpoints there). An exception
    of a ``fatal`` type while creating the node (a bad setting or file) ends the
    process with status 2 and one line.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 \
            else SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except fatal as exc:
        if node is not None:
            raise
        print(f'error: {exc}', file=sys.stderr)
        raise SystemExit(2)
    finally:
        if node is not None:
            if before_destroy is not None:
                before_destroy(node)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
