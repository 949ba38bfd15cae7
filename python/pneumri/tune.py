"""Gain tuning: a seeded CMA-ES search over ``DscGains`` fields, evaluated with
``simulate_many`` (parallel, GIL released).

The objective of a gain set is its worst normalised figure over every (plant, reference)
case: ``max(max_abs_error / target_max, steady_error / target_steady,
valve_saturation / saturation_limit)``, so a score <= 1 meets every target on every case.
Robustness comes from the cases: pass several ``PlantParams`` (other true ``b``, ``F_f``,
``d_f``, tank pressures) and the gains are scored on the worst of them.

The search works in log space for strictly positive fields (linear for fields whose range
starts at 0, such as blend weights), each field's encoded range scaled to [0, 1]. It starts
from the base gains and, by default (``method="cma"``), runs CMA-ES through its reference
implementation, the ``cma`` package on PyPI (``pip install 'pneumri[tune]'``): the
covariance of the search distribution adapts to the correlated, differently scaled gains,
the box is kept by cma's ``BoundTransform``, and a run that meets one of cma's own stopping
conditions before the budget is spent restarts from the best gains found. ``method="es"``
selects the earlier home-made (mu, lambda) evolution strategy with a shrinking scalar step,
kept so that the comparison of ``benches/tuner_compare.py`` can be reproduced. Both
evaluate one generation per ``simulate_many`` batch and stop after exactly ``budget`` gain
sets. Every random draw of either method comes from ``numpy.random.default_rng(seed)``
(cma is handed that generator's normal draws and never touches numpy's global state), so
the same call finds the same gains, bit for bit.

Usage::

    from pneumri import tune
    best = tune.tune(budget=1500, seed=1)
    best.gains, best.score, best.cases

or from a shell: ``pneumri tune --budget 1500 --seed 1 --out gains.json`` (``--method es``
for the earlier search).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import scenarios
from ._api import simulate_many
from ._core import DscGains, ParameterError, PlantParams
from .validation import error, integer, real, worker_count

#: The paper's experimental figures (:data:`pneumri.scenarios.PAPER_TARGETS`): reference ->
#: (max_abs_error, steady_error), m.
PAPER_TARGETS: dict[str, tuple[float, float]] = {
    ref: (p["max_abs_error"], p["steady_error"]) for ref, p in scenarios.PAPER_TARGETS.items()
}

#: Search methods of :func:`tune`: CMA-ES (the ``cma`` package) and the earlier (mu, lambda)
#: evolution strategy.
METHODS: tuple[str, ...] = ("cma", "es")

#: Largest ``budget`` and ``population`` :func:`tune` accepts.
MAX_BUDGET = 10**9
MAX_POPULATION = 10**5

#: Score handed to CMA-ES for a gain set whose score is not a finite number (CMA-ES ranks
#: the scores, so any value worse than every finite score serves).
_FAIL_SCORE = 1e12

#: The paper's law: its twelve DSC gains and their ranges (log-uniform unless the lower
#: bound is 0); the default ``space`` of :func:`tune` (``pneumri tune --paper-law``).
PAPER_LAW_SPACE: dict[str, tuple[float, float]] = {
    "k1": (10.0, 400.0),
    "k2": (5.0, 1000.0),
    "h1": (5.0, 100.0),
    "k3": (5.0, 1000.0),
    "k4": (5.0, 1000.0),
    "tau1": (3e-4, 0.03),
    "tau2": (3e-4, 0.03),
    "tau3": (3e-4, 0.03),
    "gamma1": (1.0, 3000.0),
    "gamma2": (1.0, 3000.0),
    "gamma3": (1.0, 3000.0),
    "omega_v": (200.0, 10000.0),
}


#: The line-preview controller's search space (``controller="line-preview"``): the ranges
#: its shipped defaults were searched in (with the nominal plant on both plants at the
#: targets of docs/scenarios.md).
LINE_PREVIEW_SPACE: dict[str, tuple[float, float]] = {
    "lp_preview": (0.0, 0.09),
    "lp_preview_lag": (0.0, 0.06),
    "lp_pv_filter": (15.0, 300.0),
    "lp_friction_preview": (0.0, 0.06),
    "lp_friction_width": (3e-4, 0.02),
    "lp_impedance": (0.4, 1.5),
    "lp_flow_ff": (0.0, 2.5),
    "lp_kp": (30.0, 800.0),
    "lp_kd": (1.0, 50.0),
    "lp_ki": (0.5, 2000.0),
    "lp_omega_v": (50.0, 1500.0),
    "lp_est_delay": (0.02, 0.05),
    "lp_est_bandwidth": (3.0, 40.0),
    "lp_est_memory": (0.5, 30.0),
    "lp_est_v_min": (0.001, 0.02),
}


@dataclass
class TuneResult:
    """Best gains found, their score (<= 1 meets every target), the figures per case, and
    the history of best scores per generation."""

    gains: DscGains
    score: float
    cases: list[dict[str, Any]]
    history: list[float] = field(default_factory=list)
    evaluations: int = 0
    seconds: float = 0.0
    #: The search method (:data:`METHODS`).
    method: str = "cma"


@dataclass(frozen=True)
class PlantCase:
    """A training plant with its own run options: ``simulate`` holds extra ``simulate``
    keyword arguments (e.g. ``{"plant": "high-fidelity"}``), ``factor`` how far it may miss
    the targets (None: 1 for the first plant, ``robust_factor`` for the others)."""

    params: PlantParams = field(default_factory=PlantParams)
    simulate: Mapping[str, Any] = field(default_factory=dict)
    factor: float | None = None
    name: str = ""


def _cases(plants, references: Sequence[str]):
    """``(index, params, reference, simulate kwargs, factor)`` per case; ``plants`` holds
    ``PlantParams`` or ``PlantCase`` entries."""
    plants = list(plants) if plants else [PlantParams()]
    out = []
    for i, p in enumerate(plants):
        c = p if isinstance(p, PlantCase) else PlantCase(params=p)
        for r in references:
            out.append((i, c.params, r, dict(c.simulate), c.factor))
    return out


def _runs(gains, cases, simulate_kwargs):
    # The tuner's spaces are a controller's gains: the DSC's unless the caller says
    # otherwise (``controller="line-preview"`` with ``space=LINE_PREVIEW_SPACE``).
    return [
        {"reference": r, "params": p, "gains": gains, "record": False, "controller": "dsc",
         **simulate_kwargs, **extra}
        for _, p, r, extra, _ in cases
    ]  # fmt: skip


def score_runs(
    results, cases, targets, saturation_limit, robust_factor: float = 1.0
) -> tuple[float, list[dict[str, Any]]]:
    """Worst normalised figure over the cases, and each case's figures. Cases on plants
    other than the first are divided by ``robust_factor`` (they may miss the targets by
    that factor)."""
    worst, rows = 0.0, []
    for case, res in zip(cases, results):
        plant_index, ref = case[0], case[2]
        factor = case[4] if len(case) > 4 else None
        if factor is None:
            factor = 1.0 if plant_index == 0 else robust_factor
        m = res.metrics
        tmax, tsteady = targets[ref]
        steady = m["steady_error"] if m["steady_error"] is not None else m["max_abs_error"]
        s = max(
            m["max_abs_error"] / tmax, steady / tsteady, m["valve_saturation"] / saturation_limit
        )
        worst = max(worst, s / factor)
        rows.append(
            {
                "plant": plant_index,
                "reference": ref,
                "max_abs_error": m["max_abs_error"],
                "steady_error": m["steady_error"],
                "valve_saturation": m["valve_saturation"],
                "score": s,
            }
        )
    return worst, rows


def evaluate(
    gains: DscGains,
    *,
    plants: Sequence[PlantParams | PlantCase] | None = None,
    references: Sequence[str] = tuple(PAPER_TARGETS),
    targets: Mapping[str, tuple[float, float]] = PAPER_TARGETS,
    saturation_limit: float = scenarios.SATURATION_LIMIT,
    robust_factor: float = 1.0,
    workers: int | None = None,
    **simulate_kwargs: Any,
) -> tuple[float, list[dict[str, Any]]]:
    """Scores one gain set over every (plant, reference) case."""
    references, targets = _check_targets(targets, references, saturation_limit, robust_factor)
    cases = _cases(plants, references)
    results = simulate_many(_runs(gains, cases, simulate_kwargs), workers=workers)
    return score_runs(results, cases, targets, saturation_limit, robust_factor)


def _check_targets(
    targets: Any, references: Any, saturation_limit: Any, robust_factor: Any
) -> tuple[list[str], dict[str, tuple[float, float]]]:
    """The references and their targets, checked: every reference has a pair of finite
    targets > 0 (a zero target would divide by zero), the limits are finite and > 0."""
    if isinstance(references, str) or not isinstance(references, Sequence) or not references:
        raise error("references", references, "a non-empty list of reference names")
    if not isinstance(targets, Mapping):
        raise error("targets", targets, "a dict reference -> (max_abs_error, steady_error)")
    checked = {}
    for r in references:
        if r not in targets:
            raise error("targets", r, "a (max_abs_error, steady_error) pair for every reference")
        pair = targets[r]
        if isinstance(pair, (str, bytes)) or not isinstance(pair, Sequence) or len(pair) != 2:
            raise error(f"targets.{r}", pair, "a pair (max_abs_error, steady_error) in m")
        a, b = (real(f"targets.{r}", v, "targets in m, finite and > 0") for v in pair)
        if not (a > 0 and b > 0):
            raise error(f"targets.{r}", pair, "targets in m, finite and > 0")
        checked[r] = (a, b)
    for name, v in (("saturation_limit", saturation_limit), ("robust_factor", robust_factor)):
        if not real(name, v, "a finite number > 0") > 0:
            raise error(name, v, "a finite number > 0")
    return list(references), checked


def _encode(value: float, lo: float) -> float:
    return math.log(value) if lo > 0 else value


def _decode(z: float, lo: float, hi: float) -> float:
    v = math.exp(z) if lo > 0 else z
    return float(min(max(v, lo), hi))


def tune(
    *,
    base: DscGains | None = None,
    space: Mapping[str, tuple[float, float]] = PAPER_LAW_SPACE,
    plants: Sequence[PlantParams | PlantCase] | None = None,
    references: Sequence[str] = tuple(PAPER_TARGETS),
    targets: Mapping[str, tuple[float, float]] = PAPER_TARGETS,
    saturation_limit: float = scenarios.SATURATION_LIMIT,
    robust_factor: float = 3.0,
    budget: int = 1000,
    population: int = 16,
    parents: int = 4,
    sigma0: float = 0.5,
    seed: int = 0,
    workers: int | None = None,
    progress: bool = True,
    method: str = "cma",
    **simulate_kwargs: Any,
) -> TuneResult:
    """Searches ``space`` for the gains with the lowest worst-case score.

    ``plants[0]`` is the nominal plant, which must meet ``targets``; the other plants
    (robustness cases) may miss them by ``robust_factor``. ``budget`` is the number of
    gain sets evaluated (each costs ``len(plants) *
    len(references)`` closed-loop runs); ``base`` (default ``DscGains()``) gives the
    fields not searched and the starting point. Extra keyword arguments go to
    ``simulate`` for every run (e.g. ``observer_init``, ``duration``).

    ``method`` is ``"cma"`` (CMA-ES, the default; needs the ``cma`` package) or ``"es"``
    (the earlier (mu, lambda) evolution strategy). Both start with the base gains (the
    first of the ``budget`` evaluations), then evaluate ``population`` gain sets per
    generation (the last one cut to the budget). ``sigma0`` is the initial step: a
    coordinate's first samples have a standard deviation of ``sigma0 / 4`` of its encoded
    range in both methods. ``parents`` is the number of parents of ``"es"``; CMA-ES
    recombines the best half of each generation with its own weights."""
    if base is None:
        base = DscGains()
    elif not isinstance(base, DscGains):
        raise error("base", type(base).__name__, "a pneumri.DscGains or None")
    base_d = base.to_dict()
    references, targets = _check_targets(targets, references, saturation_limit, robust_factor)
    if not isinstance(method, str) or method not in METHODS:
        raise error(
            "method", method, "'cma' (CMA-ES, the default) or 'es' (the earlier evolution strategy)"
        )
    budget = integer("budget", budget, 1, MAX_BUDGET)
    population = integer("population", population, 1, MAX_POPULATION)
    if method == "cma" and population < 2:
        raise error("population", population, "an int >= 2 for method='cma' (>= 1 for 'es')")
    parents = integer("parents", parents, 1)
    seed = integer("seed", seed, 0)
    workers = worker_count(workers)
    sigma0 = real("sigma0", sigma0, "a finite step > 0")
    if not sigma0 > 0:
        raise error("sigma0", sigma0, "a finite step > 0")
    if not isinstance(space, Mapping) or not space:
        raise error("space", space, "a non-empty dict DscGains field -> (low, high)")
    names = list(space)
    for n in names:
        if n not in base_d:
            raise error(f"space.{n}", n, f"a DscGains field: {', '.join(base_d)}")
        r = space[n]
        if isinstance(r, (str, bytes)) or not isinstance(r, Sequence) or len(r) != 2:
            raise error(f"space.{n}", r, "a range (low, high)")
        a, b = (real(f"space.{n}", v, "a finite range (low, high)") for v in r)
        if not (0 <= a < b):
            raise error(f"space.{n}", r, "a range (low, high) with 0 <= low < high")
    lo = np.array([float(space[n][0]) for n in names])
    hi = np.array([float(space[n][1]) for n in names])
    rng = np.random.default_rng(seed)
    cases = _cases(plants, references)
    t0 = time.perf_counter()

    def to_gains(z: np.ndarray) -> DscGains:
        d = dict(base_d)
        for n, zi, a, b in zip(names, z, lo, hi):
            d[n] = _decode(float(zi), a, b)
        return base.replace(**d)

    def score_many(zs: list[np.ndarray]) -> list[tuple[float, list, DscGains]]:
        gains = [to_gains(z) for z in zs]
        runs = [run for g in gains for run in _runs(g, cases, simulate_kwargs)]
        results = simulate_many(runs, workers=workers)
        out = []
        for i, g in enumerate(gains):
            chunk = results[i * len(cases) : (i + 1) * len(cases)]
            s, rows = score_runs(chunk, cases, targets, saturation_limit, robust_factor)
            out.append((s, rows, g))
        return out

    # Imported before the first evaluation: a missing package fails at once.
    cma = _import_cma() if method == "cma" else None
    z0 = np.array([_encode(base_d[n], a) for n, a in zip(names, lo)])
    zlo = np.array([_encode(a, a) if a > 0 else a for a in lo])
    zhi = np.array([_encode(b, a) for a, b in zip(lo, hi)])
    scale = zhi - zlo
    best = score_many([z0])[0]
    state = {"best": best, "best_z": z0, "evaluations": 1, "history": [best[0]]}

    def generation(zs: list[np.ndarray], step: float) -> list[float]:
        """Scores one generation (one simulate_many batch), keeps the best, reports."""
        scored = score_many(zs)
        state["evaluations"] += len(zs)
        i = min(range(len(zs)), key=lambda j: scored[j][0])
        if scored[i][0] < state["best"][0]:
            state["best"], state["best_z"] = scored[i], zs[i]
        state["history"].append(state["best"][0])
        if progress:
            elapsed = time.perf_counter() - t0
            print(
                f"tune: {state['evaluations']}/{budget} gain sets, best score "
                f"{state['best'][0]:.3f}, step {step:.3f}, {elapsed:.0f} s",
                file=sys.stderr,
                flush=True,
            )
        return [s for s, _, _ in scored]

    if method == "es":
        _search_es(generation, state, rng, z0, zlo, zhi, budget, population, parents, sigma0)
    else:
        _search_cma(cma, generation, state, rng, z0, zlo, scale, budget, population, sigma0)
    best, history, evaluations = state["best"], state["history"], state["evaluations"]
    return TuneResult(
        gains=best[2],
        score=best[0],
        cases=best[1],
        history=history,
        evaluations=evaluations,
        seconds=time.perf_counter() - t0,
        method=method,
    )


def _import_cma():
    try:
        import cma
    except ImportError as exc:  # pragma: no cover - cma is in the tune and test extras
        raise ImportError(
            "tune(method='cma') needs the cma package: pip install 'pneumri[tune]' (or "
            "pip install cma), or pass method='es' for the earlier evolution strategy"
        ) from exc
    return cma


def _search_es(generation, state, rng, z0, zlo, zhi, budget, population, parents, sigma0):
    """The earlier search: a (mu, lambda) evolution strategy with a shrinking scalar step.
    Each child is a random parent plus an isotropic normal step of ``sigma / 4`` of every
    range; the step grows by 1.2 after an improving generation and shrinks by 0.85 after
    any other, within [0.02, 1]."""
    scale = zhi - zlo
    sigma = sigma0
    parents_z = [z0]
    while state["evaluations"] < budget:
        n = min(population, budget - state["evaluations"])
        zs = []
        for _ in range(n):
            p = parents_z[int(rng.integers(len(parents_z)))]
            zs.append(np.clip(p + sigma * scale * rng.standard_normal(len(z0)) / 4, zlo, zhi))
        before = state["best"][0]
        scores = generation(zs, sigma)
        order = sorted(range(n), key=lambda i: scores[i])
        if state["best"][0] < before:
            sigma = min(sigma * 1.2, 1.0)
        else:
            sigma = max(sigma * 0.85, 0.02)
        parents_z = [state["best_z"]] + [zs[i] for i in order[: max(parents - 1, 0)]]


def _search_cma(cma, generation, state, rng, z0, zlo, scale, budget, population, sigma0):
    """CMA-ES (the ``cma`` package's ``CMAEvolutionStrategy``, ask and tell) in the unit
    box of the encoded ranges, bounds kept by cma's ``BoundTransform``. cma's normal draws
    come from ``rng`` (option ``randn``; ``seed=nan`` leaves numpy's global state alone);
    it writes no files and prints nothing. When cma stops on one of its own conditions
    (e.g. a flat or converged fitness) before the budget is spent, it restarts from the
    best gains found with the initial step."""

    def randn(lam: int, dim: int) -> np.ndarray:
        return rng.standard_normal((lam, dim))

    opts = {
        "bounds": [0.0, 1.0],
        "popsize": population,
        "randn": randn,
        "seed": float("nan"),
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
        "signals_filename": "",
        "maxiter": float("inf"),
        "maxfevals": float("inf"),
    }

    def start(z: np.ndarray):
        y0 = np.clip((z - zlo) / scale, 0.0, 1.0)
        return cma.CMAEvolutionStrategy(y0.tolist(), sigma0 / 4, dict(opts))

    es = start(z0)
    while state["evaluations"] < budget:
        if es.stop():
            es = start(state["best_z"])
        ys = es.ask()
        k = min(len(ys), budget - state["evaluations"])
        zs = [zlo + scale * np.asarray(y, dtype=float) for y in ys[:k]]
        scores = generation(zs, float(es.sigma))
        if k < len(ys):
            break  # the budget ends inside this generation: no update follows
        es.tell(ys, [s if math.isfinite(s) else _FAIL_SCORE for s in scores])


#: Ranges of the held-out robustness plants: true friction and disturbance inside the
#: controller's a-priori bounds (Table 1) where a 10 mm-bore cylinder can still be
#: tracked to millimetres, and other tank pressures.
ROBUSTNESS_RANGES: dict[str, tuple[float, float]] = {
    "b": (0.0, 15.0),
    "F_f": (0.0, 5.0),
    "d_f": (-5.0, 5.0),
    "p_b": (2.5e5, 3.5e5),
}


def held_out_references(dt: float = scenarios.DT):
    """References the default gains were not tuned on, as ``(name, Reference)``: slower
    and faster sines, a smaller amplitude, and a smooth random multi-sine."""
    from ._api import Reference

    t = np.arange(round(10.0 / dt)) * dt
    refs = []
    for name, amp, f in (
        ("sine 0.25 Hz 62.5 mm", 0.0625, 0.25),
        ("sine 1 Hz 30 mm", 0.030, 1.0),
        ("sine 0.5 Hz 20 mm", 0.020, 0.5),
    ):
        w = 2 * np.pi * f
        refs.append(
            (
                name,
                Reference.from_arrays(
                    t, -amp * np.cos(w * t), amp * w * np.sin(w * t), amp * w * w * np.cos(w * t)
                ),
            )
        )
    # Multi-sine 0.1-0.8 Hz with fixed phases, started at rest by a quintic blend.
    rng = np.random.default_rng(2024)
    freqs = np.array([0.13, 0.29, 0.47, 0.71])
    amps = np.array([0.025, 0.015, 0.008, 0.004])
    phases = rng.uniform(0, 2 * np.pi, freqs.size)
    w = 2 * np.pi * freqs[:, None]
    arg = w * t + phases[:, None]
    x = (amps[:, None] * (np.sin(arg) - np.sin(phases)[:, None])).sum(0)
    dx = (amps[:, None] * w * np.cos(arg)).sum(0)
    ddx = (-amps[:, None] * w * w * np.sin(arg)).sum(0)
    u = np.clip(t / 1.0, 0, 1)
    s, ds, dds = (
        10 * u**3 - 15 * u**4 + 6 * u**5,
        30 * u**2 * (1 - u) ** 2,
        60 * u * (1 - u) * (1 - 2 * u),
    )
    ds, dds = ds / 1.0, dds / 1.0
    refs.append(
        (
            "multi-sine",
            Reference.from_arrays(t, s * x, ds * x + s * dx, dds * x + 2 * ds * dx + s * ddx),
        )
    )
    return refs


def robustness(
    gains: DscGains | None = None,
    *,
    n_plants: int = 24,
    seed: int = 11,
    ranges: Mapping[str, tuple[float, float]] = ROBUSTNESS_RANGES,
    include_held_out_references: bool = True,
    controller: str = "dsc",
    workers: int | None = None,
) -> list[dict[str, Any]]:
    """Runs ``gains`` on ``n_plants`` random plants (uniform in ``ranges``, seeded) on the
    paper's three references and, optionally, on references it was not tuned on. Returns
    one row per run with the plant's values and the metrics (SI units)."""
    gains = gains or DscGains()
    rng = np.random.default_rng(seed)
    plants = []
    for _ in range(n_plants):
        plants.append({k: float(rng.uniform(lo, hi)) for k, (lo, hi) in ranges.items()})
    refs: list[tuple[str, Any]] = [(r, r) for r in PAPER_TARGETS]
    if include_held_out_references:
        refs += held_out_references()
    runs, labels = [], []
    for i, p in enumerate(plants):
        for name, ref in refs:
            runs.append(
                {
                    "reference": ref,
                    "params": p,
                    "gains": gains,
                    "controller": controller,
                    "record": False,
                }
            )
            labels.append((i, p, name))
    rows = []
    for (i, p, name), res in zip(labels, simulate_many(runs, workers=workers)):
        m = res.metrics
        rows.append(
            {
                "plant": i,
                **p,
                "reference": name,
                "tuned_on": name in PAPER_TARGETS,
                "max_abs_error": m["max_abs_error"],
                "steady_error": m["steady_error"],
                "rms_error": m["rms_error"],
                "valve_saturation": m["valve_saturation"],
            }
        )
    return rows


def spread(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per reference: median, 90th percentile and max of max/steady error and saturation."""
    out = []
    for name in dict.fromkeys(r["reference"] for r in rows):
        sel = [r for r in rows if r["reference"] == name]
        row = {"reference": name, "runs": len(sel), "tuned_on": sel[0]["tuned_on"]}
        for key in ("max_abs_error", "steady_error", "valve_saturation"):
            v = np.array([r[key] for r in sel], dtype=float)
            row[key] = {
                "median": float(np.median(v)),
                "p90": float(np.quantile(v, 0.9)),
                "max": float(v.max()),
            }
        out.append(row)
    return out


#: The robustness corners the shipped defaults were tuned on (true b, F_f, d_f, p_b), for
#: the default plant. Low-damping corners (small b and F_f) are where aggressive gains
#: lose stability; high-friction ones are where the reversal errors grow.
DEFAULT_CORNERS: tuple[dict[str, float], ...] = (
    {"b": 0.5, "F_f": 0.2, "d_f": -3.0, "p_b": 3.3e5},
    {"b": 0.5, "F_f": 0.2, "d_f": 3.0, "p_b": 2.6e5},
    {"b": 15.0, "F_f": 4.5, "d_f": 3.0, "p_b": 3.4e5},
    {"b": 2.0, "F_f": 4.5, "d_f": -4.0, "p_b": 2.6e5},
    {"b": 15.0, "F_f": 0.2, "d_f": 0.0, "p_b": 3.0e5},
    {"b": 7.0, "F_f": 2.5, "d_f": -5.0, "p_b": 3.5e5},
    {"b": 7.0, "F_f": 1.0, "d_f": 5.0, "p_b": 2.5e5},
    {"b": 0.8, "F_f": 0.05, "d_f": 3.5, "p_b": 3.1e5},
    {"b": 1.4, "F_f": 0.05, "d_f": -2.0, "p_b": 3.25e5},
)

#: The DSC's space, where its shipped default gains were searched: the paper law's gains
#: (:data:`PAPER_LAW_SPACE`) plus the desired-compensation extension (friction_ref,
#: friction_lead); ``pneumri tune``'s default.
DSC_SPACE: dict[str, tuple[float, float]] = {
    **PAPER_LAW_SPACE,
    "friction_ref": (0.0, 1.0),
    "friction_lead": (0.0, 0.1),
}


#: The DSC's line extensions' ranges, added to :data:`DSC_SPACE` by ``pneumri tune
#: --line-extensions`` (the two-plant preset was found with these, k2 down to 5 and
#: friction_lead up to 0.2 s). Not the line-preview controller's space
#: (:data:`LINE_PREVIEW_SPACE`).
DSC_LINE_EXTENSIONS_SPACE: dict[str, tuple[float, float]] = {
    "k2": (5.0, 1000.0),
    "friction_lead": (0.0, 0.2),
    "ref_lead": (0.0, 0.1),
    "obs_injection": (0.0, 2000.0),
}


def training_plants(params: PlantParams | None = None) -> list[PlantParams]:
    """The nominal plant and its robustness corners. For a plant other than the default,
    the corners' b, F_f and p_b are scaled by the plant's own values relative to the
    defaults (d_f is an offset), so a user's rig gets corners around its own values."""
    params = params or PlantParams()
    ref = PlantParams()
    scale = {k: getattr(params, k) / getattr(ref, k) for k in ("b", "F_f", "p_b")}
    plants = [params]
    for c in DEFAULT_CORNERS:
        plants.append(
            params.replace(
                b=c["b"] * scale["b"],
                F_f=c["F_f"] * scale["F_f"],
                d_f=params.d_f - ref.d_f + c["d_f"],
                p_b=c["p_b"] * scale["p_b"],
            )
        )
    return plants


def main(argv: Sequence[str] | None = None) -> int:
    """``pneumri tune``: tunes gains for a plant (default, ``--params rig.json`` from
    ``pneumri identify`` and/or ``--param NAME=VALUE``) on its robustness corners and
    writes them as JSON (load with ``DscGains(**json.load(f))``)."""
    from .cli import OneLineParser

    ap = OneLineParser(prog="pneumri tune", description=main.__doc__)
    ap.add_argument("--budget", type=int, default=1000, help="gain sets to evaluate")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--method", choices=METHODS, default="cma",
                    help="search: cma (CMA-ES, the cma package; default) or es (the earlier "
                    "(mu, lambda) evolution strategy)")  # fmt: skip
    ap.add_argument("--population", type=int, default=16, help="gain sets per generation")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="PlantParams override of the nominal plant (repeatable)")  # fmt: skip
    ap.add_argument("--params", default=None, metavar="FILE.json",
                    help="the nominal plant from a JSON file of PlantParams fields, e.g. "
                    "pneumri identify --out rig.json (--param overrides it)")  # fmt: skip
    ap.add_argument("--start", default="default", help="gain preset to start from")
    ap.add_argument("--robust-factor", type=float, default=10.0)
    ap.add_argument("--nominal-only", action="store_true", help="no robustness corners")
    ap.add_argument("--paper-law", action="store_true", help="search without the extension")
    ap.add_argument("--hifi-factor", type=float, default=None, metavar="F",
                    help="also tune on the high-fidelity plant, allowed F times the targets "
                    "(the two-plant preset: 2)")  # fmt: skip
    ap.add_argument(
        "--line-extensions",
        action="store_true",
        help="also search ref_lead and obs_injection (the line extensions)",
    )
    ap.add_argument("--controller", choices=("dsc", "line-preview"), default="dsc",
                    help="whose gains: the DSC's (default; run them with --controller dsc) or "
                    "the line-preview controller's (its lp_* fields, LINE_PREVIEW_SPACE)")  # fmt: skip
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default="gains.json")
    args = ap.parse_args(argv)
    try:
        return _main(args)
    except (ParameterError, OSError, ImportError) as exc:
        print(f"pneumri tune: error: {exc}", file=sys.stderr)
        return 2


def _main(args) -> int:
    import json
    import os

    from .cli import plant_params

    params = plant_params(args.params, args.param) or PlantParams()
    # Refuse an unwritable --out before the budget is spent, not after.
    out_dir = os.path.dirname(os.path.abspath(args.out))
    if os.path.isdir(args.out) or not os.path.isdir(out_dir) or not os.access(out_dir, os.W_OK):
        raise error("--out", args.out, "a file path in an existing, writable directory")
    plants: list = [params] if args.nominal_only else training_plants(params)
    if args.hifi_factor is not None:
        hifi = PlantCase(params, {"plant": "high-fidelity"}, args.hifi_factor, "high-fidelity")
        plants.insert(1, hifi)
    space = dict(PAPER_LAW_SPACE if args.paper_law else DSC_SPACE)
    if args.line_extensions:
        space.update(DSC_LINE_EXTENSIONS_SPACE)
    if args.controller == "line-preview":
        if args.paper_law or args.line_extensions or args.start != "default":
            raise error(
                "--controller", args.controller,
                "dsc with --paper-law, --line-extensions or --start (DSC options)",
            )  # fmt: skip
        space = dict(LINE_PREVIEW_SPACE)
    base = DscGains.preset(args.start)
    if args.paper_law:
        base = base.replace(friction_ref=0.0, friction_lead=0.0)
    result = tune(
        base=base,
        space=space,
        plants=plants,
        budget=args.budget,
        seed=args.seed,
        method=args.method,
        population=args.population,
        robust_factor=args.robust_factor,
        workers=args.workers,
        controller=args.controller,
    )
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(result.gains.to_dict(), f, indent=2)
    print(f"score {result.score:.3f} after {result.evaluations} gain sets ({result.seconds:.0f} s)")
    for c in result.cases:
        if c["plant"] == 1 and args.hifi_factor is not None:
            steady = "n/a" if c["steady_error"] is None else f"{c['steady_error'] * 1e3:.3f}"
            print(
                f"  hi-fi   {c['reference']:14} max {c['max_abs_error'] * 1e3:.3f} mm"
                f"  steady {steady} mm  saturation {c['valve_saturation'] * 100:.1f} %"
            )
        if c["plant"] == 0:
            steady = "n/a" if c["steady_error"] is None else f"{c['steady_error'] * 1e3:.3f}"
            print(
                f"  nominal {c['reference']:14} max {c['max_abs_error'] * 1e3:.3f} mm"
                f"  steady {steady} mm  saturation {c['valve_saturation'] * 100:.1f} %"
            )
    print(f"gains written to {args.out}")
    return 0
