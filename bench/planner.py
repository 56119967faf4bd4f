"""
Field D* against scipy's 8-connected Dijkstra, and batched planning throughput.

Usage: python bench/planner.py [--repeats 15] [--batch 16000] [--sizes 64,128,256]
                              [--out bench/results/planner.json]

On the same random maps (costs uniform in 1..10, corner (0, 0) to the opposite
corner) it times, one core each: Field D* (search + extraction + exact path
cost, in a :class:`Workspace` kept between plans, as the planner node keeps one; the
``fresh`` column without one) and ``scipy.sparse.csgraph.dijkstra`` on the
8-connected corner graph including the graph's construction; then plans per second of the batched
planner on all cores for ``--batch`` problems on 64x64 maps. Medians of
``--repeats`` runs; the machine is shared, so compare the ratio column.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from common import default_out, median_seconds, write_report  # noqa: E402

from deep_learch_ros.planning import plan, plan_many, Workspace  # noqa: E402
from deep_learch_ros.planning.geometry import pad_cost  # noqa: E402
from deep_learch_ros.planning.grid_graph import corner_graph  # noqa: E402
from deep_learch_ros.planning.interpolation import DIRS, SQRT2  # noqa: E402
from deep_learch_ros.planning.queues import (bucket_next, bucket_pop, bucket_push,  # noqa: E402
                                             heap_pop, heap_push)
from deep_learch_ros.planning.search import finite_range, search_begin, search_values  # noqa: E402
from deep_learch_ros.planning.workspace import new_workspace  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402
from scipy.sparse.csgraph import dijkstra  # noqa: E402


@numba.njit(cache=True)
def plain_dijkstra(padded, gx, gy):
    """
    8-connected Dijkstra from the goal with Field D*'s queue, seeds and workspace.

    A neighbour s of the node closed gets one candidate: the node's value plus the
    axis move's cheaper cell beside the edge, or sqrt(2) times the diagonal's cell.
    The queue is the one the search chose (buckets, or the heap where the costs
    range too widely). Returns the flat node values. The workspace is made here,
    as ``plan`` makes its own (one held by Python may fail to unbox from numba's
    cache).
    """
    w = padded.shape[1] - 2
    nw = w + 3
    work = new_workspace(padded.shape[0] - 2, w)
    key, value, closed, heap_keys, heap_items, cells, _, links, buckets, queue = work
    size = search_begin(padded, gx, gy, work, 0.0, 0.0, 0.0, *finite_range(padded))
    width = queue[0]
    mask = int(queue[1])
    current = int(queue[2])
    used = int(queue[3])
    offset = np.empty(8, dtype=np.int64)
    cell_a = np.empty(8, dtype=np.int64)      # cells beside the move s -> node, from s
    cell_b = np.empty(8, dtype=np.int64)
    for m in range(8):
        di = DIRS[m, 0]
        dj = DIRS[m, 1]
        offset[m] = di * nw + dj
        if di != 0 and dj != 0:
            cell_a[m] = cell_b[m] = min(di, 0) * nw + min(dj, 0)
        elif di == 0:
            cell_a[m] = -nw + min(dj, 0)
            cell_b[m] = min(dj, 0)
        else:
            cell_a[m] = min(di, 0) * nw - 1
            cell_b[m] = min(di, 0) * nw
    while size > 0:
        if mask == 0:
            _, node, size = heap_pop(heap_keys, heap_items, size)
        else:
            current = bucket_next(buckets, current, mask)
            node = bucket_pop(heap_items, links, buckets, current & mask)
            size -= 1
        if closed[node]:
            continue
        closed[node] = True
        g = key[node]
        value[node] = g
        for m in range(8):
            s = node - offset[m]
            if closed[s]:
                continue
            if m & 1:
                v = g + SQRT2 * cells[s + cell_a[m]]
            else:
                v = g + min(cells[s + cell_a[m]], cells[s + cell_b[m]])
            if v < key[s]:
                key[s] = v
                if mask == 0:
                    size = heap_push(heap_keys, heap_items, size, v, s)
                else:
                    used = bucket_push(heap_items, links, buckets, used,
                                       int(v / width) & mask, s)
                    size += 1
    return value


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=15)
    parser.add_argument('--batch', type=int, default=16000)
    parser.add_argument('--sizes', default='64,128,256',
                        help='map sides of the one-core comparison, comma-separated')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--out', default=default_out('planner'))
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)

    # Compile outside the timings.
    plan(np.ones((4, 4)), (0, 0), (4, 4))
    plan_many(np.ones((2, 4, 4)), [(0, 0), (0, 0)], [(4, 4), (4, 4)])
    search_values(pad_cost(np.ones((4, 4))), 4.0, 4.0)
    plain_dijkstra(pad_cost(np.ones((4, 4))), 4.0, 4.0)

    rows = []
    numba.set_num_threads(1)
    for size in [int(v) for v in args.sizes.split(',')]:
        cost = rng.uniform(1.0, 10.0, (size, size))
        goal = (size, size)
        # As a planner that plans again keeps its workspace (the planner node keeps one a
        # thread); the fresh column makes the search's arrays anew each plan.
        workspace = Workspace()
        fdstar = median_seconds(lambda: plan(cost, (0, 0), goal, workspace), args.repeats)
        fresh = median_seconds(lambda: plan(cost, (0, 0), goal), args.repeats)

        def scipy_dijkstra():
            graph = corner_graph(cost)
            dijkstra(graph, directed=True, indices=size * (size + 1) + size)   # symmetric

        scipy_t = median_seconds(scipy_dijkstra, args.repeats)
        padded = pad_cost(cost)
        goal_x = goal_y = float(size)
        search_t = median_seconds(lambda: search_values(padded, goal_x, goal_y),
                                  args.repeats)
        floor_t = median_seconds(lambda: plain_dijkstra(padded, goal_x, goal_y), args.repeats)
        nodes = (size + 1) ** 2
        rows.append({'size': size, 'nodes': nodes, 'field_dstar_ms': fdstar * 1e3,
                     'field_dstar_fresh_workspace_ms': fresh * 1e3,
                     'scipy_dijkstra_ms': scipy_t * 1e3,
                     'field_dstar_ns_per_node': fdstar / nodes * 1e9,
                     'ratio_field_dstar_over_scipy': fdstar / scipy_t,
                     'search_ns_per_node': search_t / nodes * 1e9,
                     'plain_dijkstra_ns_per_node': floor_t / nodes * 1e9})
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)

    costs = rng.uniform(1.0, 10.0, (args.batch, 64, 64))
    starts = np.zeros((args.batch, 2))
    goals = np.full((args.batch, 2), 64.0)
    t0 = time.perf_counter()
    result = plan_many(costs, starts, goals)
    batch_s = time.perf_counter() - t0
    assert (result.status == 0).all()

    print(f'{"size":>6} {"Field D* ms":>12} {"fresh ms":>9} {"scipy ms":>10} {"ns/node":>8} '
          f'{"ratio":>6} {"search ns/node":>15} {"floor ns/node":>14}')
    for r in rows:
        print(f'{r["size"]:>6} {r["field_dstar_ms"]:>12.2f} '
              f'{r["field_dstar_fresh_workspace_ms"]:>9.2f} {r["scipy_dijkstra_ms"]:>10.2f} '
              f'{r["field_dstar_ns_per_node"]:>8.0f} {r["ratio_field_dstar_over_scipy"]:>6.2f} '
              f'{r["search_ns_per_node"]:>15.0f} {r["plain_dijkstra_ns_per_node"]:>14.0f}')
    threads = numba.config.NUMBA_NUM_THREADS
    print(f'batched: {args.batch} plans on 64x64 in {batch_s:.2f} s on {threads} threads '
          f'= {args.batch / batch_s:.0f} plans/s')
    report = {'single_core': rows,
              'batch': {'problems': args.batch, 'size': 64, 'seconds': batch_s,
                        'plans_per_second': args.batch / batch_s, 'threads': threads},
              'repeats': args.repeats}
    write_report(args.out, report)


if __name__ == '__main__':
    main()
