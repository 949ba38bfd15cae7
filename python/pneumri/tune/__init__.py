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

Modules: ``spaces`` (the search spaces and the robustness corners), ``scoring`` (the
cases and the objective), ``search`` (:func:`tune`), ``held_out`` (:func:`robustness` on
plants and references not trained on) and ``cli`` (``pneumri tune``).
"""

from .cli import main
from .held_out import ROBUSTNESS_RANGES, held_out_references, robustness, spread
from .scoring import PAPER_TARGETS, PlantCase, evaluate, score_runs
from .search import MAX_BUDGET, MAX_POPULATION, METHODS, TuneResult, tune
from .spaces import (
    DEFAULT_CORNERS,
    DSC_LINE_EXTENSIONS_SPACE,
    DSC_SPACE,
    LINE_PREVIEW_SPACE,
    PAPER_LAW_SPACE,
    training_plants,
)

__all__ = [
    "DEFAULT_CORNERS",
    "DSC_LINE_EXTENSIONS_SPACE",
    "DSC_SPACE",
    "LINE_PREVIEW_SPACE",
    "MAX_BUDGET",
    "MAX_POPULATION",
    "METHODS",
    "PAPER_LAW_SPACE",
    "PAPER_TARGETS",
    "ROBUSTNESS_RANGES",
    "PlantCase",
    "TuneResult",
    "evaluate",
    "held_out_references",
    "main",
    "robustness",
    "score_runs",
    "spread",
    "training_plants",
    "tune",
]
