"""The ``safewalk`` subcommands: a registrar (``_add_*``) and a handler (``_cmd_*``) each."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from safewalk.cli.common import (
    DEFAULT_BENCH_SECONDS,
    UsageError,
    add_scenario_arguments,
    call_stack,
    fail,
    has_display,
    load_runner,
    non_negative_int,
    positive_int,
    positive_newtons,
    positive_seconds,
)
from safewalk.methods import DEFAULT_METHOD, METHOD_NAMES
from safewalk.scenario import (
    Scenario,
    builtin_names,
    load_scenario,
    load_sweep_scenario,
    scenario_to_toml,
)

RUN_VIDEO_FPS = 30.0
RUN_VIDEO_SIZE = (640, 480)
"""The video of ``run --video`` (frames per simulated second; width, height [px]): the defaults
of ``safewalk.analysis.render.VideoRecorder``, written out because the parser must not import
MuJoCo (``tests/test_cli.py`` checks they agree)."""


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
    if summary.get("render_time_s") is not None:
        # Apart from the real-time factor, which is the simulation's: a software-rendered
        # frame costs more than a hundred physics steps, so with it the factor would say
        # little about the controller.
        print(f"rendered video in {_fmt(summary['render_time_s'], '.1f', ' s')}")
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
        raise UsageError(f"argument --out: {out_dir} exists and is not a directory")
    if args.video and not has_display():
        # MuJoCo's default GL backend (GLFW) needs a display; it reads MUJOCO_GL at import.
        os.environ.setdefault("MUJOCO_GL", "egl")
    runner = load_runner()
    video = None
    if args.video:
        from safewalk.analysis.render import VideoRecorder

        video = VideoRecorder
    summary = call_stack(
        runner.run_episode,
        scenario,
        method=args.method,
        seed=args.seed,
        out_dir=out_dir,
        video=video,
        progress=not args.quiet,
    )
    _print_summary(summary, out_dir)
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario, args.set)
    if not has_display():
        raise UsageError(
            "view needs a display (DISPLAY and WAYLAND_DISPLAY are unset); record a video "
            f"instead with 'safewalk run {args.scenario} --video --out DIR', or run the viewer "
            "on a virtual display with 'xvfb-run safewalk view ...'")
    runner = load_runner()
    episode = call_stack(runner.Episode, scenario, method=args.method, seed=args.seed)
    from safewalk.analysis import render

    print("viewer open: the episode runs in real time; close the window to stop it")
    summary = call_stack(render.view_episode, episode)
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
    runner = load_runner()
    result = call_stack(runner.bench, scenario, seconds=args.seconds, repeats=args.repeats,
                        method=args.method, profile=args.profile)
    profile = result.pop("profile", None)
    first = [key for key in ("rtf_stack", "rtf_raw", "ratio") if key in result]
    for key in first + [key for key in result if key not in first]:
        value = result[key]
        if isinstance(value, list):
            text = "[" + ", ".join(f"{v:.4g}" if isinstance(v, float) else str(v)
                                   for v in value) + "]"
        else:
            text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"{key}: {text}")
    if profile is not None:
        print(f"profile (one more run, real-time factor {profile['rtf_profiled']:.3g}x with the "
              "stage timers on), per simulation step:")
        width = max(len(stage) for stage in profile["us_per_step"])
        for stage, us in profile["us_per_step"].items():
            print(f"  {stage:<{width}}  {us:7.1f} us  {100 * profile['share'][stage]:5.1f} %")
        total = sum(profile["us_per_step"].values())
        print(f"  {'total':<{width}}  {total:7.1f} us  100.0 %")
    return 0


def _cmd_estimate(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario, args.set)
    if not scenario.obstacles:
        raise UsageError(f"scenario {scenario.name!r} has no obstacles to estimate")
    default = Path("results") / f"{scenario.name}-estimate"
    out_dir = Path(args.out) if args.out is not None else default
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"argument --out: {out_dir} exists and is not a directory")
    from safewalk.analysis import estimation

    result = call_stack(estimation.estimate_masses, scenario, seed=args.seed)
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
        raise UsageError(f"argument --out: {out_dir} exists and is not a directory")
    if not has_display():
        os.environ.setdefault("MUJOCO_GL", "egl")  # read by MuJoCo at import, also in workers
    from safewalk.experiments import compare

    width, height = args.video_size
    video = compare.VideoOptions(fps=args.video_fps, width=width, height=height)
    result = call_stack(compare.compare, scenario, out_dir, seed=args.seed,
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
    add_scenario_arguments(parser, optional=True, default="paper")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output directory (default: results/<scenario>-compare)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="random seed for perception noise, the same for every method "
                        "(default: 0)")
    parser.add_argument("--workers", type=positive_int, default=DEFAULT_WORKERS,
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
    add_scenario_arguments(parser)
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output directory (default: results/<scenario>-estimate)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="random seed for perception noise (default: 0)")
    parser.set_defaults(handler=_cmd_estimate)


def _add_run(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("run", help="run one closed-loop episode and write its results")
    add_scenario_arguments(parser)
    parser.add_argument("--method", choices=METHOD_NAMES, default=DEFAULT_METHOD,
                        help=f"control method (default: {DEFAULT_METHOD})")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output directory (default: results/<scenario>-<method>-<seed>)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="random seed for perception noise (default: 0)")
    parser.add_argument(
        "--video", action="store_true",
        help=f"also render DIR/video.mp4 from the tracking camera, {RUN_VIDEO_SIZE[0]}x"
        f"{RUN_VIDEO_SIZE[1]} px at {RUN_VIDEO_FPS:g} frames per simulated second, so it plays "
        "at normal speed (fixed here; 'safewalk compare' has --video-size and --video-fps); "
        "the rendering time is printed apart from the real-time factor, which stays the "
        "simulation's")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(handler=_cmd_run)


def _add_view(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "view", help="watch one episode live in MuJoCo's interactive viewer (needs a display)")
    add_scenario_arguments(parser)
    parser.add_argument("--method", choices=METHOD_NAMES, default=DEFAULT_METHOD,
                        help=f"control method (default: {DEFAULT_METHOD})")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="random seed for perception noise (default: 0)")
    parser.set_defaults(handler=_cmd_view)


def _add_scenario(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("scenario", help="list built-in scenarios or show one resolved")
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    listing = actions.add_parser("list", help="list the built-in scenario names")
    listing.set_defaults(handler=_cmd_scenario_list)
    show = actions.add_parser("show", help="print a scenario as TOML with every default filled in")
    add_scenario_arguments(show)
    show.set_defaults(handler=_cmd_scenario_show)


def _add_bench(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "bench", help="real-time factor of the whole stack against the raw mj_step rate"
    )
    add_scenario_arguments(parser, optional=True)
    parser.add_argument("--seconds", type=positive_seconds, default=DEFAULT_BENCH_SECONDS,
                        help=f"simulated seconds to time (default: {DEFAULT_BENCH_SECONDS:g})")
    parser.add_argument("--repeats", type=positive_int, default=3,
                        help="stack/raw measurement pairs; medians are reported (default: 3)")
    parser.add_argument("--method", choices=METHOD_NAMES, default=DEFAULT_METHOD,
                        help=f"control method (default: {DEFAULT_METHOD})")
    parser.add_argument("--profile", action="store_true",
                        help="also print the cost of each stage per simulation step")
    parser.set_defaults(handler=_cmd_bench)


def _rate_text(rate: Mapping[str, Any] | None) -> str:
    if rate is None:
        return "n/a"
    low, high = rate["ci95"]
    return f"{100 * rate['rate']:.1f} % [{100 * low:.1f}, {100 * high:.1f}]"


def _cmd_sweep(args: argparse.Namespace) -> int:
    from safewalk.experiments import sweep

    if args.ray_address is not None and args.backend != "ray":
        raise UsageError("argument --ray-address: only with --backend ray")
    scenario, randomization = load_sweep_scenario(args.scenario, args.set)
    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"argument --out: {out_dir} exists and is not a directory")
    try:
        result = call_stack(
            sweep.run_sweep, scenario, randomization, n=args.n,
            methods=list(dict.fromkeys(args.method)), out_dir=out_dir, seed=args.seed,
            workers=args.workers, backend=args.backend, ray_address=args.ray_address,
            resume=args.resume, progress=True)
    except sweep.SweepError as err:
        raise UsageError(str(err)) from err
    for method, stats in result.report["methods"].items():
        print(f"{method}: {stats['episodes']} episodes, success {_rate_text(stats['success'])}, "
              f"falls {_rate_text(stats['fall'])}")
    print(f"episodes done: {result.done}/{result.total}")
    print(f"report: {out_dir / 'report.md'}")
    if result.interrupted:
        return fail(f"interrupted with {result.done} of {result.total} episodes done (kept in "
                     f"{out_dir / sweep.EPISODES_FILE}); to finish, run the same command again "
                     "with --resume", 130)
    return 0


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "sweep", help="Monte Carlo sweep: randomised episodes of a scenario, every method on "
        "the same draws, with a report",
        description="What is drawn comes from the scenario file's optional [randomize] table "
        "(see safewalk.scenario.Randomization); --set randomize.KEY=VALUE changes it too.")
    add_scenario_arguments(parser)
    parser.add_argument("--n", type=positive_int, required=True, metavar="N",
                        help="number of randomised episodes (draws)")
    # "extend": --method cbf --method cbf-dob runs both, as --method cbf cbf-dob does.
    parser.add_argument("--method", nargs="+", action="extend", choices=METHOD_NAMES,
                        required=True, metavar="M",
                        help=f"control methods, each run on every draw: {', '.join(METHOD_NAMES)}")
    parser.add_argument("--out", metavar="DIR", required=True, help="output directory")
    parser.add_argument("--workers", type=positive_int, default=None, metavar="W",
                        help="episodes run at once (default: the number of CPUs; with ray, "
                        "the cluster's CPUs)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local worker processes or Ray tasks (default: local)")
    parser.add_argument("--ray-address", metavar="ADDRESS", default=None,
                        help="Ray cluster address (default: $RAY_ADDRESS, else a local Ray "
                        "instance)")
    parser.add_argument("--seed", type=non_negative_int, default=0, metavar="S",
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
        raise UsageError(f"argument --out: {out_dir} exists and is not a directory")
    report, samples = call_stack(margin.study, n=args.n, n_validate=args.validate,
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
    return 0 if report["validated"] else fail("the margin did not validate: the body still "
                                               "reached into an obstacle's cylinder", 1)


def _add_margin(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "margin", help="size the CBF margin (robot extent, tracking margin) from closed-loop "
        "runs past a box, then validate it on fresh runs")
    add_scenario_arguments(parser, optional=True)
    parser.add_argument("--n", type=positive_int, default=16,
                        help="fitting runs (default: 16)")
    parser.add_argument("--validate", type=positive_int, default=8,
                        help="validation runs per round (default: 8)")
    parser.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1,
                        help="processes (default: the number of CPUs)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="first seed of the draws (default: 0)")
    parser.add_argument("--out", metavar="DIR", default="results/margin",
                        help="output directory (default: results/margin)")
    parser.set_defaults(handler=_cmd_margin)


def _cmd_capability(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario, args.set)
    from safewalk.experiments import capability
    from safewalk.io import atomic_write_json

    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"argument --out: {out_dir} exists and is not a directory")
    report = call_stack(capability.study, args.forces, n=args.n, seed=args.seed,
                        workers=args.workers, base=scenario)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out_dir / "capability.json", report)
    for row in report["forces"]:
        counts = ", ".join(f"{k} {v}" for k, v in row["statuses"].items())
        low, high = row["fall_ci95"]
        print(f"{row['force_n']:6.1f} N: {counts} (falls {100 * row['fall_rate']:.0f} % "
              f"[{100 * low:.1f}, {100 * high:.1f}])")
    cap, nxt = report["capability_n"], report["next_force_n"]
    if cap is None:
        print(f"capability: below {nxt:g} N (a run fell at the smallest force)")
    elif nxt is None:
        print(f"capability: at least {cap:g} N (nothing fell up to the largest force)")
    else:
        print(f"capability: {cap:g} N (nothing fell up to it; a run fell at {nxt:g} N); "
              f"set controller.safety.push_capability_n = {cap:g}")
    print(f"results: {out_dir}")
    return 0


def _add_capability(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "capability", help="measure the gait's push capability: the largest box slide force "
        "it pushes aside without falling, from closed-loop runs")
    add_scenario_arguments(parser, optional=True, default="paper")
    parser.add_argument("--forces", type=positive_newtons, nargs="+", metavar="N",
                        default=[10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0],
                        help="slide forces of the lighter box to try [N] "
                        "(default: 10 20 ... 80)")
    parser.add_argument("--n", type=positive_int, default=4,
                        help="draws per force (default: 4)")
    parser.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1,
                        help="processes (default: the number of CPUs)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="first seed of the draws (default: 0)")
    parser.add_argument("--out", metavar="DIR", default="results/capability",
                        help="output directory (default: results/capability)")
    parser.set_defaults(handler=_cmd_capability)


COMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_run,
    _add_compare,
    _add_sweep,
    _add_estimate,
    _add_scenario,
    _add_bench,
    _add_margin,
    _add_capability,
    _add_view,
)
"""Subcommand registrars, in help order (compare, sweep, estimate, view go here)."""
