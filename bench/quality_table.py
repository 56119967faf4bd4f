"""
The README's quality tables from the per-seed JSONs of ``bench/learning_quality.py``.

Usage: python bench/quality_table.py KIND FILE [FILE ...]

Prints one Markdown table for data set ``KIND``: every cost map row of the runs in
the files (one seed or several each), the mean and min..max over the seeds.
"""

import json
import statistics
import sys

COLUMNS = (('cost_ratio', 'true-cost ratio'), ('success_rate', 'success'),
           ('rank_correlation', 'rank corr.'), ('val_loss', 'LEARCH loss'),
           ('val_loss_scaled', 'scale-free loss'), ('edge_excess', 'edge excess'),
           ('ahead_gt_behind', 'ahead > behind'))


def cell(values) -> str:
    """Return 'mean (min..max)' to 3 places, or the value alone, or '-'."""
    if not values:
        return '-'
    mean = f'{statistics.mean(values):.3f}'
    return mean if len(values) == 1 else f'{mean} ({min(values):.3f}..{max(values):.3f})'


def main(argv=None):
    args = sys.argv[1:] if argv is None else argv
    if len(args) < 2:
        raise SystemExit(__doc__.split('\n\n')[1])
    kind, files = args[0], args[1:]
    runs = []
    for path in files:
        with open(path) as f:
            runs += json.load(f)['results'][kind]['runs']
    print(f'{kind} ({len(runs)} seed{"s" if len(runs) > 1 else ""})\n')
    print('| cost map | ' + ' | '.join(title for _, title in COLUMNS) + ' |')
    print('|---' * (len(COLUMNS) + 1) + '|')
    for name in runs[0]:
        print(f'| {name} | ' + ' | '.join(
            cell([r[name][key] for r in runs if key in r.get(name, {})])
            for key, _ in COLUMNS) + ' |')


if __name__ == '__main__':
    main()
