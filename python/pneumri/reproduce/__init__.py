"""Reproduction of the paper's section 4 (figures 4-9) in simulation.

Runs the four scenarios of docs/scenarios.md (``sine``, ``smooth-square``, ``periodic-4s``,
``disturbance``) with the proposed controller (``dsc``) and the comparison controller
(``no-line-compensation``, the paper's Fig. 4) on the lumped plant, in one parallel batch,
then writes the figures (PNG) and a report (``report.md``, ``report.json``) to a directory::

    pneumri reproduce --out out/          # or: python -m pneumri.reproduce --out out/
    python -c "from pneumri import reproduce; reproduce.run('out')"

The numbers in the report are the metrics computed by the core for each run (docs/scenarios.md:
``e = x - x_d`` with the true piston position), set beside the paper's experimental figures.

Modules: :mod:`.experiments` (the runs), :mod:`.figures` (matplotlib), :mod:`.report`
(table, findings, markdown), :mod:`.report_sections` (robustness, high-fidelity plant,
trade-off sections), :mod:`.job` (:func:`run`), :mod:`.cli` (``pneumri reproduce``).
"""

from __future__ import annotations

from ..scenarios import DT, EDGE_EXCLUSION, OBSERVER_INIT, REFERENCES, TRACKING
from .cli import add_arguments, execute, main
from .experiments import (
    CL_AMPLITUDE,
    CL_FREQS,
    CONTROLLER_LABELS,
    CONTROLLERS,
    HIFI_LABELS,
    HIFI_VARIANTS,
    LINE_FREQS,
    PAPER,
    PLANT,
    PRESET_NAMES,
    QUICK_SCALE,
    closed_loop_response,
    durations,
    resolve_gains,
    run_kwargs,
    tradeoff,
)
from .figures import COLORS, FIGURES, TITLES
from .job import run
from .report import METRICS, SI_UNITS

__all__ = [
    "CL_AMPLITUDE",
    "CL_FREQS",
    "COLORS",
    "CONTROLLERS",
    "CONTROLLER_LABELS",
    "DT",
    "EDGE_EXCLUSION",
    "FIGURES",
    "HIFI_LABELS",
    "HIFI_VARIANTS",
    "LINE_FREQS",
    "METRICS",
    "OBSERVER_INIT",
    "PAPER",
    "PLANT",
    "PRESET_NAMES",
    "QUICK_SCALE",
    "REFERENCES",
    "SI_UNITS",
    "TITLES",
    "TRACKING",
    "add_arguments",
    "closed_loop_response",
    "durations",
    "execute",
    "main",
    "resolve_gains",
    "run",
    "run_kwargs",
    "tradeoff",
]
