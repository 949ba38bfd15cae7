"""The runs of the reproduction: the paper's four experiments with both controllers, the
gain presets and the trade-off on both plants, the high-fidelity runs, the line's and the
closed loop's frequency response.

The scenario facts (references, run lengths, the sensor step, the paper's figures, the
metric windows) come from :mod:`pneumri.scenarios`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import _core
from .._api import Reference, simulate_many
from .._core import DscGains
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
#: Proposed controller first, then the comparison controller of MODEL.md section 7.
CONTROLLERS = ("dsc", "no-line-compensation")
PLANT = "lumped"
#: ``--quick``: every run shortened to 30 %.
QUICK_SCALE = 0.3

CONTROLLER_LABELS = {"dsc": "DSC (proposed)", "no-line-compensation": "no line compensation"}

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


PRESET_NAMES = ("default", "two-plant", "paper-table1", "tuned-paper-law")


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
            "gains": DscGains.preset(name),
            "record": False,
            "plant": plant,
            "duration": durations(duration_scale)[ref],
        }
        for name, plant, ref in cases
    ]
    return [
        {"preset": name, "plant": plant, "reference": ref, **res.metrics}
        for (name, plant, ref), res in zip(cases, simulate_many(kwargs))
    ]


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
        "quiet, 20 segments without gas inertance (no waves)",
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


def hifi_runs(gains: DscGains, duration_scale: float):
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


LINE_FREQS = np.round(
    np.concatenate(
        [np.geomspace(0.5, 5.0, 8), np.linspace(5.5, 9.0, 8), np.geomspace(10.0, 30.0, 6)]
    ),
    3,
)


def line_response() -> dict[str, Any]:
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
        runs.append({"reference": ref, "gains": gains, "plant": plant, "duration": dur})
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
