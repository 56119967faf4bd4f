"""path_cost and cell_lengths against brute-force sampling and closed forms."""

from deep_learch_ros.planning import cell_lengths, InvalidCostMapError, path_cost
import numpy as np
import pytest


def sampled_cell_lengths(path, shape, samples_per_unit=4000):
    """Return per-cell lengths by the midpoint rule on a fine sampling of each segment."""
    out = np.zeros(shape)
    for p, q in zip(path[:-1], path[1:]):
        length = np.hypot(*(q - p))
        n = max(int(length * samples_per_unit), 1)
        t = (np.arange(n) + 0.5) / n
        pts = p + t[:, None] * (q - p)
        r = np.floor(pts[:, 1]).astype(int)
        c = np.floor(pts[:, 0]).astype(int)
        inside = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
        np.add.at(out, (r[inside], c[inside]), length / n)
    return out


def random_polyline(rng, h, w, n):
    """Return a random polyline [n, 2] inside the map, in general position."""
    return rng.uniform(0, 1, (n, 2)) * (w, h)


def test_path_cost_matches_fine_sampling():
    rng = np.random.default_rng(0)
    for _ in range(10):
        cost = rng.uniform(0.5, 20, (12, 17))
        path = random_polyline(rng, 12, 17, 6)
        brute = (sampled_cell_lengths(path, cost.shape) * cost).sum()
        assert path_cost(cost, path) == pytest.approx(brute, rel=2e-4)


def test_cell_lengths_match_sampling_and_sum_to_the_length():
    rng = np.random.default_rng(1)
    for _ in range(10):
        path = random_polyline(rng, 9, 14, 5)
        lengths = cell_lengths(path, (9, 14))
        np.testing.assert_allclose(lengths, sampled_cell_lengths(path, (9, 14)), atol=2e-3)
        total = np.hypot(*np.diff(path, axis=0).T).sum()
        assert lengths.sum() == pytest.approx(total, rel=1e-12)


def test_cell_lengths_with_cost_reproduce_path_cost_exactly():
    rng = np.random.default_rng(2)
    cost = rng.uniform(1, 10, (10, 10))
    # Vertices on grid lines, including pieces that run along edges.
    path = np.array([(0, 0), (3, 0), (3, 4), (5.5, 4), (7, 6.25), (7, 9), (10, 10)], float)
    lengths = cell_lengths(path, cost.shape, cost)
    assert (lengths * cost).sum() == pytest.approx(path_cost(cost, path), rel=1e-12)


def test_along_an_edge_costs_the_cheaper_cell():
    cost = np.array([[2.0, 5.0],
                     [7.0, 3.0]])
    # x = 1 from y = 0 to 2: cells (0,0)|(0,1) cost min(2,5)=2, then (1,0)|(1,1) min(7,3)=3.
    assert path_cost(cost, [(1, 0), (1, 2)]) == pytest.approx(5.0)
    # y = 1 from x = 0 to 2: min(2,7) + min(5,3) = 5; the map border y = 0: 2 + 5.
    assert path_cost(cost, [(0, 1), (2, 1)]) == pytest.approx(5.0)
    assert path_cost(cost, [(0, 0), (2, 0)]) == pytest.approx(7.0)
    split = cell_lengths([(1, 0), (1, 2)], cost.shape)
    np.testing.assert_allclose(split, [[0.5, 0.5], [0.5, 0.5]])
    cheaper = cell_lengths([(1, 0), (1, 2)], cost.shape, cost)
    np.testing.assert_allclose(cheaper, [[1, 0], [0, 1]])


def test_diagonal_through_cells_closed_form():
    cost = np.array([[1.0, 4.0], [9.0, 16.0]])
    # (0,0) -> (2,2) crosses cell (0,0) and (1,1), sqrt(2) each.
    assert path_cost(cost, [(0, 0), (2, 2)]) == pytest.approx(np.sqrt(2) * 17)


def test_obstacles_and_leaving_the_map_cost_inf():
    cost = np.ones((3, 3))
    cost[1, 1] = np.inf
    assert path_cost(cost, [(0.5, 1.5), (2.5, 1.5)]) == np.inf
    assert path_cost(cost, [(1, 0), (1, 3)]) == pytest.approx(3.0)   # along the obstacle
    assert path_cost(cost, [(0.5, 0.5), (0.5, 4.0)]) == np.inf
    assert path_cost(cost, [(0.5, 0.5)]) == 0.0


def test_bad_inputs_are_refused():
    with pytest.raises(InvalidCostMapError):
        path_cost(np.array([[1.0, np.nan]]), [(0, 0), (1, 1)])
    with pytest.raises(ValueError, match='NaN or infinite'):
        path_cost(np.ones((2, 2)), [(0, 0), (np.nan, 1)])
    with pytest.raises(ValueError, match=r'\[n, 2\]'):
        cell_lengths(np.zeros((3, 3)), (2, 2))
