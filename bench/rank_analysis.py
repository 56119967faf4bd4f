"""
Where the learned cost's rank correlation is lost: the halo, the far field, the valley.

Usage: python bench/rank_analysis.py [--kind fully_observable] [--scenes 400]
                                     [--iterations 15] [--seed 0] [--set key=value ...]

Trains the package's defaults (with the ``--set`` overrides) as
``bench/learning_quality.py`` does (data seed ``seed + 1000``, the seeded 0.2 split),
then, on the held-out scenes, averaged over scenes: the metric itself (Spearman over
the free cells); the same over the halo alone (free cells whose true cost is above
free space's); the share of far-field cells (true cost at its least: all tied); the
metric with the learned far field set to its median; the share of halo cells learned
below the least learned cost of the deep far field (more than 7 cells from an
obstacle): the valley; the mean learned cost of the near far field (within 7
cells) over the deep far field's; the share of the far field learned at its most
common value exactly (tied); and two ceilings of the metric on the same scenes: any
cost whose values never tie (``untied_ceiling``), and the truth with its far field
tied only where the trained ``conv_only``'s field (``2 layers + 1`` cells square)
sees nothing but free space (``field_ceiling``: where such a network's output is one
value).

On the moving-object set also the region ahead of the object (its true heading term
above 0.01), split into the cells within the network's field of a heading pixel
(``in_view``) and the rest (``out_of_view``): the rank correlation inside each part,
the share of the free cells out of view, and the metric with the learned cost of
that part replaced by the truth (times the scene's median learned over true cost).

``--checkpoint CKPT --data NPZ`` scores a trained network (``deep-learch train``'s
checkpoint) on the held-out scenes of its own data set (the run's split, as
``deep-learch evaluate`` takes them; on every scene of another data set) instead of
training one.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from deep_learch_ros.learning.checkpoint import load_checkpoint  # noqa: E402
from deep_learch_ros.learning.metrics import rank_correlation, untied_rank_ceiling  # noqa: E402
from deep_learch_ros.learning.trainer import held_out_costs, TrainConfig  # noqa: E402
from deep_learch_ros.worlds.dataset import load_dataset  # noqa: E402
from deep_learch_ros.worlds.occupancy import FREE, HEADING, OCCUPIED  # noqa: E402
from deep_learch_ros.worlds.true_cost import chomp_cost, CostParams  # noqa: E402
from learning_quality import add_run_arguments, parse_overrides, quality_trainer  # noqa: E402
import numpy as np  # noqa: E402
from scipy.ndimage import distance_transform_edt, maximum_filter  # noqa: E402


def rank_parts(costs: np.ndarray, dataset, field_radius: int) -> dict:
    """
    Return the parts of the rank correlation of ``costs`` [N, H, W] (see the module).

    ``field_radius``: the cells a network sees each way (``conv_only``: its layers).
    """
    parts = {'metric': [], 'halo_only': [], 'far_share': [], 'far_flattened': [],
             'halo_below_far': [], 'near_far_over_deep_far': [], 'far_tied_share': [],
             'untied_ceiling': [], 'field_ceiling': []}
    rng = np.random.default_rng(0)
    for s in range(dataset.n_scenes):
        true = dataset.true_cost[s].astype(np.float64)
        free = np.isfinite(true) & (dataset.occupancy[s] != OCCUPIED)
        far = free & (true <= true[free].min() + 1e-9)
        halo = free & ~far
        c = costs[s]
        parts['metric'].append(rank_correlation(c[free], true[free]))
        if halo.sum() > 3:
            parts['halo_only'].append(rank_correlation(c[halo], true[halo]))
        parts['far_share'].append(far.sum() / free.sum())
        flat = np.where(far, np.median(c[far]), c)
        parts['far_flattened'].append(rank_correlation(flat[free], true[free]))
        _, counts = np.unique(c[far], return_counts=True)
        parts['far_tied_share'].append(counts.max() / far.sum())
        parts['untied_ceiling'].append(untied_rank_ceiling(true[free]))
        # Exact ties where the network's field sees nothing but free space.
        sees = maximum_filter(dataset.occupancy[s] != FREE, size=2 * field_radius + 1)
        broken = true + np.where(far & sees, rng.uniform(0.0, 1e-9, true.shape), 0.0)
        parts['field_ceiling'].append(rank_correlation(broken[free], true[free]))
        distance = distance_transform_edt(dataset.occupancy[s] != OCCUPIED)
        near, deep = far & (distance <= 7), far & (distance > 7)
        if halo.any() and deep.any():
            parts['halo_below_far'].append(np.mean(c[halo] < c[deep].min()))
            if near.any():
                parts['near_far_over_deep_far'].append(c[near].mean() / c[deep].mean())
    return {k: float(np.mean(v)) if v else float('nan') for k, v in parts.items()}


def heading_parts(costs: np.ndarray, dataset, field_radius: int) -> dict:
    """
    Return the rank correlation's parts ahead of the moving object (see the module).

    ``costs`` [N, H, W]; the heading term is the true cost less its CHOMP part
    (the data set's cost parameters).
    """
    params = CostParams(**dataset.params['scene']['cost'])
    parts = {'in_view_within': [], 'out_of_view_within': [], 'out_of_view_share': [],
             'truth_in_view': [], 'truth_out_of_view': []}
    for s in range(dataset.n_scenes):
        true = dataset.true_cost[s].astype(np.float64)
        free = np.isfinite(true) & (dataset.occupancy[s] != OCCUPIED)
        heading = np.zeros_like(true)
        heading[free] = true[free] - chomp_cost(dataset.occupancy[s] == OCCUPIED, params)[free]
        ahead = free & (heading > 0.01)
        sees = maximum_filter(dataset.occupancy[s] == HEADING, size=2 * field_radius + 1)
        c = costs[s]
        scale = np.median(c[free] / true[free])
        parts['out_of_view_share'].append((ahead & ~sees).sum() / free.sum())
        for name, region in (('in_view', ahead & sees), ('out_of_view', ahead & ~sees)):
            if region.sum() > 5 and np.ptp(true[region]) > 0:
                parts[f'{name}_within'].append(rank_correlation(c[region], true[region]))
            mixed = np.where(region, true * scale, c)
            parts[f'truth_{name}'].append(rank_correlation(mixed[free], true[free]))
    return {f'ahead_{k}': float(np.mean(v)) if v else float('nan') for k, v in parts.items()}


def trained_costs(checkpoint: str, data: str):
    """Return (learned costs [N, H, W], held-out data set, config) of a checkpoint."""
    return held_out_costs(load_checkpoint(checkpoint), load_dataset(data))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    add_run_arguments(parser, scenes=400, iterations=15)
    parser.add_argument('--checkpoint', help='score this trained network, do not train')
    parser.add_argument('--data', help="the checkpoint's data set (.npz)")
    args = parser.parse_args(argv)
    if args.checkpoint:
        if not args.data:
            parser.error('--checkpoint needs --data')
        costs, held_out, config = trained_costs(args.checkpoint, args.data)
    else:
        config = TrainConfig.for_kind(args.kind, **parse_overrides(args.set))
        trainer = quality_trainer(args.kind, args.scenes, args.seed, config, args.compile)
        trainer.run(args.iterations)
        costs, held_out = trainer.costs(trainer.val.inputs), trainer.val.data
    parts = rank_parts(costs, held_out, config.layers)
    if held_out.kind == 'moving_object':
        parts.update(heading_parts(costs, held_out, config.layers))
    for key, value in parts.items():
        print(f'{key:>24}: {value:.4f}')


if __name__ == '__main__':
    main()
