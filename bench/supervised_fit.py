"""
How well each network can fit the true cost when told it: the architecture's ceiling.

Usage: python bench/supervised_fit.py [--kind moving_object] [--scenes 800] [--seed 0]
                                      [--steps 3000] [--nets conv_only:4,conv_only:6,...]

LEARCH sees the true cost only through demonstrations. Here each network is instead
regressed straight onto the true log-cost of the quality benchmark's training scenes
(mean squared error over the free cells, Adam, each batch under one of the grid's 8
symmetries), labels no LEARCH learner has, then scored on the held-out scenes (the
trainer's seeded split) with the package's metrics: rank correlation, true-cost ratio,
success (occupied cells lethal) and, on the moving-object set, ahead > behind. A
network ``name:layers`` is ``conv_only`` of that depth (``name`` alone: the network at
its defaults). Beside them the true cost and the constant cost on the same scenes.

If a network fitted so stays below a goal, its architecture cannot reach the goal
whatever the training; if it clears the goal by far where LEARCH does not, what limits
the learned cost is what the demonstrations tell it, or the training.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from deep_learch_ros.learning.augmentation import grid_symmetry, N_SYMMETRIES  # noqa: E402
from deep_learch_ros.learning.config import TrainConfig  # noqa: E402
from deep_learch_ros.learning.costmaps import reference_costs  # noqa: E402
from deep_learch_ros.learning.encoding import encode_occupancy  # noqa: E402
from deep_learch_ros.learning.functional_gradient import MarginLoss  # noqa: E402
from deep_learch_ros.learning.metrics import evaluate  # noqa: E402
from deep_learch_ros.learning.quality import ahead_behind_share  # noqa: E402
from deep_learch_ros.learning.trainer import network_for  # noqa: E402
from learning_quality import quality_split, YARDSTICK_MARGIN  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402


def fit_true_cost(config: TrainConfig, train, steps: int, seed: int, batch: int = 32):
    """
    Return ``config``'s network regressed onto the true log-cost of ``train``'s free cells.

    ``train``: a data set with true costs [N, H, W] (``inf`` on obstacles).
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    x = torch.from_numpy(encode_occupancy(train.occupancy))
    free = np.isfinite(train.true_cost)
    target = torch.from_numpy(np.log(np.where(free, train.true_cost, 1.0)).astype(np.float32))
    mask = torch.from_numpy(free)
    net = network_for(config, x.shape[-1])
    optimiser = torch.optim.Adam(net.parameters(), lr=config.learning_rate)
    net.train()
    for _ in range(steps):
        pick = torch.from_numpy(rng.choice(x.shape[0], batch, replace=False))
        k = int(rng.integers(N_SYMMETRIES))
        xb, mb, yb = (grid_symmetry(t[pick], k) for t in (x, mask, target))
        loss = ((net.log_cost(xb) - yb) ** 2)[mb].mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return net.eval()


def scores(costs: np.ndarray, val, margins, kind: str) -> str:
    """Return the table cells of one cost map [N, H, W] on the held-out scenes ``val``."""
    m = evaluate(costs, margins, val, 0.05, True)
    ahead = (f'{ahead_behind_share(costs, val):.3f}' if kind == 'moving_object'
             else '-')
    return (f'{m["rank_correlation"]:.3f} | {m["cost_ratio"]:.4f} | {m["success_rate"]:.3f} '
            f'| {ahead}')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--kind', default='moving_object')
    parser.add_argument('--scenes', type=int, default=800)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--steps', type=int, default=3000)
    parser.add_argument('--nets', default='conv_only:4,conv_only:6,conv_only:8,conv_only:10')
    args = parser.parse_args(argv)
    train, val = quality_split(args.kind, args.scenes, args.seed)
    margins = MarginLoss.of(val, *YARDSTICK_MARGIN)
    print(f'{args.kind}: {train.n_scenes} training, {val.n_scenes} held-out scenes, '
          f'{args.steps} steps of 32 scenes')
    print('| cost | held-out fit (MSE of log-cost) | rank corr. | true-cost ratio | success '
          '| ahead > behind |')
    print('|---|---|---|---|---|---|')
    for name in ('true', 'constant'):
        print(f'| {name} | - | {scores(reference_costs(name, val), val, margins, args.kind)} |',
              flush=True)
    x_val = torch.from_numpy(encode_occupancy(val.occupancy))
    free = np.isfinite(val.true_cost)
    for spec in args.nets.split(','):
        model, _, layers = spec.partition(':')
        overrides = {'model': model, **({'layers': int(layers)} if layers else {})}
        config = TrainConfig.for_kind(args.kind, seed=args.seed, **overrides)
        started = time.perf_counter()
        net = fit_true_cost(config, train, args.steps, args.seed)
        with torch.no_grad():
            log_cost = net.log_cost(x_val).double().numpy()
        fit = float(np.mean((log_cost - np.log(np.where(free, val.true_cost, 1.0)))[free] ** 2))
        print(f'| {spec} ({time.perf_counter() - started:.0f} s) | {fit:.4f} | '
              f'{scores(np.exp(log_cost), val, margins, args.kind)} |', flush=True)


if __name__ == '__main__':
    main()
