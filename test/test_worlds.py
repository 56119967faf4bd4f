"""The three synthetic data sets: determinism, demonstrations, lidar, moving object, files."""

import math
import subprocess

from deep_learch_ros.install_paths import program
from deep_learch_ros.planning import path_cost, plan
from deep_learch_ros.worlds import (DatasetError, DemoParams, FREE, generate_dataset, HEADING,
                                    load_dataset, make_scene, OCCUPIED, save_dataset,
                                    SceneParams, split_scenes, UNKNOWN)
from deep_learch_ros.worlds.lidar import beam_angles
import numpy as np
import pytest

BIN = program('deep-learch')


@pytest.fixture(scope='module')
def datasets():
    return {kind: generate_dataset(kind, 12, seed=5, demo_params=DemoParams(per_scene=8))
            for kind in ('fully_observable', 'lidar', 'moving_object')}


def test_same_seed_same_bytes_different_seed_different_scenes(tmp_path):
    for kind in ('fully_observable', 'lidar', 'moving_object'):
        a, b = tmp_path / f'{kind}_a.npz', tmp_path / f'{kind}_b.npz'
        save_dataset(generate_dataset(kind, 6, seed=3, demo_params=DemoParams(per_scene=4)), a)
        save_dataset(generate_dataset(kind, 6, seed=3, demo_params=DemoParams(per_scene=4)), b)
        assert a.read_bytes() == b.read_bytes()
        other = generate_dataset(kind, 6, seed=4, demo_params=DemoParams(per_scene=4))
        same = load_dataset(a)
        assert not np.array_equal(other.true_cost, same.true_cost)
        assert not any(np.array_equal(other.occupancy[k], same.occupancy[k]) for k in range(6))


def _segment_samples(path, n=40):
    for p, q in zip(path[:-1], path[1:]):
        for t in (np.arange(n) + 0.5) / n:
            yield p + t * (q - p)


@pytest.mark.parametrize('kind', ['fully_observable', 'lidar', 'moving_object'])
def test_demonstrations_are_valid_expert_paths(datasets, kind):
    ds = datasets[kind]
    size = ds.occupancy.shape[1]
    min_distance = ds.params['demos']['min_distance'] * size
    assert ds.n_demos == 12 * 8 - ds.params['missing_demos']
    for d in range(ds.n_demos):
        path = ds.demo(d)
        cost = ds.true_cost[ds.demo_scene[d]].astype(float)
        start, goal = path[0], path[-1]
        for point in (start, goal):
            assert np.isfinite(cost[int(point[1]), int(point[0])])
        assert math.dist(start, goal) >= min_distance
        length = np.hypot(*np.diff(path, axis=0).T).sum()
        assert length >= min_distance
        for x, y in _segment_samples(path):
            if abs(x - round(x)) > 1e-7 and abs(y - round(y)) > 1e-7:
                assert np.isfinite(cost[int(y), int(x)]), 'demonstration enters an obstacle'
        assert ds.demo_cost[d] == path_cost(cost, path)
        # It is the expert's (Field D*'s) path between its ends on the true cost.
        assert plan(cost, start, goal).cost == pytest.approx(ds.demo_cost[d], rel=1e-9)


def test_true_cost_comes_from_geometry_not_occupancy(datasets):
    ds = datasets['fully_observable']
    params = SceneParams()
    for k in range(ds.n_scenes):
        occ, cost = ds.occupancy[k], ds.true_cost[k].astype(float)
        assert np.isinf(cost[occ == OCCUPIED]).all()
        free = occ == FREE
        assert (cost[free] >= params.cost.base).all()
        # Brute-force distance from each free cell centre to the nearest obstacle square.
        ys, xs = np.nonzero(occ == OCCUPIED)
        fy, fx = np.nonzero(free)
        dx = np.maximum(np.abs(fx[:, None] + 0.5 - (xs[None] + 0.5)) - 0.5, 0)
        dy = np.maximum(np.abs(fy[:, None] + 0.5 - (ys[None] + 0.5)) - 0.5, 0)
        dist = np.hypot(dx, dy).min(axis=1)
        far = dist > params.cost.influence * 32 + 1
        np.testing.assert_allclose(cost[fy[far], fx[far]], params.cost.base)
        near = ~far
        if near.sum() > 10:
            rank = np.corrcoef(np.argsort(np.argsort(dist[near])),
                               np.argsort(np.argsort(cost[fy[near], fx[near]])))[0, 1]
            assert rank < -0.9
        # Occupancy alone cannot tell these free cells apart; the true cost does.
        assert np.ptp(cost[free]) > 1.0


def test_lidar_sees_only_along_its_rays(datasets):
    ds = datasets['lidar']
    params = SceneParams()
    full = generate_dataset('fully_observable', 12, seed=5, demo_params=DemoParams(per_scene=8))
    for k in range(ds.n_scenes):
        obstacles = full.occupancy[k] == OCCUPIED       # same seed: the same scene, all of it
        seen = ds.occupancy[k]
        assert set(np.unique(seen)) <= {UNKNOWN, FREE, OCCUPIED}
        assert obstacles[seen == OCCUPIED].all(), 'a cell seen occupied is free in the scene'
        assert not obstacles[seen == FREE].any()
        x, y, yaw = ds.scene_meta[k]
        h, w = seen.shape
        max_range = params.lidar_range * h
        # March every beam in small steps, independently of the ray caster; stop
        # near the first obstacle (within 0.02 cells, so grazing a corner counts).
        for angle in beam_angles(yaw, params.lidar_beams, params.lidar_fov):
            ca, sa = math.cos(angle), math.sin(angle)
            for t in np.arange(0.0, max_range, 0.01):
                px, py = x + t * ca, y + t * sa
                if not (0.02 <= px < w - 0.02 and 0.02 <= py < h - 0.02):
                    break
                near = {(int(py + oy), int(px + ox)) for ox in (-0.02, 0.02)
                        for oy in (-0.02, 0.02)}
                if any(obstacles[c] for c in near):
                    break
                if len(near) == 1:
                    assert seen[int(py), int(px)] == FREE, 'unknown cell before the first hit'
        assert (seen != UNKNOWN).sum() > 0


def test_moving_object_costs_more_ahead_than_behind(datasets):
    ds = datasets['moving_object']
    for k in range(ds.n_scenes):
        cx, cy, heading = ds.scene_meta[k]
        cost = ds.true_cost[k].astype(float)
        occ = ds.occupancy[k]
        assert (occ == HEADING).sum() >= 2
        rows, cols = np.mgrid[0:32, 0:32] + 0.5
        vx, vy = cols - cx, rows - cy
        dist = np.hypot(vx, vy)
        angle = np.arctan2(vy, vx) - heading
        ahead = np.cos(angle) > math.cos(math.radians(30))
        behind = np.cos(angle) < -math.cos(math.radians(30))
        ring = (dist > 3) & (dist < 12) & np.isfinite(cost)
        if (ring & ahead).sum() < 5 or (ring & behind).sum() < 5:
            continue
        assert cost[ring & ahead].mean() > cost[ring & behind].mean()


def test_heading_pixels_start_at_the_object_edge():
    rng = np.random.default_rng(0)
    scene = make_scene('moving_object', rng, SceneParams(static_circles=(0, 0)))
    cx, cy, heading = scene.meta
    ys, xs = np.nonzero(scene.occupancy == HEADING)
    assert len(xs) >= 1
    along = (xs + 0.5 - cx) * math.cos(heading) + (ys + 0.5 - cy) * math.sin(heading)
    assert (along > 0).all()


def test_split_is_by_scene_and_seeded(datasets):
    ds = datasets['fully_observable']
    train, val = split_scenes(ds.n_scenes, 0.25, seed=1)
    assert sorted(np.concatenate([train, val])) == list(range(ds.n_scenes))
    assert len(val) == 3
    again = split_scenes(ds.n_scenes, 0.25, seed=1)
    assert np.array_equal(train, again[0]) and np.array_equal(val, again[1])
    part = ds.subset(val)
    assert part.n_demos == sum(len(ds.demos_of(s)) for s in val)
    for d in range(part.n_demos):
        original = ds.scene_ids[val[part.demo_scene[d]]]
        assert part.scene_ids[part.demo_scene[d]] == original
        assert ds.demo_cost[np.flatnonzero(ds.demo_cost == part.demo_cost[d])[0]] \
            == part.demo_cost[d]
    with pytest.raises(ValueError):
        split_scenes(10, 1.0, seed=0)


def _rewrite(src, dst, **changes):
    with np.load(src, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays.update(changes)
    np.savez(dst, **arrays)


@pytest.fixture(scope='module')
def good_file(tmp_path_factory, datasets):
    path = tmp_path_factory.mktemp('data') / 'good.npz'
    save_dataset(datasets['fully_observable'], path)
    return path


@pytest.mark.parametrize('corruption, message', [
    ('truncated', 'truncated'),
    ('dtype', 'dtype'),
    ('offsets', 'demo_offsets out of range'),
    ('counts', 'mismatched demonstration counts'),
    ('scene_index', 'demo_scene out of range'),
    ('missing', 'missing'),
    ('pickle', 'pickled'),
    ('occupancy_values', 'occupancy has values'),
    ('nan_cost', 'NaN'),
    ('shape', 'true_cost has shape'),
])
def test_corrupt_files_are_refused_with_a_message(good_file, tmp_path, corruption, message):
    bad = tmp_path / 'bad.npz'
    ds = load_dataset(good_file)
    if corruption == 'truncated':
        data = good_file.read_bytes()
        bad.write_bytes(data[:len(data) // 2])
    elif corruption == 'dtype':
        _rewrite(good_file, bad, true_cost=ds.true_cost.astype(np.float64))
    elif corruption == 'offsets':
        offsets = ds.demo_offsets.copy()
        offsets[-1] += 7
        _rewrite(good_file, bad, demo_offsets=offsets)
    elif corruption == 'counts':
        _rewrite(good_file, bad, demo_cost=ds.demo_cost[:-1])
    elif corruption == 'scene_index':
        scenes = ds.demo_scene.copy()
        scenes[0] = ds.n_scenes
        _rewrite(good_file, bad, demo_scene=scenes)
    elif corruption == 'missing':
        with np.load(good_file) as npz:
            np.savez(bad, **{k: npz[k] for k in npz.files if k != 'demo_points'})
    elif corruption == 'pickle':
        _rewrite(good_file, bad, params=np.array([{'kind': 'lidar'}], dtype=object))
    elif corruption == 'occupancy_values':
        occ = ds.occupancy.copy()
        occ[0, 0, 0] = 7
        _rewrite(good_file, bad, occupancy=occ)
    elif corruption == 'nan_cost':
        cost = ds.true_cost.copy()
        cost[0, 0, 0] = np.nan
        _rewrite(good_file, bad, true_cost=cost)
    elif corruption == 'shape':
        _rewrite(good_file, bad, true_cost=ds.true_cost[:, :-1])
    with pytest.raises(DatasetError, match=message):
        load_dataset(bad)


def test_generate_and_show_on_the_command_line(tmp_path):
    out = tmp_path / 'set.npz'
    proc = subprocess.run([str(BIN), 'generate', '--dataset', 'moving_object', '--scenes', '5',
                           '--demos', '3', '--size', '16', '--seed', '2', '--out', str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    ds = load_dataset(out)
    assert ds.occupancy.shape == (5, 16, 16) and ds.kind == 'moving_object'
    png = tmp_path / 'scene.png'
    proc = subprocess.run([str(BIN), 'show', str(out), '--scene', '4', '--png', str(png)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and png.read_bytes()[:4] == b'\x89PNG'
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(out.read_bytes()[:100])
    proc = subprocess.run([str(BIN), 'show', str(bad), '--png', str(png)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and 'truncated' in proc.stderr
