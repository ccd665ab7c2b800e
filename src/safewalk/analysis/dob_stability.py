"""Offline analysis of the step-to-step disturbance observers of ``safewalk.gait.dob``.

**Stability under mismatch.** The true plant is the H-LIP with another z0 and T_SSP than the
nominal model the stepping law u = u^H + K (x − x^H) and the observer were designed on.
:func:`closed_loop_spectral_radius` is the spectral radius of the combined plant/observer map
(``StepObserver.closed_loop_matrix``, built from the observers' own update code, so the analysis
cannot drift from the implementation); the loop is Schur stable ⇔ ρ < 1.
:func:`sweep_mismatch` maps ρ over a grid of both ratios, :func:`mismatch_margin` finds the
stable interval of each alone and :func:`plot_stability_region` draws the map.

**Linear S2S simulation.** :func:`simulate_s2s` runs
x_{k+1} = A_t x_k + B_t (u_k + d_k) + w_k under the stepping law with an observer's
correction, and :func:`compare_observers` scores observers on the same disturbance.

``python -m safewalk.analysis.dob_stability [out.png]`` prints both for the shipped gait and
DOB configuration and writes the stability map. Pure numpy/scipy (matplotlib for the plot).
"""

from __future__ import annotations

import itertools
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike

from safewalk.config import DobConfig, HlipConfig
from safewalk.gait.dob import FloatArray, StepObserver, check_gain, make_observer
from safewalk.gait.hlip import HlipModel, p1_orbit, spectral_radius
from safewalk.gait.stepping import SteppingLaw


def _actual_model(nominal: HlipModel, z0: float, t_ssp: float) -> HlipModel:
    return HlipModel(z0=z0, t_ssp=t_ssp, t_dsp=nominal.t_dsp, g=nominal.g)


def closed_loop_spectral_radius(
    nominal: HlipModel,
    actual_z0: float,
    actual_t_ssp: float,
    gain: ArrayLike,
    observer: StepObserver | None = None,
) -> float:
    """Spectral radius of the S2S closed loop on a mismatched plant.

    The true plant is the H-LIP with ``actual_z0`` and ``actual_t_ssp`` (T_DSP and g nominal);
    the stepping law u = u^H + K (x − x^H) and the observer use the nominal model. Without an
    observer the loop is A_t + B_t K; otherwise the combined plant/observer map of
    :meth:`StepObserver.closed_loop_matrix`. Schur stable ⇔ result < 1.

    Args:
        nominal: Model the law and the observer were designed on.
        actual_z0: True COM height [m].
        actual_t_ssp: True single-support duration [s].
        gain: Stepping gain K [1, s].
        observer: Observer designed on ``nominal``, or None for the plain law.

    Returns:
        max |eig| of the closed-loop map [-].

    Raises:
        ValueError: If the observer was designed on another model.
    """
    plant = _actual_model(nominal, actual_z0, actual_t_ssp)
    if observer is None:
        k = check_gain(gain)
        return spectral_radius(plant.A + np.outer(plant.B, k))
    if observer.model != nominal:
        raise ValueError(f"observer was designed on {observer.model}, not on {nominal}")
    return spectral_radius(observer.closed_loop_matrix(plant, gain))


@dataclass(frozen=True)
class MismatchSweep:
    """Closed-loop spectral radius over a grid of model mismatch.

    Attributes:
        nominal: Nominal model.
        z0_ratios: True / nominal z0, shape (m,) [-].
        t_ssp_ratios: True / nominal T_SSP, shape (l,) [-].
        radii: Spectral radius, shape (l, m): rows T_SSP ratio, columns z0 ratio [-].
    """

    nominal: HlipModel
    z0_ratios: FloatArray
    t_ssp_ratios: FloatArray
    radii: FloatArray

    @property
    def stable_fraction(self) -> float:
        """Fraction of the grid with ρ < 1 [-]."""
        return float(np.mean(self.radii < 1.0))

    def stable_box(self) -> float:
        """Largest h such that every grid point with both |ratio − 1| ≤ h is stable [-].

        Returns:
            Half-width h of the all-stable square around the nominal point (grid resolution;
            0 when a point next to the nominal is unstable, −1 if the nominal is unstable).
        """
        dz, dt = np.meshgrid(np.abs(self.z0_ratios - 1.0), np.abs(self.t_ssp_ratios - 1.0))
        dist = np.maximum(dz, dt)
        unstable = dist[self.radii >= 1.0]
        inside = dist[dist < (unstable.min() if unstable.size else np.inf)]
        return float(inside.max()) if inside.size else -1.0


def sweep_mismatch(
    nominal: HlipModel,
    gain: ArrayLike,
    observer: StepObserver | None = None,
    z0_ratios: ArrayLike | None = None,
    t_ssp_ratios: ArrayLike | None = None,
) -> MismatchSweep:
    """Closed-loop spectral radius on a grid of z0 and T_SSP mismatch.

    Args:
        nominal: Model the law and the observer were designed on.
        gain: Stepping gain K [1, s].
        observer: Observer, or None for the plain law.
        z0_ratios: True / nominal z0 values; default 51 points in [0.5, 1.5].
        t_ssp_ratios: True / nominal T_SSP values; default 51 points in [0.5, 1.5].

    Returns:
        The sweep.
    """
    zr = np.linspace(0.5, 1.5, 51) if z0_ratios is None else np.asarray(z0_ratios, float)
    tr = np.linspace(0.5, 1.5, 51) if t_ssp_ratios is None else np.asarray(t_ssp_ratios, float)
    radii = np.array(
        [
            [
                closed_loop_spectral_radius(
                    nominal, nominal.z0 * z, nominal.t_ssp * t, gain, observer
                )
                for z in zr
            ]
            for t in tr
        ]
    )
    return MismatchSweep(nominal, zr, tr, radii)


@dataclass(frozen=True)
class MismatchMargin:
    """Stability margin of one design against one-parameter mismatch.

    Attributes:
        rho_nominal: Spectral radius without mismatch [-].
        z0_ratio: (low, high) true/nominal z0 interval around 1 with ρ < 1, T_SSP nominal [-].
        t_ssp_ratio: (low, high) true/nominal T_SSP interval around 1 with ρ < 1, z0 nominal [-].
    """

    rho_nominal: float
    z0_ratio: tuple[float, float]
    t_ssp_ratio: tuple[float, float]


def _stable_interval(
    radius: Callable[[float], float], bounds: tuple[float, float]
) -> tuple[float, float]:
    """Interval around ratio 1 where radius(ratio) < 1: scan outward, then refine the edge."""
    ends = []
    for edge in bounds:
        ratios = np.linspace(1.0, edge, 100)
        for inner, outer in itertools.pairwise(ratios):
            if radius(outer) >= 1.0:
                ends.append(scipy.optimize.brentq(lambda r: radius(r) - 1.0, inner, outer))
                break
        else:
            ends.append(float(edge))  # stable up to the search bound
    return ends[0], ends[1]


def mismatch_margin(
    nominal: HlipModel,
    gain: ArrayLike,
    observer: StepObserver | None = None,
    bounds: tuple[float, float] = (0.25, 4.0),
) -> MismatchMargin:
    """Stable intervals of the z0 ratio and the T_SSP ratio, one parameter at a time.

    Args:
        nominal: Model the law and the observer were designed on.
        gain: Stepping gain K [1, s].
        observer: Observer, or None for the plain law.
        bounds: Search range of the ratio (low < 1 < high) [-]; an end equal to a bound means
            stable up to it.

    Returns:
        The margin.
    """
    rho = closed_loop_spectral_radius(nominal, nominal.z0, nominal.t_ssp, gain, observer)
    z0 = _stable_interval(
        lambda r: closed_loop_spectral_radius(
            nominal, nominal.z0 * r, nominal.t_ssp, gain, observer
        ),
        bounds,
    )
    t_ssp = _stable_interval(
        lambda r: closed_loop_spectral_radius(
            nominal, nominal.z0, nominal.t_ssp * r, gain, observer
        ),
        bounds,
    )
    return MismatchMargin(rho, z0, t_ssp)


def plot_stability_region(path: str | Path, sweeps: Mapping[str, MismatchSweep]) -> Path:
    """Write a PNG of ρ over the mismatch grid, one panel per design, ρ = 1 contour marked.

    Uses matplotlib's Agg canvas directly (no global backend switch).

    Args:
        path: Output PNG path.
        sweeps: Panel title → sweep (e.g. "no DOB", "paper DOB", "state DOB").

    Returns:
        The written path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.6 * len(sweeps), 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(sweeps), squeeze=False)[0]
    levels = np.linspace(0.0, 1.6, 17)
    image = None
    for ax, (title, sweep) in zip(axes, sweeps.items(), strict=True):
        z0 = sweep.nominal.z0 * sweep.z0_ratios
        t_ssp = sweep.nominal.t_ssp * sweep.t_ssp_ratios
        image = ax.contourf(z0, t_ssp, np.clip(sweep.radii, 0.0, 1.6), levels, cmap="viridis")
        ax.contour(z0, t_ssp, sweep.radii, [1.0], colors="red", linewidths=2.0)
        ax.contourf(z0, t_ssp, sweep.radii, [1.0, np.inf], colors="none", hatches=["//"])
        ax.plot(sweep.nominal.z0, sweep.nominal.t_ssp, "w*", ms=14, mec="k", label="nominal")
        ax.set_title(
            f"{title}\nstable (ρ < 1) on {100 * sweep.stable_fraction:.0f}% of the grid; "
            f"red: ρ = 1, hatched: ρ ≥ 1",
            fontsize=9,
        )
        ax.set_xlabel(f"true COM height z0 [m] (nominal {sweep.nominal.z0:g} m)")
        ax.set_ylabel(f"true single support T_SSP [s] (nominal {sweep.nominal.t_ssp:g} s)")
        ax.legend(loc="upper right")
    assert image is not None  # one panel per sweep, at least one
    fig.colorbar(image, ax=list(axes), label="closed-loop spectral radius ρ [-]")
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out


@dataclass(frozen=True)
class S2SRun:
    """Trajectory of the linear S2S closed loop.

    Attributes:
        states: Pre-impact states x_0 … x_N, shape (N + 1, 2) [m, m/s].
        steps: Commanded steps u_0 … u_{N−1} incl. corrections, shape (N,) [m].
        corrections: Observer corrections, shape (N,) [m].
        realized_steps: Foot displacements u + d, shape (N,) [m].
        target_state: Target pre-impact state x^H [m, m/s].
        target_step: Target step u^H [m].
    """

    states: FloatArray
    steps: FloatArray
    corrections: FloatArray
    realized_steps: FloatArray
    target_state: FloatArray
    target_step: float

    @property
    def errors(self) -> FloatArray:
        """x_k − x^H, shape (N + 1, 2) [m, m/s]."""
        return self.states - self.target_state


def simulate_s2s(
    nominal: HlipModel,
    gain: ArrayLike,
    velocity: float,
    steps: int,
    observer: StepObserver | None = None,
    plant: HlipModel | None = None,
    d: ArrayLike | None = None,
    w: ArrayLike | None = None,
    x0: ArrayLike | None = None,
) -> S2SRun:
    """Run x_{k+1} = A_t x_k + B_t (u_k + d_k) + w_k with u_k = u^H + K (x_k − x^H) + c_k.

    The target is the nominal period-1 orbit at ``velocity``; c_k comes from ``observer``
    (reset first) fed with x_k and u_{k−1}.

    Args:
        nominal: Model of the law, the orbit and the observer.
        gain: Stepping gain K [1, s].
        velocity: Orbit velocity [m/s].
        steps: Number of steps N.
        observer: Observer, or None.
        plant: True model; default ``nominal``.
        d: Matched disturbance per step, scalar or shape (N,) [m]; default 0.
        w: Unmatched disturbance per step, shape (2,) or (N, 2) [m, m/s]; default 0.
        x0: Initial pre-impact state; default the target state.

    Returns:
        The run.
    """
    true = nominal if plant is None else plant
    k = check_gain(gain)
    x_target, u_target = p1_orbit(nominal, velocity)
    d_k = np.broadcast_to(np.asarray(0.0 if d is None else d, float), (steps,))
    w_k = np.broadcast_to(np.asarray(0.0 if w is None else w, float), (steps, 2))
    states = np.empty((steps + 1, 2))
    states[0] = x_target if x0 is None else np.asarray(x0, float)
    commanded = np.empty(steps)
    corrections = np.zeros(steps)
    if observer is not None:
        observer.reset()
    previous = u_target
    for i in range(steps):
        x = states[i]
        if observer is not None:
            corrections[i] = observer.correction(x, previous)
        commanded[i] = u_target + k @ (x - x_target) + corrections[i]
        states[i + 1] = true.A @ x + true.B * (commanded[i] + d_k[i]) + w_k[i]
        previous = commanded[i]
    return S2SRun(states, commanded, corrections, commanded + d_k, x_target, u_target)


@dataclass(frozen=True)
class RunSummary:
    """Scores of one closed-loop run.

    Attributes:
        final_error: x_N − x^H [m, m/s].
        rms_error: RMS over steps of the velocity error v − v^H [m/s].
        speed_error: Mean COM speed over the last half − orbit velocity [m/s]; the COM advances
            one realised step per step on a periodic orbit.
        max_correction: Largest |c_k| [m].
    """

    final_error: FloatArray
    rms_error: float
    speed_error: float
    max_correction: float


def compare_observers(
    nominal: HlipModel,
    gain: ArrayLike,
    observers: Mapping[str, StepObserver | None],
    velocity: float = 0.3,
    steps: int = 60,
    plant: HlipModel | None = None,
    d: ArrayLike | None = None,
    w: ArrayLike | None = None,
) -> dict[str, RunSummary]:
    """Score observers on the same linear S2S scenario (see :func:`simulate_s2s`).

    Args:
        nominal: Model of the law, the orbit and the observers.
        gain: Stepping gain K [1, s].
        observers: Name → observer (None for the plain law).
        velocity: Orbit velocity [m/s].
        steps: Number of steps.
        plant: True model; default ``nominal``.
        d: Matched disturbance per step [m].
        w: Unmatched disturbance per step [m, m/s].

    Returns:
        Name → summary.
    """
    period = (nominal if plant is None else plant).step_period
    out = {}
    for name, observer in observers.items():
        run = simulate_s2s(nominal, gain, velocity, steps, observer, plant, d, w)
        tail = run.realized_steps[steps // 2 :]
        out[name] = RunSummary(
            final_error=run.errors[-1],
            rms_error=float(np.sqrt(np.mean(run.errors[:, 1] ** 2))),
            speed_error=float(np.mean(tail) / period - velocity),
            max_correction=float(np.max(np.abs(run.corrections))),
        )
    return out


def shipped_gait() -> tuple[HlipModel, FloatArray]:
    """The shipped gait's nominal H-LIP and stepping gain, taken from the controller's own law.

    Returns:
        ``(model, gain)``: H-LIP of ``HlipConfig()`` and the gain K [1, s] its
        ``stepping_gain`` asks for (the LQR of ``lqr_q``, ``lqr_r`` by default).
    """
    law = SteppingLaw(HlipConfig())
    return law.model, law.gain


def main(argv: Sequence[str] | None = None) -> None:
    """Print the mismatch margins of the shipped gait and write the stability plot.

    The gait is :func:`shipped_gait`; the observers have the ``DobConfig()`` cutoff and order.
    Usage: ``python -m safewalk.analysis.dob_stability [out.png]``.

    Args:
        argv: Arguments (default: ``sys.argv[1:]``); the first is the PNG path.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    model, gain = shipped_gait()
    dob = DobConfig()
    designs: dict[str, StepObserver | None] = {
        "no DOB": None,
        "paper DOB": make_observer(replace(dob, kind="paper"), model, gain),
        "state DOB": make_observer(replace(dob, kind="state", hold="velocity"), model, gain),
        "state DOB, speed hold": make_observer(replace(dob, kind="state", hold="speed"), model,
                                               gain),
    }
    sweeps = {}
    for name, observer in designs.items():
        margin = mismatch_margin(model, gain, observer)
        sweeps[name] = sweep_mismatch(model, gain, observer)
        print(
            f"{name:22s} rho {margin.rho_nominal:.3f}  "
            f"stable z0 ratio ({margin.z0_ratio[0]:.3f}, {margin.z0_ratio[1]:.3f})  "
            f"T_SSP ratio ({margin.t_ssp_ratio[0]:.3f}, {margin.t_ssp_ratio[1]:.3f})  "
            f"2-D box ±{sweeps[name].stable_box():.2f}  "
            f"grid stable {100 * sweeps[name].stable_fraction:.0f}%"
        )
    # Scenarios: a landing error, a COM velocity kick each step, a 10 % low true z0.
    scenarios: dict[str, dict[str, Any]] = {
        "matched d = 3 cm": {"d": 0.03},
        "unmatched w = [0, 5 cm/s]": {"w": (0.0, 0.05)},
        "true z0 0.9 x nominal": {"plant": replace(model, z0=0.9 * model.z0)},
    }
    for title, scenario in scenarios.items():
        print(title)
        for name, summary in compare_observers(model, gain, designs, **scenario).items():
            print(
                f"  {name:22s} final error p {1e3 * summary.final_error[0]:+7.2f} mm "
                f"v {1e3 * summary.final_error[1]:+7.2f} mm/s  rms v {1e3 * summary.rms_error:6.2f}"
                f" mm/s  speed error {1e3 * summary.speed_error:+7.2f} mm/s  "
                f"max |c| {1e3 * summary.max_correction:6.2f} mm"
            )
    if args:
        print(plot_stability_region(args[0], sweeps))


if __name__ == "__main__":
    main()
