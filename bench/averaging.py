"""
The last iteration's weights against their moving average, iteration by iteration.

Usage: python bench/averaging.py [--kind fully_observable] [--scenes 800]
                                 [--iterations 30] [--seed 0] [--average 0.7]
                                 [--set key=value ...] [--out bench/results/averaging.json]

One run of the package's defaults with ``average`` set (training is the same whatever
the decay: it goes on from the last weights), data and split as in
``bench/learning_quality.py``. After every iteration both networks are scored on the
held-out scenes (occupied cells lethal, the paper's margin as the yardstick): true-cost
ratio, success, rank correlation, scale-free loss.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from common import default_out, write_report  # noqa: E402

from deep_learch_ros.learning.functional_gradient import MarginLoss  # noqa: E402
from deep_learch_ros.learning.metrics import evaluate  # noqa: E402
from deep_learch_ros.learning.trainer import predict_costs, TrainConfig  # noqa: E402
from learning_quality import (add_run_arguments, parse_overrides,  # noqa: E402
                              quality_trainer, YARDSTICK_MARGIN)

KEYS = ('cost_ratio', 'success_rate', 'rank_correlation', 'val_loss_scaled')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    add_run_arguments(parser, scenes=800, iterations=30)
    parser.add_argument('--average', type=float, default=0.7)
    parser.add_argument('--out', default=default_out('averaging'))
    args = parser.parse_args(argv)
    config = TrainConfig.for_kind(args.kind, **parse_overrides(args.set), average=args.average)
    trainer = quality_trainer(args.kind, args.scenes, args.seed, config, args.compile)
    margins = MarginLoss.of(trainer.val.data, *YARDSTICK_MARGIN)
    rows = []
    for _ in range(args.iterations):
        trainer.step()
        row = {'iteration': trainer.iteration}
        for name, net in (('last', trainer.net), ('average', trainer.result_network())):
            metrics = evaluate(predict_costs(net, trainer.val.inputs), margins,
                               trainer.val.data, config.augmented_floor, True)
            row[name] = {k: metrics[k] for k in KEYS}
        rows.append(row)
        print(f'{row["iteration"]:>3}: rank last {row["last"]["rank_correlation"]:.3f} '
              f'average {row["average"]["rank_correlation"]:.3f}; ratio last '
              f'{row["last"]["cost_ratio"]:.4f} average {row["average"]["cost_ratio"]:.4f}',
              flush=True)
    write_report(args.out, {'kind': args.kind, 'seed': args.seed, 'average': args.average,
                            'scenes': args.scenes, 'rows': rows})


if __name__ == '__main__':
    main()
