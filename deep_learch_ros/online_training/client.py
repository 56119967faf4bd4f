"""
The learner node's side of its training process (:mod:`.training_process`).

:class:`TrainerClient` starts the process (``spawn``: a process with DDS threads is
never forked), sends it the requests of :mod:`.training_protocol` one at a time and
waits for each answer, noticing when the process dies (:class:`TrainerDied`).
"""

import multiprocessing
import threading

from .process import trainer_main
from .protocol import Save, Step, Stop

#: Seconds each step of :meth:`TrainerClient.close` waits (the answer, the exit).
STOP_WAIT_S = 0.5


class TrainerDied(RuntimeError):
    """The training process ended without answering."""


class TrainerClient:
    """One training process: start it, ask it, end it."""

    def __init__(self, device: str, checkpoint: str, threads: int,
                 compile_projection: bool = False, ray_address: str = ''):
        self._args = (device, checkpoint, threads, compile_projection, ray_address)
        self._lock = threading.Lock()       # one request at a time
        self._process = self._conn = None

    @property
    def running(self) -> bool:
        """Return whether the process is alive."""
        return self._process is not None and self._process.is_alive()

    def start(self, config: dict) -> None:
        """Start a (new) training process, training with ``config`` (a TrainConfig dict)."""
        ctx = multiprocessing.get_context('spawn')
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=trainer_main, name='deep_learch_trainer',
                                    daemon=True, args=(child, config, *self._args))
        self._process.start()
        child.close()

    def _ask(self, request):
        with self._lock:
            try:
                self._conn.send(request)
                while not self._conn.poll(0.2):
                    if not self._process.is_alive():
                        raise TrainerDied(f'exit code {self._process.exitcode}')
                return self._conn.recv()
            except (EOFError, OSError, AttributeError) as exc:
                raise TrainerDied(str(exc) or 'no training process')

    def step(self, request: Step):
        """Send a :class:`Step`; return its ``Answer`` (raises :class:`TrainerDied`)."""
        return self._ask(request)

    def save(self, path: str):
        """Ask for the checkpoint at ``path``; return ``Saved`` or ``NotSaved``."""
        return self._ask(Save(path))

    def close(self) -> None:
        """
        End the process within about a second, whatever it is doing.

        An idle process is asked to stop; a busy one (an iteration in progress) is
        killed: it wrote its checkpoint after the last finished iteration, atomically.
        """
        process = self._process
        if process is not None and process.is_alive():
            if self._lock.acquire(timeout=0.1):        # idle between requests
                try:
                    self._conn.send(Stop())
                    self._conn.poll(STOP_WAIT_S)
                except (EOFError, OSError):
                    pass
                finally:
                    self._lock.release()
                process.join(timeout=STOP_WAIT_S)
            if process.is_alive():
                process.kill()
                process.join(timeout=STOP_WAIT_S)
        self._process = None
