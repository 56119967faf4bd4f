"""Shared by the benchmark scripts: where reports go and how they are written."""

import json
import os
import platform
import statistics
import time


def default_out(name: str) -> str:
    """Return ``bench/results/<name>.json``."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), 'results', f'{name}.json')


def cpu_model() -> str:
    """Return the CPU's model name as the kernel reports it (the platform's where it cannot)."""
    try:
        with open('/proc/cpuinfo') as f:
            for line in f:
                if line.startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def write_report(path: str, report: dict) -> None:
    """Write ``report`` with the machine's description as JSON to ``path``; say so."""
    report = {**report, 'machine': platform.platform(), 'cpu_model': cpu_model(),
              'cpus': os.cpu_count()}
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w') as f:
        json.dump(report, f, indent=2)
    print(f'wrote {path}')


def median_seconds(fn, repeats: int) -> float:
    """Return the median wall-clock seconds of ``repeats`` calls of ``fn()``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)
