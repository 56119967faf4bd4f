"""The ament flake8 linter over the package, tests and benchmarks."""

from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ['deep_learch_ros', 'test', 'bench', 'launch', 'setup.py']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # In a fresh interpreter: flake8 forks its workers, and a fork of this process (DDS
    # and torch threads running by now) crashed them (segfaults in their GC).
    paths = [str(ROOT / p) for p in CHECKED if (ROOT / p).exists()]
    code = 'import sys; from ament_flake8.main import main; sys.exit(main(sys.argv[1:]))'
    proc = subprocess.run([sys.executable, '-c', code, *paths], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, 'code style errors / warnings:\n' + proc.stdout[-6000:]
