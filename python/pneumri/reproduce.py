"""Reproduction of the paper's section 4 (figures 4-9) in simulation.

Runs the four scenarios of SCENARIOS.md (``sine``, ``smooth-square``, ``periodic-4s``,
``disturbance``) with the proposed controller (``dsc``) and the comparison controller
(``no-line-compensation``, the paper's Fig. 4) on the lumped plant, in one parallel batch,
then writes the figures (PNG) and a report (``report.md``, ``report.json``) to a directory::

    pneumri reproduce --out out/          # or: python -m pneumri.reproduce --out out/
    python -c "from pneumri import reproduce; reproduce.run('out')"

The numbers in the report are the metrics computed by the core for each run (SCENARIOS.md:
``e = x - x_d`` with the true piston position), set beside the paper's experimental figures.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from ._api import DEFAULT_DURATIONS, DISTURBANCE_STEP, Reference, simulate_many
from ._core import DscGains, PlantParams

#: The scenarios, in report order; the first three are the paper's Fig. 5-8 references.
REFERENCES = ("sine", "smooth-square", "periodic-4s", "disturbance")
TRACKING = REFERENCES[:3]
#: Proposed controller first, then the comparison controller of MODEL.md section 7.
CONTROLLERS = ("dsc", "no-line-compensation")
PLANT = "lumped"
OBSERVER_INIT = 2.0e5  # Pa, the default observer start (MODEL.md section 3)
DT = 1e-3  # s, control period
#: Dead time after each sensor-step edge excluded from ``steady_error_excl_edges``, s.
EDGE_EXCLUSION = 0.5
#: ``--quick``: every run shortened to 30 %.
QUICK_SCALE = 0.3

#: The paper's experimental figures (section 4, gel phantom), m.
PAPER = {
    "sine": {"max_abs_error": 2.51e-3, "steady_error": 0.96e-3},
    "smooth-square": {"max_abs_error": 2.68e-3, "steady_error": 1.05e-3},
    "periodic-4s": {"max_abs_error": 1.81e-3, "steady_error": 1.39e-3},
}

TITLES = {
    "sine": "0.5 Hz sine",
    "smooth-square": "smooth square",
    "periodic-4s": "4 s periodic",
    "disturbance": "0.5 Hz sine + sensor step",
}
CONTROLLER_LABELS = {"dsc": "DSC (proposed)", "no-line-compensation": "no line compensation"}

#: Report rows per reference: (metric key, label, unit, SI -> unit factor).
METRICS = (
    ("max_abs_error", "max_abs_error", "mm", 1e3),
    ("steady_error", "steady_error, t ≥ 5 s", "mm", 1e3),
    ("steady_error_excl_edges", "steady_error excl. 0.5 s after step edges", "mm", 1e3),
    ("sensor_max_abs_error", "max_abs_error seen through the sensor", "mm", 1e3),
    (
        "sensor_steady_error_excl_edges",
        "steady_error excl. edges, seen through the sensor",
        "mm",
        1e3,
    ),
    ("rms_error", "rms_error", "mm", 1e3),
    ("valve_saturation", "valve_saturation", "%", 1e2),
    ("observer_error", "observer_error p_a, t ≥ 1 s", "kPa", 1e-3),
)
SI_UNITS = {
    "max_abs_error": "m",
    "steady_error": "m",
    "steady_error_excl_edges": "m",
    "sensor_max_abs_error": "m",
    "sensor_steady_error_excl_edges": "m",
    "true_mean_error_in_step": "m",
    "rms_error": "m",
    "valve_saturation": "fraction of control steps",
    "observer_error": "Pa",
    "observer_error_p_l": "Pa",
    "steps": "control steps",
}

FIGURES = (
    "fig4_no_line_compensation.png",
    "fig5_tracking.png",
    "fig6_errors.png",
    "fig7_estimates.png",
    "fig8_pressure.png",
    "fig9_disturbance.png",
    "fig_comparison_errors.png",
    "fig_robustness.png",
    "fig_hifi.png",
    "fig_line_response.png",
    "fig_tradeoff.png",
)

COLORS = {
    "ref": "0.2",
    "dsc": "tab:blue",
    "no-line-compensation": "tab:orange",
    "dsc, two-plant preset": "tab:green",
}
#: Labels of the high-fidelity runs (the two controllers, and the DSC with the two-plant
#: preset instead of the shipped gains).
HIFI_LABELS = {
    **CONTROLLER_LABELS,
    "dsc, two-plant preset": "DSC, two-plant preset",
    "dsc, isothermal chamber": "DSC, isothermal chamber (alpha = 1)",
    "dsc, no gas inertance": "DSC, line without gas inertance",
    "dsc, two-plant, no gas inertance": "DSC, two-plant preset, line without gas inertance",
}


def resolve_gains(gains: DscGains | Mapping[str, float] | str | None) -> DscGains:
    """``None`` -> the shipped default preset; a preset name; a dict of fields; or gains."""
    if gains is None:
        return DscGains.preset("default")
    if isinstance(gains, str):
        return DscGains.preset(gains)
    if isinstance(gains, Mapping):
        return DscGains(**gains)
    return gains


def durations(duration_scale: float = 1.0) -> dict[str, float]:
    """Run length of each reference, s: the scenario's, times ``duration_scale``, rounded
    to whole control periods."""
    if not (isinstance(duration_scale, (int, float)) and 0 < duration_scale <= 1e3):
        raise ValueError(f"duration_scale = {duration_scale!r}: must be a positive number")
    return {ref: round(DEFAULT_DURATIONS[ref] * duration_scale / DT) * DT for ref in REFERENCES}


def run_kwargs(
    gains: DscGains | Mapping[str, float] | str | None = None, duration_scale: float = 1.0
) -> list[dict[str, Any]]:
    """The ``simulate`` keyword arguments of every run, references outer, controllers inner."""
    gains = resolve_gains(gains)
    dur = durations(duration_scale)
    return [
        {
            "reference": ref,
            "controller": ctrl,
            "plant": PLANT,
            "gains": gains,
            "duration": dur[ref],
            "observer_init": OBSERVER_INIT,
            "dt": DT,
        }
        for ref in REFERENCES
        for ctrl in CONTROLLERS
    ]


def _log(progress: bool, msg: str) -> None:
    if progress:
        print(f"pneumri reproduce: {msg}", file=sys.stderr, flush=True)


def _finite_or_none(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _sensor_offset(t: np.ndarray) -> np.ndarray:
    start, end, offset = DISTURBANCE_STEP
    return np.where((t >= start) & (t < end), offset, 0.0)


def _sensor_error_stats(res) -> dict[str, float | None]:
    """Disturbance run: the error seen through the shifted sensor (what a rig records, the
    paper's Fig. 9) and the true error inside the step window, m."""
    t = res.t
    e_true = res.x - res.x_d
    e_seen = e_true + _sensor_offset(t)
    start, end, _ = DISTURBANCE_STEP
    edges = ((t >= start) & (t < start + EDGE_EXCLUSION)) | (
        (t >= end) & (t < end + EDGE_EXCLUSION)
    )
    steady = (t >= 5.0) & ~edges
    inside = (t >= start + EDGE_EXCLUSION) & (t < end)
    out: dict[str, float | None] = {
        "sensor_max_abs_error": float(np.max(np.abs(e_seen))),
        "sensor_steady_error_excl_edges": float(np.max(np.abs(e_seen[steady])))
        if steady.any()
        else None,
        "true_mean_error_in_step": float(np.mean(e_true[inside])) if inside.any() else None,
    }
    return out


# --------------------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(
        {
            "figure.dpi": 110,
            "savefig.dpi": 110,
            "axes.grid": True,
            "grid.alpha": 0.3,
            "legend.fontsize": 8,
            "legend.framealpha": 0.85,
            "axes.titlesize": 10,
            "axes.labelsize": 9,
            "xtick.labelsize": 8,
            "ytick.labelsize": 8,
        }
    )
    return plt


def _save(plt, fig, path: Path) -> None:
    fig.savefig(path)
    plt.close(fig)


def _headroom(ax, frac: float = 0.3) -> None:
    """Extends the y axis upwards so that a legend in the upper corner hides no data."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + frac * (hi - lo))


def _mm(a: np.ndarray) -> np.ndarray:
    return np.asarray(a) * 1e3


def _fig4(plt, runs, path: Path) -> None:
    refs = ("sine", "smooth-square")
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col", constrained_layout=True)
    for j, ref in enumerate(refs):
        r = runs[ref]["no-line-compensation"]
        ax = axes[0, j]
        ax.plot(r.t, _mm(r.x_d), color=COLORS["ref"], ls="--", lw=1.2, label="reference $x_d$")
        ax.plot(r.t, _mm(r.x), color=COLORS["no-line-compensation"], lw=1.0, label="actual $x$")
        ax.set_title(f"{TITLES[ref]}: response")
        ax.set_ylabel("position (mm)")
        _headroom(ax, 0.25)
        ax.legend(loc="upper right", ncol=2)
        ax = axes[1, j]
        e = _mm(r.x - r.x_d)
        ax.plot(r.t, e, color=COLORS["no-line-compensation"], lw=0.9, label="$e = x - x_d$")
        ax.set_title(f"{TITLES[ref]}: tracking error (max |e| = {np.max(np.abs(e)):.2f} mm)")
        ax.set_ylabel("error (mm)")
        ax.set_xlabel("time (s)")
        ax.legend(loc="upper right")
    fig.suptitle(
        "Fig. 4 - same algorithm without line compensation (line as dead volume, $p_a$ measured)"
    )
    _save(plt, fig, path)


def _fig5(plt, runs, path: Path) -> None:
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
    for ax, ref in zip(axes, TRACKING):
        r = runs[ref]["dsc"]
        ax.plot(r.t, _mm(r.x_d), color=COLORS["ref"], ls="--", lw=1.2, label="reference $x_d$")
        ax.plot(r.t, _mm(r.x), color=COLORS["dsc"], lw=1.0, label="actual $x$")
        ax.set_title(TITLES[ref])
        ax.set_ylabel("position (mm)")
        _headroom(ax, 0.25)
        ax.legend(loc="upper right", ncol=2)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Fig. 5 - tracking response of the proposed controller (DSC)")
    _save(plt, fig, path)


def _paper_lines(ax, ref: str, t_end: float) -> None:
    paper = PAPER[ref]
    m, s = paper["max_abs_error"] * 1e3, paper["steady_error"] * 1e3
    ax.hlines([m, -m], 0.0, t_end, colors="tab:red", linestyles="--", lw=1.0)
    ax.plot([], [], color="tab:red", ls="--", lw=1.0, label=f"paper max |e| = ±{m:.2f} mm")
    if t_end > 5.0:
        ax.hlines([s, -s], 5.0, t_end, colors="tab:green", linestyles="--", lw=1.0)
        ax.plot(
            [], [], color="tab:green", ls="--", lw=1.0, label=f"paper steady (t≥5 s) = ±{s:.2f} mm"
        )


def _fig6(plt, runs, path: Path) -> None:
    fig, axes = plt.subplots(3, 1, figsize=(9, 8.5), sharex=True, constrained_layout=True)
    for ax, ref in zip(axes, TRACKING):
        r = runs[ref]["dsc"]
        e = _mm(r.x - r.x_d)
        m = r.metrics
        steady = m.get("steady_error")
        label = f"simulated e: max {m['max_abs_error'] * 1e3:.2f} mm"
        if steady is not None:
            label += f", steady {steady * 1e3:.2f} mm"
        ax.plot(r.t, e, color=COLORS["dsc"], lw=0.9, label=label)
        _paper_lines(ax, ref, float(r.t[-1]))
        lim = max(np.max(np.abs(e)), PAPER[ref]["max_abs_error"] * 1e3) * 1.15
        ax.set_ylim(-lim, lim * 1.6)  # headroom for the legend
        ax.set_title(TITLES[ref])
        ax.set_ylabel("error $x - x_d$ (mm)")
        ax.legend(loc="upper right", ncol=3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Fig. 6 - tracking error of the proposed controller vs the paper's figures")
    _save(plt, fig, path)


def _fig7(plt, runs, path: Path, params: PlantParams) -> None:
    r = runs["sine"]["dsc"]
    panels = (
        ("b_hat", r"$\hat b$", params.b, "viscous friction b (N s/m)"),
        ("F_hat", r"$\hat F_f$", params.F_f, "Coulomb friction $F_f$ (N)"),
        ("d_hat", r"$\hat d_f$", params.d_f, "disturbance $d_f$ (N)"),
    )
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
    for ax, (sig, sym, true, ylabel) in zip(axes, panels):
        ax.plot(r.t, getattr(r, sig), color=COLORS["dsc"], lw=1.0, label=f"estimate {sym}")
        ax.axhline(true, color="tab:red", ls="--", lw=1.0, label=f"true value = {true:g}")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{sym}: final {getattr(r, sig)[-1]:.2f}, true {true:g}")
        ax.legend(loc="best")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Fig. 7 - parameter and disturbance estimates, 0.5 Hz sine (DSC)")
    _save(plt, fig, path)


def _fig8(plt, runs, path: Path) -> None:
    fig, axes = plt.subplots(3, 1, figsize=(9, 8.5), sharex=True, constrained_layout=True)
    for ax, ref in zip(axes, TRACKING):
        r = runs[ref]["dsc"]
        ax.plot(r.t, r.p_a / 1e5, color="0.15", lw=1.1, label="actual $p_a$")
        ax.plot(
            r.t, r.p_a_hat / 1e5, color=COLORS["dsc"], ls="--", lw=1.1, label=r"observed $\hat p_a$"
        )
        err = np.abs(r.p_a - r.p_a_hat)
        ax.set_title(
            rf"{TITLES[ref]}: $|p_a - \hat p_a|$ = "
            f"{err[min(len(err) - 1, round(1.0 / DT))] / 1e3:.0f} kPa at 1 s, "
            f"{err[-1] / 1e3:.0f} kPa at {r.t[-1]:.0f} s"
        )
        ax.set_ylabel("pressure (bar abs)")
        _headroom(ax, 0.3)
        ax.legend(loc="upper right", ncol=2)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(
        f"Fig. 8 - observed vs actual chamber pressure (observer started at "
        f"{OBSERVER_INIT / 1e5:.1f} bar)"
    )
    _save(plt, fig, path)


def _fig9(plt, runs, path: Path) -> None:
    r = runs["disturbance"]["dsc"]
    start, end, offset = DISTURBANCE_STEP
    e_true = _mm(r.x - r.x_d)
    e_seen = e_true + _mm(_sensor_offset(r.t))
    fig, ax = plt.subplots(figsize=(10, 4.8), constrained_layout=True)
    t_end = float(r.t[-1])
    if start < t_end:
        ax.axvspan(
            start,
            min(end, t_end),
            color="tab:red",
            alpha=0.12,
            label=f"sensor step +{offset * 1e3:.0f} mm [{start:.0f}, {end:.0f}) s",
        )
    ax.plot(r.t, e_true, color=COLORS["dsc"], lw=0.9, label="true error $x - x_d$")
    window = (r.t >= start - 0.05) & (r.t < end + 0.05)  # the two differ only in the step
    ax.plot(
        r.t,
        np.where(window, e_seen, np.nan),
        color="tab:purple",
        lw=0.9,
        label="error seen through the sensor (paper Fig. 9)",
    )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("error (mm)")
    ax.set_xlim(0, t_end)
    _headroom(ax, 0.3)
    ax.legend(loc="upper left", ncol=3)
    ax.set_title("Fig. 9 - DSC on the 0.5 Hz sine with a +10 mm step on the position sensor output")
    _save(plt, fig, path)


def _fig_comparison(plt, runs, path: Path) -> None:
    fig, axes = plt.subplots(3, 1, figsize=(9, 8.5), sharex=True, constrained_layout=True)
    for ax, ref in zip(axes, TRACKING):
        for ctrl in CONTROLLERS:
            r = runs[ref][ctrl]
            ax.plot(
                r.t,
                _mm(r.x - r.x_d),
                color=COLORS[ctrl],
                lw=0.9,
                alpha=0.9,
                label=f"{CONTROLLER_LABELS[ctrl]} (max {r.metrics['max_abs_error'] * 1e3:.2f} mm)",
            )
        ax.set_title(TITLES[ref])
        ax.set_ylabel("error $x - x_d$ (mm)")
        _headroom(ax, 0.45)
        ax.legend(loc="upper right", ncol=2)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Tracking error: proposed DSC vs the controller without line compensation")
    _save(plt, fig, path)


# --------------------------------------------------------------------------- report


def _fmt(v: Any, factor: float, digits: int) -> str:
    if v is None:
        return "n/a"
    return f"{v * factor:.{digits}f}"


def _table(metrics: dict[str, dict[str, dict]], extra: dict[str, dict]) -> list[dict[str, Any]]:
    rows = []
    for ref in REFERENCES:
        for key, label, unit, factor in METRICS:
            disturbance_only = key.startswith("sensor_") or key == "steady_error_excl_edges"
            if disturbance_only and ref != "disturbance":
                continue
            values = {}
            for ctrl in CONTROLLERS:
                src = extra[f"{ref}_{ctrl}"] if key.startswith("sensor_") else metrics[ref][ctrl]
                values[ctrl] = src.get(key)
            paper = PAPER.get(ref, {}).get(key)
            dsc = values["dsc"]
            meets = None if paper is None or dsc is None else bool(dsc <= paper)
            rows.append(
                {
                    "reference": ref,
                    "metric": key,
                    "label": label,
                    "unit": SI_UNITS[key],
                    "display_unit": unit,
                    "display_factor": factor,
                    "paper": paper,
                    "dsc": dsc,
                    "no-line-compensation": values["no-line-compensation"],
                    "dsc_meets_paper": meets,
                }
            )
    return rows


def _findings(metrics, runs, extra, params: PlantParams) -> list[str]:
    """Observations computed from this run's numbers (none is a fixed claim)."""
    out = []
    d, c = "dsc", "no-line-compensation"
    judged = [
        (ref, key)
        for ref in TRACKING
        for key in ("max_abs_error", "steady_error")
        if metrics[ref][d].get(key) is not None
    ]
    missed = [rk for rk in judged if metrics[rk[0]][d][rk[1]] > PAPER[rk[0]][rk[1]]]
    text = (
        f"The DSC meets {len(judged) - len(missed)} of {len(judged)} of the paper's figures "
        "(max_abs_error and steady_error on the three tracking references)"
    )
    if missed:
        text += "; above the paper: " + ", ".join(
            f"{ref} {key} {metrics[ref][d][key] * 1e3:.2f} mm vs {PAPER[ref][key] * 1e3:.2f} mm"
            for ref, key in missed
        )
    out.append(text + ".")

    sine = runs["sine"][d]
    drop = float(np.max(np.abs(sine.p_l - sine.p_a)[sine.t >= 1.0], initial=0.0))
    better = [
        ref
        for ref in TRACKING
        if metrics[ref][c]["max_abs_error"] < metrics[ref][d]["max_abs_error"]
    ]
    if better:
        out.append(
            "The comparison controller (no line compensation) has a SMALLER max_abs_error than "
            f"the DSC on {', '.join(better)}. The paper's Fig. 4 verdict (\"poor for practical "
            'application") does not appear on the lumped plant: the comparison controller '
            "measures p_a directly, and the lumped line is nearly resistance-free (Eq. 3; the "
            f"simulated drop |p_l - p_a| stays below {drop / 1e3:.1f} kPa after 1 s on the sine), "
            "so counting the line as dead volume is an accurate model of this plant, and the DSC "
            "has to work with an observed p_a instead. Wave delay and resonance of a real 10 m "
            "line, which the paper's rig had, are not in the lumped plant."
        )
    else:
        out.append(
            "The comparison controller has a larger max_abs_error than the DSC on every tracking "
            "reference, as the paper reports for Fig. 4."
        )
    sat = {ref: metrics[ref][c]["valve_saturation"] for ref in TRACKING}
    if max(sat.values()) > 0.2:
        out.append(
            "The comparison controller saturates the valve on "
            + ", ".join(f"{ref} {v * 100:.0f} %" for ref, v in sat.items())
            + " of the control steps (DSC: "
            + ", ".join(f"{metrics[ref][d]['valve_saturation'] * 100:.0f} %" for ref in TRACKING)
            + "): its accuracy comes with a nearly bang-bang command, visible as a small limit "
            "cycle in the holds of the smooth square (Fig. 4)."
        )

    err = np.abs(sine.p_a - sine.p_a_hat)
    offset = float(sine.p_a[0] - sine.p_a_hat[0])
    text = (
        "Observer (the paper's form, no output injection): the start offset p_a - p^_a is "
        f"{offset / 1e3:.0f} kPa"
    )
    if abs(offset - 0.93e5) > 5e3:
        text += (
            f" (the chamber starts at the force-balance pressure {params.rest_pressure() / 1e5:.2f}"
            " bar, so not the 0.93 bar SCENARIOS.md mentions)"
        )
    text += f"; on the sine it is {err[-1] / 1e3:.0f} kPa at t = {sine.t[-1]:.0f} s"
    dist = runs["disturbance"][d]
    before = dist.t < DISTURBANCE_STEP[0]
    e_dist = np.abs(dist.p_a - dist.p_a_hat)[before]
    if dist.t[before][-1] > sine.t[-1] + 1.0:
        text += (
            f" and {e_dist[-1] / 1e3:.0f} kPa at t = {dist.t[before][-1]:.0f} s on the "
            "disturbance run (the same sine until 22 s)"
        )
    text += (
        ", so the observer_error metric (max over t >= 1 s) measures the start-up transient. "
        'The paper reports the observed pressure "close to its actual value" (Fig. 8); in '
        "simulation the convergence takes many seconds."
    )
    out.append(text)

    truth = {"b_hat": params.b, "F_hat": params.F_f, "d_hat": params.d_f}
    finals = {k: float(getattr(sine, k)[-1]) for k in truth}
    far = [k for k in truth if abs(finals[k] - truth[k]) > 0.2 * max(abs(truth[k]), 1.0)]
    text = "Estimates at the end of the sine (Fig. 7): " + ", ".join(
        f"{k} {finals[k]:.2f} (true {truth[k]:g})" for k in truth
    )
    if far:
        text += (
            ". They do not converge to the true values within the run, unlike the paper's "
            '"converged quickly": the adaptation (Eq. 16-19) only drives s_1 to zero, so the '
            "estimates also absorb the force error of the observer's pressure bias "
            f"(A_a x 10 kPa = {params.A_a * 1e4:.2f} N) and need not identify b, F_f, d_f."
        )
    else:
        text += ": within 20 % of the true values."
    out.append(text)

    de = extra.get("disturbance_dsc", {})
    if de.get("true_mean_error_in_step") is not None:
        out.append(
            "Disturbance: the controller follows the shifted sensor, so the TRUE piston position "
            f"is offset by {de['true_mean_error_in_step'] * 1e3:.1f} mm (mean) during the step, "
            "and the true-position metrics of SCENARIOS.md (max_abs_error, steady_error, also "
            "excluding the edges) show that offset. The error seen through the sensor - what the "
            "paper's Fig. 9 plots - has only transients at the two edges (max "
            f"{de['sensor_max_abs_error'] * 1e3:.2f} mm); excluding 0.5 s after each edge its "
            f"max over t >= 5 s is {de['sensor_steady_error_excl_edges'] * 1e3:.2f} mm, against "
            f"{metrics['sine'][d]['steady_error'] * 1e3:.2f} mm without the step (sine): as the "
            "paper says, nothing but the edge spikes changes."
        )
    return out


# --------------------------------------------------------------------------- robustness


#: Gain presets compared on both plants (reproduce's trade-off table).
PRESET_NAMES = ("default", "two-plant", "paper-table1", "tuned-paper-law")


def _presets(duration_scale: float) -> list[dict[str, Any]]:
    """Every preset on the three tracking references, on the lumped plant (the
    reproduction) and on the high-fidelity plant (the trade-off of issue 6)."""
    cases = [
        (name, plant, ref)
        for plant in ("lumped", "high-fidelity")
        for name in PRESET_NAMES
        for ref in TRACKING
    ]
    kwargs = [
        {"reference": ref, "gains": DscGains.preset(name), "record": False, "plant": plant,
         "duration": durations(duration_scale)[ref]}  # fmt: skip
        for name, plant, ref in cases
    ]
    return [
        {"preset": name, "plant": plant, "reference": ref, **res.metrics}
        for (name, plant, ref), res in zip(cases, simulate_many(kwargs))
    ]


def _score(rows: list[dict[str, Any]], factor: float) -> float:
    """Worst figure over the rows as a multiple of the paper's (times ``factor``)."""
    worst = 0.0
    for r in rows:
        p = PAPER[r["reference"]]
        steady = r["steady_error"] if r["steady_error"] is not None else r["max_abs_error"]
        worst = max(worst, r["max_abs_error"] / (factor * p["max_abs_error"]),
                    steady / (factor * p["steady_error"]))  # fmt: skip
    return worst


def _both_plants(variants: list[tuple[str, DscGains]], duration_scale: float):
    """Each ``(name, gains)`` on the three tracking references on both plants: rows of
    metrics and, per variant, the worst figure relative to its target (paper on the lumped
    plant, 2x paper on the high-fidelity plant)."""
    cases = [
        (n, g, plant, ref)
        for n, g in variants
        for plant in ("lumped", "high-fidelity")
        for ref in TRACKING
    ]
    kwargs = [
        {"reference": ref, "gains": g, "duration": durations(duration_scale)[ref],
         "record": False, "plant": plant}  # fmt: skip
        for _, g, plant, ref in cases
    ]
    rows = [
        {"variant": n, "plant": plant, "reference": ref, **res.metrics}
        for (n, _, plant, ref), res in zip(cases, simulate_many(kwargs))
    ]
    summary = []
    for n, _ in variants:
        mine = [r for r in rows if r["variant"] == n]
        summary.append(
            {
                "variant": n,
                "lumped_x_target": _score([r for r in mine if r["plant"] == "lumped"], 1.0),
                "hifi_x_target": _score([r for r in mine if r["plant"] != "lumped"], 2.0),
                "lumped_saturation": max(r["valve_saturation"] for r in mine
                                         if r["plant"] == "lumped"),  # fmt: skip
                "hifi_saturation": max(r["valve_saturation"] for r in mine
                                       if r["plant"] != "lumped"),  # fmt: skip
            }
        )
    return rows, summary


def _blend(a: DscGains, b: DscGains, w: float) -> DscGains:
    """Gains a fraction ``w`` of the way from ``a`` to ``b``: geometric for positive
    fields, linear where either is 0."""
    da, db = a.to_dict(), b.to_dict()
    out = {}
    for k, va in da.items():
        vb = db[k]
        if va > 0 and vb > 0 and math.isfinite(va) and math.isfinite(vb):
            out[k] = math.exp((1 - w) * math.log(va) + w * math.log(vb))
        else:
            out[k] = (1 - w) * va + w * vb
    return a.replace(**out)


def tradeoff(duration_scale: float = 1.0, steps: int = 5):
    """The trade-off between the plants: gains blended from the shipped defaults (w = 0)
    to the two-plant preset (w = 1), and the two-plant preset with each extension switched
    off in turn (its ablation)."""
    d, t = DscGains(), DscGains.preset("two-plant")
    blends = [(f"blend w={w:.2f}", _blend(d, t, w)) for w in np.linspace(0.0, 1.0, steps)]
    ablation = [
        ("two-plant", t),
        ("two-plant, ref_lead = 0", t.replace(ref_lead=0.0)),
        ("two-plant, obs_injection = 0", t.replace(obs_injection=0.0)),
        ("two-plant, friction_ref = 0 (paper regressor)",
         t.replace(friction_ref=0.0, friction_lead=0.0)),  # fmt: skip
        ("two-plant + notch 7 Hz, q 1", t.replace(notch_freq=7.0, notch_q=1.0)),
    ]
    _, blend_summary = _both_plants(blends, duration_scale)
    _, ablation_summary = _both_plants(ablation, duration_scale)
    return {"blend": blend_summary, "ablation": ablation_summary}


def _fig_tradeoff(plt, trade, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 5))
    b = trade["blend"]
    ax.plot([r["lumped_x_target"] for r in b], [r["hifi_x_target"] for r in b], "-o",
            label="shipped defaults (w=0) -> two-plant preset (w=1)")  # fmt: skip
    for r in b:
        ax.annotate(r["variant"].split("=")[1], (r["lumped_x_target"], r["hifi_x_target"]),
                    fontsize=7, xytext=(3, 3), textcoords="offset points")  # fmt: skip
    for r in trade["ablation"][1:]:
        ax.plot(r["lumped_x_target"], r["hifi_x_target"], "s", ms=5, label=r["variant"])
    ax.axvline(1.0, color="r", ls="--", lw=1)
    ax.axhline(1.0, color="r", ls="--", lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("lumped plant: worst figure / paper's (target <= 1)")
    ax.set_ylabel("high-fidelity plant: worst figure / (2 x paper's) (target <= 1)")
    ax.set_title("Trade-off between the two plants (three references)", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    _save(plt, fig, path)


def _tradeoff_md(trade) -> list[str]:
    lines = [
        "## Trade-off between the lumped and the high-fidelity plant",
        "",
        (
            "Worst of max_abs_error and steady_error over the three references, as a multiple "
            "of its target (the paper's figures on the lumped plant, twice them on the "
            "high-fidelity plant; <= 1 meets it), and the worst valve saturation. "
            "`fig_tradeoff.png` plots the first two columns."
        ),
        "",
        "| gains | lumped / target | high-fidelity / target | saturation lumped / hi-fi (%) |",
        "|---|---|---|---|",
    ]
    for r in trade["blend"] + trade["ablation"]:
        lines.append(
            f"| {r['variant']} | {r['lumped_x_target']:.2f} | {r['hifi_x_target']:.2f} | "
            f"{r['lumped_saturation'] * 100:.0f} / {r['hifi_saturation'] * 100:.0f} |"
        )
    lines.append("")
    return lines


#: High-fidelity plant variants that isolate what breaks the lumped-tuned gains.
HIFI_VARIANTS = (
    ("full high-fidelity plant", {}),
    ("no sensor noise or quantization", {"x_noise": 0.0, "p_noise": 0.0, "x_quantum": 0.0}),
    ("quiet, isothermal, no spool lag",
     {"x_noise": 0.0, "p_noise": 0.0, "x_quantum": 0.0, "alpha_in": 1.0, "alpha_work": 1.0,
      "spool_tau": 0.0}),
    ("quiet, 20 segments without gas inertance (no waves)",
     {"x_noise": 0.0, "p_noise": 0.0, "x_quantum": 0.0, "inertance": 0.0}),
    ("quiet, 1 segment without inertance (the lumped line)",
     {"x_noise": 0.0, "p_noise": 0.0, "x_quantum": 0.0, "inertance": 0.0, "n_segments": 1.0}),
)  # fmt: skip


def _hifi_causes(gains: DscGains, duration_scale: float) -> list[dict[str, Any]]:
    """The shipped gains on each of ``HIFI_VARIANTS``: worst figure over the three
    references relative to twice the paper's, and the worst valve saturation."""
    kwargs = [
        {"reference": ref, "gains": gains, "plant": "high-fidelity", "hifi": opts,
         "duration": durations(duration_scale)[ref], "record": False}  # fmt: skip
        for _, opts in HIFI_VARIANTS
        for ref in TRACKING
    ]
    results = simulate_many(kwargs)
    out = []
    for i, (name, _) in enumerate(HIFI_VARIANTS):
        chunk = results[i * len(TRACKING) : (i + 1) * len(TRACKING)]
        rows = [{"reference": ref, **r.metrics} for ref, r in zip(TRACKING, chunk)]
        out.append({
            "variant": name,
            "x_2x_paper": _score(rows, 2.0),
            "sine_max_mm": rows[0]["max_abs_error"] * 1e3,
            "saturation": max(r["valve_saturation"] for r in rows),
        })  # fmt: skip
    return out


def _hifi_runs(gains: DscGains, duration_scale: float):
    """Both controllers, unchanged, on the high-fidelity plant (MODEL.md section 8)."""
    cases = [(ctrl, ctrl, gains) for ctrl in CONTROLLERS]
    cases.append(("dsc, two-plant preset", "dsc", DscGains.preset("two-plant")))
    kwargs = [
        {
            "reference": ref,
            "controller": ctrl,
            "plant": "high-fidelity",
            "gains": g,
            "duration": durations(duration_scale)[ref],
        }
        for ref in TRACKING
        for _, ctrl, g in cases
    ]
    labels = [label for _ in TRACKING for label, _, _ in cases]
    return [
        (kw["reference"], label, res)
        for kw, label, res in zip(kwargs, labels, simulate_many(kwargs))
    ]


def _fig_hifi(plt, hifi, path: Path) -> None:
    fig, axes = plt.subplots(len(TRACKING), 1, figsize=(10, 8), sharex=True)
    for ax, ref in zip(axes, TRACKING):
        for r, ctrl, res in hifi:
            if r == ref:
                ax.plot(res.t, _mm(res.x - res.x_d), lw=0.9, color=COLORS[ctrl],
                        label=HIFI_LABELS[ctrl])  # fmt: skip
        lim = 2 * PAPER[ref]["max_abs_error"] * 1e3
        ax.axhline(lim, color="r", ls="--", lw=1, label="2x paper max")
        ax.axhline(-lim, color="r", ls="--", lw=1)
        ax.set_ylabel("error x - x_d (mm)")
        ax.set_title(f"{TITLES[ref]} on the high-fidelity plant (20-segment line, polytropic, "
                     "spool lag, sensor noise)", fontsize=9)  # fmt: skip
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    _save(plt, fig, path)


LINE_FREQS = np.round(np.concatenate([np.geomspace(0.5, 5.0, 8), np.linspace(5.5, 9.0, 8),
                                       np.geomspace(10.0, 30.0, 6)]), 3)  # fmt: skip


def _line_response() -> dict[str, Any]:
    """|p_a/p_v| of the line: high-fidelity (steady and frequency-dependent friction) and
    the lumped model, at ``LINE_FREQS`` (Hz)."""
    from . import _core

    out = {"freqs": LINE_FREQS.tolist()}
    for name, kw in (
        ("high-fidelity", {}),
        ("high-fidelity, frequency-dependent friction", {"hifi": {"friction_correction": 1.0}}),
        ("lumped (paper's model)", {"plant": "lumped"}),
    ):
        gain, phase = _core.frequency_response(LINE_FREQS, **kw)
        out[name] = {"gain": gain.tolist(), "phase": phase.tolist()}
    return out


#: Frequencies (Hz) of the closed-loop response, and the test sine's amplitude (m).
CL_FREQS = np.round(np.geomspace(0.25, 16.0, 13), 3)
CL_AMPLITUDE = 0.005


def closed_loop_response(
    gains: DscGains, plant: str = "lumped", freqs=CL_FREQS, amplitude: float = CL_AMPLITUDE
) -> dict[str, Any]:
    """Measured closed-loop response ``x / x_d`` of the DSC: a sine of ``amplitude`` about
    mid-stroke at each frequency (after a 1 s ramp-in), gain and phase from a least-squares
    fit of the first harmonic over the last 2 s; and the -3 dB bandwidth (Hz) by linear
    interpolation of the gain in log frequency (None if the gain never falls below
    1/sqrt(2) in the range)."""
    dt = 1e-3
    runs = []
    for f in freqs:
        dur = 4.0 + max(2.0, 4.0 / f)
        t = np.arange(round(dur / dt)) * dt
        w = 2 * np.pi * f
        ramp = np.clip(t, 0.0, 1.0)
        x_d = amplitude * ramp * np.sin(w * t)
        dx_d = amplitude * (ramp * w * np.cos(w * t) + (t < 1.0) * np.sin(w * t))
        ddx_d = amplitude * (-ramp * w * w * np.sin(w * t) + 2 * (t < 1.0) * w * np.cos(w * t))
        ref = Reference.from_arrays(t, x_d, dx_d, ddx_d)
        runs.append({"reference": ref, "gains": gains, "plant": plant, "duration": dur})
    gain, phase = [], []
    for f, res in zip(freqs, simulate_many(runs)):
        sel = res.t >= res.t[-1] - 2.0
        w = 2 * np.pi * f
        basis = np.column_stack([np.sin(w * res.t[sel]), np.cos(w * res.t[sel]),
                                 np.ones(sel.sum())])  # fmt: skip
        (a, b, _), *_ = np.linalg.lstsq(basis, res.x[sel], rcond=None)
        gain.append(float(np.hypot(a, b) / amplitude))
        phase.append(float(np.arctan2(b, a)))
    bandwidth = None
    g = np.array(gain)
    below = np.nonzero(g < 1 / np.sqrt(2))[0]
    if below.size and below[0] > 0:
        i = below[0]
        lf = np.log(np.asarray(freqs, dtype=float))
        frac = (g[i - 1] - 1 / np.sqrt(2)) / (g[i - 1] - g[i])
        bandwidth = float(np.exp(lf[i - 1] + frac * (lf[i] - lf[i - 1])))
    return {"freqs": [float(f) for f in freqs], "gain": gain, "phase": phase,
            "bandwidth_hz": bandwidth, "plant": plant, "amplitude": amplitude}  # fmt: skip


def _fig_line_response(plt, resp, gains: DscGains, path: Path, closed=()) -> None:
    f = np.array(resp["freqs"])
    fig, (ax, axp) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for name, style in (
        ("high-fidelity", "-o"),
        ("high-fidelity, frequency-dependent friction", "-s"),
        ("lumped (paper's model)", "--"),
    ):
        ax.plot(f, resp[name]["gain"], style, ms=3, label=name)
        axp.plot(f, np.degrees(resp[name]["phase"]), style, ms=3, label=name)
    loops = (
        ("k1", "k1 (position loop)", "0.4", 0.9),
        ("k3", "k3 (chamber pressure)", "tab:red", 0.75),
        ("k4", "k4 (line pressure)", "tab:purple", 0.6),
    )
    for k, label, color, y in loops:
        fk = getattr(gains, k) / (2 * np.pi)
        for a in (ax, axp):
            a.axvline(fk, color=color, ls=":", lw=1.2)
        ax.text(fk, y, f"{label} {fk:.1f} Hz ", color=color, fontsize=7, ha="right",
                transform=ax.get_xaxis_transform())  # fmt: skip
    for cl, style in zip(closed, ("-^", "-v", "-d", "-x")):
        label = f"closed loop |x/x_d|, {cl['name']} ({cl['plant']})"
        if cl["bandwidth_hz"]:
            label += f", -3 dB at {cl['bandwidth_hz']:.2f} Hz"
        ax.plot(cl["freqs"], cl["gain"], style, ms=3, lw=0.9, label=label)
    c = np.sqrt(287.0 * 300.0)
    ax.axvline(c / (4 * 10.0), color="k", lw=0.8, alpha=0.5)
    ax.set_xscale("log")
    ax.set_ylabel("|p_a / p_v|, |x / x_d|")
    ax.set_title("Line response |p_a/p_v| (small valve excitation at mid-stroke), the DSC loop "
                 "gains and the measured closed-loop response", fontsize=10)  # fmt: skip
    ax.legend(fontsize=8, loc="center left")
    ax.grid(True, which="both", alpha=0.3)
    axp.set_ylabel("phase of p_a vs p_v (deg)")
    axp.set_xlabel("frequency (Hz); black line: c / (4 L_l)")
    axp.grid(True, which="both", alpha=0.3)
    _save(plt, fig, path)


def _observer_split(hifi) -> list[dict[str, Any]]:
    """Observer error on the high-fidelity plant while charging (A_u > 0) and while
    discharging (A_u < 0), t >= 1 s: the paper's Fig. 8 remark."""
    rows = []
    for ref, ctrl, res in hifi:
        if not ctrl.startswith("dsc"):
            continue
        late = res.t >= 1.0
        err = np.abs(res.p_a - res.p_a_hat)
        row = {"reference": ref, "run": ctrl}
        for name, sel in (("charging", res.A_u > 0), ("discharging", res.A_u < 0)):
            m = late & sel
            row[name] = float(np.sqrt(np.mean(err[m] ** 2))) if m.any() else None
        rows.append(row)
    return rows


def _hifi_md(hifi, split=(), closed=(), causes=()) -> list[str]:
    lines = [
        "## High-fidelity plant (MODEL.md section 8)",
        "",
        (
            "The same controllers and gains, unchanged, on the plant the controller has never "
            "seen: 20-segment line with gas inertance (waves at sqrt(R T_s), ~34 ms delay, "
            "quarter-wave resonance near 7 Hz), polytropic chamber, 100 Hz spool lag, sensor "
            "noise and quantization. Target: within twice the paper's figures."
        ),
        "",
        "| reference | controller | max_abs_error (mm) | steady_error (mm) | 2x paper max / steady | valve_saturation (%) |",
        "|---|---|---|---|---|---|",
    ]
    for ref, ctrl, res in hifi:
        m = res.metrics
        steady = "n/a" if m["steady_error"] is None else f"{m['steady_error'] * 1e3:.2f}"
        lines.append(
            f"| {ref} | {ctrl} | {m['max_abs_error'] * 1e3:.2f} | {steady} | "
            f"{2 * PAPER[ref]['max_abs_error'] * 1e3:.2f} / {2 * PAPER[ref]['steady_error'] * 1e3:.2f} | "
            f"{m['valve_saturation'] * 100:.1f} |"
        )
    tp = DscGains.preset("two-plant")
    lumped_bw = [c["bandwidth_hz"] for c in closed
                 if c["plant"] == "lumped" and c["name"] == "shipped gains"]  # fmt: skip
    bw = f"{lumped_bw[0]:.1f}" if lumped_bw and lumped_bw[0] else "n/a"
    lines += [
        "",
        (
            "On this plant the gains tuned on the lumped model chatter (the valve saturates on "
            "most steps) and miss the 2x target. The cause is the gas inertance of the line, "
            "i.e. its waves: delay and quarter-wave resonance, absent from the controller's "
            "model. The shipped gains on variants of the plant (worst figure over the three "
            "references / twice the paper's):"
        ),
        "",
        "| plant variant | worst / (2x paper) | sine max (mm) | worst saturation (%) |",
        "|---|---|---|---|",
    ]
    for c in causes:
        lines.append(
            f"| {c['variant']} | {c['x_2x_paper']:.2f} | {c['sine_max_mm']:.2f} | "
            f"{c['saturation'] * 100:.0f} |"
        )
    lines += [
        "",
        (
            "Noise, the polytropic chamber and the spool lag change little; the same 20-segment "
            "line without inertance (diffusive, no waves) is tracked within the target; with "
            "inertance the loop limit-cycles. The shipped loop's velocity surface gain "
            f"(k2 = {DscGains().k2:g} 1/s) and pressure loops act through the observer's lumped "
            "line, which answers at once, while the real line answers after ~34 ms and rings "
            f"at ~7 Hz: the measured closed-loop bandwidth ({bw} Hz on the lumped plant, "
            "table below) sits just under the resonance: between the two, the line's phase "
            "turns from about -20 to -90 degrees (`fig_line_response.png`). The `two-plant` "
            "preset "
            f"(k2 = {tp.k2:g}, a {tp.ref_lead * 1e3:.0f} ms reference preview `ref_lead`, "
            "the observer fed by the measured p_v through "
            f"`obs_injection` = {tp.obs_injection:g} 1/s) is the best compromise the tuner "
            "found; the trade-off section says how far from its targets it is on each plant."
        ),
        "",
        (
            "The comparison controller (no line compensation, measured p_a) is poor here, as "
            "the paper found on its rig, but not on the lumped plant, where it tracks as well "
            "as the DSC: on the lumped plant the line is almost a pure dead volume (about "
            "2 kPa across it), which is exactly that controller's assumption; on the "
            "distributed line its pressure loop (k3) is closed around a 34 ms delay and it "
            "chatters."
        ),
        "",
        (
            "Observer error on the high-fidelity plant, RMS of |p_a - p^_a| for t >= 1 s "
            "(kPa), split by the valve's direction (the paper's Fig. 8 finds charging errors "
            "larger):"
        ),
        "",
        "| reference | run | charging (A_u > 0) | discharging (A_u < 0) |",
        "|---|---|---|---|",
    ]
    for r in split:
        ch, dis = (
            "n/a" if r[k] is None else f"{r[k] / 1e3:.1f}" for k in ("charging", "discharging")
        )
        lines.append(f"| {r['reference']} | {HIFI_LABELS[r.get('run', 'dsc')]} | {ch} | {dis} |")
    lines += [
        "",
        (
            "The simulation does not show the paper's asymmetry: with the shipped gains the "
            "discharging error is the larger. The polytropic chamber does shift the split "
            "(compare the isothermal row), but the errors are dominated by the line: its waves "
            "swing p_a by about a bar at the resonance, and without gas inertance the "
            "observer (no injection) drifts by over 100 kPa on this plant's valve and "
            "thermodynamics while tracking stays good (the adaptation absorbs the bias); "
            "the two-plant preset's injection from the measured p_v removes that drift."
        ),
        "",
        (
            "`fig_line_response.png`: the 10 m line's |p_a/p_v| peaks near c/(4 L_l) = 7.3 Hz "
            "on the high-fidelity plant; the lumped model is flat. The DSC's pressure loops "
            "(k3, k4) are set well above that resonance, the position loop (k1) below it."
        ),
        "",
    ]
    if closed:
        lines += [
            (
                "Measured closed-loop response |x/x_d| (5 mm sines about mid-stroke, first "
                "harmonic over the last 2 s):"
            ),
            "",
            "| gains | plant | -3 dB bandwidth (Hz) | peak gain | at (Hz) |",
            "|---|---|---|---|---|",
        ]
        for cl in closed:
            i = int(np.argmax(cl["gain"]))
            bw = "n/a" if cl["bandwidth_hz"] is None else f"{cl['bandwidth_hz']:.2f}"
            lines.append(
                f"| {cl['name']} | {cl['plant']} | {bw} | {cl['gain'][i]:.2f} | "
                f"{cl['freqs'][i]:.2f} |"
            )
        lines.append("")
    return lines


def _fig_robustness(plt, rows, path: Path) -> None:
    refs = list(dict.fromkeys(r["reference"] for r in rows))
    fig, ax = plt.subplots(figsize=(10, 4.8))
    for i, ref in enumerate(refs):
        sel = [r for r in rows if r["reference"] == ref]
        err = np.array([r["max_abs_error"] for r in sel]) * 1e3
        jitter = np.linspace(-0.25, 0.25, len(sel))
        color = "tab:blue" if sel[0]["tuned_on"] else "tab:green"
        ax.scatter(i + jitter, err, s=14, color=color, alpha=0.8)
        ax.plot([i - 0.3, i + 0.3], [np.median(err)] * 2, color="k", lw=1.5)
        if ref in PAPER:
            ax.plot([i - 0.35, i + 0.35], [PAPER[ref]["max_abs_error"] * 1e3] * 2, "r--", lw=1)
    ax.set_yscale("log")
    ax.set_xticks(range(len(refs)))
    ax.set_xticklabels(refs, rotation=20, ha="right")
    ax.set_ylabel("max |x - x_d| (mm, log scale)")
    ax.set_title(
        "Robustness: default gains on random plants (b, F_f, d_f, p_b); blue: tuned-on "
        "references, green: held out; black: median; red dashed: paper",
        fontsize=9,
    )
    ax.grid(True, which="both", alpha=0.3)
    fig.subplots_adjust(bottom=0.25)
    _save(plt, fig, path)


def _robustness_md(spread_rows, ranges, n_plants, preset_rows) -> list[str]:
    lines = [
        "## Robustness of the default gains",
        "",
        (
            f"{n_plants} random plants, true values uniform in "
            + ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in ranges.items())
            + " (seeded), each on the paper's three references (tuned on) and on references "
            "the gains were never tuned on. Errors in mm; saturation in %."
        ),
        "",
        "| reference | tuned on | max_abs_error median / p90 / max | steady_error median / p90 / max | valve_saturation median / max |",
        "|---|---|---|---|---|",
    ]
    for r in spread_rows:
        m, st, sat = r["max_abs_error"], r["steady_error"], r["valve_saturation"]
        lines.append(
            f"| {r['reference']} | {'yes' if r['tuned_on'] else 'no'} | "
            f"{m['median'] * 1e3:.2f} / {m['p90'] * 1e3:.2f} / {m['max'] * 1e3:.2f} | "
            f"{st['median'] * 1e3:.2f} / {st['p90'] * 1e3:.2f} / {st['max'] * 1e3:.2f} | "
            f"{sat['median'] * 100:.1f} / {sat['max'] * 100:.1f} |"
        )
    lines += [
        "",
        "## Gain presets on both plants",
        "",
        (
            "Targets: the paper's figures on the lumped plant (max / steady 2.51 / 0.96, "
            "2.68 / 1.05, 1.81 / 1.39 mm), twice them on the high-fidelity plant."
        ),
        "",
        "| preset | plant | reference | max_abs_error (mm) | steady_error (mm) | valve_saturation (%) |",
        "|---|---|---|---|---|---|",
    ]
    for r in preset_rows:
        steady = "n/a" if r["steady_error"] is None else f"{r['steady_error'] * 1e3:.3f}"
        lines.append(
            f"| {r['preset']} | {r.get('plant', 'lumped')} | {r['reference']} | "
            f"{r['max_abs_error'] * 1e3:.3f} | {steady} | {r['valve_saturation'] * 100:.1f} |"
        )
    lines += [
        "",
        (
            "`paper-table1` is Table 1 as printed (filter constants read as seconds, erratum "
            "E7): the loop does not track and runs into the end stops. `tuned-paper-law` is "
            "the paper's law (Coulomb regressor on the estimated velocity, no preview) tuned "
            "by `pneumri.tune` on the same cases as the defaults: it does not reach the "
            "paper's figures, which is why the defaults use the desired-compensation "
            "extension (`friction_ref`, `friction_lead`). `two-plant` was tuned on the "
            "lumped and the high-fidelity plant together (and the corner plants): no gain "
            "set found meets both, so the defaults keep the paper's figures on the lumped "
            "plant (the reproduction is the contract) and `two-plant` is offered for rigs "
            "with a long line (see the high-fidelity section)."
        ),
        "",
    ]
    return lines


def _markdown(settings, rows, findings, figures, elapsed, extra_lines=()) -> str:
    lines = [
        "# pneumri: reproduction of the paper's section 4 (Fig. 4-9)",
        "",
        (
            f"Simulation with pneumri {settings['pneumri_version']}, plant `{settings['plant']}` "
            "(MODEL.md section 2, default true parameters: "
            f"b = {settings['params']['b']:g} N s/m, F_f = {settings['params']['F_f']:g} N, "
            f"d_f = {settings['params']['d_f']:g} N), observer started at "
            f"{settings['observer_init'] / 1e5:.1f} bar, control period {settings['dt'] * 1e3:g} ms. "
            "Errors are `e = x - x_d` with the true piston position (SCENARIOS.md)."
        ),
        "",
        "Run lengths: "
        + ", ".join(f"{ref} {d:g} s" for ref, d in settings["durations"].items())
        + (
            f" (duration_scale = {settings['duration_scale']:g}: shortened runs, not "
            "comparable with the paper)."
            if settings["duration_scale"] != 1.0
            else "."
        ),
        "",
        "## Results",
        "",
        "| reference | metric | paper experiment | pneumri DSC | comparison controller |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        f, unit = row["display_factor"], row["display_unit"]
        digits = 3 if unit == "mm" else (1 if unit in ("%", "kPa") else 3)
        paper = _fmt(row["paper"], f, 2)
        dsc = _fmt(row["dsc"], f, digits)
        if row["dsc_meets_paper"] is not None:
            dsc += " ✓" if row["dsc_meets_paper"] else " ✗"
        cmp_ = _fmt(row["no-line-compensation"], f, digits)
        if row["metric"] == "observer_error" and row["no-line-compensation"] == 0.0:
            cmp_ += " (p_a measured)"
        lines.append(f"| {row['reference']} | {row['label']} ({unit}) | {paper} | {dsc} | {cmp_} |")
    lines += [
        "",
        (
            "✓ / ✗: the DSC figure is at most / above the paper's experimental figure. "
            '"n/a": the paper gives no figure (comparison controller, disturbance run), or the run '
            "is shorter than 5 s (steady_error)."
        ),
        "",
        "## Findings",
        "",
    ]
    lines += [f"- {f}" for f in findings]
    lines += [""] + list(extra_lines)
    lines += ["", "## Figures", ""]
    for name in figures:
        lines.append(f"- `{name}`")
    lines += ["", ""]
    lines += [f"![{name}]({name})" for name in figures]
    lines += [
        "",
        "## Settings",
        "",
        f"- plant: `{settings['plant']}`",
        f"- controllers: {', '.join(f'`{c}`' for c in settings['controllers'])}",
        f"- gains (`DscGains.to_dict()`, both controllers): `{json.dumps(settings['gains'])}`",
        (
            f"- 8 runs in one `simulate_many` batch, {elapsed['simulate']:.2f} s; total "
            f"{elapsed['total']:.1f} s"
        ),
        "",
        "## Reproduce",
        "",
        "```sh",
        "pneumri reproduce --out DIR            # full-length runs (this report)",
        "pneumri reproduce --out DIR --quick    # duration_scale = 0.3, for a smoke test",
        "python -c \"from pneumri import reproduce; reproduce.run('DIR')\"",
        "```",
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- entry points


def run(
    out_dir: str | Path,
    *,
    gains: DscGains | Mapping[str, float] | str | None = None,
    duration_scale: float = 1.0,
    progress: bool = True,
    robustness_plants: int | None = None,
) -> dict[str, Any]:
    """Runs the 8 simulations (4 references x 2 controllers) in one batch, writes the figures,
    ``report.json`` and ``report.md`` to ``out_dir`` (created if needed), and returns
    ``{"out_dir", "figures": {name: path}, "report_json", "report_md", "metrics":
    {reference: {controller: metrics}}, "settings", "elapsed"}``.

    ``gains`` is used by both controllers (default: the shipped default preset);
    ``duration_scale`` < 1 shortens every run (tests). The robustness section runs the
    gains on ``robustness_plants`` random plants (default 24, or 4 when shortened) with
    the tuned-on and held-out references of ``pneumri.tune``."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gains = resolve_gains(gains)
    kwargs = run_kwargs(gains, duration_scale)
    params = PlantParams()

    _log(progress, f"running {len(kwargs)} simulations (4 references x 2 controllers)...")
    t0 = time.perf_counter()
    results = simulate_many(kwargs)
    t_sim = time.perf_counter() - t0
    _log(progress, f"simulations done in {t_sim:.2f} s")

    runs: dict[str, dict[str, Any]] = {ref: {} for ref in REFERENCES}
    for kw, res in zip(kwargs, results):
        runs[kw["reference"]][kw["controller"]] = res
    metrics = {
        ref: {
            ctrl: {k: _finite_or_none(v) for k, v in runs[ref][ctrl].metrics.items()}
            for ctrl in CONTROLLERS
        }
        for ref in REFERENCES
    }
    extra = {
        f"disturbance_{ctrl}": _sensor_error_stats(runs["disturbance"][ctrl])
        for ctrl in CONTROLLERS
    }

    from . import tune

    n_plants = robustness_plants or (24 if duration_scale == 1.0 else 4)
    _log(progress, f"robustness: {n_plants} random plants x 7 references...")
    rob_rows = tune.robustness(gains, n_plants=n_plants)
    rob_spread = tune.spread(rob_rows)
    _log(progress, f"gain presets {', '.join(PRESET_NAMES)} on both plants...")
    preset_rows = _presets(duration_scale)
    _log(progress, "high-fidelity plant: 3 references, 2 controllers + two-plant, line response...")
    hifi = _hifi_runs(gains, duration_scale)
    split = _observer_split(hifi)
    # The paper blames its charging errors on near-adiabatic charging: the same run with an
    # isothermal chamber (and with no gas inertance) tells the thermodynamics' share.
    iso = simulate_many([
        {"reference": "sine", "gains": g, "plant": "high-fidelity", "hifi": opts,
         "duration": durations(duration_scale)["sine"]}
        for g, opts in ((gains, {"alpha_in": 1.0, "alpha_out": 1.0, "alpha_work": 1.0}),
                        (gains, {"inertance": 0.0}),
                        (DscGains.preset("two-plant"), {"inertance": 0.0}))
    ])  # fmt: skip
    split += _observer_split([("sine", "dsc, isothermal chamber", iso[0]),
                              ("sine", "dsc, no gas inertance", iso[1]),
                              ("sine", "dsc, two-plant, no gas inertance", iso[2])])  # fmt: skip
    causes = _hifi_causes(gains, duration_scale)
    line_resp = _line_response()
    _log(progress, "trade-off between the plants: blends and extension ablation...")
    trade = tradeoff(duration_scale)
    closed = [
        {"name": name, **closed_loop_response(g, plant)}
        for name, g in (("shipped gains", gains), ("two-plant", DscGains.preset("two-plant")))
        for plant in ("lumped", "high-fidelity")
    ]

    plt = _plt()
    writers = {
        "fig4_no_line_compensation.png": lambda p: _fig4(plt, runs, p),
        "fig5_tracking.png": lambda p: _fig5(plt, runs, p),
        "fig6_errors.png": lambda p: _fig6(plt, runs, p),
        "fig7_estimates.png": lambda p: _fig7(plt, runs, p, params),
        "fig8_pressure.png": lambda p: _fig8(plt, runs, p),
        "fig9_disturbance.png": lambda p: _fig9(plt, runs, p),
        "fig_comparison_errors.png": lambda p: _fig_comparison(plt, runs, p),
        "fig_robustness.png": lambda p: _fig_robustness(plt, rob_rows, p),
        "fig_hifi.png": lambda p: _fig_hifi(plt, hifi, p),
        "fig_line_response.png": lambda p: _fig_line_response(plt, line_resp, gains, p, closed),
        "fig_tradeoff.png": lambda p: _fig_tradeoff(plt, trade, p),
    }
    figures: dict[str, str] = {}
    t0 = time.perf_counter()
    for name in FIGURES:
        _log(progress, f"writing {name}")
        path = out / name
        writers[name](path)
        figures[name] = str(path)
    t_fig = time.perf_counter() - t0

    settings = {
        "plant": PLANT,
        "controllers": list(CONTROLLERS),
        "references": list(REFERENCES),
        "durations": durations(duration_scale),
        "duration_scale": float(duration_scale),
        "observer_init": OBSERVER_INIT,
        "dt": DT,
        "sensor_step": {
            "reference": "disturbance",
            "start": DISTURBANCE_STEP[0],
            "end": DISTURBANCE_STEP[1],
            "offset": DISTURBANCE_STEP[2],
        },
        "gains": gains.to_dict(),
        "params": params.to_dict(),
        "pneumri_version": __version__,
        "command": "pneumri reproduce --out DIR" + (" --quick" if duration_scale != 1.0 else ""),
    }
    rows = _table(metrics, extra)
    findings = _findings(metrics, runs, extra, params)
    report_json = out / "report.json"
    report_md = out / "report.md"
    _log(progress, "writing report.json, report.md")
    elapsed = {"simulate": t_sim, "figures": t_fig, "total": time.perf_counter() - t_start}
    doc = {
        "title": "pneumri reproduction of the paper's section 4 (Fig. 4-9)",
        "units": SI_UNITS,
        "settings": settings,
        "paper": PAPER,
        "runs": metrics,
        "disturbance_sensor_view": extra,
        "table": [
            {k: v for k, v in row.items() if k not in ("display_unit", "display_factor", "label")}
            for row in rows
        ],
        "findings": findings,
        "robustness": {
            "ranges": {k: list(v) for k, v in tune.ROBUSTNESS_RANGES.items()},
            "plants": n_plants,
            "spread": rob_spread,
            "runs": rob_rows,
        },
        "presets": preset_rows,
        "line_response": line_resp,
        "closed_loop_response": closed,
        "high_fidelity_causes": causes,
        "tradeoff": trade,
        "observer_error_by_direction": split,
        "high_fidelity": [
            {
                "reference": r,
                "controller": c,
                **{k: _finite_or_none(v) for k, v in res.metrics.items()},
            }
            for r, c, res in hifi
        ],
        "figures": list(FIGURES),
        "elapsed_s": elapsed,
    }
    report_json.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    extra_lines = _robustness_md(rob_spread, tune.ROBUSTNESS_RANGES, n_plants, preset_rows)
    extra_lines += _hifi_md(hifi, split, closed, causes)
    extra_lines += _tradeoff_md(trade)
    report_md.write_text(
        _markdown(settings, rows, findings, FIGURES, elapsed, extra_lines), encoding="utf-8"
    )
    elapsed["total"] = time.perf_counter() - t_start
    _log(progress, f"done in {elapsed['total']:.1f} s: {out}/report.md")
    return {
        "out_dir": str(out),
        "figures": figures,
        "report_json": str(report_json),
        "report_md": str(report_md),
        "metrics": metrics,
        "settings": settings,
        "elapsed": elapsed,
    }


def execute(out: str | Path = "out", quick: bool = False) -> int:
    """Body of ``pneumri reproduce``: full-length runs, or ``duration_scale = 0.3`` when
    ``quick``; prints the report's path and returns the exit code."""
    res = run(out, duration_scale=QUICK_SCALE if quick else 1.0)
    print(res["report_md"])
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``pneumri reproduce``."""
    parser.add_argument("--out", default="out", help="output directory (default: out/)")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"shortened runs (duration_scale = {QUICK_SCALE}) for a smoke test",
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m pneumri.reproduce [--out DIR] [--quick]``; returns the exit code."""
    parser = argparse.ArgumentParser(
        prog="pneumri reproduce", description="reproduce the paper's Fig. 4-9 in simulation"
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    return execute(args.out, args.quick)


if __name__ == "__main__":
    sys.exit(main())
