"""
Draw the seeds of a reproduction as bands: one mean curve and min-max band per run.

Usage: python bench/figure_bands.py DIR [--y val_loss_scaled] [--x iteration] [--png OUT]
                                   [--iterations 30]

DIR holds ``seed*/metrics.csv`` (``bench/reproduce_figure1.sh`` with ``SEEDS="0 1 2"``
writes ``OUT/<dataset>/<settings>/seed<S>/``); a run with fewer than ``--iterations``
iterations in a seed's file (unfinished) is left out, and said so. Prints, per run, the
mean and the min..max over seeds at the last iteration of the validation loss, its
scale-free form, the true-cost ratio, success and rank correlation, so a difference
between runs can be read against the spread of each; then each run at the single-step
baseline's whole wall-clock (its last iteration ended by then, per seed): the equal
wall-clock comparison (equal planner calls is equal iterations: every run plans as much
an iteration); then each pair of runs iteration by iteration (``--y``): at how many
iterations one's mean is at or below the other's, below or above it in every seed.
"""

import argparse
import csv
import glob
import os
import statistics
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from deep_learch_ros.plotting import save_curve_bands  # noqa: E402


SUMMARY = ('val_loss', 'val_loss_scaled', 'cost_ratio', 'success_rate', 'rank_correlation')


def read_rows(folder: str, iterations: int) -> dict:
    """Return {run: [rows of one seed, per seed]}: the finished runs of every seed*/metrics.csv."""
    runs = {}
    for path in sorted(glob.glob(os.path.join(folder, 'seed*', 'metrics.csv'))):
        with open(path) as f:
            rows = list(csv.DictReader(f))
        for run in dict.fromkeys(r['run'] for r in rows):
            mine = [{k: (v if k == 'run' else float(v)) for k, v in r.items()}
                    for r in rows if r['run'] == run]
            if len(mine) < iterations + 1:
                print(f'{path}: {run} has {len(mine) - 1} of {iterations} iterations: left out')
                continue
            runs.setdefault(run, []).append(mine[:iterations + 1])
    return runs


def curves_of(runs: dict, x_key: str, y_key: str) -> dict:
    """Return {run: [(xs, ys) per seed]} for :func:`read_rows`'s runs."""
    return {run: [([r[x_key] for r in rows], [r[y_key] for r in rows]) for rows in seeds]
            for run, seeds in runs.items()}


def _spread(values) -> str:
    return f'{statistics.mean(values):.4f} ({min(values):.4f}..{max(values):.4f})'


def print_summary(runs: dict) -> None:
    """Print the last iteration's metrics, and each run at the baseline's wall-clock."""
    print('| run | seeds | ' + ' | '.join(SUMMARY) + ' |')
    print('|---|---|' + '---|' * len(SUMMARY))
    for run, seeds in runs.items():
        print(f'| {run} | {len(seeds)} | '
              + ' | '.join(_spread([rows[-1][k] for rows in seeds]) for k in SUMMARY) + ' |')
    base = runs.get('single_step')
    if not base:
        return
    budget = [rows[-1]['wall_seconds'] for rows in base]
    print(f"\nat the baseline's wall-clock ({_spread(budget)} s), per seed:")
    print('| run | iteration reached | ' + ' | '.join(SUMMARY) + ' |')
    print('|---|---|' + '---|' * len(SUMMARY))
    for run, seeds in runs.items():
        reached = [max((r for r in rows if r['wall_seconds'] <= b), key=lambda r: r['iteration'])
                   for rows, b in zip(seeds, budget)]
        print(f'| {run} | {_spread([r["iteration"] for r in reached])} | '
              + ' | '.join(_spread([r[k] for r in reached]) for k in SUMMARY) + ' |')


def print_pairs(runs: dict, y_key: str) -> None:
    """
    Print, for each pair of runs with the same seeds, how their ``y_key`` compares.

    Over iterations 1 to the last: at how many the first run's mean over seeds is at
    or below the second's, and at how many it is below (above) in every seed.
    """
    names = list(runs)
    print(f'\n{y_key}, iteration by iteration (first run against second):')
    print('| runs | mean at or below | below in every seed | above in every seed |')
    print('|---|---|---|---|')
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if len(runs[a]) != len(runs[b]):
                continue
            pairs = [([rows[t][y_key] for rows in runs[a]], [rows[t][y_key] for rows in runs[b]])
                     for t in range(1, len(runs[a][0]))]
            at_or_below = sum(statistics.mean(x) <= statistics.mean(y) for x, y in pairs)
            below = sum(all(p < q for p, q in zip(x, y)) for x, y in pairs)
            above = sum(all(p > q for p, q in zip(x, y)) for x, y in pairs)
            print(f'| {a} against {b} | {at_or_below} of {len(pairs)} | {below} | {above} |')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('folder')
    parser.add_argument('--x', default='iteration')
    parser.add_argument('--y', default='val_loss_scaled')
    parser.add_argument('--png', default=None, help='default: FOLDER/bands_<y>.png')
    parser.add_argument('--iterations', type=int, default=30)
    args = parser.parse_args(argv)
    runs = read_rows(args.folder, args.iterations)
    if not runs:
        raise SystemExit(f'no finished run in seed*/metrics.csv under {args.folder}')
    print_summary(runs)
    print_pairs(runs, args.y)
    png = args.png or os.path.join(args.folder, f'bands_{args.y}.png')
    save_curve_bands(curves_of(runs, args.x, args.y), png, y_label=args.y)
    print(f'wrote {png}')


if __name__ == '__main__':
    main()
