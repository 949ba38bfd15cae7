"""The reproduction's report: the results table, the findings computed from the runs, and
the markdown sections (robustness, presets, high-fidelity plant, trade-off)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from .._core import DscGains, PlantParams
from ..scenarios import (
    DISTURBANCE_STEP,
    EDGE_EXCLUSION,
    OBSERVER_START,
    REFERENCES,
    STEADY_START,
    TRACKING,
)
from .experiments import CONTROLLERS, HIFI_LABELS, PAPER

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
            f"disturbance run (the same sine until {DISTURBANCE_STEP[0]:g} s)"
        )
    text += (
        f", so the observer_error metric (max over t >= {OBSERVER_START:g} s) measures the "
        "start-up transient. "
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
            f"{de['sensor_max_abs_error'] * 1e3:.2f} mm); excluding {EDGE_EXCLUSION:g} s after each "
            f"edge its max over t >= {STEADY_START:g} s is {de['sensor_steady_error_excl_edges'] * 1e3:.2f} mm, against "
            f"{metrics['sine'][d]['steady_error'] * 1e3:.2f} mm without the step (sine): as the "
            "paper says, nothing but the edge spikes changes."
        )
    return out


# --------------------------------------------------------------------------- robustness


def tradeoff_md(trade) -> list[str]:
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


def hifi_md(hifi, split=(), closed=(), causes=()) -> list[str]:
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
    lumped_bw = [
        c["bandwidth_hz"] for c in closed if c["plant"] == "lumped" and c["name"] == "shipped gains"
    ]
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


def robustness_md(spread_rows, ranges, n_plants, preset_rows) -> list[str]:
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
            "Targets: the paper's figures on the lumped plant (max / steady "
            + ", ".join(
                f"{p['max_abs_error'] * 1e3:.2f} / {p['steady_error'] * 1e3:.2f}"
                for p in PAPER.values()
            )
            + " mm), twice them on the high-fidelity plant."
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


def markdown(settings, rows, findings, figures, elapsed, extra_lines=()) -> str:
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


# --------------------------------------------------------------------------- entry points
