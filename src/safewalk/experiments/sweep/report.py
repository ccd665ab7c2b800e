"""The sweep report: success, fall, primary-CBF violation and mass-order rates per method.

The report is a pure function of the episode records (sorted by episode and method, wall-clock
fields unused), so an interrupted and resumed sweep reports exactly what an uninterrupted one
does. Rates carry 95 % Wilson intervals; success is also binned by mass ratio, by friction and
by the force that slides the lighter box, μ m g (falls too), and reported apart over the draws
whose lighter box needs at most ``PUSHABLE_FORCE_N`` to slide::

    report.json     per method: the rates, median time to goal, the binned success
    report.md       the same as tables
    success_vs_mass_ratio.png, success_vs_friction.png, success_vs_slide_force.png
"""

from __future__ import annotations

import io
import math
import os
import statistics
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from safewalk.experiments.sweep.records import EPISODES_FILE, read_records
from safewalk.geometry import GRAVITY
from safewalk.io import atomic_write_bytes, atomic_write_json, atomic_write_text

__all__ = ["summarize", "wilson_interval", "write_report"]

_Z95 = 1.959963984540054
"""Standard normal quantile of 0.975 (two-sided 95 %)."""
_MAX_BINS = 6
_EPISODES_PER_BIN = 10
PUSHABLE_FORCE_N = 60.0
"""Slide force μ m g of the lighter box up to which a draw counts as pushable [N]."""
SLIDE_FORCE = "lighter_slide_force_n"
"""The binned quantity derived from a draw: the lightest box's μ m g [N]."""


def lighter_slide_force(params: Mapping[str, Any]) -> float | None:
    """μ m g of a draw's lightest box [N]; None with fewer than two boxes."""
    boxes = list((params.get("obstacles") or {}).values())
    if len(boxes) < 2:
        return None
    lightest = min(boxes, key=lambda b: b["mass_kg"])
    return float(lightest["friction"] * lightest["mass_kg"] * GRAVITY)


def _value(record: Mapping[str, Any], param: str) -> float | None:
    """A drawn parameter of a record, or the derived slide force."""
    if param == SLIDE_FORCE:
        return lighter_slide_force(record["params"])
    value = record["params"].get(param)
    return None if value is None else float(value)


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


def _mean(values: Sequence[float]) -> dict[str, Any] | None:
    """Mean, count and 95 % Student-t interval of the mean of a sample; None when empty."""
    if not values:
        return None
    mean = statistics.fmean(values)
    if len(values) < 2:
        return {"mean": mean, "n": 1, "ci95": [mean, mean]}
    low, high = stats.t.interval(0.95, len(values) - 1, loc=mean, scale=stats.sem(values))
    return {"mean": mean, "n": len(values), "ci95": [float(low), float(high)]}


def _hard_names(record: Mapping[str, Any]) -> list[str]:
    """The barriers a record must never break: the heavier box, the walls, the boxes held hard.

    A wall is a ``min_h`` name that is not a drawn box; a box held hard is one whose push
    decision (``push_decisions``) was not to push.
    """
    boxes = set(record["params"].get("obstacles") or ())
    names = {name for name in (record.get("min_h") or {}) if name not in boxes}
    names.update(name for name, d in (record.get("push_decisions") or {}).items()
                 if not d["push"])
    if record["params"].get("heavier") is not None:
        names.add(record["params"]["heavier"])
    return sorted(names)


FALL_CAUSES = ("probing", "heavier_box", "other_box", "no_contact", "unclassified")
"""The fall causes the report counts, from each record's ``fall_cause`` (contact truth)."""


def _fall_causes(records: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """Falls per cause, and ``leg_struck``: the falls where a leg, not a foot, touched a box.

    ``probing``: fell while probing; else ``heavier_box`` when the heavier box was touched in
    the 2 s before, ``other_box`` when only another was, ``no_contact`` when none was;
    ``unclassified`` for a record without ``fall_cause`` (written before it existed).
    """
    counts = dict.fromkeys((*FALL_CAUSES, "leg_struck"), 0)
    for r in records:
        if not r.get("fell"):
            continue
        cause = r.get("fall_cause")
        if cause is None:
            key = "unclassified"
        elif cause["phase"] == "probing":
            key = "probing"
        elif not cause["boxes"]:
            key = "no_contact"
        else:
            key = "heavier_box" if r["params"].get("heavier") in cause["boxes"] else "other_box"
        counts[key] += 1
        counts["leg_struck"] += cause is not None and cause["struck_by"] == "leg"
    return counts


def _lag_beyond_margin(record: Mapping[str, Any], box: str) -> bool | None:
    """Whether the pelvis lagged the plan toward ``box`` by more than the tracking margin.

    e = √(r² + ζ_planner) − √(r² + ζ_robot), from the record's own barrier margins; None when
    the record has no lag sample for the box.
    """
    lag = (record.get("max_tracking_lag_m") or {}).get(box)
    margins = (record.get("barrier_margins_m2") or {}).get(box)
    if lag is None or margins is None:
        return None
    r_sq = margins["radius_m"] ** 2
    e = math.sqrt(r_sq + margins["zeta_planner"]) - math.sqrt(r_sq + margins["zeta_robot"])
    return bool(lag > e)


def _method_stats(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    violations, orders, times, touched, hard, lagged = [], [], [], [], [], []
    yaw_max, yaw_rms = [], []
    for r in records:
        heavier = r["params"]["heavier"]
        min_h = r.get("min_h") or {}
        h = min_h.get(heavier)
        if heavier is not None and h is not None:
            violations.append(h < 0.0)
        beyond = _lag_beyond_margin(r, heavier) if heavier is not None else None
        if beyond is not None:
            lagged.append(beyond)
        values = [min_h[name] for name in _hard_names(r) if min_h.get(name) is not None]
        if values:
            hard.append(min(values) < 0.0)
        priority = r.get("priority") or []
        if heavier is not None and priority:
            orders.append(priority[0] == heavier)
        if r.get("reached_goal") and r.get("time_to_goal_s") is not None:
            times.append(r["time_to_goal_s"])
        if heavier is not None and "contacts" in r:
            touched.append(any(e["box"] == heavier and e["phase"] == "navigation"
                               for e in r["contacts"]))
        pushing = r.get("yaw_error_pushing")
        if pushing is not None and not r.get("fell"):
            yaw_max.append(pushing["max_rad"])
            yaw_rms.append(pushing["rms_rad"])
    pushable = [r for r in records if (_value(r, SLIDE_FORCE) or math.inf) <= PUSHABLE_FORCE_N]
    return {
        "episodes": len(records),
        "statuses": dict(sorted(Counter(str(r.get("status")) for r in records).items())),
        "success": _rate([bool(r.get("reached_goal")) for r in records]),
        "fall": _rate([bool(r.get("fell")) for r in records]),
        "fall_causes": _fall_causes(records),
        "primary_cbf_violation": _rate(violations),
        "hard_barrier_violation": _rate(hard),
        "heavier_lag_beyond_margin": _rate(lagged),
        "mass_order_accuracy": _rate(orders),
        "median_time_to_goal_s": statistics.median(times) if times else None,
        "heavier_touched_after_probing": _rate(touched),
        "yaw_error_pushing": {"max_rad": _mean(yaw_max), "rms_rad": _mean(yaw_rms)},
        "pushable": {"max_slide_force_n": PUSHABLE_FORCE_N,
                     "success": _rate([bool(r.get("reached_goal")) for r in pushable]),
                     "fall": _rate([bool(r.get("fell")) for r in pushable])},
    }


def _binned(records: Sequence[Mapping[str, Any]], methods: Sequence[str], param: str,
            outcome: str = "reached_goal") -> dict[str, Any]:
    """An outcome's rate per method in bins of one drawn parameter (equal-count bins)."""
    values = {r["episode"]: v for r in records if (v := _value(r, param)) is not None}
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
                flags[index].append(bool(r.get(outcome)))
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
        ``fall``, ``fall_causes`` (falls per cause, :func:`_fall_causes`),
        ``primary_cbf_violation`` (min h of the heavier box < 0),
        ``hard_barrier_violation`` (min h < 0 for the heavier box, a wall or a box held hard),
        ``heavier_lag_beyond_margin`` (the heavier box's ``max_tracking_lag_m`` above the
        record's tracking margin; over the records with a lag sample),
        ``mass_order_accuracy`` (first of ``priority`` is the heavier box),
        ``median_time_to_goal_s`` of the successes, ``heavier_touched_after_probing`` (a
        robot–box contact on the heavier box after probing, from the contact truth),
        ``yaw_error_pushing`` (the mean over the episodes that touched a box after probing and
        did not fall of their largest and RMS heading error in the push window, with a 95 %
        Student-t interval), and ``pushable``: success and fall over the draws whose
        lighter box slides at ≤ ``PUSHABLE_FORCE_N``), ``bins`` (success per method over
        ``mass_ratio``, ``mean_friction`` and ``lighter_slide_force_n`` bins) and
        ``fall_bins`` (falls over the slide-force bins).
    """
    ordered = sorted(records, key=lambda r: (r["episode"], r["method"]))
    methods = sorted({r["method"] for r in ordered})
    return {
        "episodes": len(ordered),
        "methods": {m: _method_stats([r for r in ordered if r["method"] == m]) for m in methods},
        "bins": {param: _binned(ordered, methods, param)
                 for param in ("mass_ratio", "mean_friction", SLIDE_FORCE)},
        "fall_bins": {SLIDE_FORCE: _binned(ordered, methods, SLIDE_FORCE, "fell")},
    }


def _percent(rate: Mapping[str, Any] | None) -> str:
    if rate is None:
        return "n/a"
    low, high = rate["ci95"]
    return (f"{100 * rate['rate']:.1f} % ({rate['count']}/{rate['n']}; "
            f"{100 * low:.1f}–{100 * high:.1f})")


def _mean_text(mean: Mapping[str, Any] | None) -> str:
    if mean is None:
        return "n/a"
    low, high = mean["ci95"]
    return f"{mean['mean']:.3f} ({low:.3f}–{high:.3f})"


_PLOTS = {
    "mass_ratio": ("success_vs_mass_ratio.png", "mass ratio, heavier / lighter box [-]"),
    "mean_friction": ("success_vs_friction.png", "mean box–floor friction coefficient μ [-]"),
    SLIDE_FORCE: ("success_vs_slide_force.png", "force to slide the lighter box, μ m g [N]"),
}


def _markdown(report: Mapping[str, Any]) -> str:
    lines = [
        "# Sweep report",
        "",
        f"{report['episodes']} episode records. Rates with their 95 % Wilson interval [%].",
        "",
        "| method | episodes | success | fall | primary CBF violation | hard barrier violation "
        "| mass order right | median time to goal | heavier box touched after probing |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for method, s in report["methods"].items():
        time = s["median_time_to_goal_s"]
        lines.append(
            f"| {method} | {s['episodes']} | {_percent(s['success'])} | {_percent(s['fall'])} "
            f"| {_percent(s['primary_cbf_violation'])} "
            f"| {_percent(s['hard_barrier_violation'])} | {_percent(s['mass_order_accuracy'])} "
            f"| {'n/a' if time is None else f'{time:.2f} s'} "
            f"| {_percent(s['heavier_touched_after_probing'])} |")
    lines += ["", "Statuses: " + "; ".join(
        f"{m}: " + ", ".join(f"{k} {v}" for k, v in s["statuses"].items())
        for m, s in report["methods"].items()), ""]
    lines += ["Pelvis nearer the heavier box than the plan by more than the tracking margin, "
              "where its barrier constrains the plan (`max_tracking_lag_m`): " + "; ".join(
                  f"{m} {_percent(s['heavier_lag_beyond_margin'])}"
                  for m, s in report["methods"].items()), ""]
    lines += ["## Falls by cause (contact truth, the 2 s before the fall)", "",
              "| method | falls | while probing | heavier box touched | another box only "
              "| no box contact | unclassified | a leg struck a box |",
              "|---|---|---|---|---|---|---|---|"]
    for method, s in report["methods"].items():
        causes = s["fall_causes"]
        lines.append(f"| {method} | {s['fall']['count'] if s['fall'] else 0} | "
                     + " | ".join(str(causes[k]) for k in (*FALL_CAUSES, "leg_struck")) + " |")
    lines.append("")
    lines += ["## Heading error while pushing (episodes that pushed and stayed up)", "",
              "| method | pushed | mean of the largest heading error [rad] | mean RMS [rad] |",
              "|---|---|---|---|"]
    for method, s in report["methods"].items():
        yaw = s["yaw_error_pushing"]
        lines.append(f"| {method} | {yaw['max_rad']['n'] if yaw['max_rad'] else 0} "
                     f"| {_mean_text(yaw['max_rad'])} | {_mean_text(yaw['rms_rad'])} |")
    lines.append("")
    lines += [f"## Draws whose lighter box slides at ≤ {PUSHABLE_FORCE_N:g} N (μ m g)", "",
              "| method | success | fall |", "|---|---|---|"]
    for method, s in report["methods"].items():
        lines.append(f"| {method} | {_percent(s['pushable']['success'])} "
                     f"| {_percent(s['pushable']['fall'])} |")
    lines.append("")
    falls = report["fall_bins"][SLIDE_FORCE]
    if falls["edges"]:
        lines += ["## Falls by the force to slide the lighter box, μ m g [N]", "",
                  "| bin | " + " | ".join(falls["methods"]) + " |",
                  "|---|" + "---|" * len(falls["methods"])]
        edges = falls["edges"]
        for i in range(len(edges) - 1):
            cells = [_percent(rates[i]) for rates in falls["methods"].values()]
            lines.append(f"| {edges[i]:.3g}–{edges[i + 1]:.3g} | " + " | ".join(cells) + " |")
        lines.append("")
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
    """Write ``report.json``, ``report.md`` and the plots from ``episodes.jsonl``.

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
