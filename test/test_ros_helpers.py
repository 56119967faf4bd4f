"""The test fixtures' domain ids: after the caller's ROS_DOMAIN_ID, within 1..101."""

import subprocess
import sys


def _draws(domain_id: str, n: int, worker: str = None, workers: int = None):
    code = ('import sys; sys.path.insert(0, "test"); import ros_helpers; '
            f'print(*[ros_helpers.next_domain_id() for _ in range({n})])')
    env = {'ROS_DOMAIN_ID': domain_id, 'PATH': '/usr/bin:/bin'}
    if worker is not None:
        env.update(PYTEST_XDIST_WORKER=worker, PYTEST_XDIST_WORKER_COUNT=str(workers))
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                         text=True, check=True).stdout
    return [int(x) for x in out.split()]


def test_domain_ids_follow_the_callers_and_stay_within_1_to_101():
    ids = _draws('42', 300)
    assert ids[:3] == [43, 44, 45]
    assert all(1 <= i <= 101 for i in ids)
    assert len(set(ids[:101])) == 101                  # every id once before any repeats
    assert _draws('101', 2) == [1, 2]


def test_two_xdist_workers_never_draw_the_same_domain():
    first, second = _draws('42', 300, 'gw0', 2), _draws('42', 300, 'gw1', 2)
    assert not set(first) & set(second)
    assert first[:2] == [43, 44] and len(set(first)) == len(set(second)) == 50
    assert all(1 <= i <= 101 for i in first + second)
    assert _draws('42', 5, 'gw0', 1) == _draws('42', 5) == [43, 44, 45, 46, 47]
