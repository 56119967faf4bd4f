"""How many threads torch and numba compute with, set in one place."""

import os


def usable_cores() -> int:
    """Return the cores this process may run on (its CPU affinity)."""
    return len(os.sched_getaffinity(0))


def spare_cores() -> int:
    """Return the cores this process may use but one (at least 1): a node's share."""
    return max(1, usable_cores() - 1)


def limit_threads(threads: int) -> None:
    """
    Compute with ``threads`` threads in torch and in numba's parallel loops alike.

    Both run on one OpenMP runtime (numba's ``omp`` layer), so torch's count set alone
    does not hold: a process set to 1 thread so computes with more once numba's
    parallel loops have run. Set together, it keeps 1.
    """
    import numba
    import torch
    torch.set_num_threads(threads)
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
