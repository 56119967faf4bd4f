"""Several runs of one data set: in parallel processes as one after the other."""

import time

from deep_learch_ros.learning.checkpoint import CheckpointError
from deep_learch_ros.learning.trainer import TrainConfig
from learning_cases import small_dataset
import pytest


TIMING_COLUMNS = ('wall_seconds', 'plan_seconds', 'target_seconds', 'projection_seconds',
                  'eval_seconds')


@pytest.mark.alone      # two training processes on the two cores, timed: by itself
def test_runs_trained_in_parallel_processes_match_runs_one_after_the_other(tmp_path):
    """jobs=2: the same histories (each a process of one thread), resumed alike, errors raised."""
    from deep_learch_ros.learning.experiment import run_experiment
    data = small_dataset(n=16, demos=4)
    base = TrainConfig(width=8, seed=5)
    seen = []
    one = run_experiment(data, base, [3, 6], 2, str(tmp_path / 'one'), baseline=True,
                         progress=lambda name, row: seen.append(name))
    assert sorted(seen) == ['K3', 'K3', 'K6', 'K6', 'single_step', 'single_step']
    seen.clear()
    run_experiment(data, base, [3, 6], 1, str(tmp_path / 'two'), baseline=True, jobs=2)
    two = run_experiment(data, base, [3, 6], 2, str(tmp_path / 'two'), baseline=True, jobs=2,
                         resume=True, progress=lambda name, row: seen.append(name))
    assert sorted(seen) == ['K3', 'K6', 'single_step']      # the second iterations only
    assert list(two) == list(one) == ['K3', 'K6', 'single_step']
    for name in one:
        assert two[name][0] == one[name][0]
        assert len(two[name][1]) == len(one[name][1]) == 3     # iterations 0, 1, 2
        for a, b in zip(one[name][1], two[name][1]):
            for key, value in a.items():
                if key not in TIMING_COLUMNS:
                    assert b[key] == pytest.approx(value, rel=1e-4, nan_ok=True), (name, key)
    csv_one = (tmp_path / 'one' / 'metrics.csv').read_text().splitlines()
    csv_two = (tmp_path / 'two' / 'metrics.csv').read_text().splitlines()
    assert [r.split(',')[:4] for r in csv_two] == [r.split(',')[:4] for r in csv_one]
    # A run's error in its process is the caller's, at once: the long run beside it ends.
    (tmp_path / 'two' / 'K3' / 'checkpoint.pt').write_bytes(b'garbage')
    started = time.monotonic()
    with pytest.raises(CheckpointError):
        run_experiment(data, base, [3, 5000], 50, str(tmp_path / 'two'), jobs=2, resume=True)
    assert time.monotonic() - started < 60      # K = 5,000 for 50 iterations: many minutes
    with pytest.raises(ValueError, match='jobs must be at least 1'):
        run_experiment(data, base, [3], 1, str(tmp_path / 'three'), jobs=0)
