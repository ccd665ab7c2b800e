"""Sweep backends: how many episodes run at once (the Ray run itself is in test_sweep_run)."""

import os

import pytest

from safewalk.experiments.sweep.backends import make_backend


@pytest.mark.parametrize(("workers", "jobs", "slots"), [
    (4, 10, 4), (8, 2, 2), (None, 1, 1), (None, 10_000, os.cpu_count() or 1),
])
def test_local_backend_runs_at_most_the_workers_and_never_more_than_the_jobs(workers, jobs,
                                                                             slots):
    backend = make_backend("local", workers, None, jobs)
    try:
        assert backend.slots == slots
    finally:
        backend.close()
