"""The reproduction job: :func:`run` runs the experiments, writes the figures and the report."""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from .. import __version__, tune
from .. import benchmark as bench
from .._api import simulate_many
from .._core import CONTROLLER_NAMES, DscGains, PlantParams
from ..commissioning import REAL_LINE_GAINS, acceptance
from ..scenarios import DISTURBANCE_STEP, DT, OBSERVER_INIT, REFERENCES
from ..validation import error
from . import experiments, figures, line_preview, report
from .experiments import CONTROLLERS, PAPER, PLANT, PRESET_NAMES
from .figures import FIGURES
from .report import SI_UNITS

#: The keywords of :func:`pneumri.commissioning.acceptance` that ``run(commissioning=...)``
#: passes on.
ACCEPTANCE_KEYWORDS = ("plants", "rigs", "references", "duration", "seed", "workers")


def _log(progress: bool, msg: str) -> None:
    if progress:
        print(f"pneumri reproduce: {msg}", file=sys.stderr, flush=True)


def _finite_or_none(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _require_matplotlib() -> None:
    """The figures need matplotlib: checked before any simulation runs, so that a missing
    extra fails at once and not after the runs."""
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise ImportError(
            f"pneumri reproduce draws its figures with matplotlib ({exc}): "
            "pip install 'pneumri[plot]' (nothing was run or written)"
        ) from None


def _figure_worker():
    """A second process for half of the figures (drawing is single-threaded Python): spawned
    (not forked: the simulations' thread pool is running), started before the simulations so
    that its imports overlap them; None on a single core or where processes cannot start."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    if (cores or 1) < 2:
        return None
    try:
        pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
        pool.submit(figures.warm_up)
    except (OSError, RuntimeError):
        return None
    return pool


def run(
    out_dir: str | Path,
    *,
    gains: DscGains | Mapping[str, float] | str | None = None,
    duration_scale: float = 1.0,
    progress: bool = True,
    robustness_plants: int | None = None,
    commissioning: bool | Mapping[str, Any] = False,
) -> dict[str, Any]:
    """Runs the 8 simulations (4 references x 2 controllers) in one batch, writes the figures,
    ``report.json`` and ``report.md`` to ``out_dir`` (created if needed), and returns
    ``{"out_dir", "figures": {name: path}, "report_json", "report_md", "metrics":
    {reference: {controller: metrics}}, "settings", "elapsed"}``.

    ``gains`` is used by both controllers (default: the shipped default preset);
    ``duration_scale`` < 1 shortens every run (tests). The robustness section runs the
    gains on ``robustness_plants`` random plants (default 24, or 4 when shortened) with
    the tuned-on and held-out references of ``pneumri.tune``.

    ``commissioning``: False (default) or True, the commissioning acceptance
    (:func:`pneumri.commissioning.acceptance`: every rig on both plants, minutes) as a
    section of the report and ``report.json["commissioning"]``; a dict is its keyword
    arguments (``plants``, ``rigs``, ``references``, ``duration``, ``seed``, ``workers``)
    for a smaller table. ``duration_scale`` does not shorten it; it runs first, so its
    bad arguments are refused before the other runs."""
    if not isinstance(commissioning, (bool, Mapping)):
        raise error(
            "commissioning", commissioning, "True, False or a dict of acceptance() keywords"
        )
    if isinstance(commissioning, Mapping):
        unknown = set(commissioning) - set(ACCEPTANCE_KEYWORDS)
        if unknown:
            raise error(
                "commissioning", sorted(unknown), "keywords " + ", ".join(ACCEPTANCE_KEYWORDS)
            )
    t_start = time.perf_counter()
    _require_matplotlib()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    worker = _figure_worker()
    try:
        return _run(
            out, gains, duration_scale, progress, robustness_plants, t_start, worker, commissioning
        )
    finally:
        if worker is not None:
            worker.shutdown(cancel_futures=True)


def _run(out, gains, duration_scale, progress, robustness_plants, t_start, worker, commissioning):
    """:func:`run` after its checks, with the figures' second process (or None)."""
    gains = experiments.resolve_gains(gains)
    accept = None
    if commissioning is not False:
        opts = dict(commissioning) if isinstance(commissioning, Mapping) else {}
        _log(progress, "commissioning acceptance: commission each rig, then track...")
        accept = acceptance(**opts, progress=(lambda m: _log(True, m)) if progress else None)
    kwargs = experiments.run_kwargs(gains, duration_scale)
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
        f"disturbance_{ctrl}": experiments.sensor_error_stats(runs["disturbance"][ctrl])
        for ctrl in CONTROLLERS
    }
    _log(progress, "the paper's law with gains for the nominal plant, and on the corners...")
    extra["paper_law_nominal"] = experiments.paper_law_nominal(duration_scale)

    n_plants = robustness_plants or (24 if duration_scale == 1.0 else 4)
    _log(progress, f"robustness: {n_plants} random plants x 7 references...")
    rob_rows = tune.robustness(gains, n_plants=n_plants)
    rob_spread = tune.spread(rob_rows)
    _log(progress, f"gain presets {', '.join(PRESET_NAMES)} on both plants...")
    preset_rows = experiments.presets(duration_scale)
    n_presets = len(experiments.preset_list(gains))
    _log(
        progress,
        f"high-fidelity plant: 3 references x 2 controllers x {n_presets} gain sets...",
    )
    hifi_rows = experiments.hifi_runs(gains, duration_scale)
    hifi = experiments.hifi_legacy(hifi_rows, gains)
    split = experiments.observer_split(hifi)
    # The paper blames its charging errors on near-adiabatic charging: the same run with an
    # isothermal chamber (and with no gas inertance) tells the thermodynamics' share.
    iso = simulate_many(
        [
            {
                "reference": "sine",
                "controller": "dsc",
                "gains": g,
                "plant": "high-fidelity",
                "hifi": opts,
                "duration": experiments.durations(duration_scale)["sine"],
            }
            for g, opts in (
                (gains, {"alpha_in": 1.0, "alpha_out": 1.0, "alpha_work": 1.0}),
                (gains, experiments.NO_WAVES),
                (DscGains.preset("two-plant"), experiments.NO_WAVES),
            )
        ]
    )
    split += experiments.observer_split(
        [
            ("sine", "dsc, isothermal chamber", iso[0]),
            ("sine", "dsc, no gas inertance", iso[1]),
            ("sine", "dsc, two-plant, no gas inertance", iso[2]),
        ]
    )
    _log(progress, "high-fidelity plant: variants, line response and line physics...")
    causes = experiments.hifi_causes(gains, duration_scale)
    line_resp = experiments.line_response()
    phys = experiments.line_physics()
    _log(progress, "trade-off between the plants: blends and extension ablation...")
    trade = experiments.tradeoff(duration_scale)
    _log(progress, "closed-loop response on both plants...")
    cl_freqs = experiments.CL_FREQS if duration_scale == 1.0 else experiments.QUICK_CL_FREQS
    closed = [
        {"name": name, **experiments.closed_loop_response(g, plant, freqs=cl_freqs)}
        for name, g in (("shipped gains", gains), ("two-plant", DscGains.preset("two-plant")))
        for plant in ("lumped", "high-fidelity")
    ]

    _log(progress, "the line-preview controller beside the others, and with a wrong model...")
    lp_rows, lp_sine = line_preview.comparison(duration_scale)
    lp_mismatch = line_preview.mismatch(duration_scale)
    _log(progress, "the benchmark of rigs and references (held-out set), three controllers...")
    bench_rows = _benchmark(duration_scale)

    fig_args = (runs, params, rob_rows, hifi, line_resp, gains, closed, trade, hifi_rows, lp_sine)
    t0 = time.perf_counter()
    theirs = [n for n in FIGURES if n in figures.WORKER_FIGURES] if worker is not None else []
    pending = worker.submit(figures.write, theirs, str(out), fig_args, {}) if theirs else None
    if theirs:
        _log(progress, f"writing {', '.join(theirs)} in a second process")
    writers = figures.writers(*fig_args)
    paths: dict[str, str] = {}
    for name in FIGURES:
        if name in theirs:
            continue
        _log(progress, f"writing {name}")
        path = out / name
        writers[name](path)
        paths[name] = str(path)
    if pending is not None:
        paths.update(pending.result())
    paths = {name: paths[name] for name in FIGURES}
    t_fig = time.perf_counter() - t0

    settings = {
        "plant": PLANT,
        "controllers": list(CONTROLLERS),
        "references": list(REFERENCES),
        "durations": experiments.durations(duration_scale),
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
        "gains_label": experiments.gains_label(gains),
        "params": params.to_dict(),
        "pneumri_version": __version__,
        "command": "pneumri reproduce --out DIR"
        + (" --quick" if duration_scale != 1.0 else "")
        + (" --commissioning" if commissioning is not False else ""),
    }
    rows = report.table(metrics, extra)
    findings = report.findings(metrics, runs, extra, params)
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
        "line_physics": phys,
        "high_fidelity": [
            {
                "reference": r["reference"],
                "controller": r["controller"],
                "preset": r["preset"],
                **(
                    {"error": r["error"]}
                    if "result" not in r
                    else {k: _finite_or_none(v) for k, v in r["result"].metrics.items()}
                ),
            }
            for r in hifi_rows
        ],
        "fig4_verdict_high_fidelity": report.fig4_verdict(hifi_rows),
        "line_preview": {"comparison": lp_rows, "model_mismatch": lp_mismatch},
        "benchmark": bench_rows,
        **({} if accept is None else {"commissioning": report.commissioning_json(accept)}),
        "figures": list(FIGURES),
        "elapsed_s": elapsed,
    }
    report_json.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    extra_lines = report.robustness_md(rob_spread, tune.ROBUSTNESS_RANGES, n_plants, preset_rows)
    extra_lines += report.hifi_md(hifi_rows, split, closed, causes, phys, line_resp, gains)
    extra_lines += report.tradeoff_md(trade)
    extra_lines += line_preview.markdown(lp_rows, lp_mismatch)
    extra_lines += _benchmark_md(bench_rows, duration_scale)
    if accept is not None:
        extra_lines += report.commissioning_md(accept)
    report_md.write_text(
        report.markdown(settings, rows, findings, FIGURES, elapsed, extra_lines), encoding="utf-8"
    )
    elapsed["total"] = time.perf_counter() - t_start
    _log(progress, f"done in {elapsed['total']:.1f} s: {out}/report.md")
    return {
        "out_dir": str(out),
        "figures": paths,
        "report_json": str(report_json),
        "report_md": str(report_md),
        "metrics": metrics,
        "settings": settings,
        "elapsed": elapsed,
    }


#: The label of the shipped gains in the benchmark rows, and of the real line's options.
DEFAULT_GAINS_LABEL = "shipped"
REAL_LINE_LABEL = "shipped + " + ", ".join(f"{k} {v:g}" for k, v in REAL_LINE_GAINS.items())


def _benchmark(duration_scale: float) -> list[dict[str, Any]]:
    """The distribution of the ratio to the targets on the benchmark's held-out set, per
    plant and controller with its shipped gains, and line-preview with the real line's
    options (``pneumri.commissioning.REAL_LINE_GAINS``, opt-in; 16 rigs x 4 references;
    2 x 2 with ``--quick``). Each row's ``gains`` names which."""
    n_rigs, n_refs = (16, 4) if duration_scale == 1.0 else (2, 2)
    runs = [
        (p, c, None, DEFAULT_GAINS_LABEL)
        for p in ("lumped", "high-fidelity")
        for c in CONTROLLER_NAMES
    ] + [(p, "line-preview", REAL_LINE_GAINS, REAL_LINE_LABEL) for p in ("lumped", "high-fidelity")]
    tables = [
        bench.benchmark(c, plant=p, split="held-out", n_rigs=n_rigs, n_references=n_refs, gains=g)
        for p, c, g, _ in runs
    ]
    return [
        {**{k: _finite_or_none(v) for k, v in s.items()}, "gains": label}
        for s, (*_, label) in zip(bench.summary(tables), runs)
    ]


def _benchmark_md(rows: list[dict[str, Any]], duration_scale: float) -> list[str]:
    lines = [
        "",
        "## The benchmark of rigs and references (held-out set)",
        "",
        "Each controller with its shipped gains and its model equal to the rig, on the "
        "held-out set of `pneumri.benchmark` (rigs over the envelope b 0.5-15 N s/m, F_f "
        "0.05-4.5 N, d_f -5..5 N, L_l 5-15 m, A_max and V_a0 scaled, p_b 2.5-3.5 bar; "
        "multisines, ramp-and-hold, slow passes and chirps within the paper's envelope). "
        "The ratio is the larger of the max and steady errors over the target (the paper's "
        "sine figures on the lumped plant, 1.5x them on the high-fidelity one)"
        + (" (`--quick`: 4 cases per row)." if duration_scale != 1.0 else "."),
        "",
        "| plant | controller | gains | cases | median | 90th pct | worst | meet every target |",
        "|---|---|---|---|---|---|---|---|",
    ]
    fmt = lambda v: "n/a" if v is None else f"{v:.2f}"
    for r in rows:
        lines.append(
            f"| {r['plant']} | {r['controller']} | {r['gains']} | {r['cases']} | "
            f"{fmt(r['median'])} | {fmt(r['p90'])} | {fmt(r['worst'])} | "
            f"{100 * (r['meets'] or 0):.0f} % |"
        )
    lines += [
        "",
        (
            f"The `{REAL_LINE_LABEL}` rows are an opt-in configuration for a rig with a "
            "real (distributed) line: `gains=pneumri.commissioning.REAL_LINE_GAINS` on the "
            "line-preview law, what `pneumri.commission` returns for a fit through the line "
            '(docs/controllers.md, "The estimator started at the truth").'
        ),
    ]
    return lines
