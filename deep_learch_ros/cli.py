"""
The ``deep-learch`` offline command: plan, demo (and, as they land, generate/train/evaluate).

Bad input ends the command with exit status 2 and one line on stderr that
names the problem; nothing is written in that case.
"""

import argparse
import json
import os
import sys

import numpy as np

from .planning import plan, PlanningError


class CommandError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


def _point(text: str) -> tuple:
    try:
        x, y = (float(v) for v in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected X,Y (two numbers), got {text!r}')
    return x, y


def _load_cost(path: str) -> np.ndarray:
    try:
        cost = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise CommandError(f'{path}: no such file')
    except (ValueError, OSError) as exc:
        raise CommandError(f'{path}: not a readable .npy array ({exc})')
    if not isinstance(cost, np.ndarray):
        raise CommandError(f'{path}: expected one .npy array, got an .npz archive')
    return cost


def cmd_plan(args) -> int:
    """Plan one query on a cost map file and print the path."""
    cost = _load_cost(args.cost)
    try:
        result = plan(cost, args.start, args.goal)
    except PlanningError as exc:
        raise CommandError(str(exc))
    if args.json:
        print(json.dumps({'path': result.path.tolist(), 'cost': result.cost}))
    else:
        print(f'cost {result.cost:.6g} (search value {result.value:.6g}), '
              f'{len(result.path)} points:')
        for x, y in result.path:
            print(f'{x:.6f} {y:.6f}')
    if args.png:
        from .plotting import save_cost_and_path
        save_cost_and_path(np.asarray(cost, dtype=float), result.path, args.png,
                           title=f'Field D* path, cost {result.cost:.1f}')
    return 0


def cmd_generate(args) -> int:
    """Generate a data set file with a progress bar."""
    from tqdm import tqdm

    from .worlds import DemoParams, generate_dataset, save_dataset
    from .worlds.generate import params_with
    if args.scenes < 1 or args.demos < 1:
        raise CommandError('--scenes and --demos must be at least 1')
    if args.size < 8 or args.size > 1024:
        raise CommandError(f'--size must lie in [8, 1024], got {args.size}')
    if not 0 <= args.min_distance < 1:
        raise CommandError('--min-distance is a fraction of the grid size, in [0, 1)')
    bars = {'scenes': tqdm(total=args.scenes, desc='scenes', unit='scene', leave=False),
            'plans': tqdm(total=args.scenes * args.demos, desc='demonstrations', unit='plan',
                          leave=False)}
    try:
        dataset = generate_dataset(
            args.dataset, args.scenes, args.seed, params_with(args.size),
            DemoParams(per_scene=args.demos, min_distance=args.min_distance),
            progress=lambda stage, n: bars[stage].update(n))
    finally:
        for bar in bars.values():
            bar.close()
    save_dataset(dataset, args.out)
    p = dataset.params
    print(f'wrote {args.out}: {dataset.n_scenes} {args.dataset} scenes of '
          f'{args.size}x{args.size}, {dataset.n_demos} demonstrations '
          f'({p["redrawn_pairs"]} pairs redrawn for want of a path, '
          f'{p["missing_demos"]} missing)')
    return 0


def _load_dataset(path):
    from .worlds import DatasetError, load_dataset
    try:
        return load_dataset(path)
    except DatasetError as exc:
        raise CommandError(str(exc))


def cmd_show(args) -> int:
    """Draw one scene of a data set: occupancy, true cost, demonstrations."""
    from .plotting import save_scene
    dataset = _load_dataset(args.data)
    if not 0 <= args.scene < dataset.n_scenes:
        raise CommandError(f'--scene must lie in [0, {dataset.n_scenes}), got {args.scene}')
    save_scene(dataset, args.scene, args.png)
    print(f'wrote {args.png}')
    return 0


def demo_cost_map(size: int, seed: int) -> np.ndarray:
    """Return a smooth random cost map [size, size] in 1..10 with round obstacles (inf)."""
    from scipy.ndimage import gaussian_filter
    rng = np.random.default_rng(seed)
    field = gaussian_filter(rng.uniform(size=(size, size)), size / 16)
    cost = 1.0 + 9.0 * (field - field.min()) / (np.ptp(field) + 1e-12)
    rows, cols = np.mgrid[0:size, 0:size] + 0.5
    for _ in range(4):
        cy, cx = rng.uniform(0.2, 0.8, 2) * size
        radius = rng.uniform(0.05, 0.12) * size
        cost[np.hypot(rows - cy, cols - cx) < radius] = np.inf
    cost[:2, :2] = 1.0
    cost[-2:, -2:] = 1.0
    return cost


def cmd_demo(args) -> int:
    """Plan corner to corner on a generated cost map; write the map, path and PNG."""
    from .plotting import save_cost_and_path
    os.makedirs(args.out, exist_ok=True)
    cost = demo_cost_map(args.size, args.seed)
    result = plan(cost, (0.5, 0.5), (args.size - 0.5, args.size - 0.5))
    np.save(os.path.join(args.out, 'cost.npy'), cost)
    png = os.path.join(args.out, 'plan.png')
    save_cost_and_path(cost, result.path, png, title=f'Field D* path, cost {result.cost:.1f}')
    print(f'planned {len(result.path)} points, cost {result.cost:.2f}; wrote {png}')
    return 0


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage dump), exit 2."""

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {message}\n')


def build_parser() -> argparse.ArgumentParser:
    """Return the parser of every subcommand."""
    parser = _Parser(prog='deep-learch', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)

    from .worlds import KINDS
    p = sub.add_parser('generate', help='generate a data set file')
    p.add_argument('--dataset', required=True, choices=KINDS)
    p.add_argument('--scenes', type=int, default=800)
    p.add_argument('--demos', type=int, default=20, help='demonstrations per scene')
    p.add_argument('--size', type=int, default=32, help='grid size in cells')
    p.add_argument('--min-distance', type=float, default=0.25,
                   help='least start-goal distance, a fraction of the grid size')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--out', required=True, help='the .npz file to write')
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser('show', help='draw one scene of a data set file')
    p.add_argument('data', help='a data set .npz')
    p.add_argument('--scene', type=int, default=0)
    p.add_argument('--png', required=True)
    p.set_defaults(func=cmd_show)

    p = sub.add_parser('plan', help='plan one query with Field D*')
    p.add_argument('--cost', required=True, help='cost map, .npy [H, W]; inf = obstacle')
    p.add_argument('--start', required=True, type=_point, help='X,Y in grid coordinates')
    p.add_argument('--goal', required=True, type=_point, help='X,Y in grid coordinates')
    p.add_argument('--json', action='store_true', help='print {"path": [[x, y], ...], "cost": c}')
    p.add_argument('--png', help='also draw the cost map and path to this PNG')
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser('demo', help='the main job: plan on a generated map, draw it')
    p.add_argument('--out', default='results/demo')
    p.add_argument('--size', type=int, default=64)
    p.add_argument('--seed', type=int, default=0)
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CommandError as exc:
        print(f'deep-learch {args.command}: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
