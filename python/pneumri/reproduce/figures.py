"""The reproduction's figures (matplotlib, Agg backend): the analogues of the paper's
Fig. 4-9, the controller comparison, robustness, the high-fidelity plant, the line and
closed-loop response, and the trade-off between the plants."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._core import DscGains, PlantParams
from ..scenarios import DISTURBANCE_STEP, DT, OBSERVER_INIT, OBSERVER_START, STEADY_START, TRACKING
from ..scenarios import TITLES as SCENARIO_TITLES
from . import line_preview
from .experiments import (
    CONTROLLER_LABELS,
    CONTROLLERS,
    HIFI_LABELS,
    PAPER,
    gains_label,
    preset_name,
    sensor_offset,
)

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
    "fig_command.png",
    "fig_line_preview.png",
)

#: Plot title of each reference (the core's scenario table).
TITLES = SCENARIO_TITLES

COLORS = {
    "ref": "0.2",
    "dsc": "tab:blue",
    "no-line-compensation": "tab:orange",
    "dsc, two-plant preset": "tab:green",
}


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


def _fit_titles(fig) -> None:
    """Wraps the figure's title and each panel's to the width they have (a title wider
    than its figure is clipped at both edges): about ``0.55 x`` the font size per
    character."""
    import textwrap

    width_in = fig.get_figwidth()
    titles = [(fig._suptitle, width_in)] + [
        (ax.title, ax.get_position().width * width_in) for ax in fig.axes
    ]
    for text, inches in titles:
        if text is None or not text.get_text():
            continue
        chars = max(20, int(inches * 72 / (0.55 * text.get_fontsize())))
        if len(text.get_text()) > chars:
            text.set_text(textwrap.fill(text.get_text(), chars))


def _save(plt, fig, path: Path) -> None:
    _fit_titles(fig)
    fig.savefig(path)
    plt.close(fig)


def _headroom(ax, frac: float = 0.3) -> None:
    """Extends the y axis upwards so that a legend in the upper corner hides no data."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + frac * (hi - lo))


def _mm(a: np.ndarray) -> np.ndarray:
    return np.asarray(a) * 1e3


def _fig4(plt, runs, path: Path, g: str = "") -> None:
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
    comp = max(
        float(
            np.max(np.abs(runs[r]["no-line-compensation"].x - runs[r]["no-line-compensation"].x_d))
        )
        for r in refs
    )
    dsc = max(float(np.max(np.abs(runs[r]["dsc"].x - runs[r]["dsc"].x_d))) for r in refs)
    caveat = (
        f"On this plant it does BETTER than the DSC (max {comp * 1e3:.2f} vs {dsc * 1e3:.2f} mm):\n"
        "the lumped line has no waves; the paper's 'poor' verdict shows on the high-fidelity plant"
        if comp < dsc
        else f"max {comp * 1e3:.2f} mm against the DSC's {dsc * 1e3:.2f} mm"
    )
    fig.suptitle(
        "Fig. 4 - lumped plant, controller without line compensation (line as dead volume, "
        f"$p_a$ measured)\n{g}. {caveat}",
        fontsize=9,
    )
    _save(plt, fig, path)


def _fig5(plt, runs, path: Path, g: str = "") -> None:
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
    fig.suptitle(f"Fig. 5 - tracking response, lumped plant, DSC, {g}")
    _save(plt, fig, path)


def _paper_lines(ax, ref: str, t_end: float) -> None:
    paper = PAPER[ref]
    m, s = paper["max_abs_error"] * 1e3, paper["steady_error"] * 1e3
    ax.hlines([m, -m], 0.0, t_end, colors="tab:red", linestyles="--", lw=1.0)
    ax.plot([], [], color="tab:red", ls="--", lw=1.0, label=f"paper max |e| = ±{m:.2f} mm")
    if t_end > STEADY_START:
        ax.hlines([s, -s], STEADY_START, t_end, colors="tab:green", linestyles="--", lw=1.0)
        label = f"paper steady (t≥{STEADY_START:g} s) = ±{s:.2f} mm"
        ax.plot([], [], color="tab:green", ls="--", lw=1.0, label=label)


def _fig6(plt, runs, path: Path, g: str = "") -> None:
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
    fig.suptitle(f"Fig. 6 - tracking error vs the paper's figures, lumped plant, DSC, {g}")
    _save(plt, fig, path)


def _fig7(plt, runs, path: Path, params: PlantParams, g: str = "") -> None:
    r = runs["sine"]["dsc"]
    panels = (
        ("b_hat", r"$\hat b$", params.b, "viscous friction b (N s/m)"),
        ("F_f_hat", r"$\hat F_f$", params.F_f, "Coulomb friction $F_f$ (N)"),
        ("d_f_hat", r"$\hat d_f$", params.d_f, "disturbance $d_f$ (N)"),
    )
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
    for ax, (sig, sym, true, ylabel) in zip(axes, panels):
        ax.plot(r.t, getattr(r, sig), color=COLORS["dsc"], lw=1.0, label=f"estimate {sym}")
        ax.axhline(true, color="tab:red", ls="--", lw=1.0, label=f"true value = {true:g}")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{sym}: final {getattr(r, sig)[-1]:.2f}, true {true:g}")
        ax.legend(loc="best")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Fig. 7 - estimates on the 0.5 Hz sine, lumped plant, DSC, {g}")
    _save(plt, fig, path)


def _fig8(plt, runs, path: Path, g: str = "") -> None:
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
            f"{err[min(len(err) - 1, round(OBSERVER_START / DT))] / 1e3:.0f} kPa at "
            f"{OBSERVER_START:g} s, "
            f"{err[-1] / 1e3:.0f} kPa at {r.t[-1]:.0f} s"
        )
        ax.set_ylabel("pressure (bar abs)")
        _headroom(ax, 0.3)
        ax.legend(loc="upper right", ncol=2)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(
        f"Fig. 8 - observed vs actual chamber pressure, lumped plant, DSC, {g} (observer "
        f"started at {OBSERVER_INIT / 1e5:.1f} bar)"
    )
    _save(plt, fig, path)


def _fig9(plt, runs, path: Path, g: str = "") -> None:
    r = runs["disturbance"]["dsc"]
    start, end, offset = DISTURBANCE_STEP
    e_true = _mm(r.x - r.x_d)
    e_seen = e_true + _mm(sensor_offset(r.t))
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
    ax.set_title(
        f"Fig. 9 - lumped plant, DSC, {g}: 0.5 Hz sine with a +{offset * 1e3:.0f} mm step "
        "on the position sensor output",
        fontsize=9,
    )
    _save(plt, fig, path)


def _fig_comparison(plt, runs, path: Path, g: str = "") -> None:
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
    fig.suptitle(
        f"Tracking error, lumped plant: DSC vs the controller without line compensation, {g}"
    )
    _save(plt, fig, path)


# --------------------------------------------------------------------------- report


def _fig_tradeoff(plt, trade, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    b = trade["blend"]
    ax.plot(
        [r["lumped_x_target"] for r in b],
        [r["hifi_x_target"] for r in b],
        "-o",
        label="the DSC's default gains (w=0) -> two-plant preset (w=1)",
    )
    for r in b:
        ax.annotate(
            r["variant"].split("=")[1],
            (r["lumped_x_target"], r["hifi_x_target"]),
            fontsize=7,
            xytext=(3, 3),
            textcoords="offset points",
        )
    for r in trade["ablation"][1:]:
        ax.plot(r["lumped_x_target"], r["hifi_x_target"], "s", ms=5, label=r["variant"])
    ax.axvline(1.0, color="r", ls="--", lw=1)
    ax.axhline(1.0, color="r", ls="--", lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        fmt = ScalarFormatter()
        fmt.set_scientific(False)
        axis.set_major_formatter(fmt)
        axis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("lumped plant: worst figure / paper's (target <= 1)")
    ax.set_ylabel("high-fidelity plant: worst figure / (2 x paper's) (target <= 1)")
    ax.set_title(
        "Trade-off between the lumped and the high-fidelity plant, DSC (three references)",
        fontsize=10,
    )
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    _save(plt, fig, path)


def _fig_hifi(plt, hifi, path: Path, g: str = "") -> None:
    fig, axes = plt.subplots(
        len(TRACKING), 1, figsize=(10, 8), sharex=True, constrained_layout=True
    )
    for ax, ref in zip(axes, TRACKING):
        for r, ctrl, res in hifi:
            if r == ref:
                ax.plot(
                    res.t, _mm(res.x - res.x_d), lw=0.9, color=COLORS[ctrl], label=HIFI_LABELS[ctrl]
                )
        lim = 2 * PAPER[ref]["max_abs_error"] * 1e3
        ax.axhline(lim, color="r", ls="--", lw=1, label="2x paper max")
        ax.axhline(-lim, color="r", ls="--", lw=1)
        ax.set_ylabel("error x - x_d (mm)")
        ax.set_title(
            f"{TITLES[ref]}, high-fidelity plant (dissipative line, polytropic, spool lag, "
            "sensor noise)",
            fontsize=9,
        )
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(
        f"Both controllers with {g}; DSC with {gains_label(DscGains.preset('two-plant'))}",
        fontsize=9,
    )
    _save(plt, fig, path)


def _fig_line_response(plt, resp, gains: DscGains, path: Path, closed=()) -> None:
    f = np.array(resp["freqs"])
    fig, (ax, axc, axp) = plt.subplots(
        3,
        1,
        figsize=(11, 9),
        sharex=True,
        gridspec_kw={"height_ratios": [3, 2, 2]},
        constrained_layout=True,
    )
    for name, style in (
        ("high-fidelity", "-o"),
        ("high-fidelity, plain ladder (steady laminar friction)", "-s"),
        ("lumped (paper's model)", "--"),
    ):
        label = "high-fidelity, the dissipative line" if name == "high-fidelity" else name
        ax.plot(f, resp[name]["gain"], style, ms=3, label=label)
        axp.plot(f, np.degrees(resp[name]["phase"]), style, ms=3, label=label)
    loops = (
        ("k1", "k1 (position loop)", "0.4", 0.9),
        ("k3", "k3 (chamber pressure)", "tab:red", 0.75),
        ("k4", "k4 (line pressure)", "tab:purple", 0.6),
    )
    for k, label, color, _ in loops:
        # The DSC's loop gains as frequencies, named in the legend (not over the curves).
        fk = getattr(gains, k) / (2 * np.pi)
        ax.axvline(fk, color=color, ls=":", lw=1.2, label=f"DSC gain {label}: {fk:.1f} Hz")
        axp.axvline(fk, color=color, ls=":", lw=1.2)
    for cl, style in zip(closed, ("-^", "-v", "-d", "-x")):
        label = f"closed loop |x/x_d|, {cl['name']} ({cl['plant']})"
        if cl["bandwidth_hz"]:
            label += f", -3 dB at {cl['bandwidth_hz']:.2f} Hz"
        axc.plot(cl["freqs"], cl["gain"], style, ms=3, lw=0.9, label=label)
    p = PlantParams()
    c = np.sqrt(1.4 * p.R * p.T_s)
    ax.axvline(c / (4 * p.L_l), color="k", lw=0.8, alpha=0.5)
    ax.set_xscale("log")
    ax.set_ylabel("line |p_a / p_v|")
    ax.set_title(
        "Line response |p_a/p_v| (small valve excitation at mid-stroke) and the DSC loop gains "
        f"({gains_label(gains)})",
        fontsize=10,
    )
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(True, which="both", alpha=0.3)
    axc.set_ylabel("closed loop |x / x_d|")
    axc.set_title("Closed-loop response |x / x_d| of the DSC (measured, small sine)", fontsize=10)
    axc.grid(True, which="both", alpha=0.3)
    if closed:
        axc.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axp.set_ylabel("phase of p_a vs p_v (deg)")
    axp.set_title("Line response: phase of p_a against p_v", fontsize=10)
    axp.set_xlabel("frequency (Hz); black line: sqrt(1.4 R T_s) / (4 L_l)")
    axp.grid(True, which="both", alpha=0.3)
    _plain_log_ticks(axp, np.concatenate([f] + [np.asarray(cl["freqs"]) for cl in closed]))
    _save(plt, fig, path)


def _plain_log_ticks(ax, values) -> None:
    """Decimal tick labels (0.5, 1, 2, 5, 10, ...) on a log axis, within ``values``' range."""
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    lo, hi = float(np.min(values)), float(np.max(values))
    ticks = [t for t in (0.1, 0.2, 0.3, 0.5, 1, 2, 3, 5, 10, 20, 30, 50, 100) if lo <= t <= hi]
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    fmt = ScalarFormatter()
    fmt.set_scientific(False)
    ax.xaxis.set_major_formatter(fmt)
    ax.xaxis.set_minor_formatter(NullFormatter())


def _fig_robustness(plt, rows, path: Path, g: str = "") -> None:
    refs = list(dict.fromkeys(r["reference"] for r in rows))
    fig, ax = plt.subplots(figsize=(10, 4.8), constrained_layout=True)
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
        f"Robustness: lumped plant, DSC, {g}, on random plants (b, F_f, d_f, p_b)", fontsize=9
    )
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], marker="o", ls="", color="tab:blue", label="tuned-on reference"),
        Line2D([], [], marker="o", ls="", color="tab:green", label="held-out reference"),
        Line2D([], [], color="k", lw=1.5, label="median"),
        Line2D([], [], color="r", ls="--", lw=1, label="paper's figure"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(True, which="both", alpha=0.3)
    _save(plt, fig, path)


def _fig_command(plt, runs, hifi_rows, gains: DscGains, path: Path) -> None:
    """The valve command beside the tracking error on the sine: both plants, both
    controllers with the run's gains."""
    name = preset_name(gains)
    panels = []
    for ctrl in CONTROLLERS:
        panels.append(("lumped", ctrl, runs["sine"][ctrl]))
    for ctrl in CONTROLLERS:
        hit = [
            r
            for r in hifi_rows
            if r["reference"] == "sine" and r["controller"] == ctrl and r["preset"] == name
        ]
        panels.append(("high-fidelity", ctrl, hit[0].get("result") if hit else None))
    fig, axes = plt.subplots(len(panels), 2, figsize=(15, 10), sharex=True, constrained_layout=True)
    for (plant, ctrl, res), (au, ae) in zip(panels, axes):
        what = f"{plant} plant, {CONTROLLER_LABELS[ctrl]}, preset {name}"
        if res is None:
            for a in (au, ae):
                a.text(0.5, 0.5, "run failed", ha="center", transform=a.transAxes)
            au.set_title(what, fontsize=9)
            continue
        m = res.metrics
        cv = m.get("command_variation")
        au.plot(res.t, res.u, color=COLORS[ctrl], lw=0.6)
        au.set_ylabel("valve command u (V)")
        au.set_title(
            f"{what}: u"
            + ("" if cv is None else f", command_variation {cv:.0f} V/s")
            + f", saturated {m['valve_saturation'] * 100:.0f} %",
            fontsize=8,
        )
        ae.plot(res.t, _mm(res.x - res.x_d), color=COLORS[ctrl], lw=0.8)
        ae.set_ylabel("error $x - x_d$ (mm)")
        ae.set_title(f"{what}: error, max {m['max_abs_error'] * 1e3:.2f} mm", fontsize=9)
    for a in axes[-1]:
        a.set_xlabel("time (s)")
    fig.suptitle(
        f"Valve command and tracking error, 0.5 Hz sine ({gains_label(gains)})", fontsize=10
    )
    _save(plt, fig, path)


#: The figures a second process draws while this one draws the rest (about half the drawing
#: time each, measured: fig_command 1.1 s, fig8 0.7 s, fig_hifi 0.5 s, ... of about 7 s).
WORKER_FIGURES = (
    "fig_command.png",
    "fig8_pressure.png",
    "fig_hifi.png",
    "fig_comparison_errors.png",
    "fig_tradeoff.png",
    "fig5_tracking.png",
    "fig9_disturbance.png",
)


def write(names, out_dir: str, args: tuple, kwargs: dict) -> dict[str, str]:
    """Writes the figures ``names`` to ``out_dir`` from ``writers(*args, **kwargs)`` and
    returns ``{name: path}``: what the reproduction's second process runs (a module-level
    function, so that a spawned process can import it)."""
    ws = writers(*args, **kwargs)
    paths = {}
    for name in names:
        path = Path(out_dir) / name
        ws[name](path)
        paths[name] = str(path)
    return paths


def warm_up() -> None:
    """Imports matplotlib in a second process before its figures are due."""
    _plt()


def writers(
    runs,
    params: PlantParams,
    rob_rows,
    hifi,
    line_resp,
    gains,
    closed,
    trade,
    hifi_rows=(),
    line_preview_runs=None,
) -> dict:
    """Figure name -> a function writing that figure to a path, for every name of
    ``FIGURES``, from the results of the reproduction's runs."""
    plt = _plt()
    g = gains_label(gains)
    return {
        "fig4_no_line_compensation.png": lambda p: _fig4(plt, runs, p, g),
        "fig5_tracking.png": lambda p: _fig5(plt, runs, p, g),
        "fig6_errors.png": lambda p: _fig6(plt, runs, p, g),
        "fig7_estimates.png": lambda p: _fig7(plt, runs, p, params, g),
        "fig8_pressure.png": lambda p: _fig8(plt, runs, p, g),
        "fig9_disturbance.png": lambda p: _fig9(plt, runs, p, g),
        "fig_comparison_errors.png": lambda p: _fig_comparison(plt, runs, p, g),
        "fig_robustness.png": lambda p: _fig_robustness(plt, rob_rows, p, g),
        "fig_hifi.png": lambda p: _fig_hifi(plt, hifi, p, g),
        "fig_line_response.png": lambda p: _fig_line_response(plt, line_resp, gains, p, closed),
        "fig_tradeoff.png": lambda p: _fig_tradeoff(plt, trade, p),
        "fig_command.png": lambda p: _fig_command(plt, runs, hifi_rows, gains, p),
        "fig_line_preview.png": lambda p: line_preview.figure(plt, line_preview_runs or {}, p),
    }
