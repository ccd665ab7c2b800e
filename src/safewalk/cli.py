"""The ``safewalk`` command.

Subcommands::

    safewalk run SCENARIO [--method M] [--out DIR] [--seed N] [--set KEY=VALUE ...] [--video]
                 [--quiet]
    safewalk scenario list
    safewalk scenario show SCENARIO [--set KEY=VALUE ...]
    safewalk bench [SCENARIO] [--seconds S] [--set KEY=VALUE ...]
    safewalk sweep SCENARIO --n N --method M [M ...] --out DIR [--workers W]
                   [--backend local|ray] [--ray-address ADDRESS] [--seed S] [--resume]
                   [--set KEY=VALUE ...]
    safewalk view SCENARIO [--method M] [--seed N] [--set KEY=VALUE ...]
    safewalk compare [SCENARIO] [--out DIR] [--seed N] [--workers W] [--video-fps F]
                     [--video-size WxH] [--set KEY=VALUE ...] [--quiet]

Exit codes: 0 the command completed (for ``run``: the episode ran to an end, whatever its status —
reached, fell, timeout and diverged are results, not errors); 1 the simulation could not start
(model not found, simulator unavailable); 2 a usage or input error (bad argument, invalid
scenario), 130 interrupted (Ctrl-C), 143 terminated (SIGTERM). Every error is one line
``safewalk: error: ...`` on stderr, never a traceback; bugs inside the simulation stack are not
caught here, so they keep their traceback. Warnings of the stack (why a run fell or diverged,
what degraded it) are lines ``safewalk: warning: ...`` on stderr.

An interrupt or SIGTERM unwinds normally, so no output file is left half-written (each is
written to a temporary name and renamed) and temporary files are removed.

The simulation modules are imported lazily inside the commands, so ``scenario`` works without
MuJoCo. Later subcommands (``compare``, ``sweep``, ``estimate``, ``view``) register themselves in
``_COMMANDS`` the same way as the ones here.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any, NoReturn

from safewalk import __version__
from safewalk.methods import DEFAULT_METHOD, METHOD_NAMES
from safewalk.scenario import (
    Scenario,
    ScenarioError,
    builtin_names,
    load_scenario,
    load_sweep_scenario,
    scenario_to_toml,
)

__all__ = ["main"]

DEFAULT_BENCH_SCENARIO = "flat"
DEFAULT_BENCH_SECONDS = 5.0


class _UsageError(Exception):
    """A bad command line (exit code 2)."""


class _StartError(Exception):
    """The simulation could not start (exit code 1)."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are raised, so ``main`` prints them as one line and returns."""

    def error(self, message: str) -> NoReturn:
        raise _UsageError(f"{message} (see '{self.prog} --help')")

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


_non_negative_int = _int_at_least(0, "a non-negative integer")
_positive_int = _int_at_least(1, "a positive whole number")


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


def _add_scenario_arguments(parser: argparse.ArgumentParser, *, optional: bool = False,
                            default: str = DEFAULT_BENCH_SCENARIO) -> None:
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


def _runner() -> ModuleType:
    """Import ``safewalk.runner`` (and with it MuJoCo) only when a command needs it."""
    try:
        # import_module, not "from safewalk import runner": it honours a module placed in
        # sys.modules (tests inject a fake runner this way).
        return importlib.import_module("safewalk.runner")
    except ImportError as err:
        raise _StartError(f"the simulation stack is not available: {err}") from err


def _start_errors() -> tuple[type[BaseException], ...]:
    """Exceptions meaning "the run could not start": no robot model, or no OpenGL for video."""
    errors = []
    for module_name, name in (("safewalk.robot.model", "ModelNotFoundError"),
                              ("safewalk.analysis.render", "RenderError")):
        try:
            error = getattr(importlib.import_module(module_name), name, None)
        except ImportError:
            continue
        if isinstance(error, type) and issubclass(error, BaseException):
            errors.append(error)
    return tuple(errors)


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _call_stack(function: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """Call into the simulation stack, turning a missing robot model into a _StartError."""
    errors = _start_errors()
    try:
        return function(*args, **kwargs)
    except errors as err:  # an empty tuple catches nothing
        raise _StartError(str(err)) from err
    except NotImplementedError as err:  # a method or option that is not built yet
        raise _UsageError(str(err)) from err


# --------------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------------


def _fmt(value: object, fmt: str, unit: str = "") -> str:
    """Format a summary number, ``n/a`` for missing/None/non-finite values."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return "n/a"
    return f"{value:{fmt}}{unit}"


def _print_summary(summary: Mapping[str, Any], out_dir: Path | None) -> None:
    print(f"status: {summary.get('status', 'n/a')}")
    if summary.get("status_detail"):
        print(f"  {summary['status_detail']}")
    print(f"goal error: {_fmt(summary.get('goal_error_m'), '.3f', ' m')}")
    print(f"time to goal: {_fmt(summary.get('time_to_goal_s'), '.2f', ' s')}")
    saturation = summary.get("saturation_fraction")
    scaled = saturation * 100.0 if isinstance(saturation, (int, float)) else None
    print(f"saturation: {_fmt(scaled, '.2f', ' % of ticks')}")
    print(f"real-time factor: {_fmt(summary.get('real_time_factor'), '.2f', 'x')}")
    if out_dir is not None:
        print(f"results: {out_dir}")


def _cmd_run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario, args.set)
    out_dir = (
        Path(args.out)
        if args.out is not None
        else Path("results") / f"{scenario.name}-{args.method}-{args.seed}"
    )
    if out_dir.exists() and not out_dir.is_dir():
        raise _UsageError(f"argument --out: {out_dir} exists and is not a directory")
    if args.video and not _has_display():
        # MuJoCo's default GL backend (GLFW) needs a display; it reads MUJOCO_GL at import.
        os.environ.setdefault("MUJOCO_GL", "egl")
    runner = _runner()
    summary = _call_stack(
        runner.run_episode,
        scenario,
        method=args.method,
        seed=args.seed,
        out_dir=out_dir,
        video=args.video,
        progress=not args.quiet,
    )
    _print_summary(summary, out_dir)
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario, args.set)
    if not _has_display():
        raise _UsageError(
            "view needs a display (DISPLAY and WAYLAND_DISPLAY are unset); record a video "
            f"instead with 'safewalk run {args.scenario} --video --out DIR', or run the viewer "
            "on a virtual display with 'xvfb-run safewalk view ...'")
    runner = _runner()
    episode = _call_stack(runner.Episode, scenario, method=args.method, seed=args.seed)
    from safewalk.analysis import render

    print("viewer open: the episode runs in real time; close the window to stop it")
    summary = _call_stack(render.view_episode, episode)
    if summary is None:
        print("viewer closed before the end of the episode")
    else:
        _print_summary(summary, None)
    return 0


def _cmd_scenario_list(args: argparse.Namespace) -> int:
    for name in builtin_names():
        print(name)
    return 0


def _cmd_scenario_show(args: argparse.Namespace) -> int:
    print(scenario_to_toml(load_scenario(args.scenario, args.set)), end="")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    scenario: Scenario = load_scenario(args.scenario, args.set)
    runner = _runner()
    result = _call_stack(runner.bench, scenario, seconds=args.seconds, repeats=args.repeats)
    first = [key for key in ("rtf_stack", "rtf_raw", "ratio") if key in result]
    for key in first + [key for key in result if key not in first]:
        value = result[key]
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"{key}: {text}")
    return 0


def _cmd_estimate(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario, args.set)
    if not scenario.obstacles:
        raise _UsageError(f"scenario {scenario.name!r} has no obstacles to estimate")
    default = Path("results") / f"{scenario.name}-estimate"
    out_dir = Path(args.out) if args.out is not None else default
    if out_dir.exists() and not out_dir.is_dir():
        raise _UsageError(f"argument --out: {out_dir} exists and is not a directory")
    from safewalk.analysis import estimation

    result = _call_stack(estimation.estimate_masses, scenario, seed=args.seed)
    estimation.write_estimation(result, out_dir)
    print(f"status: {result['status']}")
    print(f"priority (highest first): {', '.join(result['priority'])}")
    for name, box in result["boxes"].items():
        parts = []
        for method, points in box["estimates"].items():
            last = points[-1]
            mass = "unknown" if last["mass_kg"] is None else f"{last['mass_kg']:.2f} kg"
            parts.append(f"{method} {mass}")
        print(f"{name}: true {box['true_mass_kg']:.2f} kg, {box['n_samples']} samples; "
              + ("; ".join(parts) if parts else "no contact"))
    print(f"results: {out_dir}")
    return 0


def _video_size(text: str) -> tuple[int, int]:
    """An argparse type: ``WIDTHxHEIGHT`` in pixels, both even (H.264) and at least 16."""
    width, sep, height = text.lower().partition("x")
    if not (sep and width.isdigit() and height.isdigit()):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}")
    size = (int(width), int(height))
    if min(size) < 16 or size[0] % 2 or size[1] % 2:
        raise argparse.ArgumentTypeError(
            f"expected an even width and height of at least 16 px (H.264), got {text!r}")
    return size


def _frame_rate(text: str) -> float:
    """An argparse type: a positive, finite number of frames per second."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"expected a positive frame rate, got {text!r}")
    return value


def _cmd_compare(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario, args.set)
    out_dir = Path(args.out) if args.out is not None else Path("results") / (
        f"{scenario.name}-compare")
    if out_dir.exists() and not out_dir.is_dir():
        raise _UsageError(f"argument --out: {out_dir} exists and is not a directory")
    if not _has_display():
        os.environ.setdefault("MUJOCO_GL", "egl")  # read by MuJoCo at import, also in workers
    from safewalk.experiments import compare

    width, height = args.video_size
    video = compare.VideoOptions(fps=args.video_fps, width=width, height=height)
    result = _call_stack(compare.compare, scenario, out_dir, seed=args.seed,
                         workers=args.workers, video=video, progress=not args.quiet)
    print(result.table)
    print(f"wall time: {result.wall_time_s:.0f} s")
    print(f"results in {out_dir}: {' '.join(f for f in result.files if '/' not in f)}; each "
          f"run's files in {out_dir}/<method>/ (comparison.md lists them)")
    return 0


def _add_compare(sub: argparse._SubParsersAction) -> None:
    from safewalk.experiments.compare import DEFAULT_WORKERS, VideoOptions

    video = VideoOptions()
    parser = sub.add_parser(
        "compare", help="run baseline, cbf and cbf-dob on a scenario and compare them with the "
        "paper: table, Figures 4 and 5, videos",
        description="Runs every method on the same scenario and seed, in worker processes, and "
        "writes comparison.md/.json, fig4.png, fig5.png, video_<method>.mp4 and each run's "
        "files into DIR.")
    _add_scenario_arguments(parser, optional=True, default="paper")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output directory (default: results/<scenario>-compare)")
    parser.add_argument("--seed", type=_non_negative_int, default=0,
                        help="random seed for perception noise, the same for every method "
                        "(default: 0)")
    parser.add_argument("--workers", type=_positive_int, default=DEFAULT_WORKERS,
                        help=f"worker processes (default: {DEFAULT_WORKERS})")
    parser.add_argument("--video-fps", type=_frame_rate, default=video.fps, metavar="F",
                        help="video frames per simulated second, also the playback rate, so "
                        f"the videos play at normal speed (default: {video.fps:g})")
    parser.add_argument("--video-size", type=_video_size, default=(video.width, video.height),
                        metavar="WxH", help="video frame size in pixels (default: "
                        f"{video.width}x{video.height})")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.set_defaults(handler=_cmd_compare)


def _add_estimate(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "estimate", help="probe the boxes and plot the mass estimates (the paper's Fig. 5)")
    _add_scenario_arguments(parser)
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output directory (default: results/<scenario>-estimate)")
    parser.add_argument("--seed", type=_non_negative_int, default=0,
                        help="random seed for perception noise (default: 0)")
    parser.set_defaults(handler=_cmd_estimate)


def _add_run(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("run", help="run one closed-loop episode and write its results")
    _add_scenario_arguments(parser)
    parser.add_argument("--method", choices=METHOD_NAMES, default=DEFAULT_METHOD,
                        help=f"control method (default: {DEFAULT_METHOD})")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output directory (default: results/<scenario>-<method>-<seed>)")
    parser.add_argument("--seed", type=_non_negative_int, default=0,
                        help="random seed for perception noise (default: 0)")
    parser.add_argument("--video", action="store_true", help="also render DIR/video.mp4")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(handler=_cmd_run)


def _add_view(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "view", help="watch one episode live in MuJoCo's interactive viewer (needs a display)")
    _add_scenario_arguments(parser)
    parser.add_argument("--method", choices=METHOD_NAMES, default=DEFAULT_METHOD,
                        help=f"control method (default: {DEFAULT_METHOD})")
    parser.add_argument("--seed", type=_non_negative_int, default=0,
                        help="random seed for perception noise (default: 0)")
    parser.set_defaults(handler=_cmd_view)


def _add_scenario(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("scenario", help="list built-in scenarios or show one resolved")
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    listing = actions.add_parser("list", help="list the built-in scenario names")
    listing.set_defaults(handler=_cmd_scenario_list)
    show = actions.add_parser("show", help="print a scenario as TOML with every default filled in")
    _add_scenario_arguments(show)
    show.set_defaults(handler=_cmd_scenario_show)


def _add_bench(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "bench", help="real-time factor of the whole stack against the raw mj_step rate"
    )
    _add_scenario_arguments(parser, optional=True)
    parser.add_argument("--seconds", type=_positive_seconds, default=DEFAULT_BENCH_SECONDS,
                        help=f"simulated seconds to time (default: {DEFAULT_BENCH_SECONDS:g})")
    parser.add_argument("--repeats", type=_positive_int, default=3,
                        help="stack/raw measurement pairs; medians are reported (default: 3)")
    parser.set_defaults(handler=_cmd_bench)


def _rate_text(rate: Mapping[str, Any] | None) -> str:
    if rate is None:
        return "n/a"
    low, high = rate["ci95"]
    return f"{100 * rate['rate']:.1f} % [{100 * low:.1f}, {100 * high:.1f}]"


def _cmd_sweep(args: argparse.Namespace) -> int:
    from safewalk.experiments import sweep

    if args.ray_address is not None and args.backend != "ray":
        raise _UsageError("argument --ray-address: only with --backend ray")
    scenario, randomization = load_sweep_scenario(args.scenario, args.set)
    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise _UsageError(f"argument --out: {out_dir} exists and is not a directory")
    try:
        result = _call_stack(
            sweep.run_sweep, scenario, randomization, n=args.n,
            methods=list(dict.fromkeys(args.method)), out_dir=out_dir, seed=args.seed,
            workers=args.workers, backend=args.backend, ray_address=args.ray_address,
            resume=args.resume, progress=True)
    except sweep.SweepError as err:
        raise _UsageError(str(err)) from err
    for method, stats in result.report["methods"].items():
        print(f"{method}: {stats['episodes']} episodes, success {_rate_text(stats['success'])}, "
              f"falls {_rate_text(stats['fall'])}")
    print(f"episodes done: {result.done}/{result.total}")
    print(f"report: {out_dir / 'report.md'}")
    if result.interrupted:
        return _fail(f"interrupted with {result.done} of {result.total} episodes done (kept in "
                     f"{out_dir / sweep.EPISODES_FILE}); to finish, run the same command again "
                     "with --resume", 130)
    return 0


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "sweep", help="Monte Carlo sweep: randomised episodes of a scenario, every method on "
        "the same draws, with a report",
        description="What is drawn comes from the scenario file's optional [randomize] table "
        "(see safewalk.scenario.Randomization); --set randomize.KEY=VALUE changes it too.")
    _add_scenario_arguments(parser)
    parser.add_argument("--n", type=_positive_int, required=True, metavar="N",
                        help="number of randomised episodes (draws)")
    parser.add_argument("--method", nargs="+", choices=METHOD_NAMES, required=True, metavar="M",
                        help=f"control methods, each run on every draw: {', '.join(METHOD_NAMES)}")
    parser.add_argument("--out", metavar="DIR", required=True, help="output directory")
    parser.add_argument("--workers", type=_positive_int, default=None, metavar="W",
                        help="episodes run at once (default: the number of CPUs; with ray, "
                        "the cluster's CPUs)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local worker processes or Ray tasks (default: local)")
    parser.add_argument("--ray-address", metavar="ADDRESS", default=None,
                        help="Ray cluster address (default: $RAY_ADDRESS, else a local Ray "
                        "instance)")
    parser.add_argument("--seed", type=_non_negative_int, default=0, metavar="S",
                        help="sweep seed; episode i's seed is derived from it and i (default: 0)")
    parser.add_argument("--resume", action="store_true",
                        help="run only the episodes missing from DIR/episodes.jsonl")
    parser.set_defaults(handler=_cmd_sweep)


def _cmd_margin(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario, args.set)
    from safewalk.experiments import margin
    from safewalk.io import atomic_write_json, atomic_write_npz

    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise _UsageError(f"argument --out: {out_dir} exists and is not a directory")
    report, samples = _call_stack(margin.study, n=args.n, n_validate=args.validate,
                                  seed=args.seed, workers=args.workers, base=scenario)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out_dir / "margin.json", report)
    atomic_write_npz(out_dir / "margin_samples.npz", **samples)
    fit, ship = report["fit"], report["ship"]
    print(f"fit on {fit['n_samples']} near samples from {args.n} runs: extent "
          f"{fit['extent_m']:.3f} m, tracking margin {fit['tracking_margin_m']:.3f} m")
    for i, check in enumerate(report["validation_rounds"], 1):
        print(f"validation {i}: extent {check['extent_m']:.3f} m + tracking "
              f"{check['tracking_margin_m']:.3f} m -> min clearance "
              f"{check['min_clearance_m']:+.3f} m over {args.validate} fresh runs")
    print(f"ship: controller.safety.extent = {ship['extent_m']}, "
          f"controller.safety.tracking_margin = {ship['tracking_margin_m']} (paper box: zeta "
          f"{ship['zeta_paper_box_m2']:.3f} m^2, safe distance "
          f"{ship['safe_distance_paper_box_m']:.3f} m)")
    print(f"results: {out_dir}")
    return 0 if report["validated"] else _fail("the margin did not validate: the body still "
                                               "reached into an obstacle's cylinder", 1)


def _add_margin(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "margin", help="size the CBF margin (robot extent, tracking margin) from closed-loop "
        "runs past a box, then validate it on fresh runs")
    _add_scenario_arguments(parser, optional=True)
    parser.add_argument("--n", type=_positive_int, default=16,
                        help="fitting runs (default: 16)")
    parser.add_argument("--validate", type=_positive_int, default=8,
                        help="validation runs per round (default: 8)")
    parser.add_argument("--workers", type=_positive_int, default=os.cpu_count() or 1,
                        help="processes (default: the number of CPUs)")
    parser.add_argument("--seed", type=_non_negative_int, default=0,
                        help="first seed of the draws (default: 0)")
    parser.add_argument("--out", metavar="DIR", default="results/margin",
                        help="output directory (default: results/margin)")
    parser.set_defaults(handler=_cmd_margin)


_COMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_run,
    _add_compare,
    _add_sweep,
    _add_estimate,
    _add_scenario,
    _add_bench,
    _add_margin,
    _add_view,
)
"""Subcommand registrars, in help order (compare, sweep, estimate, view go here)."""


def build_parser() -> argparse.ArgumentParser:
    """The ``safewalk`` argument parser (errors raise instead of exiting)."""
    parser = _Parser(
        prog="safewalk",
        description="Safety-critical Cassie walking in MuJoCo (H-LIP, whole-body control, "
        "hierarchical CBF safety).",
    )
    parser.add_argument("--version", action="version", version=f"safewalk {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for register in _COMMANDS:
        register(sub)
    return parser


def _one_line(message: str) -> str:
    return "; ".join(line.strip() for line in message.splitlines() if line.strip())


def _fail(message: str, code: int) -> int:
    print(f"safewalk: error: {_one_line(message)}", file=sys.stderr)
    return code


_SIGTERM_RETRY_S = 0.5
"""Delay before SIGTERM is re-sent in case its exception was swallowed [s]."""


class _Terminated(Exception):
    """SIGTERM arrived (raised from the signal handler, so the stack unwinds)."""


class _LevelFormatter(logging.Formatter):
    """``safewalk: warning: message``, the style of the error lines."""

    def format(self, record: logging.LogRecord) -> str:
        return f"safewalk: {record.levelname.lower()}: {_one_line(record.getMessage())}"


class _StderrHandler(logging.StreamHandler):
    """A stream handler on whatever ``sys.stderr`` is when a record comes.

    ``sys.stderr`` may be replaced between in-process calls of ``main`` (a test's capture).
    """

    @property  # type: ignore[override]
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
    swallowed (seen: numba compiling through llvmlite's ctypes callbacks printed "Exception
    ignored" and the run went on). So each delivery also re-sends SIGTERM after
    `_SIGTERM_RETRY_S`, until the stack has unwound and the timer is cancelled.
    """
    timers: list[threading.Timer] = []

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
    try:
        yield
    finally:
        for timer in timers:
            timer.cancel()
        signal.signal(signal.SIGTERM, previous)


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
    except (_UsageError, ScenarioError) as err:
        return _fail(str(err), 2)
    except _StartError as err:
        return _fail(f"cannot start the simulation: {err}", 1)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    except _Terminated:
        return _fail("terminated", 143)


if __name__ == "__main__":
    sys.exit(main())
