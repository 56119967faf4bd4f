"""The ``deep-learch plan`` and ``demo`` commands as a user runs them (real processes)."""

import json
import math
import subprocess
import sys

from deep_learch_ros.install_paths import program
import numpy as np
import pytest

BIN = program('deep-learch')


def run_cli(*args, cwd=None):
    """Run the installed console script; return the completed process."""
    return subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


@pytest.fixture
def cost_file(tmp_path):
    cost = np.ones((20, 30))
    cost[5:15, 10:12] = np.inf
    path = tmp_path / 'cost.npy'
    np.save(path, cost)
    return path


def test_plan_json_and_png(cost_file, tmp_path):
    png = tmp_path / 'plan.png'
    proc = run_cli('plan', '--cost', cost_file, '--start', '0.5,10', '--goal', '29,10.5',
                   '--json', '--png', png)
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    path = np.array(answer['path'])
    np.testing.assert_allclose(path[0], (0.5, 10))
    np.testing.assert_allclose(path[-1], (29, 10.5))
    # The wall forces a detour: longer than the straight line, but not absurdly.
    assert math.hypot(28.5, 0.5) < answer['cost'] < 40
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('args, message', [
    (['--start', '0,0', '--goal', '40,0'], 'outside the map'),
    (['--start', '10.5,10', '--goal', '0,0'], 'in an obstacle'),
    (['--start', '0;0', '--goal', '1,1'], 'expected X,Y'),
])
def test_plan_bad_points_exit_2_with_one_line(cost_file, args, message):
    proc = run_cli('plan', '--cost', cost_file, *args)
    assert proc.returncode == 2
    assert proc.stdout == ''
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr


def test_plan_unreachable_goal(tmp_path):
    cost = np.ones((10, 10))
    cost[:, 5] = np.inf
    np.save(tmp_path / 'wall.npy', cost)
    proc = run_cli('plan', '--cost', tmp_path / 'wall.npy', '--start', '0,0', '--goal', '10,10')
    assert proc.returncode == 2
    assert 'cannot be reached' in proc.stderr


@pytest.mark.parametrize('content, message', [
    (None, 'no such file'),
    (b'not a numpy file', 'not a readable .npy'),
])
def test_plan_bad_cost_file(tmp_path, content, message):
    path = tmp_path / 'bad.npy'
    if content is not None:
        path.write_bytes(content)
    proc = run_cli('plan', '--cost', path, '--start', '0,0', '--goal', '1,1')
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_plan_refuses_pickled_object_arrays(tmp_path):
    path = tmp_path / 'obj.npy'
    np.save(path, np.array([{'a': 1}], dtype=object), allow_pickle=True)
    proc = run_cli('plan', '--cost', path, '--start', '0,0', '--goal', '1,1')
    assert proc.returncode == 2
    assert 'not a readable .npy' in proc.stderr


def test_plan_refuses_nan_costs(tmp_path):
    path = tmp_path / 'nan.npy'
    np.save(path, np.array([[1.0, np.nan], [1.0, 1.0]]))
    proc = run_cli('plan', '--cost', path, '--start', '0,0', '--goal', '1,1')
    assert proc.returncode == 2 and 'NaN' in proc.stderr


def test_demo_writes_a_picture(tmp_path):
    proc = run_cli('demo', '--out', tmp_path / 'demo', '--size', 32)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / 'demo' / 'plan.png').read_bytes()[:4] == b'\x89PNG'


def test_the_parser_and_a_plan_leave_torch_unimported(cost_file):
    """Every subcommand's flags are built, and a plan made, without torch (2 s of start-up)."""
    script = ('import sys\n'
              'from deep_learch_ros.cli import main\n'
              f'status = main(["plan", "--cost", {str(cost_file)!r}, "--start", "0.5,10", '
              '"--goal", "29,10.5", "--json"])\n'
              'print(status, "torch" in sys.modules)\n')
    proc = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == '0 False'
