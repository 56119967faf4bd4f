"""
Several Deep-LEARCH runs on one data set (one per K, plus the single-step baseline).

Each run lives in ``OUT/<run>/`` with its checkpoint (written after every
iteration); all runs' per-iteration metrics go to ``OUT/metrics.csv``. A run
resumed with ``resume=True`` continues from its checkpoint; a finished run is
not repeated. With ``jobs > 1`` the runs train side by side, each in its own process
on its share of the cores, the longest first; this process alone writes the metrics.
"""

import csv
from dataclasses import replace
import multiprocessing
import os
import queue as queue_module

from .checkpoint import load_checkpoint, save_checkpoint
from .trainer import LearchTrainer, TrainConfig
from ..planning import plan_many
from ..threads import limit_threads, usable_cores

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
                   planner=plan_many, jobs: int = 1) -> dict:
    """
    Train one run per K in ``inner_steps`` (and the K = 1 baseline); return the runs.

    Returns ``{name: (config, history)}``. ``progress(name, row)`` is called
    after every iteration. ``compile_projection``: the projections' loss through
    ``torch.compile`` (not for the K = 1 baseline, whose run is shorter than a
    compile). ``planner``: what plans (default :func:`plan_many`; a RayPlanner).
    ``jobs``: runs trained at once, each in a process of its own (spawned) with
    ``usable_cores() // jobs`` threads; 1 trains them one after the other here.
    """
    plans = [(replace(base, inner_steps=k), run_name(k, False)) for k in inner_steps]
    if baseline:
        plans.append((replace(base, inner_steps=1), run_name(1, True)))
    if jobs < 1:
        raise ValueError('jobs must be at least 1')
    if jobs > 1 and planner is not plan_many:
        raise ValueError('runs in parallel processes plan with their own numba planner: '
                         'jobs > 1 does not take a Ray planner')
    for _, name in plans:
        path = checkpoint_path(out_dir, name)
        if os.path.exists(path) and not resume:
            raise FileExistsError(f'{path} exists: pass --resume to continue it, or choose '
                                  'another --out')
    os.makedirs(out_dir, exist_ok=True)
    runs = {name: (config, []) for config, name in plans}
    if jobs > 1:
        _run_in_processes(dataset, plans, runs, iterations, out_dir, resume, device,
                          progress, compile_projection, jobs)
        return runs
    for config, name in plans:
        _train_run(dataset, config, name, iterations, out_dir, resume, device,
                   compile_projection, planner,
                   lambda history, row, name=name: _record(runs, out_dir, progress, name,
                                                           history, row))
    write_metrics(out_dir, runs)
    return runs


def _record(runs, out_dir, progress, name, history, row) -> None:
    """Keep run ``name``'s history; after an iteration (``row``), write the metrics, report."""
    runs[name] = (runs[name][0], history)
    if row is not None:
        write_metrics(out_dir, runs)
        if progress is not None:
            progress(name, row)


def _train_run(dataset, config, name, iterations, out_dir, resume, device, compile_projection,
               planner, update) -> None:
    """
    Train (or resume) one run, checkpointing every iteration.

    ``update(history, row)`` is called with the run's history before it trains
    (``row`` None) and after every iteration (``row`` the iteration's).
    """
    trainer = LearchTrainer(dataset, config, device,
                            compile_projection=compile_projection and config.inner_steps > 1,
                            planner=planner)
    path = checkpoint_path(out_dir, name)
    if resume and os.path.exists(path):
        trainer.load_state(load_checkpoint(path))
    update(trainer.history, None)

    def after(row):
        save_checkpoint(trainer.state(), path)
        update(trainer.history, row)

    trainer.run(iterations, callback=after)


def _run_in_processes(dataset, plans, runs, iterations, out_dir, resume, device, progress,
                      compile_projection, jobs) -> None:
    """
    Train ``plans`` in ``jobs`` spawned processes; gather their rows into ``runs`` here.

    The first run to fail ends the others (their checkpoints hold their last
    iteration) and its error is raised here.
    """
    context = multiprocessing.get_context('spawn')
    threads = max(1, usable_cores() // jobs)
    with context.Manager() as manager, context.Pool(
            jobs, initializer=limit_threads, initargs=(threads,)) as pool:
        rows = manager.Queue()
        pending = [pool.apply_async(_train_in_process, (dataset, config, name, iterations,
                                                        out_dir, resume, device,
                                                        compile_projection, rows))
                   # the most projection steps first: the longest runs set the end
                   for config, name in sorted(plans, key=lambda p: -p[0].inner_steps)]
        while pending:
            pending[0].wait(0.5)
            _drain(rows, runs, out_dir, progress)
            for result in [r for r in pending if r.ready()]:
                pending.remove(result)
                result.get()            # a run's error is raised here (the pool ends)
        _drain(rows, runs, out_dir, progress)
    write_metrics(out_dir, runs)


def _drain(rows, runs, out_dir, progress) -> None:
    """Record the messages the runs sent: their histories, then each new iteration."""
    while True:
        try:
            message = rows.get_nowait()
        except queue_module.Empty:
            return
        _record(runs, out_dir, progress, *message)


def _train_in_process(dataset, config, name, iterations, out_dir, resume, device,
                      compile_projection, rows) -> None:
    """One run of :func:`_run_in_processes`, sending (name, history, row) to ``rows``."""
    _train_run(dataset, config, name, iterations, out_dir, resume, device, compile_projection,
               plan_many, lambda history, row: rows.put((name, list(history), row)))
