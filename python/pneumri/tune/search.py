"""The search: :func:`tune`, seeded CMA-ES (the ``cma`` package) or the earlier (mu,
lambda) evolution strategy over the encoded ranges of a space."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import _core, scenarios
from .._api import simulate_many
from .._core import DscGains, LinePreviewGains, PlantParams
from ..validation import error, integer, real, worker_count
from .scoring import (
    PAPER_TARGETS,
    PlantCase,
    _cases,
    _check_targets,
    _runs,
    case_label,
    controller_of,
    dominant_case,
    score_runs,
)
from .spaces import LINE_PREVIEW_SPACE, PAPER_LAW_SPACE

#: Search methods of :func:`tune`: CMA-ES (the ``cma`` package) and the earlier (mu, lambda)
#: evolution strategy.
METHODS: tuple[str, ...] = ("cma", "es")


#: Largest ``budget`` and ``population`` :func:`tune` accepts.
MAX_BUDGET = 10**9
MAX_POPULATION = 10**5


#: Score handed to CMA-ES for a gain set whose score is not a finite number (CMA-ES ranks
#: the scores, so any value worse than every finite score serves).
_FAIL_SCORE = 1e12


@dataclass
class TuneResult:
    """Best gains found, their score (<= 1 meets every target), the figures per case, and
    the history of best scores per generation."""

    gains: DscGains | LinePreviewGains
    score: float
    cases: list[dict[str, Any]]
    history: list[float] = field(default_factory=list)
    evaluations: int = 0
    seconds: float = 0.0
    #: The search method (:data:`METHODS`).
    method: str = "cma"
    #: The law the gains are for (a name of ``pneumri.CONTROLLER_NAMES``).
    controller: str = _core.DEFAULT_CONTROLLER
    #: The score of the start (``base``) on the same cases: ``score <= start_score``
    #: always, the start being the first gain set evaluated.
    start_score: float = math.nan
    #: The start's figures per case (as ``cases``).
    start_cases: list[dict[str, Any]] = field(default_factory=list)
    #: The plant names of the cases (``case_label``), by plant index.
    plant_labels: list[str] = field(default_factory=list)

    @property
    def improved(self) -> bool:
        """True when a gain set scored better than the start (else ``gains`` is the
        start)."""
        return self.score < self.start_score

    def dominant(self, start: bool = False) -> dict[str, Any]:
        """The case that sets the score (of the start with ``start=True``): its row with
        ``label`` (the plant in words), ``weighted`` (its score over the plant's factor)
        and ``rest`` (the worst weighted score over the other plants)."""
        row, worst, rest = dominant_case(self.start_cases if start else self.cases)
        return {**row, "label": self.plant_labels[row["plant"]], "weighted": worst, "rest": rest}


def _encode(value: float, lo: float) -> float:
    return math.log(value) if lo > 0 else value


def _decode(z: float, lo: float, hi: float) -> float:
    v = math.exp(z) if lo > 0 else z
    return float(min(max(v, lo), hi))


def tune(
    *,
    base: DscGains | LinePreviewGains | None = None,
    space: Mapping[str, tuple[float, float]] | None = None,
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
    len(references)`` closed-loop runs); ``base`` gives the fields not searched and the
    starting point. The law tuned is the ``controller`` in the keyword arguments, else
    the law of ``base`` (a ``DscGains``: the DSC), else the default controller
    (line-preview); ``base`` defaults to that law's default gains and ``space`` to its
    space (:data:`LINE_PREVIEW_SPACE` for line-preview, :data:`PAPER_LAW_SPACE` for the
    DSC's laws). Extra keyword arguments go to ``simulate`` for every run (e.g.
    ``observer_init``, ``duration``).

    The start is the first gain set evaluated and the result is the best one seen, so
    the result never scores worse than the start on the training cases:
    ``result.score <= result.start_score`` (``result.improved`` says whether it is
    better); ``result.dominant()`` names the case that sets the score.

    ``method`` is ``"cma"`` (CMA-ES, the default; needs the ``cma`` package) or ``"es"``
    (the earlier (mu, lambda) evolution strategy). Both start with the base gains (the
    first of the ``budget`` evaluations), then evaluate ``population`` gain sets per
    generation (the last one cut to the budget). ``sigma0`` is the initial step: a
    coordinate's first samples have a standard deviation of ``sigma0 / 4`` of its encoded
    range in both methods. ``parents`` is the number of parents of ``"es"``; CMA-ES
    recombines the best half of each generation with its own weights."""
    if base is not None and not isinstance(base, (DscGains, LinePreviewGains)):
        raise error(
            "base", type(base).__name__, "a pneumri.DscGains, a pneumri.LinePreviewGains or None"
        )
    controller = controller_of(base, simulate_kwargs)
    # The start is the law's gains: another law's base is refused by name (core rule).
    base = _core.gains_for(controller, base)
    simulate_kwargs = {**simulate_kwargs, "controller": controller}
    if space is None:
        space = LINE_PREVIEW_SPACE if controller == "line-preview" else PAPER_LAW_SPACE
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
        raise error("space", space, f"a non-empty dict {type(base).__name__} field -> (low, high)")
    names = list(space)
    for n in names:
        if n not in base_d:
            raise error(f"space.{n}", n, f"a {type(base).__name__} field: {', '.join(base_d)}")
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

    def to_gains(z: np.ndarray) -> DscGains | LinePreviewGains:
        d = dict(base_d)
        for n, zi, a, b in zip(names, z, lo, hi):
            d[n] = _decode(float(zi), a, b)
        return base.replace(**d)

    def score_many(zs: list[np.ndarray]) -> list[tuple[float, list, Any]]:
        return score_gains([to_gains(z) for z in zs])

    def score_gains(gains: list) -> list[tuple[float, list, Any]]:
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
    # The start itself (not its image through the encoding, which may differ in the last
    # bit): the result is the start unless a gain set scores strictly better.
    best = score_gains([base])[0]
    state = {"best": best, "best_z": z0, "evaluations": 1, "history": [best[0]], "start": best}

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
    start = state["start"]
    return TuneResult(
        gains=best[2],
        score=best[0],
        cases=best[1],
        history=history,
        evaluations=evaluations,
        seconds=time.perf_counter() - t0,
        method=method,
        controller=controller,
        start_score=start[0],
        start_cases=start[1],
        plant_labels=[case_label(plants, i) for i in range(len(plants) if plants else 1)],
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
