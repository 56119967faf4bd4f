"""
``deep-learch-graph``: run the whole node graph here, as separate processes, and report.

There is no ``ros2 launch`` on PyPI, so this starts the same processes as
``launch/deep_learch.launch.py`` from the console scripts, each with the config file:
world_publisher, the expert (the planner as node ``expert`` on ``true_cost``, serving
``expert/get_plan``), the
demonstrator, the learner and the users' planner (on ``learned_costmap``). It watches
``/diagnostics`` until the learner has done ``--iterations`` iterations, the last of
them on at least ``--min-scenes`` scenes, then asks the world for one more scene (held
out: the learner has not trained on it), waits for its learned cost map and a
demonstration of it, asks the users' planner for the same start and goal, writes a
PNG (occupancy, true cost, learned cost, the demonstration and the plan) and prints the
metrics. Every process gets Ctrl-C at the end.
"""

import argparse
import os
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid, Path
from nav_msgs.srv import GetPlan
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from ..install_paths import program, share_file
from ..ros.conversions import grid_values, make_pose, path_points, stamp_key, values_to_cost
from ..ros.diagnostics import learner_status
from ..ros.qos import DEMONSTRATIONS, LATCHED
from ..ros.spin import spin_until

# The demonstrator waits for two subscribers on demonstrations: the learner and the
# runner's watcher (demonstrations are volatile: made before both listen, one is lost).
#: (log name, program, arguments), as in launch/deep_learch.launch.py.
EXPERT = ['-r', '__node:=expert', '-r', 'get_plan:=expert/get_plan', '-r', 'plan:=expert/plan']
#: The learner's buffer in the demo: the newest scenes, at most this many (a bounded
#: iteration: scenes keep arriving, and beside training runs 6 iterations once saw 230).
DEMO_MAX_SCENES = 120
#: ... and the scenes its last iteration trains on, at least (they arrive at 2 a second):
#: the held-out ratio follows the scene count, which six iterations alone leave to chance.
DEMO_MIN_SCENES = 50
NODES = [('world_publisher', 'world_publisher', []), ('expert', 'planner', EXPERT),
         ('demonstrator', 'demonstrator', ['-p', 'min_subscribers:=2']),
         ('learner', 'learner', []), ('planner', 'planner', [])]


def default_config() -> str:
    """Return the config file shipped with the package (install share/ or source tree)."""
    try:
        return share_file('config', 'deep_learch.yaml')
    except FileNotFoundError as exc:
        raise FileNotFoundError(f'{exc}; pass --config')


class Watcher(Node):
    """Collect what the graph publishes."""

    def __init__(self, **kwargs):
        super().__init__('graph_runner', **kwargs)
        self.grids = {'occupancy': {}, 'true_cost': {}, 'learned_costmap': {}}
        self.demos = {}
        self.diagnostics = {}
        self.val_loss = {}          # iteration -> the learner's validation loss
        for topic in self.grids:
            self.create_subscription(OccupancyGrid, topic,
                                     lambda m, t=topic: self._grid(t, m), LATCHED)
        self.create_subscription(Path, 'demonstrations', self._demo, DEMONSTRATIONS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._diag, 10)
        self.next_scene = self.create_client(Trigger, '/world_publisher/next')
        self.get_plan = self.create_client(GetPlan, '/get_plan')

    def _grid(self, topic, msg):
        self.grids[topic][stamp_key(msg.info.map_load_time)] = msg

    def _demo(self, msg):
        self.demos.setdefault(stamp_key(msg.header.stamp), []).append(msg)

    def _diag(self, msg):
        self.diagnostics = learner_status(msg) or self.diagnostics
        if self.diagnostics.get('iteration', 0) >= 1:
            self.val_loss[int(self.diagnostics['iteration'])] = self.diagnostics['val_loss']


def wait_for_training(watcher, iterations: int, min_scenes: int, deadline: float) -> bool:
    """
    Spin until the learner has done ``iterations``, the last on ``min_scenes`` scenes or more.

    An iteration trains on the scenes its start found in the buffer; the one under way
    when the count reaches ``min_scenes`` may have begun before it, so the iteration
    that counts is the second to finish after that. Returns whether it happened by
    ``deadline`` (a monotonic time).
    """
    def count(key):
        return int(watcher.diagnostics.get(key, 0))
    if not spin_until(watcher.executor, lambda: count('scenes') >= min_scenes,
                      deadline - time.monotonic()):
        return False
    last = max(iterations, count('iteration') + 2) if min_scenes else iterations
    return spin_until(watcher.executor, lambda: count('iteration') >= last,
                      deadline - time.monotonic())


def node_scoped(name: str, args) -> list:
    """
    Return ``args`` with each ``-p key:=value`` as ``-p name:key:=value``.

    rcl applies a parameter file's ``/**/name`` entry over a bare ``-p`` (which is
    ``/**``), whatever their order: a bare override after the file is lost.
    """
    args = list(args)
    return [f'{name}:{a}' if i > 0 and args[i - 1] == '-p' and ':' not in a.split(':=')[0]
            else a for i, a in enumerate(args)]


def start_graph(config: str, env: dict, log_dir: str, extra=None):
    """Start the graph's processes; returns them (each in its own process group)."""
    procs = []
    for name, executable, args in NODES:
        log = open(os.path.join(log_dir, f'{name}.log'), 'w')
        cmd = [program(executable), '--ros-args', '--params-file', config,
               *node_scoped(name, args), *node_scoped(name, (extra or {}).get(name, []))]
        procs.append(subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                      start_new_session=True))
    return procs


def stop_graph(procs, timeout=60.0):
    """Ctrl-C every process group; returns their exit codes."""
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
    codes = []
    for proc in procs:
        try:
            codes.append(proc.wait(timeout=timeout))
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            codes.append(proc.wait())
    return codes


def report(watcher, out_dir, timeout):
    """Hold out one new scene, plan on its learned cost, draw it; return the metrics."""
    from ..planning import path_cost
    from ..plotting import draw_grid, draw_occupancy, draw_path, plt
    known = set(watcher.grids['occupancy'])
    assert watcher.next_scene.wait_for_service(timeout_sec=timeout), 'no /world_publisher/next'
    future = watcher.next_scene.call_async(Trigger.Request())
    spin_until(watcher.executor, future.done, timeout)
    fresh = lambda: [k for k in watcher.grids['occupancy'] if k not in known]  # noqa: E731
    assert spin_until(watcher.executor, lambda: fresh() and fresh()[0] in watcher.grids[
        'learned_costmap'] and watcher.demos.get(fresh()[0]) and fresh()[0] in watcher.grids[
        'true_cost'], timeout), 'the held-out scene never got a learned cost and a demo'
    key = fresh()[0]
    # The scene's demonstrations arrive one by one: take those there within a few seconds.
    spin_until(watcher.executor, lambda: len(watcher.demos[key]) >= 10, 5.0)
    occupancy = watcher.grids['occupancy'][key]
    info = occupancy.info
    to_grid = (lambda p: (p - (info.origin.position.x, info.origin.position.y))
               / info.resolution)
    true_cost = values_to_cost(grid_values(watcher.grids['true_cost'][key]))
    learned = values_to_cost(grid_values(watcher.grids['learned_costmap'][key]))
    assert watcher.get_plan.wait_for_service(timeout_sec=timeout), 'no /get_plan service'
    ratios, plans = [], []
    for demo in watcher.demos[key]:
        points = path_points(demo)
        req = GetPlan.Request()
        req.start = make_pose(*points[0], occupancy.header.frame_id, info.map_load_time)
        req.goal = make_pose(*points[-1], occupancy.header.frame_id, info.map_load_time)
        future = watcher.get_plan.call_async(req)
        assert spin_until(watcher.executor, future.done, timeout), 'the planner did not answer'
        plan_points = path_points(future.result().plan)
        plans.append(plan_points)
        plan_cost = path_cost(true_cost, to_grid(plan_points)) if len(plan_points) > 1 \
            else np.inf
        ratios.append(plan_cost / path_cost(true_cost, to_grid(points)))
    points, plan_points = path_points(watcher.demos[key][0]), plans[0]

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.6))
    draw_occupancy(axes[0], grid_values(occupancy), 'occupancy (held-out scene)')
    image = draw_grid(axes[1], true_cost, 'true cost + demonstration')
    fig.colorbar(image, ax=axes[1], fraction=0.046)
    draw_path(axes[1], to_grid(points), 'white')
    image = draw_grid(axes[2], learned, 'learned_costmap + planner answer (red)')
    fig.colorbar(image, ax=axes[2], fraction=0.046)
    draw_path(axes[2], to_grid(points), 'white')
    if len(plan_points) > 1:
        draw_path(axes[2], to_grid(plan_points), 'tab:red')
    fig.tight_layout()
    png = os.path.join(out_dir, 'graph.png')
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return {'png': png, 'held_out_true_cost_ratio': float(np.mean(ratios)),
            'held_out_plans': len(ratios), **watcher.diagnostics}


def main(argv=None):
    parser = argparse.ArgumentParser(prog='deep-learch-graph', description=__doc__.split(
        '\n')[1])
    parser.add_argument('--config', default=None, help='ros2 params file')
    parser.add_argument('--out', default='results/graph')
    parser.add_argument('--iterations', type=int, default=6)
    parser.add_argument('--timeout', type=float, default=240.0,
                        help='seconds to wait for the iterations')
    parser.add_argument('--min-scenes', type=int, default=DEMO_MIN_SCENES,
                        help='scenes the last iteration trains on, at least: the runner '
                             'waits for them, then for an iteration begun after them')
    parser.add_argument('--max-scenes', type=int, default=DEMO_MAX_SCENES,
                        help="the learner's max_scenes: scenes arrive at the world's rate "
                             'and each iteration trains on all those kept, so on a busy '
                             'machine the iterations would grow without it')
    args = parser.parse_args(argv)
    if args.max_scenes < 1:
        parser.error('--max-scenes must be at least 1')
    if not 0 <= args.min_scenes <= args.max_scenes:
        parser.error('--min-scenes must be from 0 to --max-scenes')
    config = args.config or default_config()
    os.makedirs(args.out, exist_ok=True)
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_DOMAIN_ID', '42')
    os.environ.update(env)
    procs = start_graph(config, env, args.out,
                        {'learner': ['-p', f'max_scenes:={args.max_scenes}']})
    rclpy.init()
    watcher = Watcher()
    # The helpers spin the watcher through its executor (Node.executor).
    executor = SingleThreadedExecutor()
    executor.add_node(watcher)
    code = 0
    try:
        t0 = time.monotonic()
        done = wait_for_training(watcher, args.iterations, args.min_scenes,
                                 t0 + args.timeout)
        print(f'learner: {watcher.diagnostics.get("iteration", 0):.0f} iterations in '
              f'{time.monotonic() - t0:.0f} s' + ('' if done else ' (timed out)'))
        print('val_loss by iteration: ' + ', '.join(
            f'{k}: {v:.4f}' for k, v in sorted(watcher.val_loss.items())))
        metrics = report(watcher, args.out, 60.0)
        for key, value in metrics.items():
            # Counts come back from /diagnostics as floats: print them as integers.
            shown = int(value) if isinstance(value, float) and value.is_integer() else value
            print(f'{key:>24}  {shown}')
        code = 0 if done else 1
    except AssertionError as exc:
        print(f'deep-learch-graph: error: {exc}', file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        code = 130
    finally:
        codes = stop_graph(procs)
        executor.shutdown()
        watcher.destroy_node()
        rclpy.shutdown()
    print(f'node exit codes: {codes}; logs in {args.out}')
    return code


if __name__ == '__main__':
    sys.exit(main())
