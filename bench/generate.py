"""
Time generating each data set, and how much of its true cost occupancy alone explains.

Usage: python bench/generate.py [--scenes 800] [--demos 20] [--sizes 32,64]
                                [--out bench/results/generate.json]

For each data set type and grid size: wall-clock time to generate the whole
set (scenes, true costs, Field D* demonstrations on all cores) and the number
of redrawn pairs. Then, on the 32x32 sets, the fraction of the variance of the
finite true cost that the best per-cell function of each input explains:

* the cell's own occupancy value (what a learner that copies occupancy gets),
* the distance to the nearest cell seen occupied (spatial context), binned.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from common import default_out, write_report  # noqa: E402

from deep_learch_ros.worlds import DemoParams, generate_dataset, OCCUPIED  # noqa: E402
from deep_learch_ros.worlds.generate import params_with  # noqa: E402
from deep_learch_ros.worlds.true_cost import obstacle_distance  # noqa: E402
import numpy as np  # noqa: E402

KINDS = ('fully_observable', 'lidar', 'moving_object')


def explained_variance(target: np.ndarray, groups: np.ndarray) -> float:
    """Return R^2 of predicting ``target`` by its mean within each group label."""
    _, inverse = np.unique(groups, return_inverse=True)
    means = np.bincount(inverse, target) / np.bincount(inverse)
    residual = target - means[inverse]
    return 1.0 - residual.var() / target.var()


def context_figures(dataset) -> dict:
    """Return R^2 of the true cost from occupancy alone and from obstacle distance."""
    costs, occupancy, distance = [], [], []
    for k in range(dataset.n_scenes):
        cost = dataset.true_cost[k].astype(float)
        finite = np.isfinite(cost)
        d = obstacle_distance(dataset.occupancy[k] == OCCUPIED)
        costs.append(cost[finite])
        occupancy.append(dataset.occupancy[k][finite])
        distance.append(np.minimum(np.round(d[finite] * 4) / 4, 64))   # quarter-cell bins
    target = np.concatenate(costs)
    return {'r2_occupancy_only': explained_variance(target, np.concatenate(occupancy)),
            'r2_obstacle_distance': explained_variance(target, np.concatenate(distance))}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenes', type=int, default=800)
    parser.add_argument('--demos', type=int, default=20)
    parser.add_argument('--sizes', default='32,64')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--out', default=default_out('generate'))
    args = parser.parse_args(argv)
    generate_dataset('lidar', 2, 0, params_with(16), DemoParams(per_scene=2))   # compile

    rows = []
    for size in (int(s) for s in args.sizes.split(',')):
        for kind in KINDS:
            t0 = time.perf_counter()
            dataset = generate_dataset(kind, args.scenes, args.seed, params_with(size),
                                       DemoParams(per_scene=args.demos))
            seconds = time.perf_counter() - t0
            row = {'kind': kind, 'size': size, 'scenes': args.scenes,
                   'demonstrations': dataset.n_demos, 'seconds': seconds,
                   'redrawn_pairs': dataset.params['redrawn_pairs'],
                   'missing_demos': dataset.params['missing_demos'],
                   'free_fraction': float(np.isfinite(dataset.true_cost).mean())}
            if size == 32:
                row.update(context_figures(dataset))
            rows.append(row)
            print(f'{kind:>17} {size:>4}x{size:<4} {seconds:7.2f} s  '
                  f'{dataset.n_demos} demos, {row["redrawn_pairs"]} redrawn, '
                  f'{row["missing_demos"]} missing'
                  + (f'; R^2 occupancy {row["r2_occupancy_only"]:.3f}, '
                     f'distance {row["r2_obstacle_distance"]:.3f}' if size == 32 else ''))
    write_report(args.out, {'rows': rows})


if __name__ == '__main__':
    main()
