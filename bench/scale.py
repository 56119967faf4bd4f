"""
Planning on Ray against the local numba batch: plans per second by workers, task overhead.

Usage: python bench/scale.py [--size 128] [--plans 400] [--workers 1,2] [--repeats 3]
                             [--out bench/results/scale.json]

One batch of ``--plans`` problems on random ``--size`` maps (costs uniform in
1..10, a random start and goal each), planned in one process: by the local
batch (:func:`plan_many`) on 1 thread, then by a :class:`RayPlanner` on a local
Ray instance of 1, 2, ... workers (started afresh for each count, on loopback;
one warm-up call first: workers start and load the compiled kernels). A fresh
instance's object store faults its pages in as it is first filled (``ray.put``
of 52 MB took 20 to 25 ms in the first six calls here, 6 to 7 after), so the
``--early`` calls after the warm-up are timed on their own ('first calls').
Then ``--repeats`` rounds, each one call of the local batch on every core and
one on Ray: the ratio is the median of the rounds' ratios, so a machine that
drifts (a bare call moved by a fifth within minutes here) moves both sides of
each. The Ray batches are checked equal to the local one. A task's overhead is
timed two ways: the round trip of an empty task over 200 in flight (Ray's
throughput), and its latency, from one task's end to the next one's start on the
same worker (tasks that spin 50 ms, 6 a round on the workers, medians of 8
rounds): what a worker loses to each task beyond its first.

Then LEARCH's loss-augmented plans (``--demos`` a scene, so ``--plans`` / ``--demos``
scenes; their demonstrations the local plans between random points on them),
in rounds as above: :func:`plan_loss_augmented` here with the margin maps already
made (as a training run keeps them), on Ray with each task making the maps of
its demonstrations from its scenes' cost maps and the paths, and on Ray as
before 2026-12-18, every demonstration's augmented map made in the driver and
sent whole. All three checked equal.

From them, the planning of one LEARCH iteration of 100,000 scenes x 20
demonstrations (2 million plans) at this map size on 16 and 64 cores: plans
times the one-core time a plan, over the cores, over the measured parallel
efficiency of the largest worker count here, plus each core's tasks' latency.
"""

import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from common import default_out, median_seconds, write_report  # noqa: E402

from deep_learch_ros.learning.functional_gradient import (augmented_costs,  # noqa: E402
                                                          MarginLoss, plan_loss_augmented)
from deep_learch_ros.planning import plan_many  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402


def problems(size: int, n: int, seed: int):
    """Return (costs [n, size, size], starts [n, 2], goals [n, 2]): one map a problem."""
    rng = np.random.default_rng(seed)
    costs = rng.uniform(1.0, 10.0, (n, size, size))
    starts = rng.uniform(0, size, (n, 2))
    goals = rng.uniform(0, size, (n, 2))
    return costs, starts, goals


def augmented_problems(size: int, n: int, demos: int, seed: int) -> tuple:
    """
    Return :func:`plan_loss_augmented`'s arguments for ``n`` demonstrations, ``demos`` a scene.

    (costs [n / demos, size, size], margins, demo_scene [n], floor): the
    demonstrations are the plans on those costs between random points, the margin the
    paper's (a = 1, s = 2 cells).
    """
    rng = np.random.default_rng(seed + 1)
    costs = rng.uniform(1.0, 10.0, (n // demos, size, size))
    demo_scene = np.repeat(np.arange(n // demos), demos)
    paths = plan_many(costs, rng.uniform(0, size, (len(demo_scene), 2)),
                      rng.uniform(0, size, (len(demo_scene), 2)), demo_scene)
    return (costs, MarginLoss(paths.points, paths.offsets, (size, size), 1.0, 2.0),
            demo_scene, 0.05)


def _spin(seconds: float) -> tuple:
    """Spin ``seconds``; return (start, end) wall-clock times and the process id."""
    t0 = time.time()
    while time.time() - t0 < seconds:
        pass
    return t0, time.time(), os.getpid()


def task_latency(ray, rounds: int = 8, tasks: int = 6, seconds: float = 0.05) -> float:
    """Return the median seconds from a task's end to the next one's start on its worker."""
    spin = ray.remote(num_cpus=1)(_spin)
    gaps = []
    for _ in range(rounds):
        by_worker = {}
        for start, end, pid in ray.get([spin.remote(seconds) for _ in range(tasks)]):
            by_worker.setdefault(pid, []).append((start, end))
        for runs in by_worker.values():
            runs.sort()
            gaps += [b[0] - a[1] for a, b in zip(runs, runs[1:])]
    return statistics.median(gaps)


def rounds(ways: dict, repeats: int) -> dict:
    """
    Return each way's seconds over ``repeats`` rounds, each round one call of every way.

    ``ways``: name -> a function to call; the first is the reference: each way's
    ``'over_first'`` is the median over rounds of the reference's time over its own.
    """
    times = {name: [] for name in ways}
    for _ in range(repeats):
        for name, run in ways.items():
            t0 = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t0)
    first = times[next(iter(ways))]
    return {name: {'seconds': statistics.median(t), 'all_seconds': t,
                   'over_first': statistics.median(a / b for a, b in zip(first, t))}
            for name, t in times.items()}


def augmented_ways(planner, augmented: tuple, expected) -> dict:
    """Return the loss-augmented batch on ``planner`` two ways, each checked equal to local."""
    costs, margins, demo_scene, floor = augmented
    starts, goals = margins.ends()
    remote = margins.chunk(0, len(margins))     # the paths alone: no maps made here

    def in_tasks():
        return plan_loss_augmented(costs, remote, demo_scene, floor, planner)

    def sent():
        return planner(augmented_costs(costs, margins.maps, demo_scene, floor), starts, goals)

    for run in (in_tasks, sent):
        batch = run()
        for field in ('points', 'offsets', 'costs', 'values', 'status'):
            assert getattr(batch, field).tobytes() == getattr(expected, field).tobytes(), field
    return {'maps made in the tasks': in_tasks, 'augmented maps sent': sent}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--size', type=int, default=128)
    parser.add_argument('--plans', type=int, default=400)
    parser.add_argument('--workers', default='1,2')
    parser.add_argument('--repeats', type=int, default=9,
                        help='rounds of the local batch and Ray, one call each')
    parser.add_argument('--early', type=int, default=6,
                        help='Ray calls after the warm-up timed on their own (the store filling)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--demos', type=int, default=20,
                        help='demonstrations a scene in the loss-augmented batch')
    parser.add_argument('--out', default=default_out('scale'))
    args = parser.parse_args(argv)
    costs, starts, goals = problems(args.size, args.plans, args.seed)
    cores = numba.get_num_threads()
    plan_many(costs[:2], starts[:2], goals[:2])          # compile outside the timings
    numba.set_num_threads(1)
    one_thread = median_seconds(lambda: plan_many(costs, starts, goals), args.repeats)
    numba.set_num_threads(cores)
    expected = plan_many(costs, starts, goals)
    augmented = augmented_problems(args.size, args.plans, args.demos, args.seed)
    aug_expected = plan_loss_augmented(*augmented)       # makes the margin maps once

    def local():
        return plan_many(costs, starts, goals)

    def local_augmented():
        return plan_loss_augmented(*augmented)

    from deep_learch_ros.planning.ray_planner import RayPlanner
    latency = None
    ray_rows, local_times, aug_rows = [], [], []
    for workers in (int(w) for w in args.workers.split(',')):
        t0 = time.perf_counter()
        planner = RayPlanner('local', num_cpus=workers)
        started = time.perf_counter() - t0
        t0 = time.perf_counter()
        batch = planner(costs, starts, goals)                # warm-up
        warm_up = time.perf_counter() - t0
        for name in ('points', 'offsets', 'costs', 'values', 'status'):
            assert getattr(batch, name).tobytes() == getattr(expected, name).tobytes(), name
        early = median_seconds(lambda: planner(costs, starts, goals), args.early) \
            if args.early else None
        timed = rounds({'local': local, 'ray': lambda: planner(costs, starts, goals)},
                       args.repeats)
        local_times += timed['local']['all_seconds']
        empty = planner.ray.remote(num_cpus=1)(lambda: None)
        planner.ray.get([empty.remote() for _ in range(20)])
        t0 = time.perf_counter()
        planner.ray.get([empty.remote() for _ in range(200)])
        overhead = (time.perf_counter() - t0) / 200
        latency = task_latency(planner.ray)
        chunk = planner.chunk_size(args.plans, args.size ** 2)
        ray_rows.append({'planner': f'ray, {workers} workers', 'workers': workers,
                         'seconds': timed['ray']['seconds'],
                         'over_local': timed['ray']['over_first'],
                         'local_seconds_beside': timed['local']['seconds'],
                         'first_calls_seconds': early,
                         'start_seconds': started, 'warm_up_seconds': warm_up,
                         'task_overhead_ms': overhead * 1e3, 'task_latency_ms': latency * 1e3,
                         'tasks': -(-args.plans // chunk)})
        ways = {'local': local_augmented, **augmented_ways(planner, augmented, aug_expected)}
        for name, row in rounds(ways, args.repeats).items():
            aug_rows.append({'planner': f'local, {cores} threads, maps kept (beside {workers})'
                             if name == 'local' else f'ray, {workers} workers, {name}',
                             'workers': workers,
                             'seconds': row['seconds'], 'over_local': row['over_first']})
        planner.ray.shutdown()
    rows = [{'planner': 'local, 1 thread', 'workers': 1, 'seconds': one_thread},
            {'planner': f'local, {cores} threads', 'workers': cores,
             'seconds': statistics.median(local_times)}] + ray_rows
    local_seconds = rows[1]['seconds']
    for row in rows:
        row['plans_per_second'] = args.plans / row['seconds']
        row['speedup_over_1_thread'] = one_thread / row['seconds']
        row['efficiency'] = row['speedup_over_1_thread'] / row['workers']
        row.setdefault('over_local', local_seconds / row['seconds'])
        if row.get('first_calls_seconds'):
            row['first_calls_over_local'] = local_seconds / row['first_calls_seconds']
        print(f'{row["planner"]:>18}: {row["plans_per_second"]:8.1f} plans/s, '
              f'{row["speedup_over_1_thread"]:.2f}x one thread, efficiency '
              f'{row["efficiency"]:.2f}'
              + (f', {row["over_local"]:.2f}x the local batch (median of rounds; first '
                 f'calls {row.get("first_calls_over_local", float("nan")):.2f}), '
                 f'{row["tasks"]} tasks, start {row["start_seconds"]:.1f} s, warm-up '
                 f'{row["warm_up_seconds"]:.1f} s, {row["task_overhead_ms"]:.2f} ms a task '
                 f'(200 in flight), {row["task_latency_ms"]:.1f} ms from one to the next'
                 if 'start_seconds' in row else ''), flush=True)

    print(f'loss-augmented, {args.plans // args.demos} scenes x {args.demos} demonstrations '
          '(each Ray row against the local batch in its own rounds):')
    for row in aug_rows:
        row['plans_per_second'] = args.plans / row['seconds']
        print(f'{row["planner"]:>40}: {row["plans_per_second"]:8.1f} plans/s, '
              f'{row["over_local"]:.2f}x the local batch', flush=True)

    per_plan = one_thread / args.plans
    efficiency = ray_rows[-1]['efficiency'] if ray_rows else 1.0
    plans = 100_000 * 20
    projection = {}
    for c in (16, 64):
        tasks = 4 * c
        projection[c] = plans * per_plan / c / efficiency + tasks * (latency or 0) / c
        print(f'one LEARCH iteration, 100,000 scenes x 20 demonstrations of {args.size}x'
              f'{args.size} on {c} cores: planning {projection[c] / 60:.1f} min '
              f'({per_plan * 1e3:.2f} ms a plan on one core, efficiency {efficiency:.2f})')
    write_report(args.out, {'size': args.size, 'plans': args.plans, 'rows': rows,
                            'demos_per_scene': args.demos, 'loss_augmented_rows': aug_rows,
                            'seconds_per_plan_one_core': per_plan,
                            'projected_iteration_planning_seconds': projection})


if __name__ == '__main__':
    main()
