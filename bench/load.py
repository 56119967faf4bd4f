"""Load figures of the node graph: GetPlan from 8 clients, a demonstration burst, 50 Hz scenes.

Usage: python bench/load.py [--clients 8] [--requests 200] [--demos 10000] [--scenes 40]
                            [--stream-seconds 60] [--stream-kept 500] [--parts ...]
                            [--out bench/results/load.json]

Every node runs as a process from its console script, over real DDS (loopback, a domain
of its own); this script is the clients, the publisher and the observer.

1. GetPlan on a 128x128 map from ``--clients`` clients, ``--requests`` each: (a) each
   client keeps one request outstanding (as a navigation client does), (b) all of them
   sent at once. Every answer is checked against the core planner; p50/p99 latency.
2. ``--demos`` demonstrations published as fast as a publisher can, for ``--scenes``
   scenes, to a learner with the default caps (200 per scene): kept + dropped = sent, the
   learner's memory (with its training process) before, after and at its peak, and whether it
   trained on.
3. 64x64 scenes at 50 Hz for ``--stream-seconds`` into world publisher, expert planner,
   demonstrator (2 demonstrations a scene) and learner (``max_scenes`` ``--stream-kept``):
   memory of each process every 5 s, after the buffers filled.
"""

import argparse
import os
import statistics
import sys
import tempfile
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '88')
sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from common import default_out, write_report  # noqa: E402

from deep_learch_ros.graph.scripting import NodeProcesses, rss_mb, StatusCache  # noqa
from deep_learch_ros.planning import plan, PlanningError  # noqa: E402
from deep_learch_ros.ros.conversions import (cost_to_values, make_grid, make_path,  # noqa
                                             make_pose, metres_to_grid, values_to_cost)
from deep_learch_ros.ros.qos import (DEMONSTRATIONS, EVERY_SCENE, LATCHED,  # noqa: E402
                                     SERVICE_QUEUE)
from deep_learch_ros.ros.spin import spin_until  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Path  # noqa: E402
from nav_msgs.srv import GetPlan  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rclpy.time import Time  # noqa: E402


class Spinner:
    """One executor for the script's nodes; spin until a predicate holds."""

    def __init__(self):
        self.executor = SingleThreadedExecutor()

    def node(self, name):
        node = rclpy.create_node(name)
        self.executor.add_node(node)
        return node

    def until(self, predicate, timeout):
        return spin_until(self.executor, predicate, timeout)


def _percentiles(ms):
    ms = sorted(ms)
    return {'p50_ms': statistics.median(ms), 'p99_ms': ms[int(0.99 * (len(ms) - 1))],
            'max_ms': ms[-1]}


def get_plan_load(procs, spin, n_clients, n_requests) -> dict:
    """Both GetPlan patterns; every answer checked against the core planner."""
    procs.start('planner', 'planner', 'cost_topic:=load_map')
    probe = spin.node('load_probe')
    status = StatusCache(probe)
    rng = np.random.default_rng(0)
    values = cost_to_values(rng.uniform(1, 9, (128, 128)))
    stamp = Time(seconds=3).to_msg()
    msg = make_grid(values, 0.1, (0.0, 0.0), 'map', stamp)
    pub = probe.create_publisher(OccupancyGrid, 'load_map', LATCHED)
    pub.publish(msg)
    # The grid as the planner has it: info.resolution is a float32 on the wire.
    info = deserialize_message(serialize_message(msg), OccupancyGrid).info
    cost = values_to_cost(values)
    clients = [spin.node(f'client_{k}').create_client(GetPlan, '/get_plan',
                                                      qos_profile=SERVICE_QUEUE)
               for k in range(n_clients)]
    assert all(c.wait_for_service(timeout_sec=60) for c in clients), 'no planner'
    assert spin.until(lambda: status.get('/planner', 'maps') == 1, 30), 'no map'

    def request():
        return GetPlan.Request(start=make_pose(*rng.uniform(0, 12.8, 2), stamp=stamp),
                               goal=make_pose(*rng.uniform(0, 12.8, 2), stamp=stamp))

    def check(req, answer):
        got = np.array([(p.pose.position.x, p.pose.position.y)
                        for p in answer.plan.poses]).reshape(-1, 2)
        start = metres_to_grid(info, req.start.pose.position.x, req.start.pose.position.y)
        goal = metres_to_grid(info, req.goal.pose.position.x, req.goal.pose.position.y)
        try:
            want = info.resolution * plan(cost, start, goal).path
        except PlanningError:
            return len(got) == 0
        return got.shape == want.shape and np.allclose(got, want, atol=1e-9)

    report = {}
    # (a) closed loop: each client sends its next request when the last is answered.
    outstanding = {}
    latencies, checked, wrong = [], [], 0
    left = {c: n_requests for c in clients}
    t0 = time.perf_counter()
    while left or outstanding:
        for c in [c for c in left if c not in outstanding]:
            req = request()
            outstanding[c] = (req, c.call_async(req), time.perf_counter())
            left[c] -= 1
            if left[c] == 0:
                del left[c]
        spin.executor.spin_once(timeout_sec=0.05)
        for c, (req, future, sent) in list(outstanding.items()):
            if future.done():
                latencies.append((time.perf_counter() - sent) * 1e3)
                checked.append((req, future.result()))
                del outstanding[c]
    wall = time.perf_counter() - t0
    wrong = sum(not check(r, a) for r, a in checked)
    report['closed_loop'] = {'answers': len(checked), 'wrong': wrong, 'seconds': wall,
                             'per_second': len(checked) / wall, **_percentiles(latencies)}
    # (b) all at once.
    sent = [(req, c.call_async(req), time.perf_counter())
            for c in clients for req in [request() for _ in range(n_requests)]]
    done_at = {}

    def all_done():
        now = time.perf_counter()
        for k, (_, f, _) in enumerate(sent):
            if k not in done_at and f.done():
                done_at[k] = now
        return len(done_at) == len(sent)
    t0 = time.perf_counter()
    finished = spin.until(all_done, 600)
    wall = time.perf_counter() - t0
    answers = [(r, f.result()) for r, f, _ in sent if f.done()]
    report['burst'] = {'sent': len(sent), 'answers': len(answers),
                       'wrong': sum(not check(r, a) for r, a in answers),
                       'all_answered': finished, 'seconds': wall,
                       **_percentiles([(done_at[k] - sent[k][2]) * 1e3 for k in done_at])}
    return report


def demo_burst(procs, spin, n_demos, n_scenes=40) -> dict:
    """Publish a burst of demonstrations to a learner with the default caps."""
    learner = procs.start('learner', 'learner', f'min_scenes:={min(20, n_scenes)}')
    probe = spin.node('burst_probe')
    status = StatusCache(probe)
    occ = probe.create_publisher(OccupancyGrid, 'occupancy', EVERY_SCENE)
    demos = probe.create_publisher(Path, 'demonstrations', DEMONSTRATIONS)
    assert spin.until(lambda: demos.get_subscription_count() > 0
                      and status.get('/learner', 'scenes') == 0, 90), 'no learner'
    from deep_learch_ros.worlds import generate_dataset
    from deep_learch_ros.worlds.generate import params_with
    data = generate_dataset('fully_observable', n_scenes, 0, params_with(32))
    stamps = [Time(seconds=10 + k).to_msg() for k in range(data.n_scenes)]
    for k, stamp in enumerate(stamps):      # the scene QoS keeps every one for it
        occ.publish(make_grid(data.occupancy[k], 0.1, (0.0, 0.0), 'map', stamp))
    assert spin.until(lambda: status.get('/learner', 'scenes') == data.n_scenes, 60)
    # 40 scenes x 250: more than the 200 kept per scene.
    rng = np.random.default_rng(1)
    msgs = [make_path(0.1 * data.demo(d), 'map', stamps[data.demo_scene[d]])
            for d in rng.integers(0, data.n_demos, n_demos)]
    # One demonstration per scene first, so that it trains; then the burst, meanwhile.
    for d in range(0, data.n_demos, data.n_demos // data.n_scenes):
        demos.publish(make_path(0.1 * data.demo(d), 'map', stamps[data.demo_scene[d]]))
    assert spin.until(lambda: status.get('/learner', 'iteration') >= 1, 300), 'no training'
    before = rss_mb(learner.pid)
    iteration = status.get('/learner', 'iteration')
    t0 = time.perf_counter()
    for m in msgs:
        demos.publish(m)
    published = time.perf_counter() - t0
    peak = before

    def accounted():
        nonlocal peak
        peak = max(peak, rss_mb(learner.pid))
        return status.get('/learner', 'received') + status.get('/learner', 'dropped_overflow') \
            >= n_demos + data.n_scenes
    complete = spin.until(accounted, 300)
    ingest = time.perf_counter() - t0
    trained_on = spin.until(lambda: status.get('/learner', 'iteration') >= iteration + 2, 300)
    after = rss_mb(learner.pid)
    values = status.by_node['/learner']
    code = procs.stop()['learner']
    first = data.n_scenes
    return {'sent': n_demos, 'sent_before': first, 'kept': values['received'] - first,
            'dropped_overflow':
            values['dropped_overflow'], 'accounted': complete, 'publish_seconds': published,
            'ingest_seconds': ingest, 'rss_before_mb': before, 'rss_peak_mb': peak,
            'rss_after_mb': after, 'trained_on': trained_on, 'exit_code': code}


def scene_stream(procs, spin, seconds, kept=500) -> dict:
    """50 Hz of 64x64 scenes through the graph; memory of each process every 5 s."""
    pids = {
        'world_publisher': procs.start('world_publisher', 'world_publisher', 'rate:=50.0',
                                       'size:=64').pid,
        'expert_planner': procs.start('planner', 'planner', 'cost_topic:=/true_cost',
                                      args=('-r', '__ns:=/expert')).pid,
        'demonstrator': procs.start('demonstrator', 'demonstrator', 'demos_per_scene:=2').pid,
        'learner': procs.start('learner', 'learner', f'max_scenes:={kept}',
                               'min_scenes:=100000').pid}
    probe = spin.node('stream_probe')
    status = StatusCache(probe)
    assert spin.until(lambda: status.get('/learner', 'scenes_kept') >= kept, 120), 'no fill'
    samples = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        spin.until(lambda: False, 5.0)
        samples.append({'t': time.monotonic() - t0,
                        **{name: rss_mb(pid) for name, pid in pids.items()}})
    counts = {node: dict(values) for node, values in status.by_node.items()}
    codes = procs.stop()
    return {'seconds': seconds, 'rss_samples_mb': samples, 'final_counts': counts,
            'exit_codes': codes}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--clients', type=int, default=8)
    parser.add_argument('--requests', type=int, default=200)
    parser.add_argument('--demos', type=int, default=10000)
    parser.add_argument('--scenes', type=int, default=40,
                        help="scenes of the burst's learner (its demonstrations are theirs)")
    parser.add_argument('--stream-seconds', type=float, default=60.0)
    parser.add_argument('--stream-kept', type=int, default=500,
                        help="the stream's learner's max_scenes: the stream fills it first")
    parser.add_argument('--parts', default='get_plan,demo_burst,scene_stream')
    parser.add_argument('--out', default=default_out('load'))
    args = parser.parse_args(argv)
    rclpy.init()
    report = {}
    try:
        for name, run in (('get_plan', lambda p, s: get_plan_load(p, s, args.clients,
                                                                  args.requests)),
                          ('demo_burst', lambda p, s: demo_burst(p, s, args.demos,
                                                                 args.scenes)),
                          ('scene_stream', lambda p, s: scene_stream(p, s, args.stream_seconds,
                                                                     args.stream_kept))):
            if name not in args.parts.split(','):
                continue
            procs = NodeProcesses(dict(os.environ), tempfile.mkdtemp(prefix=f'load_{name}_'))
            spin = Spinner()
            try:
                report[name] = run(procs, spin)
            finally:
                procs.stop()
                for node in spin.executor.get_nodes():
                    node.destroy_node()
                spin.executor.shutdown()
            print(name, report[name], flush=True)
    finally:
        rclpy.shutdown()
    write_report(args.out, report)


if __name__ == '__main__':
    main()
