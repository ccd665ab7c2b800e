"""What every ``safewalk`` subcommand shares: errors, argument types, the simulation stack.

The simulation modules are imported only when a command needs them (``load_runner``), so
commands such as ``scenario`` work without MuJoCo.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import math
import os
import sys
from collections.abc import Callable
from types import ModuleType
from typing import Any, NoReturn

DEFAULT_BENCH_SCENARIO = "flat"
DEFAULT_BENCH_SECONDS = 5.0


class UsageError(Exception):
    """A bad command line (exit code 2)."""


class StartError(Exception):
    """The simulation could not start (exit code 1)."""


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are raised, so ``main`` prints them as one line and returns."""

    def error(self, message: str) -> NoReturn:
        """Raise the message as a `UsageError` (argparse would print it and exit)."""
        raise UsageError(f"{message} (see '{self.prog} --help')")

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        """Check a value against the choices, with a "did you mean" for a misspelt one.

        Covers every option with ``choices`` (``--method``, ``--backend``) and the
        subcommand names, which argparse checks the same way.
        """
        try:
            super()._check_value(action, value)
        except argparse.ArgumentError as err:
            choices = [str(choice) for choice in action.choices or ()]
            close = difflib.get_close_matches(str(value), choices, n=1, cutoff=0.6)
            # Newer Pythons may suggest on their own ("maybe you meant"): no second hint then.
            if not close or "meant" in err.message:
                raise
            raise argparse.ArgumentError(
                action, f"{err.message}; did you mean {close[0]!r}?") from None

    def _get_values(self, action: argparse.Action, arg_strings: list[str]) -> Any:
        # argparse drops a "--" given as an option's value (--seed=--) and then returns []
        # without calling the option's type: the option would silently get a list.
        if action.option_strings and action.nargs is None and arg_strings == ["--"]:
            self.error(f"argument {'/'.join(action.option_strings)}: expected a value, got '--'")
        return super()._get_values(action, arg_strings)


def _int_at_least(minimum: int, expected: str) -> Callable[[str], int]:
    """An argparse type: a whole number >= ``minimum``; ``expected`` names it in errors."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return parse


non_negative_int = _int_at_least(0, "a non-negative integer")
positive_int = _int_at_least(1, "a positive whole number")


def _positive_number(kind: str) -> Callable[[str], float]:
    """An argparse type: a positive, finite number, ``kind`` naming it ("number of seconds")."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind}, got {text!r}") from None
        if not (math.isfinite(value) and value > 0.0):
            raise argparse.ArgumentTypeError(f"expected a positive {kind}, got {text!r}")
        return value

    return parse


positive_seconds = _positive_number("number of seconds")
positive_newtons = _positive_number("force in N")


def add_scenario_arguments(parser: argparse.ArgumentParser, *, optional: bool = False,
                            default: str = DEFAULT_BENCH_SCENARIO) -> None:
    """The SCENARIO argument (optional, with ``default``, if ``optional``) and ``--set``."""
    parser.add_argument(
        "scenario",
        metavar="SCENARIO",
        nargs="?" if optional else None,
        default=default if optional else None,
        help="built-in scenario name (see 'safewalk scenario list') or path to a .toml file"
        + (f" (default: {default})" if optional else ""),
    )
    parser.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="override a scenario value (repeatable), VALUE in TOML: goal=[2.0,1.5], "
        "obstacles.heavy.mass_kg=20, controller.hlip.t_ssp=0.35",
    )


# --------------------------------------------------------------------------------------------
# Lazy access to the simulation stack
# --------------------------------------------------------------------------------------------


def load_runner() -> ModuleType:
    """Import ``safewalk.runner`` (and with it MuJoCo) only when a command needs it."""
    try:
        # import_module, not "from safewalk import runner": it honours a module placed in
        # sys.modules (tests inject a fake runner this way).
        return importlib.import_module("safewalk.runner")
    except ImportError as err:
        raise StartError(f"the simulation stack is not available: {err}") from err


def _start_errors() -> tuple[type[BaseException], ...]:
    """Exceptions meaning "the run could not start": no robot model, or no OpenGL for video."""
    errors = []
    for module_name, name in (("safewalk.robots.cassie.model", "ModelNotFoundError"),
                              ("safewalk.analysis.render", "RenderError")):
        try:
            error = getattr(importlib.import_module(module_name), name, None)
        except ImportError:
            continue
        if isinstance(error, type) and issubclass(error, BaseException):
            errors.append(error)
    return tuple(errors)


def has_display() -> bool:
    """Whether a display (X11 or Wayland) is set."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def call_stack(function: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """Call into the simulation stack, turning a missing robot model into a StartError."""
    errors = _start_errors()
    try:
        return function(*args, **kwargs)
    except errors as err:  # an empty tuple catches nothing
        raise StartError(str(err)) from err
    except NotImplementedError as err:  # a method or option that is not built yet
        raise UsageError(str(err)) from err


def one_line(message: str) -> str:
    """A message's lines joined with "; " (an error is one line on stderr)."""
    return "; ".join(line.strip() for line in message.splitlines() if line.strip())


def fail(message: str, code: int) -> int:
    """Print ``safewalk: error: MESSAGE`` on stderr as one line; return ``code``."""
    print(f"safewalk: error: {one_line(message)}", file=sys.stderr)
    return code
