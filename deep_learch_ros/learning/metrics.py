"""Held-out metrics: LEARCH loss, true-cost ratio, path distances, success, rank correlation."""

import math

import numba
import numpy as np

from .costmaps import planning_costs
from .functional_gradient import plan_loss_augmented
from ..planning import plan_many
from ..planning.geometry import path_costs
from ..planning.results import OK
from ..worlds.occupancy import OCCUPIED


@numba.njit(cache=True, nogil=True)
def resample(path: np.ndarray, step: float = 0.25) -> np.ndarray:
    """Return points [m, 2] every ``step`` cells along the polyline ``path`` [n, 2]."""
    n = path.shape[0]
    if n == 0:
        raise ValueError('a path has at least one point')
    if n == 1:
        return path.copy()
    along = np.empty(n)         # arc length at each vertex
    along[0] = 0.0
    for i in range(1, n):
        along[i] = along[i - 1] + math.hypot(path[i, 0] - path[i - 1, 0],
                                             path[i, 1] - path[i - 1, 1])
    t = np.linspace(0.0, along[-1], max(int(math.ceil(along[-1] / step)) + 1, 2))
    out = np.empty((t.shape[0], 2))
    out[:, 0] = np.interp(t, along, np.ascontiguousarray(path[:, 0]))
    out[:, 1] = np.interp(t, along, np.ascontiguousarray(path[:, 1]))
    return out


@numba.njit(cache=True, nogil=True)
def path_distances(a: np.ndarray, b: np.ndarray) -> tuple:
    """
    Return (mean, Hausdorff) distance in cells between polylines ``a`` and ``b``.

    The mean is the average of the two directed mean nearest-point distances;
    both on the paths resampled every quarter cell. (Compiled: the evaluation
    measures thousands of path pairs an iteration, and in numpy this took a third
    of its time.)
    """
    pa, pb = resample(a), resample(b)
    ab = np.full(pa.shape[0], np.inf)      # squared, nearest point of b to each of a
    ba = np.full(pb.shape[0], np.inf)
    for i in range(pa.shape[0]):
        for j in range(pb.shape[0]):
            dx = pa[i, 0] - pb[j, 0]
            dy = pa[i, 1] - pb[j, 1]
            d2 = dx * dx + dy * dy
            ab[i] = min(ab[i], d2)
            ba[j] = min(ba[j], d2)
    ab = np.sqrt(ab)
    ba = np.sqrt(ba)
    return 0.5 * (ab.mean() + ba.mean()), max(ab.max(), ba.max())


def average_ranks(x: np.ndarray) -> np.ndarray:
    """Return the ranks [n] (from 0) of the values ``x`` [n], ties given their average rank."""
    order = np.argsort(x, kind='stable')
    r = np.empty(len(x))
    r[order] = np.arange(len(x))
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, r)
    return sums[inverse] / counts[inverse]


def rank_correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Return Spearman's rank correlation of two equal-size arrays (average ranks for ties)."""
    ra, rb = average_ranks(np.ravel(a)), average_ranks(np.ravel(b))
    if ra.std() == 0 or rb.std() == 0:
        return 0.0
    return float(np.corrcoef(ra, rb)[0, 1])


def untied_rank_ceiling(truth: np.ndarray) -> float:
    """
    Return the best rank correlation with ``truth`` [n] of values that never tie.

    A cost that orders the cells as ``truth`` does but breaks its ties (the
    free space far from obstacles, where the true cost is one constant) has
    ranks ``r`` that differ from the truth's average ranks ``t`` only within
    each tied group, where they sum to nought; so ``cov(r, t) = var(t)`` and
    the correlation is ``sqrt(var(t) / var(r))``, ``var(r) = (n^2 - 1) / 12``,
    however the ties are broken. Any other untied order scores at most this.
    """
    truth = np.ravel(truth)
    n = len(truth)
    if n < 2:
        return 0.0
    return float(np.sqrt(average_ranks(truth).var() / ((n * n - 1) / 12.0)))


def untied_rank_ceilings(true_cost: np.ndarray) -> float:
    """
    Return the mean over scenes of :func:`untied_rank_ceiling` on each scene's free cells.

    ``true_cost`` [N, H, W], ``inf`` on obstacles: the same cells
    :func:`evaluate`'s ``rank_correlation`` averages over.
    """
    return float(np.mean([untied_rank_ceiling(t[np.isfinite(t)]) for t in true_cost]))


def demo_lengths(points: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Return the length [D] of each flat-stored polyline."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    return cum[offsets[1:] - 1] - cum[offsets[:-1]]


def learch_losses(costs, margins, dataset, floor, planner=plan_many):
    """
    Return per-demonstration LEARCH losses (eq. 1) and the planning batch.

    ``loss_d = C(demo_d) - min_xi (C(xi) - L_d(xi))`` on the costs [N, H, W]
    of ``dataset``'s scenes (as planned on: lethal cells ``inf``), the min
    found by Field D* on the loss-augmented cost ``max(c - l_d, floor)``
    (:func:`~.functional_gradient.plan_loss_augmented`; ``margins`` the
    demonstrations' :class:`~.functional_gradient.MarginLoss`, ``planner``
    :func:`plan_many` or one with its signature, e.g. a
    :class:`~deep_learch_ros.planning.ray_planner.RayPlanner`).
    """
    batch = plan_loss_augmented(costs, margins, dataset.demo_scene, floor, planner)
    demo_cost = path_costs(costs, dataset.demo_points, dataset.demo_offsets, dataset.demo_scene)
    return demo_cost - batch.costs, batch


def scale_to_truth(costs: np.ndarray, dataset) -> np.ndarray:
    """
    Return ``costs`` [N, H, W] rescaled, scene by scene, to the true cost's mean.

    Each scene's costs are multiplied by one number so that their mean over
    the cells known free there (true cost finite, not shown occupied) equals
    the true cost's mean over the same cells. Planning is blind to a scene's
    cost scale, the LEARCH loss is not (its margin is absolute): the loss of
    the rescaled costs measures the shape of the cost alone.
    """
    out = np.array(costs, dtype=np.float64)
    free = np.isfinite(dataset.true_cost) & (dataset.occupancy != OCCUPIED) & np.isfinite(out)
    for s in range(len(out)):
        f = free[s]
        if f.any():
            out[s] *= dataset.true_cost[s][f].mean() / out[s][f].mean()
    return out


def evaluate(costs: np.ndarray, margins: np.ndarray, dataset, floor: float,
             lethal_occupied: bool = True, planner=plan_many) -> dict:
    """
    Return held-out metrics of learned costs [N, H, W] on ``dataset`` (its scenes).

    Plans are made on the costs with the occupied cells lethal
    (``lethal_occupied``, the default; else on the costs as learned).
    ``val_loss``: the LEARCH loss per demonstration and unit demonstrated path
    length, averaged; ``val_loss_scaled`` the same for the costs rescaled by
    :func:`scale_to_truth` (scale-free; NaN without true costs). Then,
    planning on the cost without loss augmentation: ``cost_ratio`` (true cost
    of the plan over the demonstration's, mean over successes),
    ``mean_distance`` and ``hausdorff`` (cells), ``success_rate`` (a path
    that breaks no true wall), and ``rank_correlation`` of learned and true
    cost over the truly free cells, mean over scenes. ``planner_calls`` counts
    the plans made.
    """
    nan = float('nan')
    if dataset.n_demos == 0:
        return {'val_loss': nan, 'val_loss_scaled': nan, 'cost_ratio': nan,
                'success_rate': nan, 'mean_distance': nan, 'hausdorff': nan,
                'rank_correlation': nan, 'planner_calls': 0}
    plannable = planning_costs(costs, dataset.occupancy, lethal_occupied)
    losses, _ = learch_losses(plannable, margins, dataset, floor, planner)
    lengths = demo_lengths(dataset.demo_points, dataset.demo_offsets)
    if not dataset.has_true_cost:
        return {'val_loss': float(np.mean(losses / lengths)), 'val_loss_scaled': nan,
                'cost_ratio': nan, 'success_rate': nan, 'mean_distance': nan,
                'hausdorff': nan, 'rank_correlation': nan, 'planner_calls': dataset.n_demos}
    scaled, _ = learch_losses(scale_to_truth(plannable, dataset), margins, dataset, floor,
                              planner)
    starts = dataset.demo_points[dataset.demo_offsets[:-1]]
    goals = dataset.demo_points[dataset.demo_offsets[1:] - 1]
    plans = planner(plannable, starts, goals, map_index=dataset.demo_scene)
    true = path_costs(dataset.true_cost, plans.points, plans.offsets, dataset.demo_scene)
    ratios, means, hausdorffs, successes = [], [], [], []
    for d in range(dataset.n_demos):
        if plans.status[d] != OK:
            successes.append(False)
            continue
        ok = np.isfinite(true[d])
        successes.append(ok)
        if ok:
            ratios.append(true[d] / dataset.demo_cost[d])
        mean, hausdorff = path_distances(plans.path(d), dataset.demo(d))
        means.append(mean)
        hausdorffs.append(hausdorff)
    correlations = []
    for s in range(dataset.n_scenes):
        free = np.isfinite(dataset.true_cost[s])
        correlations.append(rank_correlation(costs[s][free], dataset.true_cost[s][free]))
    return {'val_loss': float(np.mean(losses / lengths)),
            'val_loss_scaled': float(np.mean(scaled / lengths)),
            'cost_ratio': float(np.mean(ratios)) if ratios else float('inf'),
            'success_rate': float(np.mean(successes)),
            'mean_distance': float(np.mean(means)) if means else nan,
            'hausdorff': float(np.mean(hausdorffs)) if hausdorffs else nan,
            'rank_correlation': float(np.mean(correlations)),
            'planner_calls': 3 * dataset.n_demos}
