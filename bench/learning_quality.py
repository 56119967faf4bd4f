"""
Learning quality: train a configuration on each data set and print its table.

Usage: python bench/learning_quality.py [--kinds fully_observable,lidar,moving_object]
           [--scenes 800] [--iterations 30] [--seeds 0,1,2] [--set key=value ...] [--compile]
           [--out bench/results/learning_quality.json]

For each data set and seed: a fresh data set of ``--scenes`` scenes (seed s), the
trainer's seeded 0.2 validation split held out (800 scenes: 640 training
scenes), ``--iterations`` LEARCH iterations of the package's defaults for the
kind (:meth:`TrainConfig.for_kind`: six layers on lidar, the heading branch on
moving object) with the ``--set`` overrides. Reported on the held-out scenes,
beside reference rows measured on the same scenes: the true cost (the ceiling),
a constant cost with the occupied cells lethal (no learning, the floor), on
the lidar set the true cost's formula on the seen obstacles (``sensor``), and
the rank correlation the truth would score with its ties broken (``true (ties
broken)``: the best any cost that never ties can reach; far from obstacles the
true cost is one tied constant). The
learned row is also evaluated in the paper's all-learned setting (nothing lethal:
``learned (all learned)``). Metrics: ``val_loss`` (the paper's LEARCH loss, always
with the margin a = 1, s = 2 cells, whatever the training margin),
``val_loss_scaled`` (the same for costs rescaled per scene to the true cost's mean:
scale-free), ``cost_ratio`` (true cost of plans on the cost over the demonstrations'),
``success_rate`` and ``rank_correlation`` with the true cost, and ``edge_excess``
(:func:`deep_learch_ros.learning.quality.edge_excess`: cells on the map's edge beside an
obstacle against inner ones, 1 as the truth has it). The moving-object set
also reports ``ahead_gt_behind``: the share of scenes whose learned cost ahead of
the object exceeds the cost behind it. The fully observable network is also scored,
untouched, on ``--other-shapes`` maps of each of three shapes it never saw
(:mod:`deep_learch_ros.worlds.other_shapes`: corridors, mazes of one-cell walls,
clutter), beside their own true-cost and constant rows.
"""

import argparse
from dataclasses import asdict, fields, replace
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from common import default_out, write_report  # noqa: E402

from deep_learch_ros.learning.costmaps import reference_costs  # noqa: E402
from deep_learch_ros.learning.functional_gradient import MarginLoss  # noqa: E402
from deep_learch_ros.learning.inference import predict_costs  # noqa: E402
from deep_learch_ros.learning.metrics import evaluate, untied_rank_ceilings  # noqa: E402
from deep_learch_ros.learning.quality import ahead_behind_share, edge_excess  # noqa: E402
from deep_learch_ros.learning.trainer import LearchTrainer, TrainConfig  # noqa: E402
from deep_learch_ros.worlds import generate_dataset, KINDS  # noqa: E402
from deep_learch_ros.worlds.dataset import split_scenes  # noqa: E402
from deep_learch_ros.worlds.other_shapes import FAMILIES, other_shapes_dataset  # noqa: E402

#: The margin loss (a, s) every reported LEARCH loss is measured with.
YARDSTICK_MARGIN = (1.0, 2.0)
METRICS = ('val_loss', 'val_loss_scaled', 'cost_ratio', 'success_rate', 'rank_correlation')


def parse_overrides(items) -> dict:
    """Turn ``key=value`` strings into typed TrainConfig overrides."""
    types = {f.name: type(f.default) for f in fields(TrainConfig)}
    out = {}
    for item in items:
        key, _, text = item.partition('=')
        if key not in types:
            raise SystemExit(f'unknown setting {key!r}; known: {", ".join(types)}')
        kind = types[key]
        out[key] = text.lower() in ('1', 'true', 'yes') if kind is bool else kind(text)
    return out


def quality_data(kind: str, n_scenes: int, seed: int):
    """Return the benchmark's data set of ``kind`` for run ``seed`` (data seed seed + 1000)."""
    return generate_dataset(kind, n_scenes, seed + 1000)


def quality_split(kind: str, n_scenes: int, seed: int):
    """Return run ``seed``'s (training, held-out) data sets: the trainer's seeded split."""
    data = quality_data(kind, n_scenes, seed)
    train, val = split_scenes(data.n_scenes, TrainConfig().validation_fraction, seed)
    return data.subset(train), data.subset(val)


def quality_trainer(kind: str, n_scenes: int, seed: int, config: TrainConfig,
                    compile_projection: bool = False) -> LearchTrainer:
    """Return the trainer of run ``seed``: its data set, network seed and split seed."""
    return LearchTrainer(quality_data(kind, n_scenes, seed),
                         replace(config, seed=seed, split_seed=seed),
                         compile_projection=compile_projection)


def add_set_argument(parser) -> None:
    """Add --set KEY=VALUE ... (TrainConfig overrides; the flag may be repeated)."""
    parser.add_argument('--set', nargs='*', action='extend', default=[], metavar='KEY=VALUE',
                        help='TrainConfig overrides, e.g. inner_steps=500 model=conv_only '
                             '(the flag may be repeated)')


def add_run_arguments(parser, scenes: int, iterations: int) -> None:
    """Add one run's arguments: --kind, --scenes, --iterations, --seed, --set."""
    parser.add_argument('--kind', default='fully_observable')
    parser.add_argument('--scenes', type=int, default=scenes)
    parser.add_argument('--iterations', type=int, default=iterations)
    parser.add_argument('--seed', type=int, default=0)
    add_set_argument(parser)
    parser.add_argument('--compile', action='store_true',
                        help="torch.compile the projection's steps")


def rows_for(trainer, kind) -> dict:
    """Evaluate the trained network and the references on the held-out scenes."""
    cfg = trainer.config
    val = trainer.val
    # One yardstick whatever the training margin: the paper's a = 1, s = 2 cells.
    margins = MarginLoss.of(val.data, *YARDSTICK_MARGIN)
    learned = trainer.costs(val.inputs)
    rows = {'learned': evaluate(learned, margins, val.data, cfg.augmented_floor, True),
            'learned (all learned)': evaluate(learned, margins, val.data,
                                              cfg.augmented_floor, False)}
    refs = ['true', 'constant'] + (['sensor'] if kind == 'lidar' else [])
    for name in refs:
        rows[name] = evaluate(reference_costs(name, val.data), margins, val.data,
                              cfg.augmented_floor, True)
    # The ceiling of the rank correlation for a cost whose values never tie.
    rows['true (ties broken)'] = {'rank_correlation': untied_rank_ceilings(val.data.true_cost)}
    # The replicate-padding artefact: edge cells beside an obstacle priced above inner ones.
    rows['learned']['edge_excess'] = edge_excess(learned, val.data.true_cost, val.data.occupancy)
    if kind == 'moving_object':
        rows['learned']['ahead_gt_behind'] = ahead_behind_share(learned, val.data)
        rows['true']['ahead_gt_behind'] = ahead_behind_share(val.data.true_cost, val.data)
    return rows


def other_shape_rows(trainer, n_scenes, seed) -> dict:
    """Evaluate the network on maps of shapes never trained on, beside their references."""
    rows = {}
    for family in FAMILIES:
        data = other_shapes_dataset(family, n_scenes, seed)
        margins = MarginLoss.of(data, *YARDSTICK_MARGIN)
        floor = trainer.config.augmented_floor
        learned = predict_costs(trainer.result_network(), data.occupancy)
        rows[f'{family}: learned'] = evaluate(learned, margins, data, floor, True)
        rows[f'{family}: true'] = evaluate(reference_costs('true', data), margins, data, floor)
        rows[f'{family}: constant'] = evaluate(reference_costs('constant', data), margins,
                                               data, floor)
    return rows


def draw(trainer, path):
    """Draw three held-out scenes: occupancy, true cost, learned cost (occupied lethal)."""
    from deep_learch_ros.learning.costmaps import with_lethal_occupied
    from deep_learch_ros.plotting import save_cost_comparison
    val = trainer.val.data
    shown = list(range(min(3, val.n_scenes)))
    learned = with_lethal_occupied(trainer.costs(trainer.val.inputs[shown]), val.occupancy[shown])
    save_cost_comparison(val.occupancy[shown], val.true_cost[shown], learned, path,
                         demos=[[val.demo(d) for d in val.demos_of(s)[:4]] for s in shown])
    print(f'wrote {path}')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--kinds', default=','.join(KINDS))
    parser.add_argument('--scenes', type=int, default=800)
    parser.add_argument('--iterations', type=int, default=30)
    parser.add_argument('--seeds', default='0,1,2')
    add_set_argument(parser)
    parser.add_argument('--out', default=default_out('learning_quality'))
    parser.add_argument('--other-shapes', type=int, default=40, metavar='N',
                        help='maps of each other shape (corridors, maze, clutter) the fully '
                             'observable network is also scored on (0: none)')
    parser.add_argument('--compile', action='store_true',
                        help="torch.compile the projection's steps")
    parser.add_argument('--png', help='also draw 3 held-out scenes of each data set '
                        '(first seed) to PNG_<kind>.png')
    args = parser.parse_args(argv)
    overrides = parse_overrides(args.set)
    kinds = args.kinds.split(',')
    configs = {kind: TrainConfig.for_kind(kind, **overrides) for kind in kinds}
    report = {'configs': {kind: asdict(c) for kind, c in configs.items()},
              'scenes': args.scenes, 'iterations': args.iterations, 'results': {}}
    for kind in kinds:
        config = configs[kind]
        per_seed = []
        for seed in (int(s) for s in args.seeds.split(',')):
            t0 = time.perf_counter()
            trainer = quality_trainer(kind, args.scenes, seed, config, args.compile)
            trainer.run(args.iterations)
            rows = rows_for(trainer, kind)
            if kind == 'fully_observable' and args.other_shapes:
                rows.update(other_shape_rows(trainer, args.other_shapes, 9000 + seed))
            if args.png and len(per_seed) == 0:
                draw(trainer, f'{args.png}_{kind}.png')
            rows['learned']['curve'] = [r['val_loss_scaled'] for r in trainer.history]
            rows['learned']['rank_curve'] = [r['rank_correlation'] for r in trainer.history]
            rows['learned']['ratio_curve'] = [r['cost_ratio'] for r in trainer.history]
            rows['learned']['seconds'] = time.perf_counter() - t0
            per_seed.append(rows)
            report['results'][kind] = {'runs': per_seed}
            write_report(args.out, report)          # after every seed: a long run keeps its part
            print(f'{kind} seed {seed}: ' + ', '.join(
                f'{m} {rows["learned"][m]:.3f}' for m in METRICS)
                + f' ({rows["learned"]["seconds"]:.0f} s)', flush=True)
        table = {}
        for name in per_seed[0]:
            keys = [k for k in per_seed[0][name]
                    if isinstance(per_seed[0][name][k], float) and k != 'seconds']
            table[name] = {k: [r[name][k] for r in per_seed] for k in keys}
        report['results'][kind] = {'table': table, 'runs': per_seed}
        print(f'\n{kind}: mean over seeds (min..max)')
        cols = METRICS + ('edge_excess',) + (('ahead_gt_behind',) if kind == 'moving_object'
                                             else ())
        print(f'{"":24}' + ''.join(f'{c:>22}' for c in cols))
        for name, values in table.items():
            cells = []
            for c in cols:
                v = values.get(c)
                cells.append(f'{statistics.mean(v):8.3f} ({min(v):.3f}..{max(v):.3f})'
                             if v else f'{"-":>22}')
            print(f'{name:24}' + ''.join(f'{c:>22}' for c in cells))
        print(flush=True)
    write_report(args.out, report)


if __name__ == '__main__':
    main()
