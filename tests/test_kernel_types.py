"""No numba compilation inside an episode: every kernel the tick calls is typed at import."""

import functools
import sys

import pytest
from numba.core import event
from numba.core.registry import CPUDispatcher

from safewalk.runner import run_episode
from safewalk.scenario import load_scenario


def _lazy_kernels():
    """(module, name, dispatcher) of every safewalk binding of a kernel without signatures."""
    found = []
    for module_name, module in list(sys.modules.items()):
        if not module_name.startswith("safewalk"):
            continue
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value._can_compile:
                found.append((module, name, value))
    return found


@pytest.fixture
def python_calls(monkeypatch):
    """Names of untyped kernels called from Python (kernels calling kernels bypass this)."""
    calls = set()
    for module, name, kernel in _lazy_kernels():
        def record(*args, _kernel=kernel, **kwargs):
            calls.add(_kernel.py_func.__qualname__)
            return _kernel(*args, **kwargs)
        monkeypatch.setattr(module, name, functools.wraps(kernel.py_func)(record))
    return calls


def test_an_episode_with_contact_calls_only_typed_kernels(python_calls):
    # Probing, estimation, the CBF planner and the observer all run within these 12 s. A kernel
    # without argument types, called from the tick, would compile (or load its cache) on its
    # first call, inside the timed episode.
    scenario = load_scenario("paper", ["duration_s=12.0"])
    with event.install_recorder("numba:compile") as recorder:
        summary = run_episode(scenario, method="cbf-dob", seed=0)
    assert summary["force_estimate"]["n_samples"] > 0  # the contact path did run
    compiled = {e.data["dispatcher"].py_func.__qualname__ for _, e in recorder.buffer
                if e.is_start}
    assert compiled == set()
    assert python_calls == set()
