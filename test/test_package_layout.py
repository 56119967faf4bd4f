"""The package as colcon builds it on a ROS install: ament_python layout under install/."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

from deep_learch_ros.install_paths import program
import pytest

ROOT = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).parent / 'colcon'


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Return a colcon workspace with this package built in it, as on a ROS install."""
    if not COLCON.exists():
        pytest.skip('colcon is not installed in this environment')
    ws = tmp_path_factory.mktemp('ws')
    shutil.copytree(ROOT, ws / 'src' / 'deep_learch_ros', ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'results', '__pycache__', '*.egg-info'))
    proc = subprocess.run([str(COLCON), 'build', '--base-paths', 'src'], cwd=ws,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws


def test_colcon_build_lays_out_an_ament_python_package(workspace):
    prefix = workspace / 'install' / 'deep_learch_ros'
    assert (prefix / 'share/ament_index/resource_index/packages/deep_learch_ros').is_file()
    assert (prefix / 'share/deep_learch_ros/package.xml').is_file()
    for executable in ('deep-learch', 'deep-learch-graph', 'world_publisher', 'planner',
                       'demonstrator', 'learner'):
        assert (prefix / 'lib/deep_learch_ros' / executable).is_file(), executable
    for folder in ('config', 'launch'):
        shipped = sorted(p.name for p in (ROOT / folder).glob('*') if p.is_file())
        installed = sorted(p.name for p in (prefix / 'share/deep_learch_ros' / folder).glob('*'))
        assert installed == shipped
    # Through the ament index (a sourced install), the programs and the config are the
    # installed ones, not the venv's or the source tree's.
    env = {**os.environ, 'AMENT_PREFIX_PATH': str(prefix)}
    code = ('from deep_learch_ros.install_paths import program, share_file; '
            "print(program('learner')); print(share_file('config', 'deep_learch.yaml'))")
    found = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                           text=True, timeout=60)
    assert found.returncode == 0, found.stderr
    assert found.stdout.split() == [str(prefix / 'lib/deep_learch_ros/learner'),
                                    str(prefix / 'share/deep_learch_ros/config/deep_learch.yaml')]


def test_graph_overrides_beat_the_parameter_files_wildcards():
    # A bare `-p rate:=0.0` after `--params-file` lost to the file's /**/world_publisher
    # entry (rcl's precedence): the whole-graph test's world then published at 2 Hz.
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from deep_learch_ros.install_paths import share_file
    from deep_learch_ros.graph.runner import node_scoped
    assert node_scoped('world_publisher', ['-p', 'rate:=0.0', '-r', 'a:=b']) == \
        ['-p', 'world_publisher:rate:=0.0', '-r', 'a:=b']
    context = Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file',
                                      share_file('config', 'deep_learch.yaml'),
                                      *node_scoped('world_publisher', ['-p', 'rate:=0.0'])])
    try:
        node = Node('world_publisher', context=context)
        assert node.declare_parameter('rate', 1.0).value == 0.0
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_the_graph_runner_refuses_an_empty_learner_buffer_before_starting_anything():
    proc = subprocess.run([program('deep-learch-graph'), '--max-scenes', '0'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].endswith('--max-scenes must be at least 1')
    proc = subprocess.run([program('deep-learch-graph'), '--min-scenes', '200'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].endswith(
        '--min-scenes must be from 0 to --max-scenes')


@pytest.mark.skipif(not (Path(sys.executable).parent / 'ros2').exists(),
                    reason='needs the ROS 2 command line tooling (ros2 launch)')
def test_ctrl_c_bench_launches_the_graph_and_every_process_ends_cleanly(workspace):
    # bench/launch_ctrlc.sh, once: ros2 launch from the workspace, Ctrl-C after 4 s.
    from ros_helpers import next_domain_id
    env = {**os.environ, 'N': '1', 'WAIT': '4', 'ROS_DOMAIN_ID': str(next_domain_id())}
    proc = subprocess.run([str(ROOT / 'bench' / 'launch_ctrlc.sh'), str(workspace),
                           str(Path(sys.executable).parents[1])],
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    line = proc.stdout.strip().splitlines()[-1]
    assert line.startswith('run 1: launch rc 0,') and ' 5 clean, 0 died' in line, line


def _imports(path: Path) -> set:
    """Return the modules a file imports (absolute names; relative ones resolved)."""
    import ast
    package = '.'.join(path.relative_to(ROOT).with_suffix('').parts[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package.split('.')[:len(package.split('.')) - node.level + 1] \
                if node.level else []
            found.add('.'.join(base + ([node.module] if node.module else [])))
    return found


def test_the_core_imports_no_ros_and_the_layers_point_one_way():
    ros_layer = ('deep_learch_ros.nodes', 'deep_learch_ros.ros', 'deep_learch_ros.graph',
                 'deep_learch_ros.online_training')
    below = {'planning': ('deep_learch_ros.worlds', 'deep_learch_ros.learning'),
             'worlds': ('deep_learch_ros.learning',), 'learning': ()}
    for layer, forbidden in below.items():
        for path in (ROOT / 'deep_learch_ros' / layer).rglob('*.py'):
            for name in _imports(path):
                assert not name.startswith(('rclpy', 'launch')) and '_msgs' not in name \
                    and '_srvs' not in name, (path, name)
                assert not name.startswith(ros_layer + forbidden), (path, name)


def test_every_module_of_the_package_reads_in_one_sitting():
    long = {str(p.relative_to(ROOT)): n for p in (ROOT / 'deep_learch_ros').rglob('*.py')
            if (n := len(p.read_text().splitlines())) > 500}
    assert not long, long


def test_test_names_say_what_they_check_in_under_a_dozen_words():
    import re
    names = [m for p in (ROOT / 'test').glob('test_*.py')
             for m in re.findall(r'^def test_(\w+)', p.read_text(), re.M)]
    assert len(names) > 100
    wordy = [n for n in names if len(n.split('_')) >= 12]
    assert not wordy, wordy
