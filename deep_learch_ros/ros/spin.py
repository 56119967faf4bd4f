"""
The one ``main`` every node shares: init, spin, clean shutdown on Ctrl-C and SIGTERM.

rclpy's own signal handlers shut the context down from another thread at any
moment, which races the executor (an ``RCLError`` out of the wait set, a node
teardown that hangs in the middle layer). Here SIGINT and SIGTERM only set a
flag; the main thread sees it within ``POLL_S``, stops spinning and tears down
in order: executor, ``before_destroy`` (the learner checkpoints), node, context.
A repeated signal while that runs is not fatal (launch, when not interactive, sends
SIGINT to a process that already had it from its process group); the third ends the
process the default way. A teardown still running ``TEARDOWN_S`` after the first
signal is cut short (status 0, one line on stderr): the node has stopped, and what the
learner keeps is on disk already. Once torn down, the process ignores the signals while
the interpreter exits.
"""

import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
import rclpy.logging
from rclpy.signals import SignalHandlerOptions

# How often the main thread looks at the stop flag while idle (s): a bound on
# the reaction time to a signal, at no measurable CPU cost.
POLL_S = 0.2
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Seconds from the stop signal to the end of the process, at most: a teardown still
#: running then is cut short (rarely, a node's teardown hangs in rmw until launch's
#: SIGKILL). Inside launch's 5 s.
TEARDOWN_S = 1.5


class StopFlag:
    """Set by SIGINT or SIGTERM; the second is ignored, the third gets the default action."""

    #: Stop signals taken before the default action ends the process.
    TOLERATED = 2

    def __init__(self):
        self.event = threading.Event()
        self.received = 0

    def install(self) -> None:
        """Take over SIGINT and SIGTERM (main thread only)."""
        for sig in STOP_SIGNALS:
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, frame):
        self.received += 1
        if self.received > self.TOLERATED:
            signal.signal(signum, signal.SIG_DFL)
            signal.raise_signal(signum)
        if not self.event.is_set():
            _exit_after(TEARDOWN_S)
        self.event.set()


def _exit_after(seconds: float) -> None:
    """End the process (status 0, one line on stderr) if it is still here in ``seconds``."""
    def cut_short():
        print(f'error: teardown not finished {seconds} s after the stop signal; exiting '
              f'without it', file=sys.stderr, flush=True)
        os._exit(0)
    timer = threading.Timer(seconds, cut_short)
    timer.daemon = True
    timer.start()


def events_executor():
    """
    Return rclpy's EventsExecutor (C++, ``rclpy.experimental``), or None where this rclpy lacks it.

    It waits and dispatches in C++ instead of rebuilding a wait set in Python at
    every spin: the planner's GetPlan requests cost its process less CPU
    (docs/ros_graph.md).
    """
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except (ImportError, AttributeError):
        return None


def run_node(make_node, args=None, before_destroy=None, fatal=(ValueError,),
             name: str = None, make_executor=None) -> None:
    """
    Create the node with ``make_node()``, spin it until a stop signal, shut down cleanly.

    A node spins ``make_executor(node)`` if given and not None (the planner's
    ``executor`` parameter), else a SingleThreadedExecutor: rclpy's
    MultiThreadedExecutor takes in messages at a fraction of its rate, and no callback
    here blocks. ``before_destroy(node)`` runs
    before the node is destroyed (the learner checkpoints there). An exception
    of a ``fatal`` type while creating the node (a bad setting or file), or rclpy's
    refusal of a parameter value (out of its range, of the wrong type), ends the
    process with status 2 and one line, through the ROS logger ``name`` (the console,
    and the log file under ``$ROS_LOG_DIR`` or ``~/.ros/log``).
    """
    stop = StopFlag()
    stop.install()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    try:
        node = make_node()
        executor = make_executor(node) if make_executor is not None else None
        if executor is None:
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.event.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterException, *fatal) as exc:
        if node is not None:
            raise
        rclpy.logging.get_logger(name or 'deep_learch_ros').fatal(f'error: {exc}')
        raise SystemExit(2)
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            if before_destroy is not None:
                before_destroy(node)
            node.destroy_node()
        rclpy.try_shutdown()
        # Torn down: what is left is the interpreter's exit, where rclpy's shutdown and
        # then Python's finalisation reset the stop signals to their default action,
        # so a repeated signal then ended the process with -2. Ignored (Python leaves
        # an ignored signal alone) until the process is gone.
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


def spin_until(executor, predicate, timeout_sec: float, poll_s: float = 0.05) -> bool:
    """
    Spin ``executor`` until ``predicate()`` or ``timeout_sec`` pass; return ``predicate()``.

    To wait for a service's answer, ``spin_until(executor, future.done, t)``, not
    ``Executor.spin_until_future_complete``, from a script that calls a service many
    times on one executor: in this rclpy (Jazzy) every spin of that method adds a done
    callback to the future, each becomes a task that wakes the executor once, and the
    wake-ups pile up from call to call (ros2/rclpy#1702), and each round trip grows.
    """
    deadline = time.monotonic() + timeout_sec
    while not predicate():
        left = deadline - time.monotonic()
        if left <= 0:
            return bool(predicate())
        executor.spin_once(timeout_sec=min(left, poll_s))
    return True
