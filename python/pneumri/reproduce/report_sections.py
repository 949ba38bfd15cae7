"""The report's markdown sections beyond the paper's table: the line physics, the
Fig. 4 verdict and the high-fidelity plant (:func:`hifi_md`), the robustness of the
presets (:func:`robustness_md`), the trade-off (:func:`tradeoff_md`) and the
commissioning acceptance (:func:`commissioning_md`, :func:`commissioning_json`; the opt-in
``--commissioning``)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from .._core import HIFI_DEFAULTS, DscGains
from ..scenarios import (
    OBSERVER_INIT,
    OBSERVER_START,
    TRACKING,
)
from .experiments import CONTROLLERS, HIFI_LABELS, PAPER, PLAIN_LADDER, gains_label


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


def _ms(v: float) -> str:
    return f"{v * 1e3:.1f} ms"


def line_md(phys: dict[str, Any]) -> list[str]:
    """The measured facts of the line (``experiments.line_physics``)."""
    pk = phys["peaks"]
    d, lad = pk["dissipative"], pk["plain ladder"]
    step = phys["small_step"]
    t10 = step["dissipative"]["t10"]
    adiabatic = abs(t10 - phys["delay_adiabatic"]) < abs(t10 - phys["delay_isothermal"])
    t10p = step["plain ladder"]["t10"]
    ladder_iso = abs(t10p - phys["delay_isothermal"]) < abs(t10p - phys["delay_adiabatic"])

    def peaks(rows):
        return ", ".join(
            f"{r['gain']:.1f} at {r['freq']:.2f} Hz"
            + ("" if r["zeta"] is None else f" (damping ratio {r['zeta']:.3f})")
            for r in rows
        )

    lines = [
        "### The line",
        "",
        (
            "The high-fidelity plant's line is the dissipative line (matched to the exact "
            "dissipative line model): "
            f"{HIFI_DEFAULTS['n_segments']:.0f} segments with gas inertance, "
            f"{HIFI_DEFAULTS['wall_modes']:.0f} modes of unsteady wall shear and wall heat "
            "exchange, and turbulent friction at high Reynolds numbers. The plain ladder "
            "(steady laminar friction, no wall heat exchange, no turbulence: "
            f"`{json.dumps(PLAIN_LADDER)}`) is what earlier versions used. Measured in this "
            f"run with the piston held at mid-stroke at {phys['p_mean'] / 1e5:g} bar and an "
            "adiabatic chamber (as the exact model closes the line), the first peaks of "
            f"|p_a/p_v| (damping ratios from the half-power band) are {peaks(d)} on the "
            f"dissipative line and {peaks(lad)} on the plain ladder."
        ),
        "",
        (
            f"A 0.02 bar port step at {phys['p_mean'] / 1e5:g} bar reaches 10 % of its change "
            f"at the cylinder after {_ms(t10)} and 50 % after {_ms(step['dissipative']['t50'])} "
            f"(plain ladder: {_ms(t10p)} and {_ms(step['plain ladder']['t50'])}); over "
            f"L_l = {phys['L_l']:g} m the adiabatic speed of sound sqrt(gamma R T_s) = "
            f"{phys['c_adiabatic']:.0f} m/s takes {_ms(phys['delay_adiabatic'])}, the "
            f"isothermal sqrt(R T_s) = {phys['c_isothermal']:.0f} m/s "
            f"{_ms(phys['delay_isothermal'])}: the front of the dissipative line arrives "
            + (
                "nearer the adiabatic travel time"
                if adiabatic
                else "nearer the isothermal travel time"
            )
            + ", that of the plain ladder nearer the "
            + ("isothermal" if ladder_iso else "adiabatic")
            + " one."
        ),
        "",
        (
            "With the valve fully open the line flow's peak Reynolds number is "
            + ", ".join(
                f"{r['re_max']:.1e} from rest at {r['p_rest'] / 1e5:g} bar"
                for r in phys["reynolds"]
            )
            + " (laminar below 2300). A 1 bar port step reaches 50 % at the cylinder after "
            + "; ".join(
                f"{_ms(r['t50_turbulent'])} with the turbulent friction and "
                f"{_ms(r['t50_laminar'])} without at {r['p_mean'] / 1e5:g} bar "
                f"({(r['t50_turbulent'] - r['t50_laminar']) * 1e3:+.1f} ms)"
                for r in phys["one_bar_step"]
            )
            + "."
        ),
        "",
    ]
    return lines


def _cell(v: Any, factor: float, digits: int) -> str:
    return "n/a" if v is None else f"{v * factor:.{digits}f}"


def fig4_verdict(rows: list[dict[str, Any]]) -> str:
    """Whether the paper's Fig. 4 verdict appears on the high-fidelity plant, from the
    table's max_abs_error: per reference the best comparison-controller run against the
    best DSC run over the presets, and the pairs with the same preset."""
    ok = [r for r in rows if "result" in r]
    per_ref = []
    for ref in TRACKING:
        best = {}
        for ctrl in CONTROLLERS:
            mine = [r for r in ok if r["reference"] == ref and r["controller"] == ctrl]
            if mine:
                best[ctrl] = min(mine, key=lambda r: r["result"].metrics["max_abs_error"])
        if len(best) == 2:
            per_ref.append((ref, best["dsc"], best["no-line-compensation"]))
    if not per_ref:
        return "No reference has a successful run of both controllers: no verdict."
    worse = [
        (ref, d, c)
        for ref, d, c in per_ref
        if c["result"].metrics["max_abs_error"] > d["result"].metrics["max_abs_error"]
    ]
    c_meets = [
        ref
        for ref, _, c in per_ref
        if c["result"].metrics["max_abs_error"] <= 2 * PAPER[ref]["max_abs_error"]
    ]
    d_meets = [
        ref
        for ref, d, _ in per_ref
        if d["result"].metrics["max_abs_error"] <= 2 * PAPER[ref]["max_abs_error"]
    ]
    pairs = worse_pairs = tied = 0
    for r in ok:
        if r["controller"] != "dsc":
            continue
        twin = [
            q
            for q in ok
            if q["controller"] != "dsc"
            and q["reference"] == r["reference"]
            and q["preset"] == r["preset"]
        ]
        if twin:
            pairs += 1
            a = twin[0]["result"].metrics["max_abs_error"]
            b = r["result"].metrics["max_abs_error"]
            worse_pairs += a > b
            tied += a == b
    detail = "; ".join(
        f"{ref}: comparison {c['result'].metrics['max_abs_error'] * 1e3:.2f} mm "
        f"({c['preset']}) vs DSC {d['result'].metrics['max_abs_error'] * 1e3:.2f} mm "
        f"({d['preset']})"
        for ref, d, c in per_ref
    )
    if len(worse) == len(per_ref) and not c_meets:
        head = (
            'The paper\'s Fig. 4 verdict ("poor for practical application" without line '
            "compensation) appears on this plant: on every reference the best comparison-"
            "controller run over the presets has a larger max_abs_error than the best DSC "
            "run and misses twice the paper's figure"
        )
    elif not worse:
        head = (
            "The paper's Fig. 4 verdict does not appear on this plant: on no reference is the "
            "best comparison-controller run over the presets worse than the best DSC run"
        )
    else:
        head = (
            "The paper's Fig. 4 verdict appears only in part on this plant: the best "
            f"comparison-controller run is worse than the best DSC run on {len(worse)} of "
            f"{len(per_ref)} references, and within twice the paper's max_abs_error on "
            f"{len(c_meets)}"
        )
    tail = (
        f" ({detail}). With the same preset the comparison controller has the larger error in "
        f"{worse_pairs} of {pairs} pairs"
        + (f", equal in {tied}" if tied else "")
        + ". The best DSC run is within twice the paper's "
        f"max_abs_error on {len(d_meets)} of {len(per_ref)} references"
        + ("." if d_meets else ", so the DSC is not good on this plant either.")
    )
    return head + tail


def hifi_md(
    rows, split=(), closed=(), causes=(), phys=None, line_resp=None, gains=None
) -> list[str]:
    """The high-fidelity section: the line's measured facts, both controllers with every
    preset, the plant variants, the observer split and the closed-loop response."""
    gains = gains or DscGains()
    opts = HIFI_DEFAULTS
    spool = opts["spool_tau"]
    lines = [
        "## High-fidelity plant (docs/model.md section 10)",
        "",
        (
            "The controllers, unchanged, on a plant they have never seen (default options "
            "`pneumri.HIFI_DEFAULTS`): the dissipative line (matched to the exact dissipative "
            f"line model), polytropic chamber (charging {opts['alpha_in']:g}, discharging "
            f"{opts['alpha_out']:g}, work {opts['alpha_work']:g}), "
            + (f"spool lag {1 / (2 * np.pi * spool):.0f} Hz, " if spool > 0 else "")
            + f"sensor noise {opts['x_noise'] * 1e6:g} um / {opts['p_noise']:g} Pa and "
            f"quantization {opts['x_quantum'] * 1e6:g} um; observer started at "
            f"{OBSERVER_INIT / 1e5:g} bar. Target: within twice the paper's figures."
        ),
        "",
    ]
    if phys:
        lines += line_md(phys)
    lines += [
        "### Both controllers with every gain preset",
        "",
        "| reference | controller | preset | max_abs_error (mm) | steady_error (mm) | 2x paper max / steady (mm) | valve_saturation (%) | command_variation (V/s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ref = r["reference"]
        target = (
            f"{2 * PAPER[ref]['max_abs_error'] * 1e3:.2f} / "
            f"{2 * PAPER[ref]['steady_error'] * 1e3:.2f}"
        )
        head = f"| {ref} | {r['controller']} | {r['preset']} |"
        if "result" not in r:
            lines.append(f"{head} failed: {r['error'].splitlines()[0]} | | {target} | | |")
            continue
        m = r["result"].metrics
        lines.append(
            f"{head} {_cell(m['max_abs_error'], 1e3, 2)} | {_cell(m['steady_error'], 1e3, 2)} | "
            f"{target} | {_cell(m['valve_saturation'], 100, 1)} | "
            f"{_cell(m.get('command_variation'), 1, 0)} |"
        )
    lines += ["", fig4_verdict(rows), ""]
    if causes:
        full = causes[0]
        lines += [
            (
                f"The run's gains ({gains_label(gains)}) on variants of the plant (worst "
                "figure over the three references / twice the paper's; the variants "
                f"without gas inertance also use the plain ladder's options):"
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
        best = min(causes, key=lambda c: c["x_2x_paper"])
        lines += [
            "",
            (
                f"On the full plant the worst figure is {full['x_2x_paper']:.2f} x the target "
                f"with the valve saturated on up to {full['saturation'] * 100:.0f} % of the "
                "steps; the variants range from "
                f"{min(c['x_2x_paper'] for c in causes):.2f} to "
                f"{max(c['x_2x_paper'] for c in causes):.2f}, the smallest on "
                f'"{best["variant"]}".'
            ),
            "",
        ]
    if phys and closed:
        lumped = [c for c in closed if c["plant"] == "lumped" and c["name"] == "shipped gains"]
        bw = lumped[0]["bandwidth_hz"] if lumped else None
        f1 = phys["peaks"]["dissipative"][0]["freq"] if phys["peaks"]["dissipative"] else None
        text = (
            f"The run's loop gains as frequencies: k1 {gains.k1 / (2 * np.pi):.1f} Hz, k3 "
            f"{gains.k3 / (2 * np.pi):.1f} Hz, k4 {gains.k4 / (2 * np.pi):.1f} Hz"
        )
        if f1 is not None:
            text += f", beside the line's first resonance at {f1:.2f} Hz"
        if bw is not None:
            text += f"; the measured closed-loop bandwidth on the lumped plant is {bw:.2f} Hz"
            if line_resp is not None:
                fr = np.asarray(line_resp["freqs"])
                ph = np.degrees(np.unwrap(line_resp["high-fidelity"]["phase"]))
                text += (
                    ", where the line's phase (default operating point, "
                    f"`fig_line_response.png`) is {np.interp(bw, fr, ph):.0f} degrees"
                )
                if f1 is not None:
                    text += f" (at the resonance {np.interp(f1, fr, ph):.0f} degrees)"
        lines += [text + ".", ""]
    tp = DscGains.preset("two-plant")
    lines += [
        (
            f"The `two-plant` preset (k2 = {tp.k2:g} 1/s against {gains.k2:g} 1/s, a "
            f"{tp.ref_lead * 1e3:.0f} ms reference preview `ref_lead`, the observer fed by "
            f"the measured p_v through `obs_injection` = {tp.obs_injection:g} 1/s) was tuned "
            "on both plants; the trade-off section says how far from its targets it is on "
            "each."
        ),
        "",
    ]
    if split:
        lines += [
            (
                "Observer error on the high-fidelity plant, RMS of |p_a - p^_a| for t >= "
                f"{OBSERVER_START:g} s (kPa), split by the valve's direction (the paper's "
                "Fig. 8 finds charging errors larger):"
            ),
            "",
            "| reference | run | charging (A_u > 0) | discharging (A_u < 0) |",
            "|---|---|---|---|",
        ]
        for r in split:
            ch, dis = (
                "n/a" if r[k] is None else f"{r[k] / 1e3:.1f}" for k in ("charging", "discharging")
            )
            lines.append(
                f"| {r['reference']} | {HIFI_LABELS[r.get('run', 'dsc')]} | {ch} | {dis} |"
            )
        both = [r for r in split if r["charging"] is not None and r["discharging"] is not None]
        larger = [r for r in both if r["charging"] > r["discharging"]]
        lines += [
            "",
            (
                f"Charging has the larger error in {len(larger)} of {len(both)} rows"
                + (
                    ", as the paper found."
                    if both and len(larger) == len(both)
                    else (
                        ": the paper's asymmetry does not appear."
                        if not larger
                        else ": the paper's asymmetry appears only in part."
                    )
                )
            ),
            "",
        ]
    if line_resp is not None:
        fr = np.asarray(line_resp["freqs"])
        g = np.asarray(line_resp["high-fidelity"]["gain"])
        gl = np.asarray(line_resp["lumped (paper's model)"]["gain"])
        i = int(np.argmax(g))
        lines += [
            (
                "`fig_line_response.png` (default operating point, sampled at "
                f"{len(fr)} frequencies): the dissipative line's |p_a/p_v| is largest, "
                f"{g[i]:.2f}, at {fr[i]:.2f} Hz; the lumped model's stays between "
                f"{gl.min():.2f} and {gl.max():.2f}."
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
        "| preset | plant | reference | max_abs_error (mm) | steady_error (mm) | valve_saturation (%) | command_variation (V/s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in preset_rows:
        head = f"| {r['preset']} | {r.get('plant', 'lumped')} | {r['reference']} |"
        if "error" in r:
            lines.append(f"{head} failed: {r['error'].splitlines()[0]} | | | |")
            continue
        lines.append(
            f"{head} {_cell(r['max_abs_error'], 1e3, 3)} | {_cell(r['steady_error'], 1e3, 3)} | "
            f"{_cell(r['valve_saturation'], 100, 1)} | "
            f"{_cell(r.get('command_variation'), 1, 0)} |"
        )
    lines.append("")
    pt1 = [
        r
        for r in preset_rows
        if r["preset"] == "paper-table1"
        and r.get("plant", "lumped") == "lumped"
        and "error" not in r
    ]
    if pt1:
        worst = max(r["max_abs_error"] / PAPER[r["reference"]]["max_abs_error"] for r in pt1)
        lines.append(
            "`paper-table1` is Table 1 as printed (filter constants read as seconds, erratum "
            f"E7): on the lumped plant its worst max_abs_error is {worst:.1f} x the paper's."
        )
    lines += [
        "",
        (
            "`tuned-paper-law` is the paper's law (Coulomb regressor on the estimated "
            "velocity, no preview) tuned by `pneumri.tune` on the same cases as the defaults; "
            "the defaults add the desired-compensation extension (`friction_ref`, "
            "`friction_lead`). `two-plant` was tuned on the lumped and the high-fidelity "
            "plant together (and the corner plants); the rows above say how each preset "
            "does on each plant."
        ),
        "",
    ]
    return lines


def commissioning_json(df) -> list[dict[str, Any]]:
    """The rows of :func:`pneumri.commissioning.acceptance` for report.json (NaN as null)."""
    rows = df.to_dict("records")
    return [
        {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in r.items()}
        for r in rows
    ]


def commissioning_md(df) -> list[str]:
    """The report's section of the commissioning acceptance (``--commissioning``)."""
    from ..commissioning import (
        ACCEPTANCE_FACTOR,
        MAX_SATURATION,
        MAX_VARIATION,
        acceptance_markdown,
    )

    text = (
        "Each rig (the truth) is a `pneumri.Plant` of the plant named, commissioned with "
        "`pneumri.commission` from `PlantParams()` with its line length given, then tracks "
        "each reference with the default controller and the commissioned model and gains "
        "(`pneumri.commissioning.acceptance`, docs/commissioning.md). Columns: the "
        "identification's errors (b, F_f, A_max in %, the constant force p_b A_b + d_f in N), "
        "then max / steady error in mm per reference (`x`: the run fails). A run passes "
        f"within {ACCEPTANCE_FACTOR:g}x the paper's figures (the benchmark's lumped targets "
        f"for held-out references), valve saturation <= {100 * MAX_SATURATION:g} % and "
        f"command variation <= {MAX_VARIATION:g} V/s."
    )
    return ["", "## Commissioning acceptance", "", text, *acceptance_markdown(df)]
