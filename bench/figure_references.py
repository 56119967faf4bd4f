"""
Reference rows for a Figure 1 reproduction: the true cost, a constant cost and the sensor's.

Usage: python bench/figure_references.py OUT DATASET [--seeds 0,1,2]

``OUT`` is ``bench/reproduce_figure1.sh``'s folder (its ``DATASET/data_seed<S>.npz``);
for each seed S the held-out scenes are the run's own (the trainer's split, seeded by
``--seed S`` as ``deep-learch train`` does), the margin the training one. Printed per
reference, mean (min..max) over the seeds: validation LEARCH loss, its scale-free form,
true-cost ratio, success and rank correlation, with occupied cells lethal: the true cost
(the ceiling), a constant cost (no learning) and, on the lidar set, the true cost's
formula applied to the seen obstacles alone (a hand-made cost from the sensor).
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from deep_learch_ros.learning.costmaps import reference_costs  # noqa: E402
from deep_learch_ros.learning.functional_gradient import MarginLoss  # noqa: E402
from deep_learch_ros.learning.metrics import evaluate  # noqa: E402
from deep_learch_ros.learning.trainer import TrainConfig  # noqa: E402
from deep_learch_ros.worlds.dataset import load_dataset, split_scenes  # noqa: E402
import numpy as np  # noqa: E402

METRICS = ('val_loss', 'val_loss_scaled', 'cost_ratio', 'success_rate', 'rank_correlation')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('out')
    parser.add_argument('dataset')
    parser.add_argument('--seeds', default='0,1,2')
    args = parser.parse_args(argv)
    config = TrainConfig()
    names = ['true', 'constant'] + (['sensor'] if args.dataset == 'lidar' else [])
    rows = {name: [] for name in names}
    for seed in (int(s) for s in args.seeds.split(',')):
        data = load_dataset(os.path.join(args.out, args.dataset, f'data_seed{seed}.npz'))
        val = data.subset(split_scenes(data.n_scenes, config.validation_fraction, seed)[1])
        margins = MarginLoss.of(val, config.margin_scale, config.margin_sigma)
        for name in names:
            m = evaluate(reference_costs(name, val), margins, val, config.cost_floor, True)
            rows[name].append([m[k] for k in METRICS])
    print('| reference | ' + ' | '.join(METRICS) + ' |')
    print('|---' * (len(METRICS) + 1) + '|')
    for name, values in rows.items():
        cells = (f'{c.mean():.4f} ({c.min():.4f}..{c.max():.4f})' for c in np.array(values).T)
        print(f'| {name} | ' + ' | '.join(cells) + ' |')


if __name__ == '__main__':
    main()
