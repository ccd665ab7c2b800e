"""Monte Carlo sweeps: many randomised episodes of one scenario, every method on the same draws.

``safewalk sweep`` calls :func:`run_sweep`. Episode ``i`` of a sweep with seed ``S`` has the seed
:func:`episode_seed` ``(S, i)`` (the ``i``-th child of ``numpy.random.SeedSequence(S)``); that seed
alone fixes both the draw (:func:`draw_episode`) and the episode's own randomness, and every
method runs on it, so methods are compared on identical worlds.

What is drawn, and from which ranges, is a :class:`safewalk.scenario.Randomization`, read
from the scenario file's optional ``[randomize]`` table and ``--set randomize.KEY=VALUE`` by
:func:`safewalk.scenario.load_sweep_scenario`.

Output directory::

    sweep.json      the sweep's definition (base scenario, randomisation, n, methods, seed);
                    --resume refuses a directory written by a different sweep
    episodes.jsonl  one JSON object per finished (episode, method): its episode index, method,
                    seed, drawn ``params`` and the runner's summary fields
    report.json     per method: success, fall, primary-CBF violation and mass-order rates with
    report.md       95 % Wilson intervals, median time to goal, success binned by mass ratio
                    and by friction
    success_vs_mass_ratio.png, success_vs_friction.png

Crash safety: only the parent process writes ``episodes.jsonl``; each finished episode is one
``os.write`` of a complete line to the file opened ``O_APPEND``, then fsync. A sweep killed at
any point (even SIGKILL) keeps every episode already written; at worst the last line is torn,
and the next ``--resume`` truncates it and runs that episode again. The report is a pure
function of the file's records (sorted by episode and method, wall-clock fields unused), so an
interrupted and resumed sweep reports exactly what an uninterrupted one does.

SIGINT (Ctrl-C): the first stops submitting episodes and lets the running ones finish and be
recorded; a second abandons them. Either way the report of what is done is written and
:attr:`SweepResult.interrupted` is set (the CLI exits 130 and says how to resume).

Backends: ``local`` runs episodes in a ``ProcessPoolExecutor`` with ``spawn`` worker processes
(each imports the simulator and builds its own MuJoCo model); ``ray`` submits the same episode
function as a Ray task, to a local Ray instance or the cluster at ``RAY_ADDRESS`` /
``ray_address``. Both keep at most ``workers`` episodes in flight.

This module does not import MuJoCo: the episodes run in the workers, and the report and draws
are pure Python and NumPy.
"""

from __future__ import annotations

import dataclasses
import fcntl
import io
import json
import logging
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import statistics
import sys
import threading
from collections import Counter, deque
from collections.abc import Iterable, Mapping, Sequence
from concurrent import futures
from dataclasses import dataclass
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any, Literal, Protocol

import numpy as np

from safewalk.io import atomic_write_bytes, atomic_write_json, atomic_write_text, to_json_ready
from safewalk.scenario import (
    Perception,
    Push,
    Randomization,
    Scenario,
    ScenarioError,
    scenario_to_dict,
)

__all__ = [
    "BACKENDS",
    "EPISODES_FILE",
    "SWEEP_FILE",
    "WALL_TIME_FIELDS",
    "SweepError",
    "SweepResult",
    "draw_episode",
    "episode_seed",
    "read_records",
    "run_sweep",
    "summarize",
    "wilson_interval",
    "write_report",
]

BACKENDS = ("local", "ray")
EPISODES_FILE = "episodes.jsonl"
SWEEP_FILE = "sweep.json"
WALL_TIME_FIELDS = ("wall_time_s", "real_time_factor")
"""Summary fields that depend on the machine's speed: never used by the report or compared."""

_FORMAT = 1
"""Version of the ``sweep.json`` layout."""
_DRAW_STREAM = 0x5357
"""Second word of the draw generator's seed ``[seed, _DRAW_STREAM]``: a stream of its own, apart
from the episode's ``default_rng(seed)`` and ``default_rng([seed, 1])``."""
_MAX_REDRAWS = 100
"""Draws of one episode rejected by scenario validation (overlapping boxes) before giving up."""
_MAX_MASS_TRIES = 10_000
"""Mass draws rejected by the ratio rule before giving up (only a ratio near max/min gets here)."""
_Z95 = 1.959963984540054
"""Standard normal quantile of 0.975 (two-sided 95 %)."""
_MAX_BINS = 6
_EPISODES_PER_BIN = 10
_POLL_S = 0.5
"""How often the parent wakes while waiting for episodes (so SIGINT is seen promptly) [s]."""


class SweepError(ValueError):
    """A sweep that cannot start or continue: an existing or foreign output, a corrupt file."""


# ---------------------------------------------------------------------------------------------
# Draws
# ---------------------------------------------------------------------------------------------


def episode_seed(seed: int, episode: int) -> int:
    """The seed of one episode of a sweep: the ``episode``-th child of ``SeedSequence(seed)``.

    Args:
        seed: The sweep's seed.
        episode: Episode index, from 0.

    Returns:
        A 32-bit seed; it fixes the episode's draw and its run.
    """
    child = np.random.SeedSequence(seed, spawn_key=(episode,))
    return int(child.generate_state(1)[0])


def _draw_masses(rng: np.random.Generator, spec: Randomization, count: int) -> np.ndarray:
    """``count`` masses in descending order, the first >= min_mass_ratio × the second."""
    for _ in range(_MAX_MASS_TRIES):
        masses = np.sort(rng.uniform(*spec.mass_kg, size=count))[::-1]
        if count < 2 or masses[0] >= spec.min_mass_ratio * masses[1]:
            return masses
    raise ScenarioError(f"no masses in {list(spec.mass_kg)} kg met the ratio in "
                        f"{_MAX_MASS_TRIES} draws; lower it or widen randomize.mass_kg",
                        key="randomize.min_mass_ratio")


def _draw_params(base: Scenario, spec: Randomization, rng: np.random.Generator,
                 ) -> dict[str, Any]:
    """One draw as JSON-ready parameters (every random number is drawn, used or not)."""
    boxes = base.obstacles
    count = len(boxes)
    masses = _draw_masses(rng, spec, count)
    by_rank = sorted(range(count), key=lambda j: -boxes[j].mass_kg)  # stable: file order
    mass = np.empty(count)
    mass[by_rank] = masses
    slots = rng.permutation(count) if spec.shuffle_positions else np.arange(count)
    jitter = rng.uniform(-1.0, 1.0, size=(count, 3))
    friction = rng.uniform(*spec.friction, size=count)
    level = float(rng.uniform(*spec.noise_level))
    push_u, push_force, push_angle, push_start = (
        rng.random(), rng.uniform(*spec.push_force_n), rng.uniform(-math.pi, math.pi),
        rng.uniform(*spec.push_start_s))
    start_jitter = rng.uniform(-1.0, 1.0, size=3)

    obstacles = {}
    for j, box in enumerate(boxes):
        x, y = boxes[slots[j]].position
        obstacles[box.name] = {
            "position": [float(x + spec.position_jitter_m * jitter[j, 0]),
                         float(y + spec.position_jitter_m * jitter[j, 1])],
            "yaw": float(box.yaw + math.radians(spec.yaw_jitter_deg) * jitter[j, 2]),
            "mass_kg": float(mass[j]),
            "friction": float(friction[j]),
        }
    noise = base.perception
    push = None
    if push_u < spec.push_probability:
        push = {"start_s": float(push_start), "duration_s": spec.push_duration_s,
                "force_n": [float(push_force * math.cos(push_angle)),
                            float(push_force * math.sin(push_angle)), 0.0]}
    return {
        "obstacles": obstacles,
        "heavier": boxes[by_rank[0]].name if count else None,
        "mass_ratio": float(masses[0] / masses[1]) if count >= 2 else None,
        "mean_friction": float(friction.mean()) if count else None,
        "noise_level": level,
        "perception": {
            "position_noise_m": noise.position_noise_m + level * spec.position_noise_m,
            "velocity_noise_mps": noise.velocity_noise_mps + level * spec.velocity_noise_mps,
            "yaw_noise_rad": noise.yaw_noise_rad + level * math.radians(spec.yaw_noise_deg),
        },
        "push": push,
        "start": [float(base.start[0] + spec.start_jitter_m * start_jitter[0]),
                  float(base.start[1] + spec.start_jitter_m * start_jitter[1])],
        "start_yaw": float(base.start_yaw
                           + math.radians(spec.start_yaw_jitter_deg) * start_jitter[2]),
    }


def _apply_params(base: Scenario, params: Mapping[str, Any]) -> Scenario:
    """The base scenario with drawn parameters (validated: raises ScenarioError)."""
    obstacles = tuple(
        dataclasses.replace(box, position=tuple(p["position"]), yaw=p["yaw"],
                            mass_kg=p["mass_kg"], friction=p["friction"])
        for box, p in ((box, params["obstacles"][box.name]) for box in base.obstacles))
    push = params["push"]
    extra = (Push(push["start_s"], push["duration_s"], tuple(push["force_n"])),) if push else ()
    return dataclasses.replace(
        base, obstacles=obstacles, pushes=base.pushes + extra,
        perception=Perception(**params["perception"]), start=tuple(params["start"]),
        start_yaw=params["start_yaw"])


def draw_episode(base: Scenario, spec: Randomization, seed: int,
                 ) -> tuple[Scenario, dict[str, Any]]:
    """Draw one episode's world: deterministic in ``seed``.

    A draw the scenario rejects (boxes overlapping each other or the start, the goal inside a
    box) is replaced by the next draw of the same generator.

    Args:
        base: The sweep's base scenario.
        spec: What to draw and from which ranges.
        seed: The episode's seed (:func:`episode_seed`).

    Returns:
        The drawn scenario and the drawn parameters (JSON-ready: per box position, yaw, mass
        and friction; ``heavier`` box name, ``mass_ratio`` heaviest / second, ``mean_friction``,
        ``noise_level``, ``perception``, ``push`` or None, ``start``, ``start_yaw``).

    Raises:
        ScenarioError: No valid draw in ``_MAX_REDRAWS`` attempts.
    """
    rng = np.random.default_rng([seed, _DRAW_STREAM])
    error: ScenarioError | None = None
    for _ in range(_MAX_REDRAWS):
        params = _draw_params(base, spec, rng)
        try:
            return _apply_params(base, params), params
        except ScenarioError as err:
            error = err
    raise ScenarioError(f"no valid draw in {_MAX_REDRAWS} attempts for seed {seed} (last: "
                        f"{error}); lower the position jitter", key="randomize")


# ---------------------------------------------------------------------------------------------
# Episode records
# ---------------------------------------------------------------------------------------------


def _parse_lines(data: bytes, name: str) -> tuple[list[dict[str, Any]], int]:
    """Records of a JSON-lines file's complete lines, and the byte length of those lines.

    A last line without its newline is torn (the write was cut off) and left out.
    """
    end = data.rfind(b"\n") + 1
    records = []
    for number, line in enumerate(data[:end].splitlines(), start=1):
        try:
            record = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise SweepError(f"{name}:{number}: not a JSON record ({err})") from None
        if not (isinstance(record, dict) and isinstance(record.get("episode"), int)
                and isinstance(record.get("method"), str)):
            raise SweepError(f"{name}:{number}: not an episode record (no episode and method)")
        records.append(record)
    return records, end


def read_records(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The episode records of an ``episodes.jsonl``, a torn last line ignored.

    Args:
        path: The file; a missing file has no records.

    Returns:
        Records in file (completion) order.

    Raises:
        SweepError: A complete line that is not an episode record.
    """
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        return []
    return _parse_lines(data, str(path))[0]


class _Appender:
    """The parent's append-only handle on ``episodes.jsonl``, locked against a second sweep."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            raise SweepError(f"{path} is being written by another sweep") from None

    def load(self) -> list[dict[str, Any]]:
        """Read the records and truncate a torn last line (appends must start on a new line)."""
        data = self.path.read_bytes()
        records, end = _parse_lines(data, str(self.path))
        if end < len(data):
            os.ftruncate(self.fd, end)
            os.fsync(self.fd)
        return records

    def append(self, record: Mapping[str, Any]) -> None:
        """Append one record as one line, durably."""
        line = json.dumps(to_json_ready(record), sort_keys=True, allow_nan=False) + "\n"
        data = line.encode("utf-8")
        written = os.write(self.fd, data)
        while written < len(data):  # only on a short write (disk full): finish the line
            written += os.write(self.fd, data[written:])
        os.fsync(self.fd)

    def close(self) -> None:
        os.close(self.fd)


# ---------------------------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------------------------


def wilson_interval(successes: int, trials: int) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion.

    Args:
        successes: Number of successes, 0 <= successes <= trials.
        trials: Number of trials, > 0.

    Returns:
        (low, high), within [0, 1].

    Raises:
        ValueError: Counts out of range.
    """
    if not 0 <= successes <= trials or trials <= 0:
        raise ValueError(f"expected 0 <= successes <= trials, trials > 0; got {successes}, "
                         f"{trials}")
    p = successes / trials
    z2 = _Z95 * _Z95
    denominator = 1.0 + z2 / trials
    centre = (p + z2 / (2 * trials)) / denominator
    half = _Z95 * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials)) / denominator
    # The ends are exactly 0 and 1 at 0 and all successes (the formula's rounding aside).
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def _rate(flags: Sequence[bool]) -> dict[str, Any] | None:
    """Count, trials, rate and 95 % Wilson interval of a list of outcomes; None when empty."""
    if not flags:
        return None
    count = sum(flags)
    low, high = wilson_interval(count, len(flags))
    return {"count": count, "n": len(flags), "rate": count / len(flags), "ci95": [low, high]}


def _method_stats(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    violations, orders, times = [], [], []
    for r in records:
        heavier = r["params"]["heavier"]
        h = (r.get("min_h") or {}).get(heavier)
        if heavier is not None and h is not None:
            violations.append(h < 0.0)
        priority = r.get("priority") or []
        if heavier is not None and priority:
            orders.append(priority[0] == heavier)
        if r.get("reached_goal") and r.get("time_to_goal_s") is not None:
            times.append(r["time_to_goal_s"])
    return {
        "episodes": len(records),
        "statuses": dict(sorted(Counter(str(r.get("status")) for r in records).items())),
        "success": _rate([bool(r.get("reached_goal")) for r in records]),
        "fall": _rate([bool(r.get("fell")) for r in records]),
        "primary_cbf_violation": _rate(violations),
        "mass_order_accuracy": _rate(orders),
        "median_time_to_goal_s": statistics.median(times) if times else None,
    }


def _binned(records: Sequence[Mapping[str, Any]], methods: Sequence[str], param: str,
            ) -> dict[str, Any]:
    """Success per method in bins of one drawn parameter (equal-count bins over episodes)."""
    values = {r["episode"]: r["params"][param] for r in records
              if r["params"].get(param) is not None}
    if not values:
        return {"edges": [], "methods": {m: [] for m in methods}}
    ordered = np.array(sorted(values.values()))
    n_bins = max(1, min(_MAX_BINS, len(ordered) // _EPISODES_PER_BIN))
    edges = np.unique(np.quantile(ordered, np.linspace(0.0, 1.0, n_bins + 1)))
    if len(edges) == 1:
        edges = np.repeat(edges, 2)
    out: dict[str, list[dict[str, Any] | None]] = {}
    for method in methods:
        flags: list[list[bool]] = [[] for _ in range(len(edges) - 1)]
        for r in records:
            if r["method"] == method and r["episode"] in values:
                index = int(np.searchsorted(edges[1:-1], values[r["episode"]], side="right"))
                flags[index].append(bool(r.get("reached_goal")))
        out[method] = [_rate(f) for f in flags]
    return {"edges": edges.tolist(), "methods": out}


def summarize(records: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """The sweep report of a set of episode records: a pure function of their content.

    Records are sorted by (episode, method), so the order they finished in does not matter,
    and wall-clock fields are not read. The heavier box of an episode is the drawn one with
    the larger true mass (``params.heavier``). Rates are dicts of count, n, rate and 95 %
    Wilson interval ``ci95``, None when nothing applies (mass order for a method without a
    priority list, like ``baseline``).

    Args:
        records: Episode records as written to ``episodes.jsonl``.

    Returns:
        ``episodes`` (count), ``methods`` (per method: ``episodes``, ``statuses``, ``success``,
        ``fall``, ``primary_cbf_violation`` (min h of the heavier box < 0),
        ``mass_order_accuracy`` (first of ``priority`` is the heavier box),
        ``median_time_to_goal_s`` of the successes) and ``bins`` (success per method over
        ``mass_ratio`` and ``mean_friction`` bins).
    """
    ordered = sorted(records, key=lambda r: (r["episode"], r["method"]))
    methods = sorted({r["method"] for r in ordered})
    return {
        "episodes": len(ordered),
        "methods": {m: _method_stats([r for r in ordered if r["method"] == m]) for m in methods},
        "bins": {param: _binned(ordered, methods, param)
                 for param in ("mass_ratio", "mean_friction")},
    }


def _percent(rate: Mapping[str, Any] | None) -> str:
    if rate is None:
        return "n/a"
    low, high = rate["ci95"]
    return (f"{100 * rate['rate']:.1f} % ({rate['count']}/{rate['n']}; "
            f"{100 * low:.1f}–{100 * high:.1f})")


_PLOTS = {
    "mass_ratio": ("success_vs_mass_ratio.png", "mass ratio, heavier / lighter box [-]"),
    "mean_friction": ("success_vs_friction.png", "mean box–floor friction coefficient μ [-]"),
}


def _markdown(report: Mapping[str, Any]) -> str:
    lines = [
        "# Sweep report",
        "",
        f"{report['episodes']} episode records. Rates with their 95 % Wilson interval [%].",
        "",
        "| method | episodes | success | fall | primary CBF violation | mass order right "
        "| median time to goal |",
        "|---|---|---|---|---|---|---|",
    ]
    for method, s in report["methods"].items():
        time = s["median_time_to_goal_s"]
        lines.append(
            f"| {method} | {s['episodes']} | {_percent(s['success'])} | {_percent(s['fall'])} "
            f"| {_percent(s['primary_cbf_violation'])} | {_percent(s['mass_order_accuracy'])} "
            f"| {'n/a' if time is None else f'{time:.2f} s'} |")
    lines += ["", "Statuses: " + "; ".join(
        f"{m}: " + ", ".join(f"{k} {v}" for k, v in s["statuses"].items())
        for m, s in report["methods"].items()), ""]
    for param, (png, label) in _PLOTS.items():
        binned = report["bins"][param]
        lines += [f"## Success by {label}", ""]
        if not binned["edges"]:
            lines += ["n/a (fewer than two boxes)", ""]
            continue
        edges = binned["edges"]
        lines += ["| bin | " + " | ".join(binned["methods"]) + " |",
                  "|---|" + "---|" * len(binned["methods"])]
        for i in range(len(edges) - 1):
            cells = [_percent(rates[i]) for rates in binned["methods"].values()]
            lines.append(f"| {edges[i]:.3g}–{edges[i + 1]:.3g} | " + " | ".join(cells) + " |")
        lines += ["", f"![success by {param}]({png})", ""]
    return "\n".join(lines)


def _plot(binned: Mapping[str, Any], xlabel: str) -> bytes:
    """PNG of the binned success rate per method with Wilson error bars (Agg, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.0, 4.0), dpi=100)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    edges = np.asarray(binned["edges"])
    if len(edges):
        centres = (edges[:-1] + edges[1:]) / 2
        span = max(float(edges[-1] - edges[0]), 1e-9)
        methods = list(binned["methods"])
        for k, method in enumerate(methods):
            points = [(c, r) for c, r in zip(centres, binned["methods"][method], strict=True)
                      if r is not None]
            if not points:
                continue
            shift = (k - (len(methods) - 1) / 2) * 0.015 * span
            x = np.array([c for c, _ in points]) + shift
            rate = np.array([100 * r["rate"] for _, r in points])
            ci = np.array([[100 * r["ci95"][0], 100 * r["ci95"][1]] for _, r in points])
            yerr = np.clip([rate - ci[:, 0], ci[:, 1] - rate], 0.0, None)
            axes.errorbar(x, rate, yerr=yerr, fmt="o-",
                          capsize=4, label=method)
        axes.legend()
    else:
        axes.text(0.5, 0.5, "no data", ha="center", va="center", transform=axes.transAxes)
    axes.set_xlabel(xlabel)
    axes.set_ylabel("success rate (goal reached) [%]")
    axes.set_ylim(-5.0, 105.0)
    axes.grid(alpha=0.3)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()


def write_report(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Write ``report.json``, ``report.md`` and the two plots from ``episodes.jsonl``.

    Args:
        out_dir: The sweep's output directory.

    Returns:
        The report (:func:`summarize` of the records).
    """
    out = Path(out_dir)
    report = summarize(read_records(out / EPISODES_FILE))
    atomic_write_json(out / "report.json", report)
    atomic_write_text(out / "report.md", _markdown(report))
    for param, (png, label) in _PLOTS.items():
        atomic_write_bytes(out / png, _plot(report["bins"][param], label))
    return report


# ---------------------------------------------------------------------------------------------
# Backends
# ---------------------------------------------------------------------------------------------


def _run_job(scenario: Scenario, method: str, seed: int) -> dict[str, Any]:
    """Run one episode (in a worker process); the JSON-ready summary."""
    from safewalk.runner import run_episode

    return to_json_ready(run_episode(scenario, method=method, seed=seed))


class _Backend(Protocol):
    slots: int

    def submit(self, scenario: Scenario, method: str, seed: int) -> Any: ...

    def wait(self, handles: Sequence[Any]) -> list[Any]: ...

    def result(self, handle: Any) -> dict[str, Any]: ...

    def abandon(self, handles: Sequence[Any]) -> None: ...

    def close(self) -> None: ...


def _exit_with_parent(sentinel: int) -> None:
    multiprocessing.connection.wait([sentinel])
    os._exit(1)


def _init_worker(pids: Any) -> None:
    # SIGINT is the parent's business: Ctrl-C in a terminal reaches the whole process group,
    # and a running episode must not die half-way while the parent lets it finish.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    pids.put(os.getpid())
    # A parent killed outright (SIGKILL) cannot stop its workers, and an idle worker would wait
    # for work forever: each one leaves when its parent's sentinel says the parent is gone.
    parent = multiprocessing.parent_process()
    if parent is not None:
        threading.Thread(target=_exit_with_parent, args=(parent.sentinel,), daemon=True).start()


class _LocalBackend:
    """A pool of ``spawn`` worker processes on this machine."""

    def __init__(self, workers: int) -> None:
        context = multiprocessing.get_context("spawn")
        self.slots = workers
        self._pids = context.SimpleQueue()
        self._pool = futures.ProcessPoolExecutor(workers, mp_context=context,
                                                 initializer=_init_worker,
                                                 initargs=(self._pids,))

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
            # Running episodes cannot be cancelled: stop the workers (ours, by their pid).
            while not self._pids.empty():
                try:
                    os.kill(self._pids.get(), signal.SIGTERM)
                except ProcessLookupError:
                    pass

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


# ---------------------------------------------------------------------------------------------
# The sweep
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        out_dir: The output directory.
        total: (episode, method) pairs of the whole sweep.
        done: Pairs recorded in ``episodes.jsonl`` now.
        ran: Pairs this call ran.
        interrupted: SIGINT stopped it before every pair was done.
        report: The written report (:func:`summarize`).
    """

    out_dir: Path
    total: int
    done: int
    ran: int
    interrupted: bool
    report: dict[str, Any]


class _Interrupts:
    """SIGINT handling while episodes run: the first is counted, the second raises."""

    def __init__(self) -> None:
        self.count = 0
        self._previous: Any = None
        self._installed = False

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1
        if self.count > 1:
            raise KeyboardInterrupt

    def __enter__(self) -> _Interrupts:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
            self._installed = True
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        if self._installed:
            previous = signal.default_int_handler if self._previous is None else self._previous
            signal.signal(signal.SIGINT, previous)


def _config(base: Scenario, spec: Randomization, n: int, methods: Sequence[str],
            seed: int) -> dict[str, Any]:
    scenario = scenario_to_dict(base)
    scenario.pop("source")
    config = {"format": _FORMAT, "scenario": scenario,
              "randomization": dataclasses.asdict(spec), "n": n, "methods": list(methods),
              "seed": seed}
    return json.loads(json.dumps(to_json_ready(config), sort_keys=True))


def _differences(old: Any, new: Any, key: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        return [d for k in sorted(set(old) | set(new))
                for d in _differences(old.get(k), new.get(k), f"{key}.{k}" if key else k)]
    if old != new:
        return [f"{key} is {json.dumps(old)} there, {json.dumps(new)} now"]
    return []


def _check_config(path: Path, config: Mapping[str, Any]) -> None:
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise SweepError(f"cannot read {path}: {err}") from None
    differences = _differences(old, config)
    if differences:
        shown = "; ".join(differences[:3]) + ("; ..." if len(differences) > 3 else "")
        raise SweepError(f"{path} was written by a different sweep ({shown}); resume with the "
                         "same SCENARIO, --n, --method, --seed and --set, or use another --out")


def _running_success(records: Sequence[Mapping[str, Any]]) -> str:
    counts: dict[str, list[int]] = {}
    for r in records:
        tally = counts.setdefault(r["method"], [0, 0])
        tally[0] += bool(r.get("reached_goal"))
        tally[1] += 1
    return ", ".join(f"{m} {100 * k / n:.0f}% ({k}/{n})" for m, (k, n) in sorted(counts.items()))


def _notice(message: str) -> None:
    from tqdm import tqdm

    tqdm.write(message, file=sys.stderr)


def run_sweep(
    base: Scenario,
    randomization: Randomization,
    *,
    n: int,
    methods: Sequence[str],
    out_dir: str | os.PathLike[str],
    seed: int = 0,
    workers: int | None = None,
    backend: Literal["local", "ray"] = "local",
    ray_address: str | None = None,
    resume: bool = False,
    progress: bool = False,
) -> SweepResult:
    """Run ``n`` randomised episodes of ``base`` with each method and write the report.

    Episodes are submitted episode by episode (every method of episode 0, then of episode 1,
    ...), at most ``workers`` at a time; each finished one is appended to
    ``out_dir/episodes.jsonl`` at once. See the module docstring for the files, crash safety
    and SIGINT.

    Args:
        base: Base scenario.
        randomization: What to draw (checked against ``base``).
        n: Number of episodes (draws), >= 1.
        methods: Control methods, each run on every draw.
        out_dir: Output directory (created).
        seed: The sweep's seed; episode ``i`` uses :func:`episode_seed` ``(seed, i)``.
        workers: Episodes in flight: worker processes for ``local`` (default
            ``os.cpu_count()``), concurrent tasks for ``ray`` (default the cluster's CPUs).
        backend: ``local`` or ``ray``.
        ray_address: Ray cluster address (default ``RAY_ADDRESS``, else a local instance).
        resume: Run only the pairs missing from an existing ``episodes.jsonl`` (which must come
            from the same sweep); without it, an existing non-empty file is an error.
        progress: Show a progress bar with the running success rate (only on a terminal).

    Returns:
        What was done; ``interrupted`` when SIGINT stopped it early.

    Raises:
        SweepError: Existing results without ``resume``, results of a different sweep, a
            corrupt ``episodes.jsonl``, another sweep writing it, Ray unavailable.
        ScenarioError: The randomisation does not fit the scenario.
        ValueError: Bad ``n``, ``methods``, ``workers`` or ``backend``.
    """
    if n < 1 or not methods or len(set(methods)) != len(methods) or (
            workers is not None and workers < 1) or backend not in BACKENDS:
        raise ValueError(f"expected n >= 1, distinct methods, workers >= 1 and a backend in "
                         f"{BACKENDS}; got n={n}, methods={list(methods)}, workers={workers}, "
                         f"backend={backend!r}")
    randomization.check(base)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = _config(base, randomization, n, methods, seed)
    appender = _Appender(out / EPISODES_FILE)
    try:
        records = appender.load()
        if records and not resume:
            raise SweepError(f"{appender.path} already holds {len(records)} episode records; "
                             "add --resume to run the missing ones, or use another --out")
        if records and not (out / SWEEP_FILE).exists():
            raise SweepError(f"{appender.path} has records but {out / SWEEP_FILE} is missing, "
                             "so they cannot be checked against this sweep; use another --out")
        if records:
            _check_config(out / SWEEP_FILE, config)
        atomic_write_json(out / SWEEP_FILE, config)
        expected = {(i, m) for i in range(n) for m in methods}
        done: set[tuple[int, str]] = set()
        for number, r in enumerate(records, start=1):
            key = (r["episode"], r["method"])
            if key not in expected or key in done:
                what = "repeats" if key in done else "is not part of this sweep:"
                raise SweepError(f"{appender.path}:{number} {what} episode {key[0]} method "
                                 f"{key[1]!r}")
            done.add(key)
        pending = [(i, m) for i in range(n) for m in methods if (i, m) not in done]
        ran, interrupted = _run_pending(base, randomization, seed, pending, appender, records,
                                        workers, backend, ray_address, progress, len(expected))
    finally:
        appender.close()
    report = write_report(out)
    return SweepResult(out_dir=out, total=len(expected), done=report["episodes"], ran=ran,
                       interrupted=interrupted, report=report)


def _make_backend(backend: str, workers: int | None, ray_address: str | None,
                  jobs: int) -> _Backend:
    if backend == "ray":
        return _RayBackend(workers, ray_address)
    return _LocalBackend(min(workers or os.cpu_count() or 1, jobs))


def _run_pending(base: Scenario, spec: Randomization, seed: int,
                 pending: Sequence[tuple[int, str]], appender: _Appender,
                 records: list[dict[str, Any]], workers: int | None, backend: str,
                 ray_address: str | None, progress: bool, total: int) -> tuple[int, bool]:
    """Run the pending pairs; (how many were recorded, whether SIGINT stopped it)."""
    if not pending:
        return 0, False
    from tqdm import tqdm

    draws: dict[int, tuple[int, Scenario, dict[str, Any]]] = {}
    for episode in dict.fromkeys(i for i, _ in pending):
        s = episode_seed(seed, episode)
        draws[episode] = (s, *draw_episode(base, spec, s))
    queue = deque(pending)
    in_flight: dict[Any, tuple[int, str]] = {}
    ran = 0
    bar = tqdm(total=total, initial=total - len(pending), unit="episode", disable=None,
               desc="sweep", leave=False) if progress else None
    with _Interrupts() as interrupts:
        pool = _make_backend(backend, workers, ray_address, len(pending))
        try:
            announced = False
            while queue or in_flight:
                while queue and len(in_flight) < pool.slots and not interrupts.count:
                    episode, method = queue.popleft()
                    s, scenario, _ = draws[episode]
                    in_flight[pool.submit(scenario, method, s)] = (episode, method)
                if interrupts.count and not announced:
                    announced = True
                    _notice(f"interrupted: letting {len(in_flight)} running episode(s) finish "
                            "(Ctrl-C again to abandon them)")
                if not in_flight:
                    break
                for handle in pool.wait(list(in_flight)):
                    episode, method = in_flight.pop(handle)
                    s, _, params = draws[episode]
                    record = {**pool.result(handle), "episode": episode, "method": method,
                              "seed": s, "params": params}
                    appender.append(record)
                    records.append(record)
                    ran += 1
                    if bar is not None:
                        bar.update()
                        bar.set_postfix_str(f"success {_running_success(records)}")
        except KeyboardInterrupt:
            pool.abandon(list(in_flight))
        except BaseException:
            pool.abandon(list(in_flight))
            raise
        finally:
            pool.close()
            if bar is not None:
                bar.close()
    return ran, ran < len(pending)
