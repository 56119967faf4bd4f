"""
Two versions of the planner timed in one process, plan by plan, interleaved.

Usage: python bench/planner_ab.py BEFORE_TREE [AFTER_TREE] [--repeats 15] [--pairs 150]
                                  [--sizes 64,128,256] [--pair-sizes 128,96] [--workspace]

Each tree's ``deep_learch_ros/planning`` package (self-contained: relative imports
only) is copied into a temporary folder under its own name and imported, so both
are compiled by numba and timed in the same process, one plan of each in turn: on a
shared, noisy machine the ratio then holds where two separate runs drift apart.
The two go first in turn (the one timed second runs slower, whichever it is).
AFTER_TREE defaults to this checkout. One core (numba's threads set to 1).

Problems: corner to corner on random 1..10 costs (``--sizes``: 64x64, the batch's,
128x128 and 256x256, the cases of bench/planner.py), random pairs on a random 1..9
map (128x128, GetPlan's bench map) and random pairs on a uniform map (96x96).
Prints medians and after / before.
"""

import argparse
import importlib
import os
import shutil
import statistics
import sys
import tempfile
import time

import numba
import numpy as np


def load_planning(tree: str, name: str, into: str):
    """Import ``tree``'s planning package as module ``name`` (a copy in ``into``)."""
    source = os.path.join(tree, 'deep_learch_ros', 'planning')
    if not os.path.isfile(os.path.join(source, 'field_dstar.py')):
        raise SystemExit(f'planner_ab: no deep_learch_ros/planning in {tree}')
    shutil.copytree(source, os.path.join(into, name),
                    ignore=shutil.ignore_patterns('__pycache__'))
    return importlib.import_module(name)


def problems(rng, pairs: int, repeats: int, sizes=(64, 128, 256), pair_sizes=(128, 96)):
    """Return [(label, [(cost, start, goal)], nodes or None)]: the cases timed."""
    cases = []
    for size in sizes:
        cost = rng.uniform(1.0, 10.0, (size, size))
        cases.append((f'{size}x{size} corner to corner, ns a node',
                      [(cost, (0, 0), (size, size))] * repeats, (size + 1) ** 2))
    random_side, uniform_side = pair_sizes
    cost = rng.uniform(1.0, 9.0, (random_side, random_side))
    cases.append((f'{random_side}x{random_side} random pairs, ms',
                  [(cost, rng.uniform(0, random_side, 2), rng.uniform(0, random_side, 2))
                   for _ in range(pairs)], None))
    uniform = np.ones((uniform_side, uniform_side))
    cases.append((f'{uniform_side}x{uniform_side} uniform, random pairs, ms',
                  [(uniform, rng.uniform(0, uniform_side, 2), rng.uniform(0, uniform_side, 2))
                   for _ in range(pairs)], None))
    return cases


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('before')
    parser.add_argument('after', nargs='?',
                        default=os.path.join(os.path.dirname(__file__), '..'))
    parser.add_argument('--repeats', type=int, default=15)
    parser.add_argument('--pairs', type=int, default=150)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--sizes', default='64,128,256',
                        help='map sides planned corner to corner, comma-separated')
    parser.add_argument('--pair-sizes', default='128,96',
                        help='sides of the random map and the uniform map of the random pairs')
    parser.add_argument('--workspace', action='store_true',
                        help='plan in a kept Workspace where a tree has one (as the planner '
                        'node does)')
    args = parser.parse_args(argv)
    numba.set_num_threads(1)
    with tempfile.TemporaryDirectory() as into:
        sys.path.insert(0, into)
        versions = {'before': load_planning(args.before, 'planning_before', into),
                    'after': load_planning(args.after, 'planning_after', into)}
        extra = {name: (module.Workspace(),)
                 if args.workspace and hasattr(module, 'Workspace') else ()
                 for name, module in versions.items()}
        for name, module in versions.items():          # compile outside the timings
            module.plan(np.ones((4, 4)), (0, 0), (4, 4), *extra[name])
        print(f'{"problem":<36} {"before":>8} {"after":>8} {"after/before":>12}')
        sizes = [int(v) for v in args.sizes.split(',')]
        pair_sizes = [int(v) for v in args.pair_sizes.split(',')]
        for label, cases, nodes in problems(np.random.default_rng(args.seed), args.pairs,
                                            args.repeats, sizes, pair_sizes):
            times = {name: [] for name in versions}
            order = list(versions.items())
            for cost, start, goal in cases:
                # Who goes first alternates: the second of a pair runs slower than
                # the first, whichever tree it is.
                order.reverse()
                for name, module in order:
                    t0 = time.perf_counter()
                    module.plan(cost, start, goal, *extra[name])
                    times[name].append(time.perf_counter() - t0)
            scale = 1e9 / nodes if nodes else 1e3
            med = {name: statistics.median(t) * scale for name, t in times.items()}
            print(f'{label:<36} {med["before"]:>8.3g} {med["after"]:>8.3g} '
                  f'{med["after"] / med["before"]:>12.3f}')


if __name__ == '__main__':
    main()
