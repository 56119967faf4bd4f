"""ROS graph figures: GetPlan round trips, demonstration ingestion, learned-map latency.

Usage: python bench/ros_graph.py [--requests 300] [--demos 10000] [--scenes 40]
                                 [--latencies 3] [--get-plan-only N] [--executors N]
                                 [--out bench/results/ros_graph.json]

The planner and the learner run as they do for users: separate processes started from
the console scripts, over real DDS (loopback, a domain of their own); this script is
the client, the publisher and the subscriber.

1. GetPlan round trip on a 128x128 cost map (random costs 1..9, random start and goal),
   p50 and p99, client call to answer; beside it, the core planner's own time on the
   same requests in this process (what the ROS layer adds is the difference).
2. Demonstrations ingested per second by the learner (a) idle, before it trains, and
   (b) while it trains: ``--demos`` paths published as fast as a publisher can, for
   scenes the learner has; counted from its ``/diagnostics``.
3. Time from the end of a learner iteration (its training process's wall clock) to the
   learned cost map arriving here.

``--executors N`` instead times the planner's two executors side by side: two planner
processes on the same map (``executor:=events`` and ``executor:=single``), each request
sent to both in turn (the order alternating), N rounds of ``--requests``; per executor
the round trip's p50 and p99 and the planner process's CPU time a request.
"""

import argparse
import collections
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '87')
sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from common import default_out, write_report  # noqa: E402

from deep_learch_ros.graph.scripting import cpu_seconds, StatusCache  # noqa: E402
from deep_learch_ros.install_paths import program  # noqa: E402
from deep_learch_ros.planning import plan, Workspace  # noqa: E402
from deep_learch_ros.ros.conversions import (cost_to_values, make_grid, make_pose,  # noqa: E402
                                             metres_to_grid, values_to_cost)
from deep_learch_ros.ros.qos import DEMONSTRATIONS, EVERY_SCENE, LATCHED  # noqa: E402
from deep_learch_ros.ros.spin import spin_until  # noqa: E402
from deep_learch_ros.worlds import generate_dataset  # noqa: E402
from deep_learch_ros.worlds.generate import params_with  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Path  # noqa: E402
from nav_msgs.srv import GetPlan  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.time import Time  # noqa: E402


def _start(name, *params, log, remap=()):
    cmd = [program(name), '--ros-args']
    for p in params:
        cmd += ['-p', p]
    for r in remap:
        cmd += ['-r', r]
    return subprocess.Popen(cmd, start_new_session=True, stdout=log, stderr=subprocess.STDOUT)


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)


def _spin_until(node, predicate, timeout):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
    return predicate()


def _bench_map(node, rng):
    """Publish the 128x128 random cost map (latched) on ``bench_map``; return the message."""
    pub = node.create_publisher(OccupancyGrid, 'bench_map', LATCHED)
    msg = make_grid(cost_to_values(rng.uniform(1, 9, (128, 128))), 0.1, (0.0, 0.0),
                    'map', Time(seconds=1).to_msg())
    pub.publish(msg)
    return msg


def _random_request(rng):
    req = GetPlan.Request()
    req.start = make_pose(*rng.uniform(0, 12.8, 2))
    req.goal = make_pose(*rng.uniform(0, 12.8, 2))
    return req


def executor_round_trips(n_requests: int, log) -> dict:
    """Time the planner under each executor, requests alternating between two processes."""
    kinds = ('events', 'single')
    planners = {k: _start('planner', 'cost_topic:=bench_map', f'executor:={k}',
                          remap=(f'__node:=planner_{k}', f'get_plan:=get_plan_{k}'), log=log)
                for k in kinds}
    node = rclpy.create_node('bench_client')
    times = {k: [] for k in kinds}
    cpu = dict.fromkeys(kinds, 0.0)
    try:
        rng = np.random.default_rng(0)
        _bench_map(node, rng)
        clients = {k: node.create_client(GetPlan, f'get_plan_{k}') for k in kinds}
        for client in clients.values():
            assert client.wait_for_service(timeout_sec=60), 'no planner'
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        for k in range(n_requests + 20):
            req = _random_request(rng)
            for kind in (kinds if k % 2 else kinds[::-1]):
                before = cpu_seconds(planners[kind].pid)
                t0 = time.perf_counter()
                future = clients[kind].call_async(req)
                spin_until(executor, future.done, 30)
                dt = time.perf_counter() - t0
                after = cpu_seconds(planners[kind].pid)
                if k >= 20 and future.result() is not None \
                        and len(future.result().plan.poses) >= 2:
                    times[kind].append(dt * 1e3)
                    cpu[kind] += after - before
    finally:
        node.destroy_node()
        for proc in planners.values():
            _stop(proc)
    return {kind: {'requests': len(t), 'p50_ms': statistics.median(t),
                   'p99_ms': sorted(t)[int(0.99 * (len(t) - 1))],
                   'server_cpu_ms': cpu[kind] / len(t) * 1e3}
            for kind, t in times.items()}


def get_plan_round_trips(n_requests: int, log) -> dict:
    """Time ``n_requests`` GetPlan calls on a 128x128 map; return p50/p99 in ms."""
    planner = _start('planner', 'cost_topic:=bench_map', log=log)
    node = rclpy.create_node('bench_client')
    try:
        rng = np.random.default_rng(0)
        msg = _bench_map(node, rng)
        cost = values_to_cost(np.array(msg.data, dtype=np.int8).reshape(128, 128))
        client = node.create_client(GetPlan, 'get_plan')
        assert client.wait_for_service(timeout_sec=60), 'no planner'
        executor = SingleThreadedExecutor()      # a client keeps its executor
        executor.add_node(node)
        _wait_for_a_plan(executor, client)
        workspace = Workspace()
        times, core, failed = [], [], 0
        for k in range(n_requests + 20):
            req = _random_request(rng)
            t0 = time.perf_counter()
            future = client.call_async(req)
            spin_until(executor, future.done, 30)
            dt = time.perf_counter() - t0
            if future.result() is None or len(future.result().plan.poses) < 2:
                failed += 1               # no obstacles on the map: every request plans
                continue
            if k >= 20:                   # the first calls warm DDS and the JIT caches
                times.append(dt * 1e3)
                start = metres_to_grid(msg.info, req.start.pose.position.x,
                                       req.start.pose.position.y)
                goal = metres_to_grid(msg.info, req.goal.pose.position.x,
                                      req.goal.pose.position.y)
                t0 = time.perf_counter()
                plan(cost, start, goal, workspace)      # as the planner node plans
                core.append((time.perf_counter() - t0) * 1e3)
    finally:
        node.destroy_node()
        _stop(planner)
    times.sort()
    return {'requests': len(times), 'failed': failed, 'p50_ms': statistics.median(times),
            'p99_ms': times[int(0.99 * (len(times) - 1))], 'max_ms': times[-1],
            'core_plan_p50_ms': statistics.median(core)}


def _wait_for_a_plan(executor, client, timeout=30.0):
    """Ask for one plan until the planner answers with a path (it has the latched map)."""
    req = _random_request(np.random.default_rng(1))
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        future = client.call_async(req)
        spin_until(executor, future.done, timeout)
        if future.result() is not None and len(future.result().plan.poses) >= 2:
            return
        time.sleep(0.05)
    raise RuntimeError(f'the planner planned nothing in {timeout:g} s: no map?')


def _burst(node, value, pub, msgs, n, timeout=180):
    """
    Publish ``n`` demonstrations at once; return (received, publish s, ingest s).

    ``value(key)`` is the learner's latest /diagnostics value ``key``.
    """
    before = value('received')
    t0 = time.perf_counter()
    for k in range(n):
        pub.publish(msgs[k % len(msgs)])
    sent_s = time.perf_counter() - t0
    _spin_until(node, lambda: value('received') - before >= n, timeout)
    # The count arrives with the next diagnostics (once a second): take the time it says.
    return value('received') - before, sent_s, time.perf_counter() - t0


def learner_figures(n_demos: int, log, n_scenes: int = 40, n_latencies: int = 3) -> dict:
    """Return ingestion rates idle and while training, and learned-map latency."""
    data = generate_dataset('fully_observable', n_scenes, 0, params_with(32))
    tmp = tempfile.mkdtemp(prefix='bench_learner_')
    learner = _start('learner', 'width:=16', 'inner_steps:=100', 'min_scenes:=1000',
                     f'max_pending:={n_demos}', f'max_demos_per_scene:={n_demos}',
                     f'checkpoint:={tmp}/learner.pt', log=log)
    node = rclpy.create_node('bench_source')
    try:
        status = StatusCache(node)

        def value(key):
            return status.get('/learner', key, 0.0)
        occ_pub = node.create_publisher(OccupancyGrid, 'occupancy', EVERY_SCENE)
        demo_pub = node.create_publisher(Path, 'demonstrations', DEMONSTRATIONS)
        arrivals = []
        node.create_subscription(OccupancyGrid, 'learned_costmap',
                                 lambda m: arrivals.append(time.time()), LATCHED)
        assert _spin_until(node, lambda: demo_pub.get_subscription_count() > 0, 60)
        stamps = [Time(seconds=10 + k).to_msg() for k in range(data.n_scenes)]
        for k, stamp in enumerate(stamps):      # the scene QoS keeps every one for it
            occ_pub.publish(make_grid(data.occupancy[k], 0.1, (0.0, 0.0), 'map', stamp))
        assert _spin_until(node, lambda: value('scenes') >= data.n_scenes, 60), 'scenes lost'

        msgs = []
        # The data set's demonstrations, in metres, the scenes' first ones first: a short
        # burst still covers the scenes the second learner waits for (min_scenes).
        seen_in_scene = collections.Counter()
        rank = [seen_in_scene.update([s]) or seen_in_scene[s] for s in data.demo_scene]
        for d in np.lexsort((data.demo_scene, rank)):
            msg = Path()
            msg.header.frame_id = 'map'
            msg.header.stamp = stamps[data.demo_scene[d]]
            msg.poses = [make_pose(*(0.1 * p)) for p in data.demo(d)]
            msgs.append(msg)
        # (a) idle: min_scenes is out of reach, so it never trains on these.
        idle = _burst(node, value, demo_pub, msgs, n_demos)
        _stop(learner)                 # checkpoint path set: its journal keeps the input
        learner = _start('learner', 'width:=16', 'inner_steps:=100',
                         f'min_scenes:={min(20, data.n_scenes)}',
                         f'max_pending:={n_demos}', f'max_demos_per_scene:={2 * n_demos}',
                         f'checkpoint:={tmp}/learner.pt', log=log)
        assert _spin_until(node, lambda: value('iteration') >= 1, 300), 'never trained'
        busy = _burst(node, value, demo_pub, msgs, n_demos)
        training_during = status.get('/learner', 'state', '') == 'training'
        latencies, seen = [], value('iteration')
        deadline = time.monotonic() + 300
        while len(latencies) < n_latencies and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.01)
            finished = value('iteration_finished_unix')
            if value('iteration') > seen and arrivals and arrivals[-1] >= finished:
                latencies.append((arrivals[-1] - finished) * 1e3)
                seen = value('iteration')
    finally:
        node.destroy_node()
        _stop(learner)
    report = {'demonstrations_sent': n_demos, 'trained_meanwhile': training_during,
              'learned_map_latency_ms': latencies}
    for name, (received, sent_s, ingest_s) in (('idle', idle), ('training', busy)):
        report[name] = {'received': int(received), 'publish_seconds': sent_s,
                        'ingest_seconds': ingest_s, 'per_second': received / ingest_s}
    return report


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--requests', type=int, default=300)
    parser.add_argument('--demos', type=int, default=10000)
    parser.add_argument('--scenes', type=int, default=40,
                        help='scenes the learner is sent (its demonstrations are theirs)')
    parser.add_argument('--latencies', type=int, default=3,
                        help='iterations whose learned map latency is measured')
    parser.add_argument('--get-plan-only', type=int, default=0, metavar='N',
                        help='time only GetPlan, N rounds of --requests against one '
                        'planner process each (the first warms it), and print each')
    parser.add_argument('--executors', type=int, default=0, metavar='N',
                        help="only the planner's two executors side by side, N rounds")
    parser.add_argument('--out', default=default_out('ros_graph'))
    args = parser.parse_args(argv)
    rclpy.init()
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    log = open(os.path.splitext(args.out)[0] + '_nodes.log', 'w')
    learner, rounds, plans = None, [], None
    try:
        if args.executors:
            for _ in range(args.executors):
                ab = executor_round_trips(args.requests, log)
                rounds.append(ab)
                print('  '.join(f'{kind}: p50 {r["p50_ms"]:.2f} ms, p99 {r["p99_ms"]:.2f} ms, '
                                f'planner CPU {r["server_cpu_ms"]:.2f} ms a request'
                                for kind, r in ab.items()), flush=True)
        for _ in range(max(args.get_plan_only, 1) if not args.executors else 0):
            plans = get_plan_round_trips(args.requests, log)
            rounds.append(plans)
            print(f'GetPlan 128x128: p50 {plans["p50_ms"]:.2f} ms, p99 {plans["p99_ms"]:.2f} '
                  f'ms over {plans["requests"]} requests ({plans["failed"]} failed; target: p50 '
                  f'under 5 ms); the core planner alone: p50 {plans["core_plan_p50_ms"]:.2f} ms',
                  flush=True)
        if not args.get_plan_only and not args.executors:
            learner = learner_figures(args.demos, log, args.scenes, args.latencies)
            for name in ('idle', 'training'):
                r = learner[name]
                print(f'learner {name}: {r["received"]} of {learner["demonstrations_sent"]} '
                      f'demonstrations in {r["ingest_seconds"]:.2f} s = '
                      f'{r["per_second"]:.0f}/s (published in {r["publish_seconds"]:.2f} s)')
            print(f'trained meanwhile: {learner["trained_meanwhile"]} (target: 2,000/s, '
                  'none lost)')
            print(f'end of iteration to learned_costmap at a subscriber: '
                  f'{", ".join(f"{v:.1f}" for v in learner["learned_map_latency_ms"])} ms')
    finally:
        rclpy.shutdown()
        log.close()
    report = {'get_plan': plans, 'get_plan_rounds': rounds, 'learner': learner}
    write_report(args.out, report)


if __name__ == '__main__':
    main()
