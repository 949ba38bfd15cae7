"""The objective: the cases (plant, reference) of a gain set, their closed-loop runs and
the worst normalised figure over them (:func:`evaluate`, :func:`score_runs`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .. import scenarios
from .._api import simulate_many
from .._core import DscGains, PlantParams
from ..validation import error, real

#: The paper's experimental figures (:data:`pneumri.scenarios.PAPER_TARGETS`): reference ->
#: (max_abs_error, steady_error), m.
PAPER_TARGETS: dict[str, tuple[float, float]] = {
    ref: (p["max_abs_error"], p["steady_error"]) for ref, p in scenarios.PAPER_TARGETS.items()
}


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
