"""The paper's experiments as data: references, run lengths, the sensor-step disturbance,
the paper's figures and the metric windows.

Every value comes from the Rust core (``pneu_core::scenario``), so the simulation, the
reproduction report, the tuner and the benchmarks read one source. Units are SI (s, m, Pa).

- ``REFERENCES``: the named references, in report order; ``TRACKING`` the three tracking
  references of the paper's Fig. 5-8 (the ones with experimental figures).
- ``TITLES``: a short title of each named reference, for figures and tables.
- ``DURATIONS``: run length of each named reference, s.
- ``DISTURBANCE_STEP``: ``(start, end, offset)`` of the paper's Fig. 9 sensor step (s, s, m).
- ``PAPER_TARGETS``: reference -> ``{"max_abs_error": m, "steady_error": m}``, the figures the
  paper measured on its rig (section 4, gel phantom).
- ``STEADY_START``: start of the ``steady_error`` window, s; ``OBSERVER_START``: start of the
  ``observer_error`` window, s; ``EDGE_EXCLUSION``: time excluded after each sensor-step edge
  in ``steady_error_excl_edges``, s.
- ``DT``: the control period, s; ``OBSERVER_INIT``: the observer's default start, Pa.
- ``SATURATION_LIMIT``: the largest ``valve_saturation`` a target allows (fraction of steps);
  ``COMMAND_VARIATION_LIMIT`` the largest ``command_variation`` (V/s).
- ``HIFI_TARGET_FACTOR``: the allowance on the paper's figures on the high-fidelity plant
  (1.5: its line has waves); ``MISMATCH_TARGET_FACTOR`` the allowance with a controller model
  that is not the truth (2).
"""

from __future__ import annotations

from . import _core

_S = _core.SCENARIOS

REFERENCES: tuple[str, ...] = tuple(_S["references"])
TITLES: dict[str, str] = {name: s["title"] for name, s in _S["references"].items()}
DURATIONS: dict[str, float] = {name: float(s["duration"]) for name, s in _S["references"].items()}
TRACKING: tuple[str, ...] = tuple(n for n, s in _S["references"].items() if s["paper"] is not None)
PAPER_TARGETS: dict[str, dict[str, float]] = {
    n: dict(s["paper"]) for n, s in _S["references"].items() if s["paper"] is not None
}
DISTURBANCE_STEP: tuple[float, float, float] = tuple(_S["references"]["disturbance"]["sensor_step"])
STEADY_START: float = _S["steady_start"]
OBSERVER_START: float = _S["observer_start"]
EDGE_EXCLUSION: float = _S["edge_exclusion"]
DT: float = _S["dt"]
OBSERVER_INIT: float = _S["observer_init"]
SATURATION_LIMIT: float = _S["saturation_limit"]
COMMAND_VARIATION_LIMIT: float = _S["command_variation_limit"]
HIFI_TARGET_FACTOR: float = _S["hifi_target_factor"]
MISMATCH_TARGET_FACTOR: float = _S["mismatch_target_factor"]

__all__ = [
    "COMMAND_VARIATION_LIMIT",
    "DISTURBANCE_STEP",
    "DT",
    "DURATIONS",
    "EDGE_EXCLUSION",
    "HIFI_TARGET_FACTOR",
    "MISMATCH_TARGET_FACTOR",
    "OBSERVER_INIT",
    "OBSERVER_START",
    "PAPER_TARGETS",
    "REFERENCES",
    "SATURATION_LIMIT",
    "STEADY_START",
    "TITLES",
    "TRACKING",
]
