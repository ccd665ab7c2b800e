"""Running a sweep: its definition, resuming, SIGINT, and the loop that feeds the backend.

SIGINT (Ctrl-C): the first stops submitting episodes and lets the running ones finish and be
recorded; a second abandons them. Either way the report of what is done is written and
:attr:`SweepResult.interrupted` is set (the CLI exits 130 and says how to resume).
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import sys
import threading
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any, Literal

from safewalk.experiments.sweep.backends import BACKENDS, make_backend
from safewalk.experiments.sweep.draws import draw_episode, episode_seed
from safewalk.experiments.sweep.records import EPISODES_FILE, Appender, SweepError
from safewalk.experiments.sweep.report import write_report
from safewalk.io import atomic_write_json, to_json_ready
from safewalk.scenario import Randomization, Scenario, scenario_to_dict

__all__ = ["SWEEP_FILE", "SweepResult", "run_sweep"]

SWEEP_FILE = "sweep.json"
_FORMAT = 1
"""Version of the ``sweep.json`` layout."""


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        out_dir: The output directory.
        total: (episode, method) pairs of the whole sweep.
        done: Pairs recorded in ``episodes.jsonl`` now.
        ran: Pairs this call ran.
        interrupted: SIGINT stopped it before every pair was done.
        report: The written report (:func:`~safewalk.experiments.sweep.report.summarize`).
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
    ``out_dir/episodes.jsonl`` at once. The files are listed in :mod:`safewalk.experiments.sweep`,
    crash safety in :mod:`~safewalk.experiments.sweep.records`, SIGINT in this module's
    docstring.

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
    appender = Appender(out / EPISODES_FILE)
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


def _run_pending(base: Scenario, spec: Randomization, seed: int,
                 pending: Sequence[tuple[int, str]], appender: Appender,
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
        pool = make_backend(backend, workers, ray_address, len(pending))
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
