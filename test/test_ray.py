"""Planning on a local Ray cluster of 2 workers: the same plans, iterations and faults survived."""

import os
import signal
import threading
import time

from deep_learch_ros.learning.costmaps import planning_costs
from deep_learch_ros.learning.functional_gradient import MarginLoss, plan_loss_augmented
from deep_learch_ros.learning.trainer import LearchTrainer, TrainConfig
from deep_learch_ros.planning import plan_many, PointInObstacleError
from deep_learch_ros.planning.ray_planner import check_address, map_ranges, RayPlanner
from deep_learch_ros.worlds import DemoParams, generate_dataset
import numpy as np
import pytest
import torch

FIELDS = ('points', 'offsets', 'costs', 'values', 'status')


#: Loopback in /proc/net/tcp{,6}: 127.0.0.1, ::1 and ::ffff:127.0.0.1 (little-endian words).
LOOPBACK_HEX = {'0100007F', '0' * 24 + '01000000', '0' * 16 + 'FFFF0000' + '0100007F'}


def _listening(loopback: bool) -> set:
    """Return the TCP sockets listening on (or off) loopback, from /proc/net/tcp{,6}."""
    found = set()
    for name in ('tcp', 'tcp6'):
        try:
            with open(f'/proc/net/{name}') as f:
                rows = [line.split() for line in f.readlines()[1:]]
        except FileNotFoundError:
            continue
        for row in rows:
            address, state = row[1], row[3]
            if state == '0A' and (address.split(':')[0] in LOOPBACK_HEX) == loopback:
                found.add((name, address))
    return found


@pytest.fixture(scope='module')
def ray_planner():
    before = _listening(loopback=False)
    planner = RayPlanner('local', num_cpus=2, chunk=16)
    # Every Ray process listens on loopback only (connect's RAY_ENABLE_... setting).
    assert _listening(loopback=False) <= before
    assert planner.cpus() == 2
    yield planner
    planner.ray.shutdown()


def random_problems(rng, n_maps=12, size=24, n=300):
    costs = rng.uniform(1.0, 10.0, (n_maps, size, size))
    costs[rng.random(costs.shape) < 0.25] = np.inf      # some goals unreachable
    costs[:, 0, 0] = costs[:, -1, -1] = 1.0
    map_index = rng.integers(0, n_maps, n)
    starts = np.tile([0.5, 0.5], (n, 1))
    goals = np.tile([size - 0.5, size - 0.5], (n, 1))
    starts[::3] = rng.uniform(0, 1, (len(starts[::3]), 2))     # anywhere in the free corner
    return costs, starts, goals, map_index


def assert_same_batch(a, b):
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), f'{name} differs'


def test_ray_plans_are_the_local_plans_bit_for_bit(ray_planner):
    rng = np.random.default_rng(5)
    costs, starts, goals, map_index = random_problems(rng)
    local = plan_many(costs, starts, goals, map_index)
    assert (local.status != 0).any() and (local.status == 0).any()   # both kinds present
    remote = ray_planner(costs, starts, goals, map_index)
    assert_same_batch(local, remote)
    done = []
    remote = ray_planner(costs, starts, goals, map_index, progress=done.append)
    assert sum(done) == len(starts) and len(done) == -(-len(starts) // 16)


def test_bad_problems_raise_here_as_plan_many_raises(ray_planner):
    costs = np.ones((1, 8, 8))
    costs[0, 2, 2] = np.inf
    with pytest.raises(PointInObstacleError, match=r'start \(2\.5, 2\.5\) lies in an obstacle'):
        ray_planner(costs, [[2.5, 2.5]], [[6.5, 6.5]])
    for bad in ('nonsense', 'host:', ':80', 'host:port'):
        with pytest.raises(ValueError, match='HOST:PORT'):
            check_address(bad)


class _ShippedShapes(RayPlanner):
    """A RayPlanner that notes the maps each object it puts in the store holds."""

    def __init__(self, planner):
        self.__dict__.update(planner.__dict__)
        self.shipped, self.events = [], []

    def _put(self, maps):
        self.shipped.append(maps.copy())
        self.events.append('put')
        return super()._put(maps)

    def _collect(self, future, progress):
        self.events.append('collect')
        return super()._collect(future, progress)


def test_each_task_is_sent_the_maps_its_problems_lie_on(ray_planner):
    rng = np.random.default_rng(8)
    costs, starts, goals, _ = random_problems(rng, n_maps=40, n=120)
    in_order = np.sort(rng.integers(0, 40, 120))         # every map used by 0 to 8 problems
    spy = _ShippedShapes(ray_planner)                     # chunks of 16: 8 tasks
    assert_same_batch(plan_many(costs, starts, goals, in_order),
                      spy(costs, starts, goals, in_order))
    assert len(spy.shipped) == 8
    for k, maps in enumerate(spy.shipped):
        used = in_order[16 * k:16 * k + 16]
        assert np.array_equal(maps, costs[used.min():used.max() + 1])
    # Two tasks a CPU in flight: task k's maps are put once task k - 4 has come back.
    for k in range(8):
        before = spy.events[:[i for i, e in enumerate(spy.events) if e == 'put'][k]]
        assert before.count('collect') == max(0, k - 3)
    # In no order of their maps, one object of every map serves all the tasks.
    spy.shipped.clear()
    shuffled = rng.permutation(in_order)
    assert_same_batch(plan_many(costs, starts, goals, shuffled),
                      spy(costs, starts, goals, shuffled))
    assert len(spy.shipped) == 1 and np.array_equal(spy.shipped[0], costs)


def test_map_ranges_span_each_chunk_and_give_up_where_chunks_interleave():
    rng = np.random.default_rng(3)
    for _ in range(200):
        n_maps = int(rng.integers(1, 30))
        index = np.sort(rng.integers(0, n_maps, int(rng.integers(1, 80))))
        cuts = np.sort(rng.choice(np.arange(1, len(index) + 1), min(len(index), 5),
                                  replace=False))
        chunks = np.split(index, cuts[:-1]) if len(cuts) > 1 else [index]
        ranges = map_ranges(chunks, n_maps)
        # Sorted problems: a chunk's range is its least to its greatest map, and the
        # ranges overlap at most at a boundary map each.
        assert ranges == [(c.min(), c.max() + 1) for c in chunks]
        assert sum(b - a for a, b in ranges) <= n_maps + len(chunks) - 1
    # Every chunk spanning every map: sending each its range is all the maps 4 times.
    spread = [np.array([0, 9]), np.array([1, 9]), np.array([0, 8]), np.array([2, 9])]
    assert map_ranges(spread, 10) is None
    assert map_ranges([np.array([3, 3]), np.array([], int)], 10) == [(3, 4), (0, 0)]


def test_ray_loss_augmented_plans_ship_scene_maps_and_equal_local_ones(ray_planner):
    data = generate_dataset('fully_observable', 10, 3, demo_params=DemoParams(per_scene=6))
    costs = planning_costs(np.random.default_rng(1).uniform(1, 5, data.occupancy.shape),
                           data.occupancy, True)
    margins = MarginLoss.of(data, 1.0, 2.0)
    local = plan_loss_augmented(costs, margins, data.demo_scene, 0.05)
    spy = _ShippedShapes(ray_planner)
    remote = plan_loss_augmented(costs, MarginLoss.of(data, 1.0, 2.0), data.demo_scene, 0.05,
                                 spy)
    assert_same_batch(local, remote)
    # Chunks of 16 of the 60 demonstrations: each task is sent its scenes' maps, not one
    # a demonstration, and the N maps go about once (a scene split by a cut twice).
    assert len(spy.shipped) == 4
    for k, maps in enumerate(spy.shipped):
        scenes = data.demo_scene[16 * k:16 * k + 16]
        assert np.array_equal(maps, costs[scenes.min():scenes.max() + 1])
    assert sum(len(m) for m in spy.shipped) <= len(costs) + 3
    blocked = costs.copy()
    x, y = data.demo_points[0].astype(int)          # every cell round the first start
    blocked[data.demo_scene[0], max(y - 1, 0):y + 2, max(x - 1, 0):x + 2] = np.inf
    with pytest.raises(PointInObstacleError, match='start .* lies in an obstacle'):
        plan_loss_augmented(blocked, margins, data.demo_scene, 0.05, spy)


def test_a_batch_is_cut_into_one_to_four_tasks_per_cpu(ray_planner):
    planner = _ShippedShapes(ray_planner)           # the same 2-CPU cluster, no fixed chunk
    planner.chunk = None
    # Problems x cells against TASK_CELLS (16 million), between 2 and 8 tasks here, a
    # whole number a CPU:
    assert planner.chunk_size(400, 128 * 128) == 200            # 6.6 million cells: 2 tasks
    assert planner.chunk_size(1_600, 128 * 128) == 800          # 26 million: 2 tasks
    assert planner.chunk_size(51_200, 32 * 32) == 12_800        # 52 million: 3, so 4 tasks
    assert planner.chunk_size(1_000, 256 * 256) == 250          # 66 million: 4 tasks
    assert planner.chunk_size(2_000_000, 128 * 128) == 250_000  # 4 a CPU at most
    assert planner.chunk_size(10, 16 * 16) == 5                 # 1 a CPU at least
    assert planner.chunk_size(1, 16 * 16) == 1
    assert ray_planner.chunk_size(400, 128 * 128) == 16         # a chunk given is kept


def _trainers(planner):
    data = generate_dataset('fully_observable', 40, 11, demo_params=DemoParams(per_scene=8))
    config = TrainConfig(model='conv_only', width=4, inner_steps=3, seed=4)
    return LearchTrainer(data, config), LearchTrainer(data, config, planner=planner)


def assert_same_iteration(local, remote):
    a, b = local.history[-1], remote.history[-1]
    for key in a:
        if not key.endswith('seconds'):
            assert np.array_equal(a[key], b[key], equal_nan=True), key
    for x, y in zip(local.net.state_dict().values(), remote.net.state_dict().values()):
        assert torch.equal(x, y)


def test_a_learch_iteration_on_ray_is_the_local_iteration(ray_planner):
    local, remote = _trainers(ray_planner)
    local.step()
    remote.step()
    assert_same_iteration(local, remote)
    data = generate_dataset('moving_object', 6, 2, demo_params=DemoParams(per_scene=4))
    on_ray = generate_dataset('moving_object', 6, 2, demo_params=DemoParams(per_scene=4),
                              planner=ray_planner)
    assert on_ray.demo_points.tobytes() == data.demo_points.tobytes()


def _worker_pids(title: str) -> list:
    """Return the pids of processes whose command line starts with ``title``."""
    pids = []
    for pid in os.listdir('/proc'):
        if pid.isdigit():
            try:
                with open(f'/proc/{pid}/cmdline', 'rb') as f:
                    if f.read().startswith(title.encode()):
                        pids.append(int(pid))
            except OSError:
                pass
    return pids


def test_a_worker_killed_mid_iteration_is_replaced_and_the_iteration_unchanged(ray_planner):
    local, remote = _trainers(RayPlanner('local', chunk=1))   # many short tasks
    local.step()
    killed = []

    def kill_one_busy_worker():
        deadline = time.monotonic() + 60
        while not killed and time.monotonic() < deadline:
            for pid in _worker_pids('ray::_run_chunk'):
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                break
            time.sleep(0.002)

    killer = threading.Thread(target=kill_one_busy_worker)
    killer.start()
    remote.step()
    killer.join()
    assert killed, 'no worker was seen planning'
    assert_same_iteration(local, remote)
