"""The runs of the reproduction: the paper's four experiments with both controllers, the
gain presets and the trade-off on both plants, the high-fidelity runs, the line's and the
closed loop's frequency response.

The scenario facts (references, run lengths, the sensor step, the paper's figures, the
metric windows) come from :mod:`pneumri.scenarios`.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import _core
from .._api import Reference, frequency_response, open_loop, simulate_many
from .._core import HIFI_DEFAULTS, DscGains, PlantParams
from ..scenarios import (
    DISTURBANCE_STEP,
    DT,
    DURATIONS,
    EDGE_EXCLUSION,
    OBSERVER_INIT,
    OBSERVER_START,
    PAPER_TARGETS,
    REFERENCES,
    STEADY_START,
    TRACKING,
)

#: The paper's experimental figures (section 4, gel phantom): reference ->
#: ``{"max_abs_error", "steady_error"}``, m.
PAPER = PAPER_TARGETS
#: Proposed controller first, then the comparison controller of docs/model.md section 6.
CONTROLLERS = ("dsc", "no-line-compensation")
PLANT = "lumped"
#: ``--quick``: every run shortened to 30 %.
QUICK_SCALE = 0.3

CONTROLLER_LABELS = {"dsc": "DSC", "no-line-compensation": "no line compensation"}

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
    return {ref: round(DURATIONS[ref] * duration_scale / DT) * DT for ref in REFERENCES}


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


def sensor_offset(t: np.ndarray) -> np.ndarray:
    start, end, offset = DISTURBANCE_STEP
    return np.where((t >= start) & (t < end), offset, 0.0)


def sensor_error_stats(res) -> dict[str, float | None]:
    """Disturbance run: the error seen through the shifted sensor (what a rig records, the
    paper's Fig. 9) and the true error inside the step window, m."""
    t = res.t
    e_true = res.x - res.x_d
    e_seen = e_true + sensor_offset(t)
    start, end, _ = DISTURBANCE_STEP
    edges = ((t >= start) & (t < start + EDGE_EXCLUSION)) | (
        (t >= end) & (t < end + EDGE_EXCLUSION)
    )
    steady = (t >= STEADY_START) & ~edges
    inside = (t >= start + EDGE_EXCLUSION) & (t < end)
    out: dict[str, float | None] = {
        "sensor_max_abs_error": float(np.max(np.abs(e_seen))),
        "sensor_steady_error_excl_edges": float(np.max(np.abs(e_seen[steady])))
        if steady.any()
        else None,
        "true_mean_error_in_step": float(np.mean(e_true[inside])) if inside.any() else None,
    }
    return out


PRESET_NAMES = tuple(DscGains.presets)


def presets(duration_scale: float) -> list[dict[str, Any]]:
    """Every preset on the three tracking references, on the lumped plant (the
    reproduction) and on the high-fidelity plant (the trade-off of issue 6)."""
    cases = [
        (name, plant, ref)
        for plant in ("lumped", "high-fidelity")
        for name in PRESET_NAMES
        for ref in TRACKING
    ]
    kwargs = [
        {
            "reference": ref,
            "controller": "dsc",
            "gains": DscGains.preset(name),
            "record": False,
            "plant": plant,
            "duration": durations(duration_scale)[ref],
        }
        for name, plant, ref in cases
    ]
    rows = []
    for (name, plant, ref), res in zip(cases, simulate_many(kwargs, errors="return")):
        row: dict[str, Any] = {"preset": name, "plant": plant, "reference": ref}
        if isinstance(res, Exception):
            row["error"] = f"{type(res).__name__}: {res}"
        else:
            row.update(res.metrics)
        rows.append(row)
    return rows


def score(rows: list[dict[str, Any]], factor: float) -> float:
    """Worst figure over the rows as a multiple of the paper's (times ``factor``)."""
    worst = 0.0
    for r in rows:
        p = PAPER[r["reference"]]
        steady = r["steady_error"] if r["steady_error"] is not None else r["max_abs_error"]
        worst = max(
            worst,
            r["max_abs_error"] / (factor * p["max_abs_error"]),
            steady / (factor * p["steady_error"]),
        )
    return worst


def both_plants(variants: list[tuple[str, DscGains]], duration_scale: float):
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
        {
            "reference": ref,
            "controller": "dsc",
            "gains": g,
            "duration": durations(duration_scale)[ref],
            "record": False,
            "plant": plant,
        }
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
                "lumped_x_target": score([r for r in mine if r["plant"] == "lumped"], 1.0),
                "hifi_x_target": score([r for r in mine if r["plant"] != "lumped"], 2.0),
                "lumped_saturation": max(
                    r["valve_saturation"] for r in mine if r["plant"] == "lumped"
                ),
                "hifi_saturation": max(
                    r["valve_saturation"] for r in mine if r["plant"] != "lumped"
                ),
            }
        )
    return rows, summary


def blend(a: DscGains, b: DscGains, w: float) -> DscGains:
    """Gains a fraction ``w`` of the way from ``a`` to ``b``: geometric for positive
    fields, linear where either is 0."""
    da, db = a.to_dict(), b.to_dict()
    out = {}
    for k, va in da.items():
        vb = db[k]
        if va == vb:
            out[k] = va  # exact: fields the two share (e.g. the lp_* ones) stay bit for bit
        elif va > 0 and vb > 0 and math.isfinite(va) and math.isfinite(vb):
            out[k] = math.exp((1 - w) * math.log(va) + w * math.log(vb))
        else:
            out[k] = (1 - w) * va + w * vb
    return a.replace(**out)


def tradeoff(duration_scale: float = 1.0, steps: int = 5):
    """The trade-off between the plants: gains blended from the shipped defaults (w = 0)
    to the two-plant preset (w = 1), and the two-plant preset with each extension switched
    off in turn (its ablation)."""
    d, t = DscGains(), DscGains.preset("two-plant")
    blends = [(f"blend w={w:.2f}", blend(d, t, w)) for w in np.linspace(0.0, 1.0, steps)]
    ablation = [
        ("two-plant", t),
        ("two-plant, ref_lead = 0", t.replace(ref_lead=0.0)),
        ("two-plant, obs_injection = 0", t.replace(obs_injection=0.0)),
        (
            "two-plant, friction_ref = 0 (paper regressor)",
            t.replace(friction_ref=0.0, friction_lead=0.0),
        ),
        ("two-plant + notch 7 Hz, q 1", t.replace(notch_freq=7.0, notch_q=1.0)),
    ]
    _, blend_summary = both_plants(blends, duration_scale)
    _, ablation_summary = both_plants(ablation, duration_scale)
    return {"blend": blend_summary, "ablation": ablation_summary}


#: High-fidelity options of the plain ladder of earlier versions: steady laminar friction,
#: isothermal segments, no turbulence (its line rings about twice too hard).
PLAIN_LADDER = {"wall_modes": 0.0, "heat_transfer": 0.0, "turbulence": 0.0}
#: High-fidelity options of a line without gas inertance (a resistive ladder: no waves).
NO_WAVES = {"inertance": 0.0, **PLAIN_LADDER}

#: High-fidelity plant variants that isolate what breaks the lumped-tuned gains.
HIFI_VARIANTS = (
    ("full high-fidelity plant", {}),
    ("no sensor noise or quantization", {"x_noise": 0.0, "p_noise": 0.0, "x_quantum": 0.0}),
    (
        "quiet, isothermal, no spool lag",
        {
            "x_noise": 0.0,
            "p_noise": 0.0,
            "x_quantum": 0.0,
            "alpha_in": 1.0,
            "alpha_work": 1.0,
            "spool_tau": 0.0,
        },
    ),
    (
        f"quiet, {HIFI_DEFAULTS['n_segments']:.0f} segments without gas inertance (no waves)",
        {"x_noise": 0.0, "p_noise": 0.0, "x_quantum": 0.0, **NO_WAVES},
    ),
    (
        "quiet, 1 segment without inertance (the lumped line)",
        {"x_noise": 0.0, "p_noise": 0.0, "x_quantum": 0.0, **NO_WAVES, "n_segments": 1.0},
    ),
)


def hifi_causes(gains: DscGains, duration_scale: float) -> list[dict[str, Any]]:
    """The shipped gains on each of ``HIFI_VARIANTS``: worst figure over the three
    references relative to twice the paper's, and the worst valve saturation."""
    kwargs = [
        {
            "reference": ref,
            "controller": "dsc",
            "gains": gains,
            "plant": "high-fidelity",
            "hifi": opts,
            "duration": durations(duration_scale)[ref],
            "record": False,
        }
        for _, opts in HIFI_VARIANTS
        for ref in TRACKING
    ]
    results = simulate_many(kwargs)
    out = []
    for i, (name, _) in enumerate(HIFI_VARIANTS):
        chunk = results[i * len(TRACKING) : (i + 1) * len(TRACKING)]
        rows = [{"reference": ref, **r.metrics} for ref, r in zip(TRACKING, chunk)]
        out.append(
            {
                "variant": name,
                "x_2x_paper": score(rows, 2.0),
                "sine_max_mm": rows[0]["max_abs_error"] * 1e3,
                "saturation": max(r["valve_saturation"] for r in rows),
            }
        )
    return out


#: Fields of :class:`DscGains` that extend the paper's law (0: off).
EXTENSIONS = ("friction_ref", "friction_lead", "obs_injection", "ref_lead", "notch_freq")


def preset_name(gains: DscGains) -> str:
    """The name of the preset ``gains`` equals, or ``"custom"``."""
    d = gains.to_dict()
    for name in DscGains.presets:
        if DscGains.preset(name).to_dict() == d:
            return name
    return "custom"


def extensions(gains: DscGains) -> list[str]:
    """The extensions of the paper's law that ``gains`` switch on."""
    d = gains.to_dict()
    return [k for k in EXTENSIONS if d.get(k, 0.0) != 0.0]


def gains_label(gains: DscGains) -> str:
    """``preset default, extensions friction_ref, friction_lead`` (for titles)."""
    ext = extensions(gains)
    return f"preset {preset_name(gains)}, " + (
        "extensions " + ", ".join(ext) if ext else "no extension (the paper's law)"
    )


def preset_list(gains: DscGains) -> list[tuple[str, DscGains]]:
    """Every preset of ``DscGains.presets``, and ``gains`` if it is none of them."""
    out = [(name, DscGains.preset(name)) for name in DscGains.presets]
    if preset_name(gains) == "custom":
        out.append(("custom", gains))
    return out


def hifi_runs(gains: DscGains, duration_scale: float) -> list[dict[str, Any]]:
    """Both controllers with every preset (and ``gains``) on the high-fidelity plant with
    its default options (the dissipative line, sensor noise on), observer started at
    ``OBSERVER_INIT``, on the three tracking references (docs/model.md section 10). A run that
    fails has its exception as ``"error"`` instead of a ``"result"``."""
    cases = [
        (ref, ctrl, name, g)
        for ref in TRACKING
        for ctrl in CONTROLLERS
        for name, g in preset_list(gains)
    ]
    kwargs = [
        {
            "reference": ref,
            "controller": ctrl,
            "plant": "high-fidelity",
            "gains": g,
            "observer_init": OBSERVER_INIT,
            "duration": durations(duration_scale)[ref],
        }
        for ref, ctrl, _, g in cases
    ]
    rows = []
    for (ref, ctrl, name, _), res in zip(cases, simulate_many(kwargs, errors="return")):
        row: dict[str, Any] = {"reference": ref, "controller": ctrl, "preset": name}
        if isinstance(res, Exception):
            row["error"] = f"{type(res).__name__}: {res}"
        else:
            row["result"] = res
        rows.append(row)
    return rows


def hifi_legacy(rows: list[dict[str, Any]], gains: DscGains) -> list[tuple[str, str, Any]]:
    """``(reference, label, result)`` of the runs ``fig_hifi.png`` and the observer split
    show: both controllers with ``gains``, and the DSC with the two-plant preset."""
    mine = preset_name(gains)
    out = []
    for r in rows:
        if "result" not in r:
            continue
        if r["preset"] == mine:
            out.append((r["reference"], r["controller"], r["result"]))
        if r["preset"] == "two-plant" and r["controller"] == "dsc" and mine != "two-plant":
            out.append((r["reference"], "dsc, two-plant preset", r["result"]))
    return out


LINE_FREQS = np.round(
    np.concatenate(
        [np.geomspace(0.5, 5.0, 8), np.linspace(5.5, 9.0, 8), np.geomspace(10.0, 30.0, 6)]
    ),
    3,
)


@functools.lru_cache(maxsize=1)
def _line_response() -> dict[str, Any]:
    """|p_a/p_v| of the line: high-fidelity (the dissipative line, and the plain ladder of
    earlier versions) and the lumped model, at ``LINE_FREQS`` (Hz)."""
    out = {"freqs": LINE_FREQS.tolist()}
    for name, kw in (
        ("high-fidelity", {}),
        ("high-fidelity, plain ladder (steady laminar friction)", {"hifi": PLAIN_LADDER}),
        ("lumped (paper's model)", {"plant": "lumped"}),
    ):
        gain, phase = _core.frequency_response(LINE_FREQS, **kw)
        out[name] = {"gain": gain.tolist(), "phase": phase.tolist()}
    return out


#: Quiet high-fidelity options with an adiabatic chamber (all polytropic coefficients
#: gamma), as the exact dissipative line model closes the line (tests/test_line_physics.py).
LINE_CHECK = {
    "alpha_in": 1.4,
    "alpha_out": 1.4,
    "alpha_work": 1.4,
    "x_noise": 0.0,
    "p_noise": 0.0,
    "x_quantum": 0.0,
    "spool_tau": 0.0,
}
#: Mean pressures (Pa) of the line measurements: the resonances at the first, the
#: turbulence's effect on a 1 bar step at each.
LINE_PRESSURES = (5e5, 3e5)


def held_at(p_rest: float, **fields) -> PlantParams:
    """Default plant at rest at mid-stroke at ``p_rest`` (the tank pressure set for the
    force balance), the piston held still by a 10^4 kg mass."""
    p = PlantParams(**fields)
    p_b = (p_rest * p.A_a - p.p_0 * p.A_r - p.d_f) / p.A_b
    return p.replace(p_b=p_b, m=1e4)


def _crossing(t: np.ndarray, y: np.ndarray, frac: float) -> float:
    """First time ``y`` crosses ``frac`` of the way from its first to its last value."""
    level = y[0] + frac * (y[-1] - y[0])
    i = int(np.argmax(y >= level))
    if i == 0:
        return float(t[0])
    return float(t[i - 1] + (level - y[i - 1]) / (y[i] - y[i - 1]) * (t[i] - t[i - 1]))


def _port_step(p_mean: float, amplitude: float, hifi: Mapping[str, float]) -> dict[str, float]:
    """Chamber response to a port step from ``p_mean - amplitude`` to ``p_mean +
    amplitude`` (a valve of 100x the orifice, opened fully, against a supply at the top of
    the step): times (s) to 10 % and 50 % of the chamber's change."""
    p = held_at(p_mean - amplitude, A_max=100 * PlantParams().A_max, p_s=p_mean + amplitude)
    dt = 1e-4
    ol = open_loop(np.full(999, 10.0), params=p, plant="high-fidelity", hifi=hifi, dt=dt)
    return {"t10": _crossing(ol.t, ol.p_a, 0.1), "t50": _crossing(ol.t, ol.p_a, 0.5)}


def _peaks(f: np.ndarray, gain: np.ndarray, n: int = 2) -> list[dict[str, float]]:
    """The first ``n`` local maxima of a sampled gain: frequency and gain refined by a
    parabola in log gain, and the damping ratio from the half-power band (linear
    interpolation, ``zeta = (f_hi - f_lo) / (2 f_peak)``)."""
    out = []
    idx = [i for i in range(1, len(f) - 1) if gain[i - 1] < gain[i] > gain[i + 1]][:n]
    for i in idx:
        y0, y1, y2 = np.log(gain[i - 1 : i + 2])
        d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
        fp = float(f[i] + d * (f[i + 1] - f[i]))
        gp = float(np.exp(y1 - 0.25 * (y0 - y2) * d))
        half = gp / math.sqrt(2.0)
        j = i
        while j > 0 and gain[j] > half:
            j -= 1
        k = i
        while k < len(f) - 1 and gain[k] > half:
            k += 1
        lo = f[j] + (half - gain[j]) / (gain[j + 1] - gain[j]) * (f[j + 1] - f[j])
        hi = f[k - 1] + (gain[k - 1] - half) / (gain[k - 1] - gain[k]) * (f[k] - f[k - 1])
        ok = gain[j] <= half and gain[k] <= half
        out.append({"freq": fp, "gain": gp, "zeta": float((hi - lo) / (2 * fp)) if ok else None})
    return out


@functools.lru_cache(maxsize=1)
def _line_physics() -> dict[str, Any]:
    """Measured facts of the high-fidelity line (the dissipative line and the plain
    ladder), piston held at mid-stroke, adiabatic chamber: the first two resonances of
    ``|p_a/p_v|`` at ``LINE_PRESSURES[0]`` with their damping ratios; the times to 10 % and
    50 % of a small (0.02 bar) port step at the cylinder, beside the travel times
    ``L_l / c`` at the adiabatic and the isothermal speed of sound; a 1 bar step at each
    of ``LINE_PRESSURES`` with and without the turbulent friction; the peak Reynolds number
    of the line flow with the valve fully open (from the rate of change of the gas mass in
    the line and the chamber: ``Re = 4 mdot / (pi D_l mu)``)."""
    p = PlantParams()
    gamma = HIFI_DEFAULTS["gamma"]
    c_ad, c_iso = math.sqrt(gamma * p.R * p.T_s), math.sqrt(p.R * p.T_s)
    lines = {"dissipative": dict(LINE_CHECK), "plain ladder": {**LINE_CHECK, **PLAIN_LADDER}}
    f = np.linspace(2.0, 32.0, 121)
    p_mean = LINE_PRESSURES[0]
    out: dict[str, Any] = {
        "p_mean": p_mean,
        "gamma": gamma,
        "L_l": p.L_l,
        "T_s": p.T_s,
        "c_adiabatic": c_ad,
        "c_isothermal": c_iso,
        "delay_adiabatic": p.L_l / c_ad,
        "delay_isothermal": p.L_l / c_iso,
        "peaks": {},
        "small_step": {},
    }
    for name, opts in lines.items():
        fr = frequency_response(
            f, plant="high-fidelity", params=held_at(p_mean), hifi=opts, amplitude_u=0.05
        )
        out["peaks"][name] = _peaks(f, fr.gain)
        out["small_step"][name] = _port_step(p_mean, 1e3, opts)
    out["one_bar_step"] = [
        {
            "p_mean": pm,
            "t50_turbulent": _port_step(pm, 0.5e5, LINE_CHECK)["t50"],
            "t50_laminar": _port_step(pm, 0.5e5, {**LINE_CHECK, "turbulence": 0.0})["t50"],
        }
        for pm in LINE_PRESSURES
    ]
    out["reynolds"] = []
    for pm in LINE_PRESSURES:
        q = held_at(pm)
        dt = 1e-4
        ol = open_loop(np.full(999, 10.0), params=q, plant="high-fidelity", hifi=LINE_CHECK, dt=dt)
        v_a = q.V_a0 + q.A_a * q.L_c / 2
        mass = (v_a * ol.p_a + q.A_l * q.L_l * ol.p_l) / (gamma * q.R * q.T_s)
        mdot = np.gradient(mass, dt)
        out["reynolds"].append(
            {"p_rest": pm, "re_max": float(4 * np.max(mdot) / (math.pi * q.D_l * q.mu))}
        )
    return out


def line_response() -> dict[str, Any]:
    """|p_a/p_v| of the line (see ``_line_response``; computed once per process)."""
    return copy.deepcopy(_line_response())


def line_physics() -> dict[str, Any]:
    """The line's measured facts (see ``_line_physics``; computed once per process)."""
    return copy.deepcopy(_line_physics())


#: Frequencies (Hz) of the closed-loop response, and the test sine's amplitude (m).
CL_FREQS = np.round(np.geomspace(0.25, 16.0, 13), 3)
CL_AMPLITUDE = 0.005
#: ``--quick``: every other frequency of :data:`CL_FREQS` (one per octave, same range).
QUICK_CL_FREQS = CL_FREQS[::2]


def closed_loop_response(
    gains: DscGains, plant: str = "lumped", freqs=CL_FREQS, amplitude: float = CL_AMPLITUDE
) -> dict[str, Any]:
    """Measured closed-loop response ``x / x_d`` of the DSC: a sine of ``amplitude`` about
    mid-stroke at each frequency (after a 1 s ramp-in), gain and phase from a least-squares
    fit of the first harmonic over the last 2 s; and the -3 dB bandwidth (Hz) by linear
    interpolation of the gain in log frequency (None if the gain never falls below
    1/sqrt(2) in the range)."""
    dt = DT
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
        runs.append(
            {"reference": ref, "controller": "dsc", "gains": gains, "plant": plant, "duration": dur}
        )
    gain, phase = [], []
    for f, res in zip(freqs, simulate_many(runs)):
        sel = res.t >= res.t[-1] - 2.0
        w = 2 * np.pi * f
        basis = np.column_stack(
            [np.sin(w * res.t[sel]), np.cos(w * res.t[sel]), np.ones(sel.sum())]
        )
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
    return {
        "freqs": [float(f) for f in freqs],
        "gain": gain,
        "phase": phase,
        "bandwidth_hz": bandwidth,
        "plant": plant,
        "amplitude": amplitude,
    }


def observer_split(hifi) -> list[dict[str, Any]]:
    """Observer error on the high-fidelity plant while charging (A_u > 0) and while
    discharging (A_u < 0), t >= 1 s: the paper's Fig. 8 remark."""
    rows = []
    for ref, ctrl, res in hifi:
        if not ctrl.startswith("dsc"):
            continue
        late = res.t >= OBSERVER_START
        err = np.abs(res.p_a - res.p_a_hat)
        row = {"reference": ref, "run": ctrl}
        for name, sel in (("charging", res.A_u > 0), ("discharging", res.A_u < 0)):
            m = late & sel
            row[name] = float(np.sqrt(np.mean(err[m] ** 2))) if m.any() else None
        rows.append(row)
    return rows


#: A gain set of the paper's law alone (no extension: ``friction_ref = friction_lead = 0``)
#: found by a search held to the nominal lumped plant only: it shows that the paper's law can
#: meet the paper's figures there, and what that costs on the robustness corners.
PAPER_LAW_NOMINAL = {
    "k1": 32.4, "k2": 9.3, "h1": 7.3, "eta1": 10.5, "k3": 10.3, "k4": 466.0,
    "tau1": 3.1e-4, "tau2": 4e-5, "tau3": 5.4e-3, "gamma1": 60.5, "gamma2": 152.0,
    "gamma3": 33.6, "omega_v": 1140.0, "friction_ref": 0.0, "friction_lead": 0.0,
}  # fmt: skip


def paper_law_nominal(duration_scale: float) -> dict[str, Any]:
    """``PAPER_LAW_NOMINAL`` on the nominal lumped plant (the three tracking references) and
    on the tuner's robustness corners (``tune.DEFAULT_CORNERS``): per-reference metrics and the
    worst corner's max and steady errors."""
    from .. import tune

    gains = DscGains(**PAPER_LAW_NOMINAL)
    base = [{"reference": r, "controller": "dsc", "gains": gains, "record": False,
             "duration": durations(duration_scale)[r]} for r in TRACKING]  # fmt: skip
    nominal = simulate_many(base, errors="return")
    corners = [(c, b) for c in tune.DEFAULT_CORNERS for b in base]
    rows = simulate_many([{**b, "params": PlantParams(**c)} for c, b in corners], errors="return")
    worst = {"max_abs_error": 0.0, "steady_error": 0.0, "corner": None, "failed": 0}
    for (c, _), r in zip(corners, rows):
        if isinstance(r, Exception):
            worst["failed"] += 1
            continue
        for key in ("max_abs_error", "steady_error"):
            v = r.metrics.get(key)
            if v is not None and v > worst[key]:
                worst[key] = v
                if key == "max_abs_error":
                    worst["corner"] = dict(c)
    return {
        "nominal": {
            r: (None if isinstance(m, Exception) else dict(m.metrics))
            for r, m in zip(TRACKING, nominal)
        },
        "corners": worst,
        "n_corners": len(tune.DEFAULT_CORNERS),
    }
