"""
LEARCH's margin loss and functional-gradient regression targets (eqs. 2 to 4).

The functional gradient of the LEARCH loss with respect to the cost of cell
x is ``len_demo(x) - len_plan(x)``: the length of the demonstrations minus
that of the loss-augmented plans inside x (the exact gradient of the path
integrals). A step of size ``eta`` gives the regression target
``c(x) + eta * (len_plan(x) - len_demo(x))``: up where the planner went, down
where the expert went, summed over a scene's paths (a cell on both gets the
difference). The data set D of eq. 5 is every cell some path touched.

Plans made with the occupied cells lethal never enter one, so that gradient never
prices a known obstacle; :func:`occupied_targets` adds the cells that need it.

The loss-augmented plans (:func:`plan_loss_augmented`) are made on one map per
demonstration, ``max(c - l_d, floor)``: D maps where the scenes have N (20 times
as many on the synthetic data sets). Planned locally, the margin maps l_d are made once and
kept (:class:`MarginLoss`); planned on Ray, the tasks get the N cost maps and the
paths, and make the maps of their own demonstrations, so that nothing of size
D x H x W is made in the driver or sent.
"""

import numba
import numpy as np

from ..planning import cell_lengths, plan_many
from ..planning.field_dstar import plan_validated, validate_problems
from ..planning.geometry import signed_cell_lengths
from ..planning.ray_planner import RayPlanner
from ..planning.results import BatchPlan, concatenate_plans
from ..worlds.occupancy import OCCUPIED

#: Demonstrations whose augmented maps a Ray task holds at once (8 MB at 64x64).
TASK_MAPS = 256


@numba.njit(cache=True, nogil=True)
def squared_distances(feature: np.ndarray) -> np.ndarray:
    """
    Return the squared Euclidean distance [H, W] int64 of each cell to the nearest True cell.

    ``feature`` bool [H, W], at least one True (else every distance is (H + W)^2).
    Exact, in two passes (Felzenszwalb and Huttenlocher's distance transform):
    down each column, the distance g to the nearest feature in that column (two
    sweeps); then along each row, ``min over x' of (x - x')^2 + g(x')^2``, the lower
    envelope of one parabola per column that has a feature, found left to right.
    ``sqrt`` of it is scipy's ``distance_transform_edt(~feature)``, bit for bit, at
    a third of its time.
    """
    h, w = feature.shape
    g = np.empty((h, w), np.int64)          # -1: no feature in the column
    last = np.full(w, -1, np.int64)         # the nearest feature row so far, each column
    for y in range(h):                      # the columns swept a row at a time: in memory order
        for x in range(w):
            if feature[y, x]:
                last[x] = y
            g[y, x] = y - last[x] if last[x] >= 0 else -1
    last[:] = -1
    for y in range(h - 1, -1, -1):
        for x in range(w):
            if feature[y, x]:
                last[x] = y
            if last[x] >= 0 and (g[y, x] < 0 or last[x] - y < g[y, x]):
                g[y, x] = last[x] - y
    out = np.full((h, w), (h + w) ** 2, np.int64)
    apex = np.empty(w, np.int64)            # the envelope's parabolas, left to right
    lift = np.empty(w, np.int64)            # each one's g^2 + apex^2
    start = np.empty(w, np.float64)         # where each begins to be the lowest
    for y in range(h):
        k = -1
        for q in range(w):
            if g[y, q] < 0:
                continue
            height = g[y, q] ** 2 + q * q
            cross = -np.inf
            while k >= 0:               # drop the parabolas q lies below from their start on
                cross = (height - lift[k]) / (2.0 * (q - apex[k]))
                if cross > start[k]:
                    break
                cross = -np.inf
                k -= 1
            k += 1
            apex[k] = q
            lift[k] = height
            start[k] = cross            # where q crosses the one before it (none: -inf)
        j = 0
        for x in range(w if k >= 0 else 0):
            while j < k and start[j + 1] < x:
                j += 1
            out[y, x] = (x - apex[j]) ** 2 + lift[j] - apex[j] * apex[j]
    return out


def margin_values(squared: np.ndarray, scale: float, sigma: float) -> np.ndarray:
    """
    Return the margin loss (float32, ``squared``'s shape) at squared distances ``squared``.

    ``l = scale * (1 - exp(-d^2 / (2 sigma^2)))``, ``d = sqrt(squared)`` in cells.
    """
    d = np.sqrt(np.asarray(squared).astype(np.float64))
    return (scale * (1.0 - np.exp(-d ** 2 / (2.0 * sigma ** 2)))).astype(np.float32)


def margin_table(shape, scale: float, sigma: float) -> np.ndarray:
    """
    Return :func:`margin_values` [(H + W)^2 + 1] of every squared distance a map can hold.

    Up to :func:`squared_distances`' ``(H + W)^2`` where a map has no feature. Each
    entry is the same ufuncs on the same float64 value as on a map, so looking a
    map's distances up in it gives its margins bit for bit, one gather against six
    passes a map.
    """
    h, w = shape
    return margin_values(np.arange((h + w) ** 2 + 1), scale, sigma)


def margin_map(path: np.ndarray, shape, scale: float, sigma: float,
               table: np.ndarray = None) -> np.ndarray:
    """
    Return the margin loss l [H, W] of one demonstration (float32).

    ``l(x) = scale * (1 - exp(-d(x)^2 / (2 sigma^2)))``, ``d`` the distance in
    cells from x to the nearest cell the demonstration passes through.
    ``table``: :func:`margin_table` of ``shape``, ``scale`` and ``sigma``, to look
    the loss up (the same values) instead of evaluating it.
    """
    squared = squared_distances(cell_lengths(path, shape) > 0)
    return margin_values(squared, scale, sigma) if table is None else table[squared]


class MarginLoss:
    """
    The margin losses of D demonstrations on maps of one shape (:func:`margin_map`).

    ``points`` [P, 2] and ``offsets`` [D + 1]: the paths, demonstration d being
    ``points[offsets[d]:offsets[d + 1]]``; ``shape`` (H, W). :attr:`maps` [D, H, W]
    float32 are made on first use and kept; with ``cache`` (a dict) and ``keys``
    (one hashable a demonstration), each map is looked up there first and stored
    there once made. Maps are made from :attr:`table`, itself made once (and handed
    to the chunks made after it).
    """

    def __init__(self, points: np.ndarray, offsets: np.ndarray, shape, scale: float,
                 sigma: float, keys=None, cache=None):
        self.points = np.asarray(points, dtype=np.float64)
        self.offsets = np.asarray(offsets, dtype=np.int64)
        self.shape = tuple(shape)
        self.scale, self.sigma = float(scale), float(sigma)
        self.keys, self.cache = keys, cache
        self._maps = None
        self._table = None

    @classmethod
    def of(cls, dataset, scale: float, sigma: float, keys=None, cache=None) -> 'MarginLoss':
        """Return the margin loss of every demonstration of ``dataset``."""
        return cls(dataset.demo_points, dataset.demo_offsets, dataset.occupancy.shape[1:],
                   scale, sigma, keys, cache)

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def ends(self) -> tuple:
        """Return (starts [D, 2], goals [D, 2]): each demonstration's first and last points."""
        return self.points[self.offsets[:-1]], self.points[self.offsets[1:] - 1]

    def path(self, d: int) -> np.ndarray:
        """Return demonstration ``d``'s points [n, 2]."""
        return self.points[self.offsets[d]:self.offsets[d + 1]]

    def chunk(self, lo: int, hi: int) -> 'MarginLoss':
        """Return the margins of demonstrations ``lo`` to ``hi`` (no cache; the table if made)."""
        offsets = self.offsets[lo:hi + 1]
        part = MarginLoss(self.points[offsets[0]:offsets[-1]], offsets - offsets[0],
                          self.shape, self.scale, self.sigma)
        part._table = self._table
        return part

    @property
    def table(self) -> np.ndarray:
        """Return :func:`margin_table` of this shape, scale and sigma (made on first use)."""
        if self._table is None:
            self._table = margin_table(self.shape, self.scale, self.sigma)
        return self._table

    @property
    def maps(self) -> np.ndarray:
        """Return the margin maps [D, H, W] float32 (made on first use, then kept)."""
        if self._maps is None:
            maps = np.empty((len(self), *self.shape), dtype=np.float32)
            for d in range(len(self)):
                key = None if self.cache is None else self.keys[d]
                margin = None if key is None else self.cache.get(key)
                if margin is None:
                    margin = margin_map(self.path(d), self.shape, self.scale, self.sigma,
                                        self.table)
                    if key is not None:
                        self.cache[key] = margin
                maps[d] = margin
            self._maps = maps
        return self._maps


def augmented_costs(costs: np.ndarray, margins: np.ndarray, demo_scene: np.ndarray,
                    floor: float) -> np.ndarray:
    """
    Return loss-augmented costs [D, H, W]: ``max(c[scene] - l_d, floor)`` per demonstration.

    ``costs`` [N, H, W], ``margins`` [D, H, W], ``demo_scene`` [D] each
    demonstration's scene. In numpy's dtype (float64 for float64 costs), made in
    one pass: numpy's gather, difference and maximum made three D x H x W arrays.
    """
    costs = np.asarray(costs)
    margins = np.asarray(margins)
    demo_scene = np.asarray(demo_scene, dtype=np.int64)
    # The kernel reads unchecked: numpy's IndexError and broadcasting errors, here.
    if costs.ndim != 3 or margins.ndim != 3 or costs.shape[1:] != margins.shape[1:] \
            or demo_scene.shape != margins.shape[:1]:
        raise ValueError(f'costs {costs.shape}, margins {margins.shape} and demo_scene '
                         f'{demo_scene.shape} must be [N, H, W], [D, H, W] and [D]')
    if len(demo_scene) and (demo_scene.min() < 0 or demo_scene.max() >= len(costs)):
        raise IndexError(f'demo_scene must lie in [0, {len(costs)})')
    out = np.empty(margins.shape, dtype=np.result_type(costs.dtype, margins.dtype))
    _augment_into(costs, margins, demo_scene, float(floor), out)
    return out


@numba.njit(cache=True, nogil=True)
def _augment_into(costs, margins, demo_scene, floor, out):
    """Write ``max(costs[demo_scene[d]] - margins[d], floor)`` into ``out[d]``, each d."""
    for d in range(margins.shape[0]):
        cost = costs[demo_scene[d]]
        margin = margins[d]
        target = out[d]
        for i in range(margin.shape[0]):
            for j in range(margin.shape[1]):
                target[i, j] = max(cost[i, j] - margin[i, j], floor)


def plan_loss_augmented(costs: np.ndarray, margins: MarginLoss, demo_scene: np.ndarray,
                        floor: float, planner=plan_many) -> BatchPlan:
    """
    Return the loss-augmented plans of eq. 2, one a demonstration.

    Plan d goes from demonstration d's first point to its last on
    :func:`augmented_costs`, ``max(costs[demo_scene[d]] - l_d, floor)``.
    ``costs`` [N, H, W] the scenes' costs as planned on (lethal cells ``inf``);
    ``margins`` the demonstrations' :class:`MarginLoss`; ``planner``
    :func:`plan_many` or one of its signature. On a
    :class:`~deep_learch_ros.planning.ray_planner.RayPlanner` the tasks make
    the augmented maps of their own demonstrations from their scenes' cost maps
    and the paths: the same plans, bit for bit. Raises ValueError unless ``floor`` > 0, and
    what :func:`plan_many` raises for bad maps or end points.
    """
    if not floor > 0:           # the augmented maps must stay valid cost maps
        raise ValueError(f'the loss-augmented floor must be positive, got {floor}')
    starts, goals = margins.ends()
    if not isinstance(planner, RayPlanner) or not len(margins):
        return planner(augmented_costs(costs, margins.maps, demo_scene, floor), starts, goals)
    # Checked here against the scenes' maps: augmenting keeps each cell finite or not
    # and positive (floor > 0), so the errors are plan_many's on the augmented maps.
    costs, starts, goals, demo_scene = validate_problems(costs, starts, goals, demo_scene)
    size = planner.chunk_size(len(margins), costs.shape[1] * costs.shape[2])
    chunks = [(demo_scene[lo:lo + size], margins.chunk(lo, lo + size),
               starts[lo:lo + size], goals[lo:lo + size], floor)
              for lo in range(0, len(margins), size)]
    return concatenate_plans(planner.map_chunks(_plan_augmented_chunk, costs, chunks))


def _plan_augmented_chunk(costs: np.ndarray, demo_scene: np.ndarray, margins: MarginLoss,
                          starts: np.ndarray, goals: np.ndarray, floor: float) -> BatchPlan:
    """Plan checked loss-augmented problems, their maps made :data:`TASK_MAPS` at a time."""
    parts = []
    margins.table               # made once here, handed to every slice below
    for lo in range(0, len(margins), TASK_MAPS):
        hi = min(lo + TASK_MAPS, len(margins))
        aug = augmented_costs(costs, margins.chunk(lo, hi).maps, demo_scene[lo:hi], floor)
        parts.append(plan_validated(aug, starts[lo:hi], goals[lo:hi], np.arange(hi - lo)))
    return concatenate_plans(parts)


def regression_targets(costs: np.ndarray, demo_points, demo_offsets, plan_points,
                       plan_offsets, demo_scene: np.ndarray, eta: float, floor: float,
                       exponentiated: bool = False):
    """
    Return (targets float32 [N, H, W], mask bool [N, H, W]) for the projection.

    ``costs`` [N, H, W] the current costs of the N scenes; demonstration d and
    its loss-augmented plan d lie on scene ``demo_scene[d]``. Targets are
    ``c + eta * (len_plan - len_demo)``, clamped at ``floor`` so they stay
    positive; with ``exponentiated``, log-cost targets
    ``log c + eta * (len_plan - len_demo)`` (the exponentiated functional
    gradient: a multiplicative step on c), clamped at ``log(floor)``.
    ``mask`` marks the cells of D.
    """
    n_demo = len(demo_offsets) - 1
    points = np.concatenate([plan_points, demo_points])
    offsets = np.concatenate([plan_offsets[:-1], plan_offsets[-1] + demo_offsets])
    sign = np.concatenate([np.ones(n_demo), -np.ones(n_demo)])
    scenes = np.concatenate([demo_scene, demo_scene])
    lengths, touched = signed_cell_lengths(costs, points, offsets, scenes, sign)
    if exponentiated:
        targets = np.maximum(np.log(costs) + eta * lengths, np.log(floor))
    else:
        targets = np.maximum(costs + eta * lengths, floor)
    # Lethal (inf) cells are never touched by a path; give them a finite 0.
    return np.where(touched, targets, 0.0).astype(np.float32), touched


def occupied_targets(costs: np.ndarray, occupancy: np.ndarray, above: float,
                     exponentiated: bool = False):
    """
    Return (targets float32 [N, H, W], mask bool [N, H, W]) raising known obstacles.

    ``costs`` [N, H, W] the network's costs as learned (nothing lethal),
    ``occupancy`` [N, H, W] the scenes' grids. An occupied cell whose cost is below
    ``above`` times the largest cost of its scene's cells that are not occupied (free
    or unknown) gets that as its target (its log with ``exponentiated``); every other
    cell has none. A one-sided pull: once the obstacles cost more than the scene's
    free space, nothing of it reaches the regression.
    """
    occupied = np.asarray(occupancy) == OCCUPIED
    costs = np.asarray(costs, dtype=np.float64)
    top = np.where(occupied, -np.inf, costs).max(axis=(1, 2), keepdims=True)
    # A scene with no cell but obstacles has nothing to be above.
    need = above * np.where(np.isfinite(top), top, 0.0)
    mask = occupied & (costs < need)
    target = np.log(np.maximum(need, np.finfo(np.float64).tiny)) if exponentiated else need
    return np.where(mask, target, 0.0).astype(np.float32), mask
