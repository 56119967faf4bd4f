"""What planning returns: one plan, a batch of plans, the compiled planner's status codes."""

from dataclasses import dataclass

import numpy as np

from .errors import NoPathError

# Status codes of the compiled planner.
OK = 0
NO_PATH = 1
EXTRACTION_FAILED = 2
BUFFER_FULL = 3


@dataclass(frozen=True)
class Plan:
    """
    One planned path.

    ``path`` [n, 2] (x, y) from start to goal; ``cost`` its exact path cost;
    ``value`` the search's interpolated value at the start.
    """

    path: np.ndarray
    cost: float
    value: float


@dataclass(frozen=True)
class BatchPlan:
    """
    Many planned paths, flat: path b is ``points[offsets[b]:offsets[b + 1]]``.

    ``costs`` [B] exact path costs (``inf`` where there is no path), ``values``
    [B] search values at the starts, ``status`` [B] (``OK`` or ``NO_PATH``).
    """

    points: np.ndarray
    offsets: np.ndarray
    costs: np.ndarray
    values: np.ndarray
    status: np.ndarray

    def __len__(self) -> int:
        return len(self.costs)

    def path(self, b: int) -> np.ndarray:
        """Return path b [n, 2]; raises :class:`NoPathError` if it has none."""
        if self.status[b] != OK:
            raise NoPathError(f'problem {b}: the goal cannot be reached from the start')
        return self.points[self.offsets[b]:self.offsets[b + 1]]


def concatenate_plans(parts) -> BatchPlan:
    """Return the batches ``parts`` (in order) as one :class:`BatchPlan`."""
    parts = list(parts)
    if not parts:
        return BatchPlan(np.empty((0, 2)), np.zeros(1, np.int64), np.empty(0), np.empty(0),
                         np.empty(0, np.int64))
    starts = np.cumsum([0] + [len(p.points) for p in parts[:-1]])
    offsets = np.concatenate([[0]] + [p.offsets[1:] + s for p, s in zip(parts, starts)])
    return BatchPlan(np.concatenate([p.points for p in parts]), offsets.astype(np.int64),
                     np.concatenate([p.costs for p in parts]),
                     np.concatenate([p.values for p in parts]),
                     np.concatenate([p.status for p in parts]))
