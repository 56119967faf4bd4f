"""
Several Deep-LEARCH runs on one data set (one per K, plus the single-step baseline).

Each run lives in ``OUT/<run>/`` with its checkpoint (written after every
iteration); all runs' per-iteration metrics go to ``OUT/metrics.csv``. A run
resumed with ``resume=True`` continues from its checkpoint; a finished run is
not repeated.
"""

import csv
from dataclasses import replace
import os

from .checkpoint import load_checkpoint, save_checkpoint
from .trainer import LearchTrainer, TrainConfig
from ..planning import plan_many

COLUMNS = ('run', 'inner_steps', 'iteration', 'planner_calls', 'wall_seconds', 'plan_seconds',
           'target_seconds', 'projection_seconds', 'eval_seconds', 'train_loss',
           'regression_loss', 'val_loss', 'val_loss_scaled', 'cost_ratio', 'success_rate',
           'mean_distance', 'hausdorff', 'rank_correlation', 'val_planner_calls')


def run_name(inner_steps: int, baseline: bool) -> str:
    """Return the folder name of a run: ``K100`` or ``single_step``."""
    return 'single_step' if baseline else f'K{inner_steps}'


def checkpoint_path(out_dir: str, name: str) -> str:
    """Return where run ``name`` keeps its checkpoint."""
    return os.path.join(out_dir, name, 'checkpoint.pt')


def write_metrics(out_dir: str, runs: dict) -> str:
    """Write every run's history to ``OUT/metrics.csv``; returns the path."""
    path = os.path.join(out_dir, 'metrics.csv')
    tmp = path + '.tmp'
    with open(tmp, 'w', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction='ignore')
        writer.writeheader()
        for name, (config, history) in runs.items():
            for row in history:
                writer.writerow({'run': name, 'inner_steps': config.inner_steps, **row})
    os.replace(tmp, path)
    return path


def run_experiment(dataset, base: TrainConfig, inner_steps, iterations: int, out_dir: str,
                   resume: bool = False, baseline: bool = False, device: str = 'cpu',
                   progress=None, compile_projection: bool = False,
                   planner=plan_many) -> dict:
    """
    Train one run per K in ``inner_steps`` (and the K = 1 baseline); return the runs.

    Returns ``{name: (config, history)}``. ``progress(name, row)`` is called
    after every iteration. ``compile_projection``: the projections' loss through
    ``torch.compile`` (not for the K = 1 baseline, whose run is shorter than a
    compile). ``planner``: what plans (default :func:`plan_many`; a RayPlanner).
    """
    plans = [(replace(base, inner_steps=k), run_name(k, False)) for k in inner_steps]
    if baseline:
        plans.append((replace(base, inner_steps=1), run_name(1, True)))
    runs = {}
    for config, name in plans:
        trainer = LearchTrainer(dataset, config, device,
                                compile_projection=compile_projection and config.inner_steps > 1,
                                planner=planner)
        path = checkpoint_path(out_dir, name)
        if resume and os.path.exists(path):
            trainer.load_state(load_checkpoint(path))
        elif os.path.exists(path) and not resume:
            raise FileExistsError(f'{path} exists: pass --resume to continue it, or choose '
                                  'another --out')
        runs[name] = (config, trainer.history)

        def after(row, name=name, trainer=trainer, path=path, config=config):
            save_checkpoint(trainer.state(), path)
            runs[name] = (config, trainer.history)
            write_metrics(out_dir, runs)
            if progress is not None:
                progress(name, row)

        trainer.run(iterations, callback=after)
        runs[name] = (config, trainer.history)
    write_metrics(out_dir, runs)
    return runs
