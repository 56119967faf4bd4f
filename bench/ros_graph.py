"""ROS graph figures: GetPlan round trips, demonstration ingestion, learned-map latency.

Usage: python bench/ros_graph.py [--requests 300] [--demos 10000]
                                 [--out bench/results/ros_graph.json]

Real rclpy nodes over real DDS (loopback, a domain of its own), in one process with
multi-threaded executors:

1. GetPlan round trip on a 128x128 cost map (random costs 1..9, random start and goal),
   p50 and p99, client call to answer, the planner node answering with Field D*.
2. Demonstrations ingested per second by the learner while it trains: ``--demos`` paths
   published as fast as a publisher can, for scenes the learner has; how many arrived.
3. Time from the end of a learner iteration to its learned cost map arriving at a
   subscriber.
"""

import argparse
import os
import statistics
import sys
import threading
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '87')
sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from common import default_out, write_report  # noqa: E402

from deep_learch_ros.nodes.conversions import cost_to_values, make_grid  # noqa: E402
from deep_learch_ros.nodes.learner import LearnerNode  # noqa: E402
from deep_learch_ros.nodes.planner import PlannerNode  # noqa: E402
from deep_learch_ros.nodes.qos import DEMONSTRATIONS, LATCHED  # noqa: E402
from deep_learch_ros.worlds import generate_dataset  # noqa: E402
from deep_learch_ros.worlds.generate import params_with  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Path  # noqa: E402
from nav_msgs.srv import GetPlan  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.time import Time  # noqa: E402


def _spin(executor):
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    return thread


def _pose(x, y):
    pose = PoseStamped()
    pose.header.frame_id = 'map'
    pose.pose.position.x, pose.pose.position.y = float(x), float(y)
    pose.pose.orientation.w = 1.0
    return pose


def get_plan_round_trips(n_requests: int) -> dict:
    """Time ``n_requests`` GetPlan calls on a 128x128 map; return p50/p99 in ms."""
    planner = PlannerNode(parameter_overrides=[Parameter('cost_topic', value='bench_map')])
    server = MultiThreadedExecutor(num_threads=2)
    server.add_node(planner)
    _spin(server)
    client_node = rclpy.create_node('bench_client')
    pub = client_node.create_publisher(OccupancyGrid, 'bench_map', LATCHED)
    rng = np.random.default_rng(0)
    pub.publish(make_grid(cost_to_values(rng.uniform(1, 9, (128, 128))), 0.1, (0.0, 0.0),
                          'map', Time(seconds=1).to_msg()))
    client = client_node.create_client(GetPlan, 'get_plan')
    client.wait_for_service(timeout_sec=30)
    deadline = time.monotonic() + 30
    while planner.counts['maps'] == 0 and time.monotonic() < deadline:
        rclpy.spin_once(client_node, timeout_sec=0.05)
    times = []
    for k in range(n_requests + 10):
        req = GetPlan.Request()
        req.start, req.goal = _pose(*rng.uniform(0, 12.8, 2)), _pose(*rng.uniform(0, 12.8, 2))
        t0 = time.perf_counter()
        future = client.call_async(req)
        rclpy.spin_until_future_complete(client_node, future, timeout_sec=30)
        dt = time.perf_counter() - t0
        assert future.result() is not None and len(future.result().plan.poses) > 1
        if k >= 10:                     # the first calls warm DDS and the JIT caches
            times.append(dt * 1e3)
    server.shutdown()
    planner.destroy_node()
    client_node.destroy_node()
    times.sort()
    return {'requests': n_requests, 'p50_ms': statistics.median(times),
            'p99_ms': times[int(0.99 * (len(times) - 1))], 'max_ms': times[-1]}


def learner_figures(n_demos: int) -> dict:
    """Return ingestion rate while training, losses, and learned-map latency."""
    data = generate_dataset('fully_observable', 40, 0, params_with(32))
    learner = LearnerNode(parameter_overrides=[
        Parameter('width', value=16), Parameter('inner_steps', value=100),
        Parameter('min_scenes', value=20), Parameter('max_pending', value=n_demos)])
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(learner)
    _spin(executor)
    node = rclpy.create_node('bench_source')
    occ_pub = node.create_publisher(OccupancyGrid, 'occupancy', LATCHED)
    demo_pub = node.create_publisher(Path, 'demonstrations', DEMONSTRATIONS)
    arrivals = []
    node.create_subscription(OccupancyGrid, 'learned_costmap',
                             lambda m: arrivals.append(time.monotonic()), LATCHED)
    stamps = []
    for k in range(data.n_scenes):
        stamp = Time(seconds=10 + k).to_msg()
        stamps.append(stamp)
        occ_pub.publish(make_grid(data.occupancy[k], 0.1, (0.0, 0.0), 'map', stamp))
        time.sleep(0.02)
    deadline = time.monotonic() + 30
    while learner.buffer.counts['scenes'] < data.n_scenes and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    msgs = []
    for d in range(data.n_demos):          # the data set's demonstrations, in metres
        msg = Path()
        msg.header.frame_id = 'map'
        msg.header.stamp = stamps[data.demo_scene[d]]
        msg.poses = [_pose(*(0.1 * p)) for p in data.demo(d)]
        msgs.append(msg)
    for msg in msgs:                        # the learner starts training on these
        demo_pub.publish(msg)
    deadline = time.monotonic() + 120
    while learner.iteration < 1 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    before = learner.buffer.counts['demonstrations']
    t0 = time.perf_counter()
    for k in range(n_demos):                # a burst while it trains
        demo_pub.publish(msgs[k % len(msgs)])
    sent_s = time.perf_counter() - t0
    deadline = time.monotonic() + 120
    while learner.buffer.counts['demonstrations'] - before < n_demos \
            and time.monotonic() < deadline:
        time.sleep(0.01)
    ingest_s = time.perf_counter() - t0
    received = learner.buffer.counts['demonstrations'] - before
    training_during = learner.state == 'training'
    # Latency: iteration end (learner clock) to arrival here, over a few iterations.
    latencies = []
    seen = learner.iteration
    deadline = time.monotonic() + 300
    while len(latencies) < 3 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
        if learner.iteration > seen and arrivals and learner.iteration_end is not None \
                and arrivals[-1] >= learner.iteration_end:
            latencies.append((arrivals[-1] - learner.iteration_end) * 1e3)
            seen = learner.iteration
    learner.stop_training()
    executor.shutdown()
    learner.destroy_node()
    node.destroy_node()
    return {'demonstrations_sent': n_demos, 'demonstrations_received': received,
            'publish_seconds': sent_s, 'ingest_seconds': ingest_s,
            'ingested_per_second': received / ingest_s, 'trained_meanwhile': training_during,
            'learned_map_latency_ms': latencies}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--requests', type=int, default=300)
    parser.add_argument('--demos', type=int, default=10000)
    parser.add_argument('--out', default=default_out('ros_graph'))
    args = parser.parse_args(argv)
    rclpy.init()
    try:
        plans = get_plan_round_trips(args.requests)
        print(f'GetPlan 128x128: p50 {plans["p50_ms"]:.2f} ms, p99 {plans["p99_ms"]:.2f} ms '
              f'over {plans["requests"]} requests (goal: p50 under 10 ms)')
        learner = learner_figures(args.demos)
        print(f'learner ingested {learner["demonstrations_received"]} of '
              f'{learner["demonstrations_sent"]} demonstrations in '
              f'{learner["ingest_seconds"]:.2f} s = {learner["ingested_per_second"]:.0f}/s '
              f'while training (goal: 2,000/s, none lost)')
        print(f'end of iteration to learned_costmap at a subscriber: '
              f'{", ".join(f"{v:.1f}" for v in learner["learned_map_latency_ms"])} ms')
    finally:
        rclpy.shutdown()
    report = {'get_plan': plans, 'learner': learner}
    write_report(args.out, report)


if __name__ == '__main__':
    main()
