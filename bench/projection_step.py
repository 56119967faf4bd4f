"""
The projection's Adam step against a bare PyTorch training step of the same network.

Usage: python bench/projection_step.py [--steps 200] [--repeats 5] [--width 16]
                                       [--threads 1] [--size 32] [--networks NAME,...]
                                       [--layers 4] [--heading-reach 0]
                                       [--precision float32]
                                       [--no-compile]
                                       [--out bench/results/projection_step.json]

For each network, on 32x32 (``--size``) fully observable scenes with a batch of 32
(the package's defaults): the bare step (a fixed batch: forward, masked squared loss,
backward, Adam; nothing else) and the projection's step (``LearchTrainer.project``: batch drawn,
indexed and transformed by a random symmetry, proximal and weight-decay terms),
median seconds a step over ``--repeats`` runs of ``--steps`` steps, in one process
one after the other, and the median of each projection's time over the bare run's
just before it; then the same two with the loss compiled
(``torch.compile``, the trainer's ``compile=True``), its compile time apart.
``--precision bfloat16`` runs both steps' passes under the trainer's bfloat16 autocast.
``--heading-reach 32`` gives ``conv_only`` the (experimental) heading branch, on
moving-object scenes, its L1 term in both steps' loss.
"""

import argparse
import functools
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from common import default_out, write_report  # noqa: E402

from deep_learch_ros.learning.config import NETWORKS, PRECISIONS, TrainConfig  # noqa: E402
from deep_learch_ros.learning.projection import (  # noqa: E402
    masked_regression_loss, projection_autocast)
from deep_learch_ros.learning.trainer import LearchTrainer  # noqa: E402
from deep_learch_ros.worlds import DemoParams, generate_dataset  # noqa: E402
from deep_learch_ros.worlds.generate import params_with  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402


def bare_step_seconds(trainer, targets, mask, steps: int, loss_fn) -> float:
    """Seconds a step of plain training on one fixed batch of the projection's size."""
    net = trainer.net
    batch = min(trainer.config.batch_scenes, len(targets))
    x = trainer.train.inputs[:batch].contiguous(memory_format=trainer.memory_format)
    y = torch.from_numpy(targets[:batch])
    m = torch.from_numpy(mask[:batch])
    optimiser = torch.optim.Adam(net.parameters(), lr=trainer.config.learning_rate)
    net.train()
    autocast = projection_autocast(trainer.device, trainer.config.precision)
    start = time.perf_counter()
    for _ in range(steps):
        with autocast:
            loss = loss_fn(net, x, y, m)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
    return (time.perf_counter() - start) / steps


def timed_pair(trainer, targets, mask, steps: int, repeats: int, loss_fn) -> tuple:
    """
    Return (median bare step, median projection step, median of their ratios), in seconds.

    The repeats alternate a run of bare steps and a projection of as many steps; the
    ratio is the median over repeats of each projection over the bare run just before
    it, so that the machine's drift between repeats (its steps moved by a third within
    minutes on 2026-12-18) cancels.
    """
    bare, projection = [], []
    for _ in range(repeats):
        bare.append(bare_step_seconds(trainer, targets, mask, steps, loss_fn))
        start = time.perf_counter()
        trainer.project(targets, mask)
        projection.append((time.perf_counter() - start) / steps)
    ratios = [p / b for p, b in zip(projection, bare)]
    return statistics.median(bare), statistics.median(projection), statistics.median(ratios)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--steps', type=int, default=200)
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--width', type=int, default=16)
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--size', type=int, default=32, help='grid side, cells')
    parser.add_argument('--networks', default=','.join(NETWORKS))
    parser.add_argument('--layers', type=int, default=TrainConfig().layers,
                        help="conv_only's layers")
    parser.add_argument('--heading-reach', type=int, default=0,
                        help="conv_only's heading branch (0: none)")
    parser.add_argument('--precision', choices=PRECISIONS, default=TrainConfig().precision,
                        help="the projection's passes")
    parser.add_argument('--no-compile', dest='compile', action='store_false',
                        help='eager steps only')
    parser.add_argument('--out', default=default_out('projection_step'))
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    kind = 'moving_object' if args.heading_reach else 'fully_observable'
    data = generate_dataset(kind, 80, 0, params_with(args.size), DemoParams(per_scene=10))
    rows = []
    for name in args.networks.split(','):
        config = TrainConfig(model=name, width=args.width, inner_steps=args.steps,
                             layers=args.layers, heading_reach=args.heading_reach,
                             precision=args.precision)
        trainer = LearchTrainer(data, config)
        bare_loss = functools.partial(masked_regression_loss,
                                      sparsity=config.heading_sparsity)
        costs, plans = trainer.loss_augmented_plans()
        rng = np.random.default_rng(0)
        targets = np.log(costs.clip(0.05, 1e3)) + rng.normal(0, 0.1, costs.shape)
        mask = np.isfinite(targets) & (rng.random(costs.shape) < 0.3)
        targets = np.where(mask, targets, 0.0)
        bare, projection, ratio = timed_pair(trainer, targets, mask, args.steps, args.repeats,
                                             bare_loss)
        row = {'network': name, 'width': args.width, 'threads': args.threads, 'size': args.size,
               'layers': args.layers, 'heading_reach': args.heading_reach,
               'precision': args.precision,
               'bare_step_ms': bare * 1e3, 'projection_step_ms': projection * 1e3,
               'ratio': ratio}
        line = (f'{name:>20}: bare {row["bare_step_ms"]:.2f} ms, projection '
                f'{row["projection_step_ms"]:.2f} ms a step, ratio {row["ratio"]:.2f}')
        if args.compile:
            compiled = torch.compile(masked_regression_loss, dynamic=False)
            trainer.regression_loss = compiled      # what compile_projection=True sets
            start = time.perf_counter()     # the first call compiles forward and backward
            compiled_bare = functools.partial(compiled, sparsity=config.heading_sparsity)
            bare_step_seconds(trainer, targets, mask, 2, compiled_bare)
            row['compile_seconds'] = time.perf_counter() - start
            bare, projection, ratio = timed_pair(trainer, targets, mask, args.steps,
                                                 args.repeats, compiled_bare)
            row.update(compiled_bare_step_ms=bare * 1e3, compiled_projection_step_ms=projection
                       * 1e3, compiled_ratio=ratio,
                       speedup=row['projection_step_ms'] / (projection * 1e3))
            line += (f'; compiled ({row["compile_seconds"]:.0f} s to compile): bare '
                     f'{bare * 1e3:.2f} ms, projection {projection * 1e3:.2f} ms, ratio '
                     f'{row["compiled_ratio"]:.2f}, {row["speedup"]:.2f}x eager projection')
        rows.append(row)
        print(line, flush=True)
    write_report(args.out, {'rows': rows, 'steps': args.steps, 'repeats': args.repeats})


if __name__ == '__main__':
    main()
