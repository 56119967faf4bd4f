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


@pytest.mark.skipif(not COLCON.exists(), reason='colcon is not installed in this environment')
def test_colcon_build_lays_out_an_ament_python_package(tmp_path):
    src = tmp_path / 'src' / 'deep_learch_ros'
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'results', '__pycache__', '*.egg-info'))
    proc = subprocess.run([str(COLCON), 'build', '--base-paths', 'src'], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    prefix = tmp_path / 'install' / 'deep_learch_ros'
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


def test_every_bench_script_imports():
    """The benchmarks are not in the suite's runs; each must at least import (its names exist)."""
    bench = ROOT / 'bench'
    scripts = sorted(p.stem for p in bench.glob('*.py'))
    assert 'planner' in scripts and 'projection_step' in scripts
    check = ('import importlib, sys\n'
             f'sys.path.insert(0, {str(bench)!r})\n'
             'failed = []\n'
             f'for name in {scripts!r}:\n'
             '    try:\n'
             '        importlib.import_module(name)\n'
             '    except Exception as exc:\n'
             '        failed.append(f"{name}: {exc!r}")\n'
             'print("\\n".join(failed) or "all imported")\n')
    proc = subprocess.run([sys.executable, '-c', check], capture_output=True, text=True,
                          timeout=300, cwd=bench)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == 'all imported', proc.stdout
