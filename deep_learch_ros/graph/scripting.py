"""
Scripting the node graph from tests and benchmarks (no rosbags, no ros2cli).

:class:`NodeProcesses` starts the console scripts as processes (each in its own
process group, its log in a file) and stops them with Ctrl-C, returning their exit
codes; :class:`StatusCache` keeps the latest ``/diagnostics`` values of every node;
:func:`rss_mb` and :func:`cpu_seconds` measure a process with its children (the
learner's training process).
"""

import os
import signal
import subprocess

from diagnostic_msgs.msg import DiagnosticArray

from ..install_paths import program
from ..ros.diagnostics import status_values


def rss_mb(pid: int, children: bool = True) -> float:
    """Return the resident memory (MB) of process ``pid``, with its descendants (Linux)."""
    total = 0.0
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                total += int(line.split()[1]) / 1024
    if not children:
        return total
    for child in _children(pid):
        try:
            total += rss_mb(child)
        except FileNotFoundError:
            pass
    return total


def _children(pid: int) -> list:
    found = []
    for task in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{task}/children') as f:
                found += [int(c) for c in f.read().split()]
        except FileNotFoundError:      # the thread ended meanwhile
            continue
    return found


def cpu_seconds(pid: int) -> float:
    """Return the CPU time (user + system, s) process ``pid`` and its descendants used."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    total = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    for child in _children(pid):
        try:
            total += cpu_seconds(child)
        except FileNotFoundError:
            pass
    return total


class NodeProcesses:
    """Node processes started from the console scripts, stopped with Ctrl-C."""

    def __init__(self, env: dict, log_dir: str, bin_dir: str = None):
        self.env = env
        self.log_dir = log_dir
        self.bin_dir = bin_dir
        self.procs = {}

    def start(self, name: str, script: str, *params: str, args=()) -> subprocess.Popen:
        """Start ``script`` as node ``name`` with ``-p`` ``params``; its log: ``<name>.log``."""
        path = os.path.join(self.bin_dir, script) if self.bin_dir else program(script)
        cmd = [path, '--ros-args', '-r', f'__node:={name}',
               *args]
        for p in params:
            cmd += ['-p', p]
        log = open(os.path.join(self.log_dir, f'{name}.log'), 'w')
        self.procs[name] = subprocess.Popen(cmd, env=self.env, stdout=log,
                                            stderr=subprocess.STDOUT, start_new_session=True)
        log.close()          # the child has it
        return self.procs[name]

    def stop(self, timeout: float = 60.0) -> dict:
        """Send SIGINT to every process group still running; return {name: exit code}."""
        for proc in self.procs.values():
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        codes = {}
        for name, proc in self.procs.items():
            try:
                codes[name] = proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                codes[name] = proc.wait()
        return codes


class StatusCache:
    """The latest ``/diagnostics`` values of each deep_learch_ros node, by node name."""

    def __init__(self, node):
        self.by_node = {}
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on, 50)

    def _on(self, msg: DiagnosticArray):
        for status in msg.status:
            if status.name.startswith('deep_learch_ros: '):
                self.by_node[status.hardware_id] = status_values(status)

    def get(self, node: str, key: str, default: float = -1.0):
        """Return value ``key`` of node ``node`` (fully qualified name), or ``default``."""
        return self.by_node.get(node, {}).get(key, default)
