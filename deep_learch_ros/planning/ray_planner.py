"""
Batches of Field D* problems fanned out to a Ray cluster: :class:`RayPlanner`.

A :class:`RayPlanner` is called as :func:`~.field_dstar.plan_many` is and returns
the same :class:`~.results.BatchPlan`, bit for bit: the problems are checked
here (:func:`~.field_dstar.validate_problems`, the same errors), chunks of problems
run as Ray tasks of one CPU each (numba on one thread), each sent the cost maps
its own problems lie on (:func:`map_ranges`: one object a task, put just before
the task is submitted, so a node fetches its tasks' maps alone and the store
holds those of the tasks in flight), and the chunks come back in order
(:func:`~.results.concatenate_plans`). Each problem is planned alone by the
same code, so where it runs changes nothing. A task whose worker dies is run
again (``max_retries``). :meth:`RayPlanner.map_chunks` runs any such body:
LEARCH's loss-augmented plans send the scenes' cost maps and the demonstrations'
paths, and each task makes its own margin maps
(:func:`~deep_learch_ros.learning.functional_gradient.plan_loss_augmented`).

Ray is imported only when a planner is made (``--ray`` on the command line,
``ray_address`` on the learner); without it nothing of Ray is loaded.

Addresses (:func:`connect`): ``'local'`` starts a Ray instance in this process
(``num_cpus`` workers); ``'auto'`` joins the cluster running on this machine
(``ray start --head``, or ``RAY_ADDRESS``) and starts a local one if there is
none; ``'HOST:PORT'`` joins that cluster. For a local instance, and for a
cluster on 127.0.0.1, every Ray process listens on 127.0.0.1 only: Ray 2.60
replaces a loopback ``node_ip_address`` by the machine's outward address and
listens on all interfaces unless ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, which
:func:`connect` sets for those addresses, with ``RAY_worker_niceness=0`` (the
workers of an instance started here at the driver's priority, not Ray's nice 15),
and ``RAY_USAGE_STATS_ENABLED=0`` everywhere, unless the environment already
says otherwise.
"""

import collections
import math
import os
import socket

import numpy as np

from .field_dstar import plan_validated, validate_problems
from .results import BatchPlan, concatenate_plans

#: Map cells (problems x cells a map) a Ray task should plan at least: about a second of
#: one core, long against a task's own latency of a few milliseconds (docs/speed.md).
TASK_CELLS = 16_000_000

#: Tasks a CPU of the cluster in flight at once: the maps of the rest wait in the driver.
IN_FLIGHT_PER_CPU = 2

#: Addresses that mean a Ray on this machine, reached over loopback only.
LOOPBACK = ('local', 'auto', '127.0.0.1', 'localhost')


def _is_loopback(address: str) -> bool:
    return address.split(':')[0] in LOOPBACK


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Raise ConnectionError unless something listens at HOST:PORT (Ray retries for minutes)."""
    host, _, port = address.rpartition(':')
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ConnectionError(f'no Ray cluster answers at {address} ({exc.strerror or exc})')


def check_address(address: str) -> None:
    """Raise ValueError unless ``address`` is empty, 'local', 'auto' or HOST:PORT."""
    if address and address not in ('local', 'auto') and not (
            address.rpartition(':')[0] and address.rpartition(':')[2].isdigit()):
        raise ValueError(f"a Ray address is 'local', 'auto' or HOST:PORT, got {address!r}")


def connect(address: str = 'auto', num_cpus: int = None):
    """
    Join (or start) the Ray cluster ``address``; return the ``ray`` module.

    Raises ValueError for a malformed address and ConnectionError where no
    cluster answers at ``address`` (within 5 s). Joining again in the same process is a no-op.
    """
    if not address:
        raise ValueError("a Ray address is 'local', 'auto' or HOST:PORT, got ''")
    check_address(address)
    if _is_loopback(address):
        os.environ.setdefault('RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER', '0')
        # Ray runs its workers at nice 15: beside other work (training runs) they
        # starve; a local planner runs at the driver's priority.
        os.environ.setdefault('RAY_worker_niceness', '0')
    os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')
    import ray
    if ray.is_initialized():
        return ray
    options = {'include_dashboard': False, 'log_to_driver': False,
               'logging_level': 'warning'}
    if address == 'local':
        ray.init(num_cpus=num_cpus, **options)
    elif address == 'auto':
        try:
            ray.init(address='auto', **options)
        except ConnectionError:
            ray.init(num_cpus=num_cpus, **options)
    else:
        _check_reachable(address)
        _use_token_if_there_is_one()
        ray.init(address=address, **options)
    return ray


def _use_token_if_there_is_one() -> None:
    """
    Send this machine's Ray token (``ray start`` made one) to a cluster named by address.

    Ray 2.60 does so for ``address='auto'`` only; a HOST:PORT of a cluster with token
    authentication (the default) is otherwise refused. ``RAY_AUTH_MODE`` set by the user
    is kept.
    """
    try:
        from ray._private.authentication.authentication_token_setup import (
            maybe_enable_token_auth_if_token_available)
    except ImportError:         # a Ray without token authentication
        return
    maybe_enable_token_auth_if_token_available(warn_if_disabled=False)


def map_ranges(indices: list, n_maps: int) -> list | None:
    """
    Return the maps ``[a, b)`` each chunk's problems lie on, or None where they interleave.

    ``indices``: a chunk's map indices [n] each (of ``n_maps`` maps). A chunk's
    range runs from its least index to its greatest. None where the ranges hold
    more than ``n_maps + len(indices)`` maps in all: the problems are in no order
    of their maps, and sending each task its range would send the maps several
    times over; one object of every map then serves all the tasks. Problems in
    their maps' order (one map a problem, or a scene's demonstrations together)
    share at most a map at each boundary.
    """
    ranges = [(int(i.min()), int(i.max()) + 1) if len(i) else (0, 0) for i in indices]
    if sum(b - a for a, b in ranges) > n_maps + len(indices):
        return None
    return ranges


def _plan_chunk(maps, map_index, starts, goals) -> BatchPlan:
    """Plan a chunk of checked problems (:func:`plan_validated`) on its maps."""
    return plan_validated(maps, starts, goals, map_index)


def _run_chunk(body, maps, *chunk):
    """Return ``body(maps, *chunk)`` on one numba thread (every Ray task of a planner)."""
    import numba
    numba.set_num_threads(1)
    return body(maps, *chunk)


class RayPlanner:
    """
    :func:`~.field_dstar.plan_many` with its problems planned as Ray tasks.

    ``chunk``: problems a task (default: :meth:`chunk_size`'s, one to four tasks a
    CPU of the cluster); ``max_retries``: reruns of a task whose worker died.
    """

    def __init__(self, address: str = 'auto', chunk: int = None, num_cpus: int = None,
                 max_retries: int = 3):
        self.ray = connect(address, num_cpus)
        self.chunk = chunk
        self._task = self.ray.remote(num_cpus=1, max_retries=max_retries)(_run_chunk)

    def cpus(self) -> int:
        """Return the cluster's CPUs."""
        return int(self.ray.cluster_resources().get('CPU', 1))

    def chunk_size(self, total: int, cells: int) -> int:
        """
        Return the problems a task for a batch of ``total`` on maps of ``cells`` cells.

        The batch is cut into between one and four tasks a CPU of the cluster, as
        many as give each task :data:`TASK_CELLS` map cells or more to plan (a task's
        own latency is then small beside its work), rounded up to a whole number a
        CPU (3 tasks on 2 CPUs would leave one to run alone at the end), and cut
        evenly. ``chunk``, where given, is used instead.
        """
        if self.chunk:
            return self.chunk
        cpus = self.cpus()
        tasks = min(4 * cpus, max(cpus, total * cells // TASK_CELLS))
        tasks = math.ceil(tasks / cpus) * cpus
        return max(1, math.ceil(total / tasks))

    def __call__(self, costs, starts, goals, map_index=None, progress=None) -> BatchPlan:
        """Plan as :func:`~.field_dstar.plan_many` does; ``progress(n)`` after each chunk."""
        costs, starts, goals, map_index = validate_problems(costs, starts, goals, map_index)
        total = len(map_index)
        if total == 0:
            return concatenate_plans([])
        chunk = self.chunk_size(total, costs.shape[1] * costs.shape[2])
        return concatenate_plans(self.map_chunks(
            _plan_chunk, costs, [(map_index[lo:lo + chunk], starts[lo:lo + chunk],
                                  goals[lo:lo + chunk]) for lo in range(0, total, chunk)],
            progress))

    def map_chunks(self, body, maps, chunks, progress=None) -> list:
        """
        Return ``[body(maps[a:b], index - a, *rest) for index, *rest in chunks]`` as Ray tasks.

        ``maps`` [M, H, W]; a chunk's first item, ``index`` [n], the maps its
        problems lie on, and ``a:b`` their :func:`map_ranges` range, put in the
        object store as the task's own object just before it is submitted (where
        the chunks interleave, one object of all ``maps`` and ``a`` = 0 for every
        task). ``body`` is a module-level function (the workers import it). At most
        :data:`IN_FLIGHT_PER_CPU` tasks a CPU are in flight: the next is put and
        submitted as the oldest comes back, and a result's maps leave the store
        with it. The results come back in the chunks' order, ``progress(len(result))``
        after each.
        """
        ranges = map_ranges([chunk[0] for chunk in chunks], len(maps))
        everything = self._put(maps) if ranges is None else None
        # A cluster has a CPU at least: asking it (a round trip) pays only for more chunks.
        window = IN_FLIGHT_PER_CPU * (self.cpus() if len(chunks) > IN_FLIGHT_PER_CPU else 1)
        in_flight, parts = collections.deque(), []
        for k, (index, *rest) in enumerate(chunks):
            if len(in_flight) >= window:
                parts.append(self._collect(in_flight.popleft(), progress))
            if ranges is None:
                shipped, first = everything, 0
            else:
                first, last = ranges[k]
                shipped = self._put(maps[first:last])
            in_flight.append(self._task.remote(body, shipped, np.asarray(index) - first, *rest))
        while in_flight:                # in order: the batch is the problems' order
            parts.append(self._collect(in_flight.popleft(), progress))
        return parts

    def _put(self, maps: np.ndarray):
        """Return a reference to ``maps`` in the object store (one copy)."""
        return self.ray.put(maps)

    def _collect(self, future, progress):
        """Return the result of ``future``; ``progress(len(result))`` where given."""
        result = self.ray.get(future)
        if progress is not None:
            progress(len(result))
        return result
