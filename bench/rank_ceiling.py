"""
What the rank correlation can reach: the ceilings of the quality benchmark's held-out scenes.

Usage: python bench/rank_ceiling.py [--kinds fully_observable,moving_object] [--seeds 0,1,2]
                                    [--scenes 800] [--reach 3,6,9,12,18]

No training: for each data set and seed, the held-out scenes of
``bench/learning_quality.py`` (the same data seed and seeded split), and on them,
averaged over scenes like the metric itself:

- ``ties broken``: the best rank correlation of any cost whose values never tie
  (:func:`untied_rank_ceiling`; far from obstacles the true cost is one tied
  constant, and a learned cost that varies there at all is ranked against it);
- on the moving-object set, ``heading within R``: the truth with the term ahead of
  the object kept only within R cells of the heading pixels, ties kept: the best a
  cost can do that sees R cells round each cell (``conv_only`` sees 6).
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from deep_learch_ros.learning.metrics import rank_correlation, untied_rank_ceilings  # noqa: E402
from deep_learch_ros.worlds.occupancy import HEADING  # noqa: E402
from deep_learch_ros.worlds.true_cost import chomp_cost, CostParams  # noqa: E402
from learning_quality import quality_split  # noqa: E402
import numpy as np  # noqa: E402
from scipy.ndimage import distance_transform_edt  # noqa: E402


def heading_within(dataset, reaches) -> list:
    """Return the mean rank correlation of the truth with its heading term cut at each reach."""
    out = []
    for s in range(dataset.n_scenes):
        true = dataset.true_cost[s].astype(np.float64)
        free = np.isfinite(true)
        static = chomp_cost(~free, CostParams())
        to_pixels = distance_transform_edt(dataset.occupancy[s] != HEADING)
        cuts = [np.where((to_pixels <= r) & free, true, static) for r in reaches]
        out.append([rank_correlation(cut[free], true[free]) for cut in cuts])
    return np.mean(out, axis=0).tolist()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--kinds', default='fully_observable,lidar,moving_object')
    parser.add_argument('--seeds', default='0,1,2')
    parser.add_argument('--scenes', type=int, default=800)
    parser.add_argument('--reach', default='3,6,9,12,18')
    args = parser.parse_args(argv)
    for kind in args.kinds.split(','):
        for seed in (int(s) for s in args.seeds.split(',')):
            val = quality_split(kind, args.scenes, seed)[1]
            line = f'{kind} seed {seed} ({val.n_scenes} held out): ties broken ' \
                   f'{untied_rank_ceilings(val.true_cost):.4f}'
            if kind == 'moving_object':
                reaches = [float(r) for r in args.reach.split(',')]
                line += ''.join(f', heading within {r:g}: {v:.4f}'
                                for r, v in zip(reaches, heading_within(val, reaches)))
            print(line, flush=True)


if __name__ == '__main__':
    main()
