"""
Time one Deep-LEARCH iteration and say where the time goes.

Usage: python bench/learch_iteration.py [--scenes 800] [--demos 20] [--inner-steps 100]
                                        [--repeats 3] [--profile]
                                        [--out bench/results/learch_iteration.json]

800 scenes with a 0.2 validation split give 640 training scenes x 20
demonstrations at 32x32. Each repeat times one iteration split into: the forward pass
and loss-augmented planning (12,800 Field D* plans, all cores), the functional-gradient
targets, the K Adam steps of the projection, and the held-out evaluation (not part of the
iteration proper, reported apart). ``--profile`` adds a cProfile of one iteration.
"""

import argparse
import cProfile
import os
import pstats
import statistics
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from common import default_out, write_report  # noqa: E402

from deep_learch_ros.learning.trainer import LearchTrainer, TrainConfig  # noqa: E402
from deep_learch_ros.worlds import DemoParams, generate_dataset  # noqa: E402
from deep_learch_ros.worlds.generate import params_with  # noqa: E402
import torch  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenes', type=int, default=800)
    parser.add_argument('--demos', type=int, default=20)
    parser.add_argument('--size', type=int, default=32)
    parser.add_argument('--inner-steps', type=int, default=100)
    parser.add_argument('--width', type=int, default=32)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--profile', action='store_true')
    parser.add_argument('--out', default=default_out('learch_iteration'))
    args = parser.parse_args(argv)
    data = generate_dataset('fully_observable', args.scenes, 0, params_with(args.size),
                            DemoParams(per_scene=args.demos))
    trainer = LearchTrainer(data, TrainConfig(inner_steps=args.inner_steps, width=args.width))
    print(f'{trainer.train.data.n_scenes} training scenes, {trainer.train.data.n_demos} '
          f'demonstrations, {args.size}x{args.size}, K={args.inner_steps}, '
          f'torch threads {torch.get_num_threads()}')
    trainer.step()                      # compiles, records iteration 0, warms caches
    rows = []
    for _ in range(args.repeats):
        row = trainer.step()
        rows.append(row)
        print(f'iteration {row["iteration"]}: '
              f'plan {row["plan_seconds"]:.2f} s, targets {row["target_seconds"]:.2f} s, '
              f'projection {row["projection_seconds"]:.2f} s, iteration '
              f'{row["plan_seconds"] + row["target_seconds"] + row["projection_seconds"]:.2f} s'
              f' (+ held-out evaluation {row["eval_seconds"]:.2f} s)')
    totals = [r['plan_seconds'] + r['target_seconds'] + r['projection_seconds'] for r in rows]
    report = {'scenes_train': trainer.train.data.n_scenes, 'demos_train':
              trainer.train.data.n_demos, 'size': args.size, 'inner_steps': args.inner_steps,
              'width': args.width, 'iteration_seconds_median': statistics.median(totals),
              'plan_seconds_median': statistics.median(r['plan_seconds'] for r in rows),
              'target_seconds_median': statistics.median(r['target_seconds'] for r in rows),
              'projection_seconds_median': statistics.median(r['projection_seconds']
                                                             for r in rows),
              'eval_seconds_median': statistics.median(r['eval_seconds'] for r in rows)}
    print(f'median iteration {report["iteration_seconds_median"]:.2f} s (target: under 15 s)')
    if args.profile:
        profiler = cProfile.Profile()
        profiler.enable()
        trainer.step()
        profiler.disable()
        pstats.Stats(profiler).sort_stats('cumulative').print_stats(18)
    write_report(args.out, report)


if __name__ == '__main__':
    main()
