"""
Batches of Field D* problems fanned out to a Ray cluster: :class:`RayPlanner`.

A :class:`RayPlanner` is called as :func:`~.field_dstar.plan_many` is and returns
the same :class:`~.field_dstar.BatchPlan`, bit for bit: the problems are checked
here (:func:`~.field_dstar.validate_problems`, the same errors), the cost maps go
into the object store once a call (``ray.put``: one copy, shared by the tasks of
a node), chunks of problems run as Ray tasks of one CPU each (numba on one
thread), and the chunks come back in order (:func:`~.field_dstar.concatenate_plans`).
Each problem is planned alone by the same code, so where it runs changes nothing.
A task whose worker dies is run again (``max_retries``). :meth:`RayPlanner.map_chunks`
runs any such body: LEARCH's loss-augmented plans send the scenes' cost maps and
the demonstrations' paths, and each task makes its own margin maps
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

import math
import os
import socket

from .field_dstar import BatchPlan, concatenate_plans, plan_validated, validate_problems

#: Map cells (problems x cells a map) a Ray task should plan at least: about 0.1 s.
TASK_CELLS = 4_000_000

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
        # Ray runs its workers at nice 15: beside other work they starve (25x slower
        # here beside two training runs); a local planner runs at the driver's priority.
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


def _run_chunk(body, shared, *chunk):
    """Return ``body(shared, *chunk)`` on one numba thread (every Ray task of a planner)."""
    import numba
    numba.set_num_threads(1)
    return body(shared, *chunk)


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
        many as give each task :data:`TASK_CELLS` map cells or more to plan (about
        0.1 s; a task's own cost is about a millisecond, and on this 2-core machine,
        beside Ray's own processes, four tasks a CPU of 128x128 problems planned at
        0.83 to 0.86 of the local batch where one a CPU did at 0.92 to 0.95), rounded
        up to a whole number a CPU (3 tasks on 2 CPUs left one to run alone: 200
        plans of 256x256 at 0.71 of the local batch), and cut evenly. ``chunk``,
        where given, is used instead.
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
            plan_validated, costs, [(starts[lo:lo + chunk], goals[lo:lo + chunk],
                                     map_index[lo:lo + chunk])
                                    for lo in range(0, total, chunk)], progress))

    def map_chunks(self, body, shared, chunks, progress=None) -> list:
        """
        Return ``[body(shared, *c) for c in chunks]``, each call a Ray task of one CPU.

        ``shared`` (the cost maps) goes into the object store once; ``body`` is a
        module-level function (the workers import it); the results come back in
        the chunks' order, ``progress(len(result))`` after each.
        """
        shared = self.ray.put(shared)
        futures = [self._task.remote(body, shared, *chunk) for chunk in chunks]
        parts = []
        for future in futures:          # in order: the batch is the problems' order
            parts.append(self.ray.get(future))
            if progress is not None:
                progress(len(parts[-1]))
        return parts
