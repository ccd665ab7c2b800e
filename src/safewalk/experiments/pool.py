"""The one process-pool policy of the experiments (sweep, compare, the margin study).

Episodes run in worker processes of a :class:`WorkerPool`, a ``ProcessPoolExecutor`` with:

- ``spawn`` workers: each is a fresh interpreter that imports the simulator and builds its own
  MuJoCo model, so nothing of the parent's threads, numba state or open files is forked.
- SIGINT ignored in the workers: Ctrl-C in a terminal reaches the whole process group, and the
  parent decides what it means (a sweep lets running episodes finish; compare stops).
- Workers that leave when the parent dies: a parent killed outright (SIGKILL) cannot stop them,
  and an idle worker would otherwise wait for work forever.
- :meth:`WorkerPool.terminate` to stop running jobs: the executor has no public way to do that
  before Python 3.14, so each worker reports its pid and the parent kills it by that pid.

Leaving a ``with WorkerPool(...)`` block by an exception (a failed job, Ctrl-C, SIGTERM
unwinding) terminates the workers, so a command never outlives its interrupt by minutes.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
from collections.abc import Callable
from concurrent import futures
from types import TracebackType
from typing import Any

__all__ = ["CONTEXT", "WorkerPool"]

CONTEXT = multiprocessing.get_context("spawn")
"""The workers' start method; a queue shared with the workers is made from it."""


def _exit_with_parent(sentinel: int) -> None:
    multiprocessing.connection.wait([sentinel])
    os._exit(1)


def _init_worker(pids: Any, stopping: Any, initializer: Callable[..., object] | None,
                 initargs: tuple[Any, ...]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    pids.put(os.getpid())
    # A worker that starts after terminate() drained the pids would run a job nobody waits
    # for: it registers first and then looks, so either the parent kills it or it sees this.
    if stopping.is_set():
        os._exit(1)
    parent = multiprocessing.parent_process()
    if parent is not None:
        threading.Thread(target=_exit_with_parent, args=(parent.sentinel,), daemon=True).start()
    if initializer is not None:
        initializer(*initargs)


class WorkerPool:
    """A pool of ``spawn`` worker processes with the policy of this module.

    Args:
        workers: Number of worker processes, >= 1 (started as jobs arrive).
        initializer: Called in each worker after the policy is installed, or None.
        initargs: Arguments of ``initializer`` (picklable).
    """

    def __init__(self, workers: int, initializer: Callable[..., object] | None = None,
                 initargs: tuple[Any, ...] = ()) -> None:
        self._pids = CONTEXT.SimpleQueue()
        self._stopping = CONTEXT.Event()
        self._executor = futures.ProcessPoolExecutor(
            workers, mp_context=CONTEXT, initializer=_init_worker,
            initargs=(self._pids, self._stopping, initializer, initargs))

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> futures.Future:
        """Schedule ``fn(*args, **kwargs)`` in a worker (``fn`` and the arguments picklable)."""
        return self._executor.submit(fn, *args, **kwargs)

    def terminate(self) -> None:
        """Stop every worker now (SIGTERM by pid): running jobs end and their futures fail.

        The pool is unusable afterwards; its remaining futures fail with ``BrokenProcessPool``.
        """
        self._stopping.set()
        # Each pid is killed once: it leaves the queue, so a pid the system hands to another
        # process later is never signalled.
        while not self._pids.empty():
            try:
                os.kill(self._pids.get(), signal.SIGTERM)
            except ProcessLookupError:
                pass

    def shutdown(self, *, wait: bool = True, cancel_futures: bool = False) -> None:
        """Release the pool (``ProcessPoolExecutor.shutdown``).

        Args:
            wait: Wait for the running jobs (and, without ``cancel_futures``, the queued ones).
            cancel_futures: Cancel the jobs that have not started.
        """
        self._executor.shutdown(wait=wait, cancel_futures=cancel_futures)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        if kind is None:
            self.shutdown()
            return
        self.terminate()
        self.shutdown(wait=False, cancel_futures=True)
