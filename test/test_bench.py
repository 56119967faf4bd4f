"""Each maintained benchmark run end to end at a tiny size: it works and reports what it says."""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest
from ros_helpers import next_domain_id

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / 'bench'


def run_bench(*args, timeout=300, env=None):
    """Run ``python bench/<script> args`` (or a shell script); return its stdout."""
    script = BENCH / args[0]
    command = [str(script), *args[1:]] if script.suffix == '.sh' else \
        [sys.executable, str(script), *args[1:]]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT, env={**os.environ, **(env or {})})
    assert proc.returncode == 0, f'{args[0]} exited {proc.returncode}:\n' + \
        (proc.stdout + proc.stderr)[-3000:]
    return proc.stdout


def report(path) -> dict:
    """Return a bench report, checking it names the machine it ran on."""
    data = json.loads(Path(path).read_text())
    assert data['cpus'] >= 1 and data['cpu_model']
    return data


def test_every_bench_file_is_listed_in_the_bench_readme():
    listed = (BENCH / 'README.md').read_text()
    files = sorted(p.name for p in BENCH.iterdir() if p.is_file() and p.name != 'README.md')
    assert files and all(f'`{name}`' in listed for name in files), \
        [name for name in files if f'`{name}`' not in listed]


def test_planner_bench(tmp_path):
    run_bench('planner.py', '--repeats', '1', '--batch', '20', '--sizes', '16',
              '--out', str(tmp_path / 'planner.json'))
    data = report(tmp_path / 'planner.json')
    row, = data['single_core']
    assert row['size'] == 16 and row['nodes'] == 17 * 17
    assert row['ratio_field_dstar_over_scipy'] > 0 and data['batch']['problems'] == 20


def test_planner_ab_bench_compares_a_tree_with_itself():
    # Pure Python (no compiling two copies of the planner): the script's logic, tiny maps.
    out = run_bench('planner_ab.py', str(ROOT), '--repeats', '1', '--pairs', '2',
                    '--sizes', '8', '--pair-sizes', '8,6', env={'NUMBA_DISABLE_JIT': '1'})
    rows = [line for line in out.splitlines() if line.startswith(('8x8', '6x6'))]
    assert len(rows) == 3 and all(float(r.split()[-1]) > 0 for r in rows)


def test_generate_bench(tmp_path):
    run_bench('generate.py', '--scenes', '3', '--demos', '2', '--sizes', '16',
              '--out', str(tmp_path / 'generate.json'))
    assert report(tmp_path / 'generate.json')


def test_learch_iteration_bench(tmp_path):
    run_bench('learch_iteration.py', '--scenes', '10', '--demos', '3', '--size', '16',
              '--inner-steps', '2', '--width', '4', '--repeats', '1',
              '--out', str(tmp_path / 'iteration.json'))
    assert report(tmp_path / 'iteration.json')['iteration_seconds_median'] > 0


def test_projection_step_bench(tmp_path):
    run_bench('projection_step.py', '--steps', '2', '--repeats', '1', '--size', '16',
              '--networks', 'conv_only', '--no-compile', '--out', str(tmp_path / 'step.json'))
    assert report(tmp_path / 'step.json')


def test_learning_quality_bench_and_its_table(tmp_path):
    out = tmp_path / 'quality.json'
    run_bench('learning_quality.py', '--kinds', 'fully_observable', '--scenes', '10',
              '--iterations', '1', '--seeds', '0', '--other-shapes', '2',
              '--set', 'inner_steps=2', 'width=4', '--out', str(out))
    assert report(out)
    table = run_bench('quality_table.py', 'fully_observable', str(out))
    for row in ('| learned |', '| true |', '| constant |', '| maze: learned |'):
        assert row in table


def test_figure1_reproduction_its_bands_and_references(tmp_path):
    run_bench('reproduce_figure1.sh', str(tmp_path), env={
        'SEEDS': '0', 'KS': '3', 'SCENES': '10', 'DEMOS': '2', 'SIZE': '16',
        'ITERATIONS': '2', 'COMPILE': '0', 'TRAIN_ARGS': '--width 4'})
    runs = tmp_path / 'fully_observable' / 'package'
    assert (runs / 'seed0' / 'metrics.csv').is_file()
    bands = run_bench('figure_bands.py', str(runs), '--iterations', '2',
                      '--png', str(tmp_path / 'bands.png'))
    assert 'K3 against single_step' in bands and (tmp_path / 'bands.png').is_file()
    references = run_bench('figure_references.py', str(tmp_path), 'fully_observable',
                           '--seeds', '0')
    assert '| true |' in references and '| constant |' in references


def test_scale_bench_on_a_local_ray(tmp_path):
    run_bench('scale.py', '--size', '16', '--plans', '8', '--workers', '1', '--repeats', '1',
              '--early', '1', '--demos', '2', '--out', str(tmp_path / 'scale.json'))
    assert report(tmp_path / 'scale.json')


@pytest.mark.slow
def test_ros_graph_bench(tmp_path):
    env = {'ROS_DOMAIN_ID': str(next_domain_id())}
    out = run_bench('ros_graph.py', '--requests', '5', '--demos', '40', '--scenes', '20',
                    '--latencies', '1', '--out', str(tmp_path / 'graph.json'), env=env)
    assert 'GetPlan 128x128' in out
    data = report(tmp_path / 'graph.json')
    assert data['get_plan']['failed'] == 0
    assert len(data['learner']['learned_map_latency_ms']) == 1


@pytest.mark.slow
def test_load_bench(tmp_path):
    env = {'ROS_DOMAIN_ID': str(next_domain_id())}
    run_bench('load.py', '--clients', '2', '--requests', '3', '--demos', '60', '--scenes', '20',
              '--stream-seconds', '1', '--stream-kept', '30',
              '--out', str(tmp_path / 'load.json'), env=env)
    data = report(tmp_path / 'load.json')
    assert data['get_plan']['closed_loop']['wrong'] == 0
    assert data['demo_burst']['accounted'] and data['demo_burst']['exit_code'] == 0
    assert set(data['scene_stream']['exit_codes'].values()) == {0}
