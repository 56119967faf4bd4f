"""The scipy baseline's graph against the 8-connected corner graph built by hand."""

from deep_learch_ros.planning.grid_graph import corner_graph
from grid_checks import closed_corners
import numpy as np
from planning_cases import random_map
import pytest


def test_the_baseline_graph_is_the_hand_built_8_connected_corner_graph():
    # Each edge from the rule itself, corner by corner in Python loops: an axis edge
    # costs the cheaper cell beside it, a diagonal sqrt(2) times the cell it crosses;
    # no edge through an obstacle or at a corner pinched between two diagonal obstacles.
    rng = np.random.default_rng(11)
    for _ in range(25):
        h, w = rng.integers(1, 9, 2)
        cost = random_map(rng, h, w, obstacle_fraction=0.3)
        pinch = closed_corners(cost)

        def cell(i, j):
            return cost[i, j] if 0 <= i < h and 0 <= j < w else np.inf
        expected = {}
        for i in range(h + 1):
            for j in range(w + 1):
                for di in (-1, 0, 1):
                    for dj in (-1, 0, 1):
                        a, b = i + di, j + dj
                        if (di, dj) == (0, 0) or not (0 <= a <= h and 0 <= b <= w):
                            continue
                        if pinch[i, j] or pinch[a, b]:
                            continue
                        if di and dj:
                            weight = np.sqrt(2.0) * cell(min(i, a), min(j, b))
                        elif di:
                            weight = min(cell(min(i, a), j - 1), cell(min(i, a), j))
                        else:
                            weight = min(cell(i - 1, min(j, b)), cell(i, min(j, b)))
                        if np.isfinite(weight):
                            expected[(i * (w + 1) + j, a * (w + 1) + b)] = weight
        graph = corner_graph(cost).tocoo()
        got = {(int(r), int(c)): v for r, c, v in zip(graph.row, graph.col, graph.data)}
        assert got.keys() == expected.keys()
        assert all(got[k] == pytest.approx(v, rel=1e-12) for k, v in expected.items())
