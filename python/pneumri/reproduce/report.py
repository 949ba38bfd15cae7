"""The reproduction's report: the results table, the findings computed from the runs and
the markdown document (:func:`markdown`); its further sections (robustness, presets,
high-fidelity plant, trade-off) are in :mod:`.report_sections`, re-exported here."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from .._core import PlantParams
from ..scenarios import (
    DISTURBANCE_STEP,
    EDGE_EXCLUSION,
    OBSERVER_INIT,
    OBSERVER_START,
    REFERENCES,
    STEADY_START,
    TRACKING,
)
from .experiments import CONTROLLERS, PAPER
from .report_sections import (
    commissioning_json,
    commissioning_md,
    fig4_verdict,
    hifi_md,
    line_md,
    robustness_md,
    tradeoff_md,
)

__all__ = [
    "METRICS",
    "SI_UNITS",
    "commissioning_json",
    "commissioning_md",
    "fig4_verdict",
    "findings",
    "hifi_md",
    "line_md",
    "markdown",
    "robustness_md",
    "table",
    "tradeoff_md",
]


#: Report rows per reference: (metric key, label, unit, SI -> unit factor).
METRICS = (
    ("max_abs_error", "max_abs_error", "mm", 1e3),
    ("steady_error", f"steady_error, t ≥ {STEADY_START:g} s", "mm", 1e3),
    (
        "steady_error_excl_edges",
        f"steady_error excl. {EDGE_EXCLUSION:g} s after step edges",
        "mm",
        1e3,
    ),
    ("sensor_max_abs_error", "max_abs_error seen through the sensor", "mm", 1e3),
    (
        "sensor_steady_error_excl_edges",
        "steady_error excl. edges, seen through the sensor",
        "mm",
        1e3,
    ),
    ("rms_error", "rms_error", "mm", 1e3),
    ("valve_saturation", "valve_saturation", "%", 1e2),
    ("observer_error", f"observer_error p_a, t ≥ {OBSERVER_START:g} s", "kPa", 1e-3),
    ("command_variation", f"command_variation, t ≥ {STEADY_START:g} s", "V/s", 1.0),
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
    "command_variation": "V/s (mean |u_k - u_(k-1)| / T over t >= 5 s)",
}


def _fmt(v: Any, factor: float, digits: int) -> str:
    if v is None:
        return "n/a"
    return f"{v * factor:.{digits}f}"


def table(metrics: dict[str, dict[str, dict]], extra: dict[str, dict]) -> list[dict[str, Any]]:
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


def findings(metrics, runs, extra, params: PlantParams) -> list[str]:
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

    pl = extra.get("paper_law_nominal")
    if pl:
        nom = pl["nominal"]
        ok = [
            r
            for r in TRACKING
            if nom.get(r)
            and nom[r]["max_abs_error"] <= PAPER[r]["max_abs_error"]
            and nom[r]["steady_error"] is not None
            and nom[r]["steady_error"] <= PAPER[r]["steady_error"]
        ]
        figs = " / ".join(
            f"{nom[r]['max_abs_error'] * 1e3:.2f}" if nom.get(r) else "failed" for r in TRACKING
        )
        sats = " / ".join(
            f"{nom[r]['valve_saturation'] * 100:.0f}" if nom.get(r) else "-" for r in TRACKING
        )
        steadies = " / ".join(
            f"{nom[r]['steady_error'] * 1e3:.2f}"
            if nom.get(r) and nom[r]["steady_error"] is not None
            else "-"
            for r in TRACKING
        )
        w = pl["corners"]
        corner_steady = (
            f", {w['steady_error'] * 1e3:.1f} mm steady" if w["steady_error"] > 0 else ""
        )
        out.append(
            "The paper's law alone (no extension), with a gain set found for the nominal lumped "
            f"plant only, meets both of the paper's figures on {len(ok)} of {len(TRACKING)} "
            f"references there (max {figs} mm, steady {steadies} mm, saturation {sats} %"
            + ("; shortened runs reach no steady window" if "-" in steadies.split(" / ") else "")
            + f"). On the tuner's {pl['n_corners']} robustness corners its worst run has "
            f"{w['max_abs_error'] * 1e3:.1f} mm max{corner_steady}"
            + (f" ({w['failed']} corner runs failed)" if w["failed"] else "")
            + ": the tuner, held to those corners, settled on the `tuned-paper-law` preset for "
            "the paper's law, and on the desired-compensation extension for the defaults."
        )

    sine = runs["sine"][d]
    drop = float(np.max(np.abs(sine.p_l - sine.p_a)[sine.t >= OBSERVER_START], initial=0.0))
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
            f"simulated drop |p_l - p_a| stays below {drop / 1e3:.1f} kPa after {OBSERVER_START:g} s on the sine), "
            "so counting the line as dead volume is an accurate model of this plant, and the DSC "
            "has to work with an observed p_a instead. Wave delay and resonance of a real "
            f"{params.L_l:g} m line, which the paper's rig had, are not in the lumped plant "
            "(see the high-fidelity section)."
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
            + ")"
            + _variation_clause(metrics, c, d)
            + "."
        )

    err = np.abs(sine.p_a - sine.p_a_hat)
    offset = float(sine.p_a[0] - sine.p_a_hat[0])
    text = (
        "Observer (the paper's form, no output injection): the start offset p_a - p^_a is "
        f"{offset / 1e3:.0f} kPa"
    )
    text += (
        f" (the chamber starts at the force-balance pressure {params.rest_pressure() / 1e5:.2f}"
        f" bar, the observer at {OBSERVER_INIT / 1e5:.1f} bar)"
    )
    text += f"; on the sine it is {err[-1] / 1e3:.0f} kPa at t = {sine.t[-1]:.0f} s"
    dist = runs["disturbance"][d]
    before = dist.t < DISTURBANCE_STEP[0]
    e_dist = np.abs(dist.p_a - dist.p_a_hat)[before]
    if dist.t[before][-1] > sine.t[-1] + 1.0:
        text += (
            f" and {e_dist[-1] / 1e3:.0f} kPa at t = {dist.t[before][-1]:.0f} s on the "
            f"disturbance run (the same sine until {DISTURBANCE_STEP[0]:g} s)"
        )
    text += (
        f", so the observer_error metric (max over t >= {OBSERVER_START:g} s) measures the "
        "start-up transient. "
        'The paper reports the observed pressure "close to its actual value" (Fig. 8); in '
        f"simulation it is still {err[-1] / 1e3:.0f} kPa off at the end of the sine."
    )
    out.append(text)

    truth = {"b_hat": params.b, "F_f_hat": params.F_f, "d_f_hat": params.d_f}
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
            "and the true-position metrics of docs/scenarios.md (max_abs_error, steady_error, also "
            "excluding the edges) show that offset. The error seen through the sensor - what the "
            "paper's Fig. 9 plots - peaks at the two edges (max "
            f"{de['sensor_max_abs_error'] * 1e3:.2f} mm); excluding {EDGE_EXCLUSION:g} s after each "
            f"edge its max over t >= {STEADY_START:g} s is {de['sensor_steady_error_excl_edges'] * 1e3:.2f} mm, against "
            f"{metrics['sine'][d]['steady_error'] * 1e3:.2f} mm without the step (sine)"
            + (
                ": as the paper says, nothing but the edge spikes changes."
                if de["sensor_steady_error_excl_edges"] <= 1.1 * metrics["sine"][d]["steady_error"]
                else ': unlike the paper\'s "nothing but transient spikes", the error through '
                "the sensor stays larger than without the step away from the edges too."
            )
        )
    return out


def _variation_clause(metrics, c: str, d: str) -> str:
    """``; command_variation ... V/s`` on the tracking references with a figure."""
    refs = [ref for ref in TRACKING if metrics[ref][c].get("command_variation") is not None]
    if not refs:
        return ""
    return (
        "; command_variation (V/s) of the comparison controller "
        + ", ".join(f"{ref} {metrics[ref][c]['command_variation']:.0f}" for ref in refs)
        + ", of the DSC "
        + ", ".join(f"{metrics[ref][d]['command_variation']:.0f}" for ref in refs)
    )


def markdown(settings, rows, findings, figures, elapsed, extra_lines=()) -> str:
    lines = [
        "# pneumri: reproduction of the paper's section 4 (Fig. 4-9)",
        "",
        (
            f"Simulation with pneumri {settings['pneumri_version']}, plant `{settings['plant']}` "
            "(docs/model.md section 2, default true parameters: "
            f"b = {settings['params']['b']:g} N s/m, F_f = {settings['params']['F_f']:g} N, "
            f"d_f = {settings['params']['d_f']:g} N), observer started at "
            f"{settings['observer_init'] / 1e5:.1f} bar, control period {settings['dt'] * 1e3:g} ms. "
            "Errors are `e = x - x_d` with the true piston position (docs/scenarios.md)."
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
        (
            "| reference | metric | paper experiment | "
            f"DSC ({settings.get('gains_label', 'run gains')}) | comparison controller |"
        ),
        "|---|---|---|---|---|",
    ]
    for row in rows:
        f, unit = row["display_factor"], row["display_unit"]
        digits = 3 if unit == "mm" else (1 if unit in ("%", "kPa", "V/s") else 3)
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
            f"is shorter than {STEADY_START:g} s (steady_error)."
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
