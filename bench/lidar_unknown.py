"""
What pricing the unknown cells can buy on the lidar set's success rate, without learning.

Usage: python bench/lidar_unknown.py [--scenes 800] [--seed 0] [--penalties 0,0.5,1,2,4,8,16]
                                     [--bands 1.5,2.5,3.5,5]

The quality benchmark's lidar data (``--scenes`` scenes of seed ``seed + 1000``, the
trainer's seeded 0.2 split held out), planned on two hand-made costs plus ``p`` on
every unknown cell: the true cost's formula on the seen obstacles (``sensor``) and
cost 1 (``constant``), occupied cells lethal. Prints the share of unknown cells and of
demonstrations that start in one, then success, true-cost ratio and rank correlation
for each ``p``: how far a cost that prices what it cannot see gets towards the goal.
Then the share of unknown cells that hide an obstacle, how many of those lie within
``r`` cells of a seen obstacle (``--bands``), and the sensor cost with the unknown cells
of that band priced ``FORBIDDING`` (all but lethal: a demonstration may start in
one), alone and with ``p`` = 4 on the other unknown cells: whether
pricing the cells beside what was seen (where a partly seen obstacle goes on) buys
more than a flat price.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from deep_learch_ros.learning.costmaps import reference_costs  # noqa: E402
from deep_learch_ros.learning.functional_gradient import MarginLoss  # noqa: E402
from deep_learch_ros.learning.metrics import evaluate  # noqa: E402
from deep_learch_ros.worlds.occupancy import OCCUPIED, UNKNOWN  # noqa: E402
from learning_quality import quality_split, YARDSTICK_MARGIN  # noqa: E402
import numpy as np  # noqa: E402
from scipy.ndimage import distance_transform_edt  # noqa: E402

#: The price of a band cell: no plan crosses one where it can go round.
FORBIDDING = 1e6


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--scenes', type=int, default=800)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--penalties', default='0,0.5,1,2,4,8,16')
    parser.add_argument('--bands', default='1.5,2.5,3.5,5')
    args = parser.parse_args(argv)
    val = quality_split('lidar', args.scenes, args.seed)[1]
    margins = MarginLoss.of(val, *YARDSTICK_MARGIN)
    unknown = val.occupancy == UNKNOWN
    size = val.occupancy.shape[1]
    starts = np.clip(val.demo_points[val.demo_offsets[:-1]].astype(int), 0, size - 1)
    goals = np.clip(val.demo_points[val.demo_offsets[1:] - 1].astype(int), 0, size - 1)
    at = (lambda p: unknown[val.demo_scene, p[:, 1], p[:, 0]])
    print(f'{val.n_scenes} held-out scenes: unknown cells {unknown.mean():.3f}; '
          f'demonstrations starting in one {at(starts).mean():.3f}, ending in one '
          f'{at(goals).mean():.3f}, either {(at(starts) | at(goals)).mean():.3f}')
    print('| cost | p on unknown cells | success | true-cost ratio | rank corr. |')
    print('|---|---|---|---|---|')
    bases = {name: reference_costs(name, val) for name in ('sensor', 'constant')}
    for name, base in bases.items():
        for p in (float(x) for x in args.penalties.split(',')):
            m = evaluate(base + p * unknown, margins, val, 0.05, True)
            print(f'| {name} | {p:g} | {m["success_rate"]:.3f} | {m["cost_ratio"]:.3f} | '
                  f'{m["rank_correlation"]:.3f} |', flush=True)
    hidden = unknown & ~np.isfinite(val.true_cost)
    seen_distance = np.stack([distance_transform_edt(o != OCCUPIED) for o in val.occupancy])
    print(f'\nunknown cells hiding an obstacle: {hidden.sum() / unknown.sum():.3f}')
    print('| band r (cells from a seen obstacle) | hidden obstacle cells in it | p elsewhere '
          '| success | true-cost ratio | rank corr. |')
    print('|---|---|---|---|---|---|')
    sensor = bases['sensor']
    for r in (float(x) for x in args.bands.split(',')):
        band = unknown & (seen_distance <= r)
        caught = (hidden & band).sum() / hidden.sum()
        for p in (0.0, 4.0):
            m = evaluate(np.where(band, FORBIDDING, sensor + p * unknown), margins, val, 0.05,
                         True)
            print(f'| {r:g} | {caught:.3f} | {p:g} | {m["success_rate"]:.3f} | '
                  f'{m["cost_ratio"]:.3f} | {m["rank_correlation"]:.3f} |', flush=True)


if __name__ == '__main__':
    main()
