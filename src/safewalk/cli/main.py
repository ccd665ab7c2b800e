"""The ``safewalk`` entry point: parser, one-line errors and exit codes, logging, SIGTERM."""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any, NoReturn

from safewalk import __version__
from safewalk.cli.commands import COMMANDS
from safewalk.cli.common import Parser, StartError, UsageError, fail, one_line
from safewalk.scenario import ScenarioError


def build_parser() -> argparse.ArgumentParser:
    """The ``safewalk`` argument parser (errors raise instead of exiting)."""
    parser = Parser(
        prog="safewalk",
        description="Safety-critical Cassie walking in MuJoCo (H-LIP, whole-body control, "
        "hierarchical CBF safety).",
    )
    parser.add_argument("--version", action="version", version=f"safewalk {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for register in COMMANDS:
        register(sub)
    return parser


_SIGTERM_RETRY_S = 0.5
"""Delay before SIGTERM is re-sent in case its exception was swallowed [s]."""


class _Terminated(Exception):
    """SIGTERM arrived (raised from the signal handler, so the stack unwinds)."""


class _LevelFormatter(logging.Formatter):
    """``safewalk: warning: message``, the style of the error lines."""

    def format(self, record: logging.LogRecord) -> str:
        return f"safewalk: {record.levelname.lower()}: {one_line(record.getMessage())}"


class _StderrHandler(logging.StreamHandler):
    """A stream handler on whatever ``sys.stderr`` is when a record comes.

    ``sys.stderr`` may be replaced between in-process calls of ``main`` (a test's capture).
    """

    @property
    def stream(self) -> Any:
        return sys.stderr

    @stream.setter
    def stream(self, value: Any) -> None:
        """Ignored: the stream is always the current ``sys.stderr``."""


def _configure_logging() -> None:
    """Send the package's warnings to stderr once (main may be called many times in-process)."""
    logger = logging.getLogger("safewalk")
    if not any(isinstance(h, _StderrHandler) for h in logger.handlers):
        handler = _StderrHandler()
        handler.setFormatter(_LevelFormatter())
        logger.addHandler(handler)
    if logger.level == logging.NOTSET:
        logger.setLevel(logging.WARNING)


@contextlib.contextmanager
def _sigterm_unwinds() -> Any:
    """Turn SIGTERM into an exception while the command runs (main thread only).

    An exception raised by a signal handler while C code is calling back into Python is
    swallowed (seen: numba compiling through llvmlite's ctypes callbacks, and llvmlite's
    ``__del__``, went on running). So each delivery also re-sends SIGTERM after
    `_SIGTERM_RETRY_S`, until the stack has unwound and the timer is cancelled; and while the
    command runs, Python's report of such a swallowed `_Terminated` ("Exception ignored in",
    a traceback on stderr) is dropped, other unraisable exceptions still being reported.
    """
    timers: list[threading.Timer] = []
    report_unraisable = sys.unraisablehook

    def drop_swallowed_termination(unraisable: Any) -> None:
        if not isinstance(unraisable.exc_value, _Terminated):
            report_unraisable(unraisable)

    def handler(signum: int, frame: object) -> NoReturn:
        timer = threading.Timer(_SIGTERM_RETRY_S, os.kill, (os.getpid(), signal.SIGTERM))
        timer.daemon = True
        timer.start()
        timers.append(timer)
        raise _Terminated

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    sys.unraisablehook = drop_swallowed_termination
    try:
        yield
    finally:
        for timer in timers:
            timer.cancel()
        signal.signal(signal.SIGTERM, previous)
        sys.unraisablehook = report_unraisable


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``safewalk`` command.

    Args:
        argv: Arguments without the program name; ``sys.argv[1:]`` when None.

    Returns:
        Exit code: 0 done, 1 the simulation could not start, 2 usage or input error,
        130 interrupted, 143 terminated.
    """
    _configure_logging()
    try:
        with _sigterm_unwinds():
            args = build_parser().parse_args(argv)
            return int(args.handler(args))
    except SystemExit as exit_:  # --help and --version
        return exit_.code if isinstance(exit_.code, int) else 0
    except (UsageError, ScenarioError) as err:
        return fail(str(err), 2)
    except StartError as err:
        return fail(f"cannot start the simulation: {err}", 1)
    except KeyboardInterrupt:
        return fail("interrupted", 130)
    except _Terminated:
        return fail("terminated", 143)
