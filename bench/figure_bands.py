"""
Draw the seeds of a reproduction as bands: one mean curve and min-max band per run.

Usage: python bench/figure_bands.py DIR [--y val_loss_scaled] [--x iteration] [--png OUT]

DIR holds ``seed*/metrics.csv`` (``bench/reproduce_figure1.sh`` with ``SEEDS="0 1 2"``
writes ``OUT/<dataset>/<settings>/seed<S>/``). Prints, per run, the mean and the
min..max over seeds of the last iteration, so a difference between runs can be read
against the spread of each.
"""

import argparse
import csv
import glob
import os
import statistics
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from deep_learch_ros.plotting import save_curve_bands  # noqa: E402


def read_runs(folder: str, x_key: str, y_key: str) -> dict:
    """Return {run: [(xs, ys) per seed]} from the seed folders' metrics.csv files."""
    curves = {}
    for path in sorted(glob.glob(os.path.join(folder, 'seed*', 'metrics.csv'))):
        with open(path) as f:
            rows = list(csv.DictReader(f))
        for run in dict.fromkeys(r['run'] for r in rows):
            mine = [r for r in rows if r['run'] == run]
            curves.setdefault(run, []).append(([float(r[x_key]) for r in mine],
                                               [float(r[y_key]) for r in mine]))
    return curves


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('folder')
    parser.add_argument('--x', default='iteration')
    parser.add_argument('--y', default='val_loss_scaled')
    parser.add_argument('--png', default=None, help='default: FOLDER/bands_<y>.png')
    args = parser.parse_args(argv)
    curves = read_runs(args.folder, args.x, args.y)
    if not curves:
        raise SystemExit(f'no seed*/metrics.csv under {args.folder}')
    for run, seeds in curves.items():
        last = [ys[-1] for _, ys in seeds]
        print(f'{run:>12}: {args.y} at the end {statistics.mean(last):.4f} '
              f'({min(last):.4f}..{max(last):.4f}, {len(seeds)} seeds)')
    png = args.png or os.path.join(args.folder, f'bands_{args.y}.png')
    save_curve_bands(curves, png, y_label=args.y)
    print(f'wrote {png}')


if __name__ == '__main__':
    main()
