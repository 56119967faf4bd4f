"""ComputeCost against brute force, and every search value against the paper's rule."""

import math

from deep_learch_ros.planning import value_function
from deep_learch_ros.planning.geometry import pad_cost, segment_cost
from deep_learch_ros.planning.interpolation import CELL_B, CELL_C, compute_cost, S1, S2
from deep_learch_ros.planning.search import SEED_RADIUS
from grid_checks import closed_corners, touching_free_cells
import numpy as np
import pytest


def test_compute_cost_is_the_best_of_four_moves_by_brute_force():
    """The closed forms equal a fine grid search over every move of the pair."""
    rng = np.random.default_rng(11)
    t = np.linspace(0.0, 1.0, 20001)
    kinds = set()
    for _ in range(3000):
        c, b = rng.uniform(0.1, 10.0, 2)
        g1, g2 = rng.uniform(0.0, 20.0, 2)
        if rng.random() < 0.1:
            b = np.inf
        value, kind, t_best = compute_cost(g1, g2, c, b)
        # Along the edge s-s1 to s1; diagonal to s2; straight to the point of s1-s2 at
        # t (its value linear from g1 to g2); along s-s1 for t, then straight to s2.
        moves = [min(c, b) + g1, math.sqrt(2.0) * c + g2,
                 np.min(c * np.sqrt(1.0 + t * t) + g1 + t * (g2 - g1))]
        if np.isfinite(b):
            moves.append(np.min(b * t + c * np.sqrt((1.0 - t) ** 2 + 1.0) + g2))
        assert value == pytest.approx(min(moves), abs=1e-7)
        # The move it names costs what it says.
        if kind == 3:
            assert c * math.hypot(1.0, t_best) + g1 + t_best * (g2 - g1) == pytest.approx(value)
        elif kind == 4:
            assert b * t_best + c * math.hypot(1.0 - t_best, 1.0) + g2 == pytest.approx(value)
        kinds.add(kind)
    assert kinds == {1, 2, 3, 4}


def field_dstar_fixed_point(cost, goal, values):
    """
    Each node's value recomputed from its neighbours' by the paper's rule, in Python.

    Dijkstra's order closes a node after every neighbour of lower value, so its value
    is the least of the goal's segment (within the seeded window) and, over its 8
    pairs, :func:`compute_cost` (tested above by brute force) with each neighbour's
    value where it is lower than the node's, else ``inf``. ``values``: the search's,
    padded with ``inf`` to [H + 3, W + 3]; returns the node values this rule gives,
    [H + 1, W + 1] (``inf`` at the closed corners).
    """
    h, w = cost.shape
    padded = pad_cost(cost)
    pinched = closed_corners(cost)
    gx, gy = goal
    out = np.full((h + 1, w + 1), np.inf)
    for i in range(h + 1):
        for j in range(w + 1):
            if pinched[i, j]:
                continue
            own = values[i + 1, j + 1]
            best = np.inf
            if abs(j - gx) <= SEED_RADIUS and abs(i - gy) <= SEED_RADIUS:
                best = segment_cost(padded, float(j), float(i), gx, gy)
            for k in range(8):
                g1 = values[i + S1[k, 0] + 1, j + S1[k, 1] + 1]
                g2 = values[i + S2[k, 0] + 1, j + S2[k, 1] + 1]
                c = padded[i + CELL_C[k, 0] + 1, j + CELL_C[k, 1] + 1]
                b = padded[i + CELL_B[k, 0] + 1, j + CELL_B[k, 1] + 1]
                v, _, _ = compute_cost(g1 if g1 < own else np.inf, g2 if g2 < own else np.inf,
                                       c, b)
                best = min(best, v)
            out[i, j] = best
    return out


def test_every_value_is_the_papers_rule_over_lower_neighbours():
    """
    The search's values against :func:`field_dstar_fixed_point`, exactly.

    The search evaluates at each node's closing only the candidates it makes new;
    this recomputes every pair whole. Random maps with obstacles and diagonal walls,
    costs from 1.2:1 to 200:1 and integer ones (ties), goals on nodes and off them.
    """
    rng = np.random.default_rng(17)
    reached = 0
    for trial in range(24):
        h, w = (int(v) for v in rng.integers(4, 22, 2))
        if trial % 3 == 2:
            cost = rng.integers(1, 4, (h, w)).astype(float)
        else:
            cost = rng.uniform(1.0, float(rng.choice([1.2, 10.0, 200.0])), (h, w))
        cost[rng.random((h, w)) < rng.choice([0.0, 0.15, 0.3])] = np.inf
        if trial % 4 == 1:
            n = min(h, w)
            cost[np.arange(n), n - 1 - np.arange(n)] = np.inf
        goal = rng.uniform(0, [w, h])
        if trial % 2:
            goal = np.floor(goal)
        if not touching_free_cells(cost, *goal) or (goal == np.round(goal)).all() \
                and closed_corners(cost)[int(goal[1]), int(goal[0])]:
            continue
        values = value_function(cost, goal)
        expected = field_dstar_fixed_point(cost, goal, np.pad(values, 1, constant_values=np.inf))
        np.testing.assert_array_equal(values, expected)
        reached += int(np.isfinite(expected).sum())
    assert reached > 2000
