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
    planner = _planner(args.ray)
    bars = {'scenes': tqdm(total=args.scenes, desc='scenes', unit='scene', leave=False),
            'plans': tqdm(total=args.scenes * args.demos, desc='demonstrations', unit='plan',
                          leave=False)}
    try:
        dataset = generate_dataset(
            args.dataset, args.scenes, args.seed, params_with(args.size),
            DemoParams(per_scene=args.demos, min_distance=args.min_distance),
            progress=lambda stage, n: bars[stage].update(n), planner=planner)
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


def _planner(address):
    """Return the planner of ``--ray ADDRESS``: a RayPlanner, or plan_many (plan here)."""
    from .planning import plan_many
    if not address:
        return plan_many
    from .planning.ray_planner import RayPlanner
    try:
        return RayPlanner(address)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CommandError(f'--ray {address}: {reason}')


def _add_ray_flag(parser) -> None:
    parser.add_argument('--ray', metavar='ADDRESS',
                        help="plan on a Ray cluster: 'auto' (the cluster on this machine, or "
                        "a local one), 'local' or HOST:PORT (default: this machine's cores, "
                        'no Ray)')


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


def _inner_steps(text: str) -> list:
    try:
        values = [int(v) for v in text.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected comma-separated integers, got {text!r}')
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError('inner steps must be positive integers')
    return values


def _train_config(args, kind: str):
    from dataclasses import fields, replace

    from .learning.config import TrainConfig
    values = {f.name: getattr(args, f.name) for f in fields(TrainConfig) if hasattr(args, f.name)}
    if 'split_seed' not in values and 'seed' in values:
        values['split_seed'] = values['seed']       # one --seed sets both, unless told
    try:
        base = TrainConfig.paper() if args.paper_settings else TrainConfig.for_kind(kind)
        return replace(base, **values)
    except ValueError as exc:
        raise CommandError(str(exc))


def add_training_flags(parser) -> None:
    """
    Add one flag per :class:`TrainConfig` field: ``--inner-steps`` for ``inner_steps``.

    Help and defaults come from the field; a bool is ``--name`` / ``--no-name``.
    ``--inner-steps`` takes a comma-separated list (one run per K).
    ``--paper-settings`` starts from :meth:`TrainConfig.paper` instead; the
    flags given override either.
    """
    from dataclasses import fields

    from .learning.config import TrainConfig
    parser.add_argument('--paper-settings', action='store_true',
                        help="start from the paper's settings (Conv-Deconv-Linear, "
                             'deconvolutions, margin 1, no augmentation, nothing lethal)')
    for f in fields(TrainConfig):
        flag = '--' + f.name.replace('_', '-')
        help_text = f'{f.metadata.get("help", "")} (default {f.default})'
        if f.name == 'inner_steps':
            help_text += '; comma-separated: one run per K'
        elif f.name == 'split_seed':
            help_text = f.metadata['help'] + ' (default: --seed)'
        if isinstance(f.default, bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction,
                                default=argparse.SUPPRESS, help=help_text)
        else:
            kind = _inner_steps if f.name == 'inner_steps' else type(f.default)
            parser.add_argument(flag, type=kind, default=argparse.SUPPRESS, help=help_text)


def cmd_train(args) -> int:
    """Train Deep-LEARCH runs (one per K, and the baseline), write metrics and figures."""
    from tqdm import tqdm

    from .learning.checkpoint import CheckpointError
    from .learning.experiment import run_experiment
    from .learning.networks import GridSizeError
    from .learning.inference import resolve_device
    from .learning.projection import bfloat16_is_emulated, EMULATED_BFLOAT16
    dataset = _load_dataset(args.data)
    inner_steps = getattr(args, 'inner_steps', None)
    if inner_steps is not None:
        args.inner_steps = inner_steps[0]
    config = _train_config(args, dataset.kind)
    inner_steps = inner_steps or [config.inner_steps]
    if args.iterations < 1:
        raise CommandError('--iterations must be at least 1')
    try:
        device = str(resolve_device(args.device))
    except ValueError as exc:
        raise CommandError(str(exc))
    if config.precision == 'bfloat16' and bfloat16_is_emulated(device):
        print(f'deep-learch train: warning: {EMULATED_BFLOAT16}', file=sys.stderr)
    total = args.iterations * (len(inner_steps) + bool(args.baseline))
    bar = tqdm(total=total, desc='LEARCH iterations', unit='it')

    def progress(name, row):
        bar.update(1)
        bar.set_postfix(run=name, val_loss=f'{row["val_loss"]:.4f}')
    try:
        runs = run_experiment(dataset, config, inner_steps, args.iterations, args.out,
                              resume=args.resume, baseline=args.baseline == 'single_step',
                              device=device, progress=progress, compile_projection=args.compile,
                              planner=_planner(args.ray), jobs=args.jobs)
    except (CheckpointError, GridSizeError, FileExistsError, ValueError) as exc:
        raise CommandError(str(exc))
    finally:
        bar.close()
    _training_figures(runs, dataset, args.out, device)
    for name, (cfg, history) in runs.items():
        last = history[-1]
        print(f'{name}: {last["iteration"]} iterations, val_loss {history[0]["val_loss"]:.4f} '
              f'-> {last["val_loss"]:.4f}, cost ratio {last["cost_ratio"]:.3f}, '
              f'success {last["success_rate"]:.3f}, {last["planner_calls"]} planner calls, '
              f'{last["wall_seconds"]:.0f} s')
    print(f'wrote {os.path.join(args.out, "metrics.csv")} and figures in {args.out}')
    return 0


def _training_figures(runs, dataset, out, device):
    from .learning.checkpoint import load_checkpoint
    from .learning.experiment import checkpoint_path
    from .plotting import save_cost_comparison, save_learning_curves
    save_learning_curves(runs, 'iteration', 'LEARCH iterations',
                         os.path.join(out, 'figure1.png'))
    save_learning_curves(runs, 'planner_calls', 'planner calls (training)',
                         os.path.join(out, 'figure1_planner_calls.png'))
    save_learning_curves(runs, 'wall_seconds', 'wall-clock seconds (training)',
                         os.path.join(out, 'figure1_wall_clock.png'))
    save_learning_curves(runs, 'iteration', 'LEARCH iterations',
                         os.path.join(out, 'figure1_scaled.png'), y_key='val_loss_scaled',
                         y_label='validation LEARCH loss, scale-free')
    best = max((n for n in runs if n != 'single_step'),
               key=lambda n: runs[n][0].inner_steps, default='single_step')
    from .learning.costmaps import planning_costs
    from .learning.inference import held_out_costs
    costs, val, _ = held_out_costs(load_checkpoint(checkpoint_path(out, best)), dataset,
                                   device)
    shown = list(range(min(3, val.n_scenes)))
    costs = planning_costs(costs[shown], val.occupancy[shown], runs[best][0].lethal_occupied)
    save_cost_comparison(val.occupancy[shown], val.true_cost[shown], costs,
                         os.path.join(out, 'costmaps.png'),
                         demos=[[val.demo(d) for d in val.demos_of(s)[:4]] for s in shown])


def cmd_evaluate(args) -> int:
    """Print a checkpoint's held-out metrics as a table and JSON."""
    from .learning.checkpoint import CheckpointError, load_checkpoint
    from .learning.functional_gradient import MarginLoss
    from .learning.metrics import evaluate
    from .learning.inference import held_out_costs
    dataset = _load_dataset(args.data)
    try:
        state = load_checkpoint(args.checkpoint)
        costs, held_out, config = held_out_costs(state, dataset, args.device, args.scenes)
    except CheckpointError as exc:
        raise CommandError(str(exc))
    margins = MarginLoss.of(held_out, config.margin_scale, config.margin_sigma)
    metrics = evaluate(costs, margins, held_out, config.augmented_floor, config.lethal_occupied)
    metrics.update({'scenes': held_out.n_scenes, 'demonstrations': held_out.n_demos,
                    'iteration': int(state['iteration']), 'model': config.model})
    for key, value in metrics.items():
        print(f'{key:>18}  {value:.4f}' if isinstance(value, float) else f'{key:>18}  {value}')
    print(json.dumps(metrics))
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
    _add_ray_flag(p)
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser('show', help='draw one scene of a data set file')
    p.add_argument('data', help='a data set .npz')
    p.add_argument('--scene', type=int, default=0)
    p.add_argument('--png', required=True)
    p.set_defaults(func=cmd_show)

    p = sub.add_parser('train', help='train Deep-LEARCH (one run per K) and the baseline')
    p.add_argument('--data', required=True, help='a data set .npz (deep-learch generate)')
    p.add_argument('--iterations', type=int, default=30)
    p.add_argument('--out', required=True, help='folder for checkpoints, CSV and figures')
    p.add_argument('--resume', action='store_true', help='continue runs from checkpoints')
    p.add_argument('--baseline', choices=['single_step'], help='also train the K=1 baseline')
    p.add_argument('--device', default='auto', help='auto (CUDA when present), cpu or cuda')
    p.add_argument('--compile', action='store_true',
                   help="torch.compile the projection's steps (faster on CPU; needs a C++ "
                   'compiler and time to compile each run)')
    p.add_argument('--jobs', type=int, default=1,
                   help='runs trained at once, each in a process of its own with its share '
                   'of the cores, the most steps first (default 1: one after the other)')
    _add_ray_flag(p)
    add_training_flags(p)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser('evaluate', help="print a checkpoint's held-out metrics")
    p.add_argument('--checkpoint', required=True)
    p.add_argument('--data', required=True)
    p.add_argument('--scenes', default='validation', choices=['validation', 'all'],
                   help="the checkpoint's validation scenes (if trained on this file) or all")
    p.add_argument('--device', default='cpu')
    p.set_defaults(func=cmd_evaluate)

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
