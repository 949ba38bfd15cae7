"""The line-preview controller in the reproduction: every controller on both plants (table
and figure: error and valve command), and the line-preview controller with a model of the
plant that is not the truth.

The line-preview controller (``controller="line-preview"``) is an extension, not the paper's
law: feedforward previewed through the line, the valve as a source matched to the line's
impedance on the measured ``p_v``, position PID and a friction estimator in the line's
delayed frame (docs/controllers.md). Its estimates start from the controller's model
(``PlantParams.b``, ``F_f``), so the mismatch table below is where a wrong friction model
shows.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .. import tune
from .._api import simulate_many
from .._core import DscGains, LinePreviewGains, PlantParams
from ..scenarios import (
    COMMAND_VARIATION_LIMIT,
    HIFI_TARGET_FACTOR,
    MISMATCH_TARGET_FACTOR,
    PAPER_TARGETS,
    SATURATION_LIMIT,
    TRACKING,
)
from .experiments import PAPER_LAW_NOMINAL, durations

PLANTS = ("lumped", "high-fidelity")

#: The compared controllers: label -> (controller, gains).
COMPARED: dict[str, tuple[str, DscGains | LinePreviewGains]] = {
    "line-preview": ("line-preview", LinePreviewGains()),
    "DSC (default preset)": ("dsc", DscGains()),
    "DSC (two-plant preset)": ("dsc", DscGains.preset("two-plant")),
    "DSC, paper's law (nominal gains)": ("dsc", DscGains(**PAPER_LAW_NOMINAL)),
    "no line compensation": ("no-line-compensation", DscGains()),
}

#: The allowance on the paper's figures per plant (the targets of docs/scenarios.md).
FACTOR = {"lumped": 1.0, "high-fidelity": HIFI_TARGET_FACTOR}


def _model_cases() -> list[tuple[str, dict[str, float], dict[str, float]]]:
    """(label, true-plant fields, controller-model fields): the line, valve, volume and
    temperature errors of the controller's model, then the tuner's friction/load corners
    (true plant at the corner, the controller's model at the defaults)."""
    nom = PlantParams()
    cases = [
        ("line length -10 %", {}, {"L_l": nom.L_l * 0.9}),
        ("line length +10 %", {}, {"L_l": nom.L_l * 1.1}),
        ("valve area -20 %", {}, {"A_max": nom.A_max * 0.8}),
        ("valve area +20 %", {}, {"A_max": nom.A_max * 1.2}),
        ("dead volume 2x", {}, {"V_a0": nom.V_a0 * 2.0}),
        ("gas temperature 293 K (true 300 K)", {}, {"T_s": 293.0}),
    ]
    for i, c in enumerate(tune.DEFAULT_CORNERS):
        label = f"corner {i}: " + ", ".join(f"{k} = {v:g}" for k, v in c.items())
        cases.append((label, dict(c), {k: getattr(nom, k) for k in c}))
    return cases


def _ratio(m: dict[str, Any], ref: str, factor: float) -> float:
    """The larger of max and steady error over their targets (the steady error is None in
    a run shorter than its window: then the max error alone)."""
    t = PAPER_TARGETS[ref]
    r = m["max_abs_error"] / (factor * t["max_abs_error"])
    if m["steady_error"] is not None:
        r = max(r, m["steady_error"] / (factor * t["steady_error"]))
    return r


def _row(m: dict[str, Any], ref: str, factor: float) -> dict[str, Any]:
    cv, ratio = m["command_variation"], _ratio(m, ref, factor)
    return {
        "max_abs_error": m["max_abs_error"],
        "steady_error": m["steady_error"],
        "valve_saturation": m["valve_saturation"],
        "command_variation": cv,
        "ratio": ratio,
        "meets": bool(
            ratio <= 1.0
            and m["valve_saturation"] <= SATURATION_LIMIT
            and (cv is None or cv <= COMMAND_VARIATION_LIMIT)
        ),
    }


def comparison(duration_scale: float = 1.0) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Every compared controller on both plants and the three tracking references (noise on
    the high-fidelity plant, observer at its default start). Returns the rows and the sine
    runs ``{(plant, label): result}`` for the figure."""
    d = durations(duration_scale)
    keys, runs = [], []
    for plant in PLANTS:
        for label, (ctrl, gains) in COMPARED.items():
            for ref in TRACKING:
                keys.append((plant, label, ref))
                runs.append(
                    {
                        "reference": ref,
                        "controller": ctrl,
                        "gains": gains,
                        "plant": plant,
                        "duration": d[ref],
                        "record": ref == "sine",
                    }
                )
    rows, sine = [], {}
    for (plant, label, ref), res in zip(keys, simulate_many(runs, errors="return")):
        row: dict[str, Any] = {"plant": plant, "controller": label, "reference": ref}
        if isinstance(res, Exception):
            row["error"] = str(res)
        else:
            row.update(_row(res.metrics, ref, FACTOR[plant]))
            if ref == "sine":
                sine[(plant, label)] = res
        rows.append(row)
    return rows, sine


def mismatch(duration_scale: float = 1.0) -> list[dict[str, Any]]:
    """The line-preview controller with a model of the plant that is not the truth, on both
    plants and the three tracking references, against twice the paper's figures."""
    d = durations(duration_scale)
    keys, runs = [], []
    for label, truth, model in _model_cases():
        for plant in PLANTS:
            for ref in TRACKING:
                keys.append((label, plant, ref))
                runs.append(
                    {
                        "reference": ref,
                        "controller": "line-preview",
                        "plant": plant,
                        "params": PlantParams(**truth),
                        "model": model,
                        "duration": d[ref],
                        "record": False,
                    }
                )
    rows = []
    for (label, plant, ref), res in zip(keys, simulate_many(runs, errors="return")):
        row: dict[str, Any] = {"case": label, "plant": plant, "reference": ref}
        if isinstance(res, Exception):
            row["error"] = str(res)
        else:
            row.update(_row(res.metrics, ref, MISMATCH_TARGET_FACTOR))
        rows.append(row)
    return rows


def _cell(r: dict[str, Any]) -> str:
    if "error" in r:
        return "failed"
    mark = "✓" if r["meets"] else "✗"
    steady = "n/a" if r["steady_error"] is None else f"{r['steady_error'] * 1e3:.2f}"
    cv = "n/a" if r["command_variation"] is None else f"{r['command_variation']:.0f}"
    return (
        f"{r['max_abs_error'] * 1e3:.2f} / {steady} mm, "
        f"{r['valve_saturation'] * 100:.0f} %, {cv} V/s {mark}"
    )


def markdown(comp: list[dict[str, Any]], mism: list[dict[str, Any]]) -> list[str]:
    """The report's section on the line-preview controller."""
    lines = [
        "## The line-preview controller (extension) beside the others, on both plants",
        "",
        (
            '`controller="line-preview"` is not the paper\'s law: feedforward previewed '
            "through the line, the valve as a source matched to the line's impedance on the "
            "measured p_v, position PID, friction estimator in the line's delayed frame "
            "(docs/controllers.md). Each cell: max / steady error, valve saturation, "
            "command variation; ✓ when all four meet the target: the paper's figures on the "
            f"lumped plant, {HIFI_TARGET_FACTOR:g}x them on the high-fidelity plant (sensor "
            f"noise on), saturation <= {SATURATION_LIMIT * 100:.0f} %, command variation <= "
            f"{COMMAND_VARIATION_LIMIT:g} V/s. Default true plant; the line-preview "
            "controller's model is the truth here (its friction estimates start from the "
            "model's b and F_f), the DSC starts from the paper's a-priori 9 N s/m and 6 N."
        ),
        "",
    ]
    for plant in PLANTS:
        lines += [
            f"**{plant} plant**",
            "",
            "| controller | " + " | ".join(TRACKING) + " |",
            "|---|" + "---|" * len(TRACKING),
        ]
        for label in COMPARED:
            cells = [
                _cell(r)
                for ref in TRACKING
                for r in comp
                if r["plant"] == plant and r["controller"] == label and r["reference"] == ref
            ]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    met = {
        label: sum(1 for r in comp if r["controller"] == label and r.get("meets"))
        for label in COMPARED
    }
    n = len(PLANTS) * len(TRACKING)
    lines += [
        "Targets met (of "
        + f"{n} plant x reference pairs): "
        + ", ".join(f"{label} {k}" for label, k in met.items())
        + ".",
        "",
        (
            "**The line-preview controller with a controller model that is not the truth** "
            f"(target: {MISMATCH_TARGET_FACTOR:g}x the paper's figures on both plants; worst "
            "ratio to that target over the three references, and the worst cell):"
        ),
        "",
        (
            "| case | lumped: worst ratio | lumped: worst run | high-fidelity: worst ratio | "
            "high-fidelity: worst run |"
        ),
        "|---|---|---|---|---|",
    ]
    cases = list(dict.fromkeys(r["case"] for r in mism))
    for case in cases:
        cells = []
        for plant in PLANTS:
            rs = [r for r in mism if r["case"] == case and r["plant"] == plant]
            bad = [r for r in rs if "error" in r]
            if bad:
                cells += ["failed", bad[0]["reference"]]
                continue
            worst = max(rs, key=lambda r: r["ratio"])
            cells += [
                f"{worst['ratio']:.2f}" + (" ✓" if all(r["meets"] for r in rs) else " ✗"),
                f"{worst['reference']}: {_cell(worst)}",
            ]
        lines.append(f"| {case} | " + " | ".join(cells) + " |")
    ok = [c for c in cases if all(r.get("meets") for r in mism if r["case"] == c)]

    def worst(names: list[str]) -> float:
        rs = [r for r in mism if r["case"] in names and "error" not in r]
        return max((r["ratio"] for r in rs), default=float("nan"))

    nominal = max(
        _ratio(r, r["reference"], MISMATCH_TARGET_FACTOR)
        for r in comp
        if r["controller"] == "line-preview" and "error" not in r
    )
    model_cases = [c for c in cases if not c.startswith("corner")]
    corners = [c for c in cases if c.startswith("corner")]
    m = PlantParams().m
    lines += [
        "",
        (
            f"Within the target: {len(ok)} of {len(cases)} cases. With the true model the worst "
            f"ratio to {MISMATCH_TARGET_FACTOR:g}x the paper is {nominal:.2f}; the model's line, "
            f"valve, volume and temperature errors give at most {worst(model_cases):.2f}; the "
            f"friction and load corners up to {worst(corners):.2f} "
            f"({sum(1 for c in corners if c not in ok)} of {len(corners)} outside). The "
            "controller starts from the model's b and F_f, and through the line's delay a "
            f"friction error at the first motion moves the piston before any estimate can see it "
            f"(1 N too much on a plant with little damping accelerates the {m:g} kg piston at "
            f"{1.0 / m:.1f} m/s^2 for the tens of milliseconds the line takes to answer). "
            "Identifying b and F_f from a log (`pneumri.identify`) gives the controller its model."
        ),
        "",
    ]
    return lines


def figure(plt, sine: dict[Any, Any], path: Path) -> None:
    """Tracking error and valve command of every compared controller on the sine, both
    plants."""
    fig, axes = plt.subplots(2, 2, figsize=(17, 8), constrained_layout=True)
    colors = dict(zip(COMPARED, ["tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange"]))
    # The line-preview controller last, on top; the others thinner and translucent.
    order = [label for label in COMPARED if label != "line-preview"] + ["line-preview"]
    # The command panels: a fifth of a period from 60 % of the run (6.0-6.4 s of the 10 s
    # run), where a chattering command reads as one (over a whole period five commands that
    # switch every few steps fill the panel).
    t_end = max((float(r.t[-1]) for r in sine.values() if r is not None), default=10.0)
    window = (round(0.6 * t_end, 1), round(0.6 * t_end, 1) + 0.4)
    for col, plant in enumerate(PLANTS):
        ae, au = axes[0][col], axes[1][col]
        for label in order:
            res = sine.get((plant, label))
            if res is None:
                continue
            m = res.metrics
            mine = label == "line-preview"
            style = {
                "color": colors[label],
                "lw": 1.3 if mine else 0.6,
                "alpha": 1 if mine else 0.6,
            }
            ae.plot(
                res.t,
                np.asarray(res.x - res.x_d) * 1e3,
                label=f"{label}: max {m['max_abs_error'] * 1e3:.1f} mm",
                **style,
            )
            cv = m["command_variation"]
            au.plot(res.t, res.u, label=label + ("" if cv is None else f": {cv:.0f} V/s"), **style)
        ae.set_ylim(-8, 8)
        ae.set_ylabel("error x - x_d (mm; clipped at 8)")
        ae.set_title(f"{plant} plant, 0.5 Hz sine: tracking error", fontsize=9)
        au.set_xlim(*window)
        au.set_ylabel("valve command u (V)")
        au.set_title(
            f"{plant} plant: valve command, {window[0]:g}-{window[1]:g} s "
            "(command_variation over t >= 5 s in the legend)",
            fontsize=9,
        )
        au.set_xlabel("time (s)")
        # The legends beside the panels, off the data.
        ae.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        au.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(
        "Line-preview controller (extension) beside the DSC presets and the comparison "
        "controller; default true plant, high-fidelity plant with sensor noise",
        fontsize=10,
    )
    from .figures import _save

    _save(plt, fig, path)
