"""The objective: the cases (plant, reference) of a gain set, their closed-loop runs and
the worst normalised figure over them (:func:`evaluate`, :func:`score_runs`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .. import _core, scenarios
from .._api import simulate_many
from .._core import DscGains, LinePreviewGains, PlantParams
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

    def __post_init__(self) -> None:
        # A NaN or negative factor let every gain set pass (a comparison with NaN is
        # false) or none: refused here, whether from the API or tune --hifi-factor.
        if self.factor is not None:
            label = f"factor of plant {self.name}" if self.name else "factor"
            if not real(label, self.factor, "a finite number > 0") > 0:
                raise error(label, self.factor, "a finite number > 0")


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


def controller_of(gains, simulate_kwargs: Mapping[str, Any]) -> str:
    """The law the gains are run with: ``simulate_kwargs["controller"]`` when given, else
    the law of the gains object (a ``DscGains`` runs the DSC, a ``LinePreviewGains`` or
    None the default controller, line-preview)."""
    if "controller" in simulate_kwargs:
        return simulate_kwargs["controller"]
    return "dsc" if isinstance(gains, DscGains) else _core.DEFAULT_CONTROLLER


def _runs(gains, cases, simulate_kwargs):
    controller = controller_of(gains, simulate_kwargs)
    return [
        {"reference": r, "params": p, "gains": gains, "record": False,
         **simulate_kwargs, "controller": controller, **extra}
        for _, p, r, extra, _ in cases
    ]  # fmt: skip


def case_label(plants, index: int) -> str:
    """A plant of the cases in words: ``nominal``, a ``PlantCase``'s name, or its index
    and the values that make it a robustness corner (``b``, ``F_f``, ``d_f``, ``p_b``)."""
    plants = list(plants) if plants else [PlantParams()]
    p = plants[index]
    if isinstance(p, PlantCase):
        if p.name:
            return p.name
        p = p.params
    if index == 0:
        return "nominal"
    return f"corner {index} (b {p.b:.3g}, F_f {p.F_f:.3g}, d_f {p.d_f:.3g}, p_b {p.p_b:.4g})"


def dominant_case(rows: Sequence[Mapping[str, Any]]):
    """The case (a row of :func:`score_runs`) that sets the score, its weighted score
    (its figure over its plant's factor), and the worst weighted score over the other
    plants' cases (0 when there is one plant)."""
    weighted = [(r["score"] / r["factor"], r) for r in rows]
    worst, row = max(weighted, key=lambda w: w[0])
    rest = [w for w, r in weighted if r["plant"] != row["plant"]]
    return row, worst, (max(rest) if rest else 0.0)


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
                "factor": factor,
            }
        )
    return worst, rows


def evaluate(
    gains: DscGains | LinePreviewGains,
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
