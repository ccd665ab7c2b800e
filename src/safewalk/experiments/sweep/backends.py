"""Where a sweep's episodes run: a local pool of worker processes, or Ray.

``local`` runs episodes on a :class:`~safewalk.experiments.pool.WorkerPool` (``spawn`` workers,
each importing the simulator and building its own MuJoCo model); ``ray`` submits the same
episode function as a Ray task, to a local Ray instance or the cluster at ``RAY_ADDRESS`` /
``ray_address``. Both keep at most ``slots`` episodes in flight.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from concurrent import futures
from typing import Any, Protocol

from safewalk.experiments.pool import WorkerPool
from safewalk.experiments.sweep.records import SweepError
from safewalk.io import to_json_ready
from safewalk.scenario import Scenario

__all__ = ["BACKENDS", "Backend", "make_backend"]

BACKENDS = ("local", "ray")
_POLL_S = 0.5
"""How often the parent wakes while waiting for episodes (so SIGINT is seen promptly) [s]."""


def _run_job(scenario: Scenario, method: str, seed: int) -> dict[str, Any]:
    """Run one episode (in a worker process); the JSON-ready summary."""
    from safewalk.runner import run_episode

    return to_json_ready(run_episode(scenario, method=method, seed=seed))


class Backend(Protocol):
    """What the sweep loop needs of a backend; a handle is one submitted episode.

    Attributes:
        slots: Episodes it runs at once.
    """

    slots: int

    def submit(self, scenario: Scenario, method: str, seed: int) -> Any:
        """Start one episode; its handle."""
        ...

    def wait(self, handles: Sequence[Any]) -> list[Any]:
        """The handles of finished episodes, waiting at most ``_POLL_S`` for one."""
        ...

    def result(self, handle: Any) -> dict[str, Any]:
        """A finished episode's JSON-ready summary (re-raises the episode's exception)."""
        ...

    def abandon(self, handles: Sequence[Any]) -> None:
        """Stop these episodes, running or not."""
        ...

    def close(self) -> None:
        """Release the workers (after ``abandon`` of whatever still runs)."""
        ...


class _LocalBackend:
    """A :class:`~safewalk.experiments.pool.WorkerPool` on this machine."""

    def __init__(self, workers: int) -> None:
        self.slots = workers
        self._pool = WorkerPool(workers)

    def submit(self, scenario: Scenario, method: str, seed: int) -> futures.Future:
        return self._pool.submit(_run_job, scenario, method, seed)

    def wait(self, handles: Sequence[futures.Future]) -> list[futures.Future]:
        done, _ = futures.wait(handles, timeout=_POLL_S, return_when=futures.FIRST_COMPLETED)
        return list(done)

    def result(self, handle: futures.Future) -> dict[str, Any]:
        return handle.result()

    def abandon(self, handles: Sequence[futures.Future]) -> None:
        for handle in handles:
            handle.cancel()
        if any(not handle.done() for handle in handles):
            # Running episodes cannot be cancelled: stop the workers.
            self._pool.terminate()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class _RayBackend:
    """Ray tasks, on a local Ray instance or an existing cluster."""

    def __init__(self, workers: int | None, address: str | None) -> None:
        try:
            import ray
        except ImportError:
            raise SweepError("backend 'ray' needs Ray: pip install 'safewalk[ray]'") from None
        self._ray = ray
        self._owner = not ray.is_initialized()
        if self._owner:
            address = address or os.environ.get("RAY_ADDRESS") or None
            options: dict[str, Any] = {"logging_level": logging.WARNING}
            if address is None:
                options.update(num_cpus=workers, include_dashboard=False)
            try:
                ray.init(address=address, **options)
            except Exception as err:  # Ray raises many kinds; all mean "no Ray here"
                raise SweepError(f"cannot start Ray ({address or 'local instance'}): "
                                 f"{err}") from None
        self.slots = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._task = ray.remote(num_cpus=1, max_retries=0)(_run_job)

    def submit(self, scenario: Scenario, method: str, seed: int) -> Any:
        return self._task.remote(scenario, method, seed)

    def wait(self, handles: Sequence[Any]) -> list[Any]:
        done, _ = self._ray.wait(list(handles), num_returns=1, timeout=_POLL_S)
        return done

    def result(self, handle: Any) -> dict[str, Any]:
        try:
            return self._ray.get(handle)
        except self._ray.exceptions.RayTaskError as err:
            # The episode's own exception (a missing model, a method not available), unwrapped.
            cause = getattr(err, "cause", None)
            if isinstance(cause, BaseException):
                raise cause from None
            raise

    def abandon(self, handles: Sequence[Any]) -> None:
        for handle in handles:
            self._ray.cancel(handle, force=True)

    def close(self) -> None:
        if self._owner:
            self._ray.shutdown()


def make_backend(backend: str, workers: int | None, ray_address: str | None,
                 jobs: int) -> Backend:
    """The backend called ``backend``.

    Args:
        backend: ``local`` or ``ray``.
        workers: Episodes in flight: worker processes for ``local`` (default
            ``os.cpu_count()``, never more than ``jobs``), concurrent tasks for ``ray``
            (default the cluster's CPUs).
        ray_address: Ray cluster address (default ``RAY_ADDRESS``, else a local instance).
        jobs: Episodes to run.

    Raises:
        SweepError: Ray is not installed or cannot start.
    """
    if backend == "ray":
        return _RayBackend(workers, ray_address)
    return _LocalBackend(min(workers or os.cpu_count() or 1, jobs))
