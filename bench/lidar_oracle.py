"""
How far the lidar set's success can go on a cost that knows what the sensor hides, at best.

Usage: python bench/lidar_oracle.py [--scenes 800] [--seed 0] [--steps 3000]
                                    [--networks conv_only,conv_deconv] [--layers 8]
                                    [--prices 0,0.5,1,2,4,8,16,64]

A generous stand-in for the best cost any learner could take from what the sensor shows:
a network trained with the answer, supervised (binary cross-entropy, the 8 grid
symmetries as augmentation) to tell which unknown cells of the quality benchmark's
lidar training scenes hide an obstacle, labels a LEARCH learner never sees. On the
held-out scenes (the trainer's seeded split, as ``bench/lidar_unknown.py``) each
unknown cell gets its probability q of hiding an obstacle, and the plans are made on
the sensor's hand-made cost plus ``p * -log(1 - q)`` on the unknown cells (a path's sum
of it is ``p`` times minus the log of the chance, cells taken as independent, that it
meets no hidden obstacle), occupied cells lethal. Printed for each network: held-out
cross-entropy, the ranking of hidden against clear unknown cells (area under the ROC
curve), then success, true-cost ratio and rank correlation for each ``p``, beside the
flat price of ``bench/lidar_unknown.py`` (``p`` on every unknown cell) and the true cost.
If the best of these stays well below the goal's 0.97, the goal asks more of the
observation than it holds.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))

from deep_learch_ros.learning.augmentation import grid_symmetry, N_SYMMETRIES  # noqa: E402
from deep_learch_ros.learning.costmaps import reference_costs  # noqa: E402
from deep_learch_ros.learning.encoding import encode_occupancy  # noqa: E402
from deep_learch_ros.learning.functional_gradient import MarginLoss  # noqa: E402
from deep_learch_ros.learning.metrics import evaluate  # noqa: E402
from deep_learch_ros.learning.networks import build_network  # noqa: E402
from deep_learch_ros.worlds.occupancy import UNKNOWN  # noqa: E402
from learning_quality import quality_split, YARDSTICK_MARGIN  # noqa: E402
import numpy as np  # noqa: E402
from scipy.stats import rankdata  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Return the area under the ROC curve of ``scores`` [n] for bool ``labels`` [n]."""
    ranks = rankdata(scores)
    positives = labels.sum()
    negatives = labels.size - positives
    return float((ranks[labels].sum() - positives * (positives + 1) / 2)
                 / (positives * negatives))


def train_hidden_obstacles(name: str, layers: int, train, steps: int, seed: int,
                           batch: int = 32) -> torch.nn.Module:
    """
    Return a network whose body's output is the logit of an unknown cell hiding an obstacle.

    ``train``: a lidar data set with true costs; the loss is the binary
    cross-entropy over its unknown cells, each batch under one random symmetry.
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    x = torch.from_numpy(encode_occupancy(train.occupancy))
    unknown = torch.from_numpy(train.occupancy == UNKNOWN)
    hidden = torch.from_numpy(~np.isfinite(train.true_cost)).float()
    net = build_network(name, x.shape[1], x.shape[-1], width=32, layers=layers)
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-3)
    net.train()
    for _ in range(steps):
        pick = torch.from_numpy(rng.choice(x.shape[0], batch, replace=False))
        k = int(rng.integers(N_SYMMETRIES))
        xb, mb, yb = (grid_symmetry(t[pick], k) for t in (x, unknown, hidden))
        logits = net.body(xb)[:, 0]
        loss = F.binary_cross_entropy_with_logits(logits[mb], yb[mb])
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return net.eval()


def hidden_probability(net: torch.nn.Module, dataset) -> np.ndarray:
    """Return each cell's probability [N, H, W] float64 of hiding an obstacle."""
    with torch.no_grad():
        logits = net.body(torch.from_numpy(encode_occupancy(dataset.occupancy)))[:, 0]
    return torch.sigmoid(logits.double()).numpy()


def row(name: str, p: float, metrics: dict) -> str:
    """Return one table row for a cost ``name`` at price ``p``."""
    return (f'| {name} | {p:g} | {metrics["success_rate"]:.3f} | {metrics["cost_ratio"]:.3f} '
            f'| {metrics["rank_correlation"]:.3f} |')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--scenes', type=int, default=800)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--steps', type=int, default=3000)
    parser.add_argument('--networks', default='conv_only,conv_deconv')
    parser.add_argument('--layers', type=int, default=8, help="conv_only's depth")
    parser.add_argument('--prices', default='0,0.5,1,2,4,8,16,64')
    args = parser.parse_args(argv)
    prices = [float(p) for p in args.prices.split(',')]
    train, val = quality_split('lidar', args.scenes, args.seed)
    margins = MarginLoss.of(val, *YARDSTICK_MARGIN)
    unknown = val.occupancy == UNKNOWN
    hidden = unknown & ~np.isfinite(val.true_cost)
    sensor = reference_costs('sensor', val)
    print(f'{train.n_scenes} training, {val.n_scenes} held-out scenes; held-out unknown cells '
          f'{unknown.mean():.3f} of all, hiding an obstacle {hidden.sum() / unknown.sum():.3f}')
    print('| cost | p | success | true-cost ratio | rank corr. |')
    print('|---|---|---|---|---|')
    print(row('true', 0, evaluate(reference_costs('true', val), margins, val, 0.05, True)))
    for p in prices:
        print(row('sensor + p (flat)', p, evaluate(sensor + p * unknown, margins, val, 0.05,
                                                   True)), flush=True)
    for name in args.networks.split(','):
        started = time.perf_counter()
        net = train_hidden_obstacles(name, args.layers, train, args.steps, args.seed)
        q = hidden_probability(net, val)
        qu, yu = q[unknown], hidden[unknown]
        entropy = -np.mean(np.where(yu, np.log(qu), np.log1p(-qu)))
        prior = yu.mean()
        flat = -(prior * np.log(prior) + (1 - prior) * np.log1p(-prior))
        print(f'\n{name}: trained {args.steps} steps in {time.perf_counter() - started:.0f} s; '
              f'held-out cross-entropy {entropy:.3f} (a flat prior: {flat:.3f}), '
              f'ROC AUC {roc_auc(qu, yu):.3f}')
        risk = -np.log1p(-np.clip(q, 0.0, 1.0 - 1e-9))
        for p in prices:
            m = evaluate(sensor + p * np.where(unknown, risk, 0.0), margins, val, 0.05, True)
            print(row(f'sensor + p x risk ({name})', p, m), flush=True)


if __name__ == '__main__':
    main()
