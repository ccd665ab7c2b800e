"""The control methods safewalk compares, as compositions of its layers (no heavy imports).

The one list of methods: the CLI, the runner, ``compare`` and ``sweep`` read it from here, so
this module imports nothing beyond the standard library (the CLI uses it to parse arguments
before MuJoCo is loaded).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType


@dataclass(frozen=True)
class MethodSpec:
    """Which layers a method composes.

    Attributes:
        name: The method's name on the command line and in results.
        probes: Probe the boxes first and estimate their masses (only with obstacles).
        safety: Filter the goal reference through the CBF safety planner (only with
            obstacles; it orders the barriers by the estimated masses).
        dob: Run the disturbance observers of ``controller.dob`` on the H-LIP stepping law.
        summary: One line for help texts.
    """

    name: str
    probes: bool
    safety: bool
    dob: bool
    summary: str


METHODS = MappingProxyType({spec.name: spec for spec in (
    MethodSpec("baseline", probes=False, safety=False, dob=False,
               summary="H-LIP stepping and the whole-body controller"),
    MethodSpec("cbf", probes=True, safety=True, dob=False,
               summary="baseline + probing, mass estimation and the CBF safety planner"),
    MethodSpec("cbf-dob", probes=True, safety=True, dob=True,
               summary="cbf + a disturbance observer per plane on the stepping law"),
)})
"""Every method by name, in the order results list them."""

METHOD_NAMES = tuple(METHODS)
DEFAULT_METHOD = "baseline"


def method_spec(name: str) -> MethodSpec:
    """The method called ``name``.

    Raises:
        ValueError: For an unknown name, listing the known ones.
    """
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; expected one of "
                         f"{', '.join(METHOD_NAMES)}") from None
