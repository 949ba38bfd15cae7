"""System identification: from a rig's log to the ``PlantParams`` of its model.

Three parts (docs/identification.md walks through them), one module each:

- :func:`excitation` (module ``design``) designs what to send to the rig: valve voltages
  for open-loop pressure tests (``"steps"``, ``"chirp"``, ``"multisine"``) and references
  for a closed-loop log (``"ramps"``, ``"closed-loop"``), each with its stated guarantees.
- :func:`simulate_log` (``design``) records such a log on a simulated plant (the rehearsal
  of a rig session, and what the tests fit), with the high-fidelity plant's sensor noise.
- :func:`identify` (``fit``) fits chosen ``PlantParams`` fields to a log of ``t, u, x,
  p_v`` (and ``p_a`` where a test bench has that sensor) by **multiple shooting**: the log
  is cut into short windows (0.25 s by default), each window is simulated through the Rust
  core from the state measured at its start (``shooting``), and
  ``scipy.optimize.least_squares`` minimises the weighted prediction errors of ``x`` and
  ``p_v`` over all windows; the standard errors and refusals are ``covariance``'s, the
  :class:`IdentificationResult` is ``result``'s.

Logs and parameter files are read by ``logs`` (:func:`load_log`, :func:`load_params`).

Why multiple shooting: open loop, this piston is nearly neutrally stable (chamber A is a
small volume behind a large line, a weak gas spring), so a replay of a whole closed-loop
log's voltages (output error) drifts to an end stop within seconds for any parameter
error, and its cost is then flat or discontinuous in the parameters. Restarting every
window from the measured state bounds the drift to what a window can accumulate, keeps
the cost smooth, and does not need the controller (a log recorded under any controller,
or by hand, is fitted the same way). The unmeasured states at a window's start are
estimated consistently with the model: ``v`` from a local quadratic fit of the measured
positions, ``p_l`` from the measured ``p_v`` (the lumped plant's valve port sees the
line's mean pressure) and ``p_a`` from the chamber's quasi-steady balance (Eq. 2 with
``dp_a/dt = 0``: the lumped chamber follows the line within about 0.4 ms, so a free
``p_a`` per window would not be determined) or from the measured ``p_a`` when the log has
it.
"""

from .._core import ParameterError
from .design import EXCITATION_KINDS, MAX_SAMPLES, Excitation, excitation, simulate_log
from .fit import (
    ADEQUACY_FACTOR,
    DEFAULT_FIELDS,
    VALVE_LINE_FIELDS,
    identify,
)
from .fit import MOTION_SPEED as MOTION_SPEED  # public, not in __all__ (as before)
from .logs import LOG_COLUMNS, load_log, load_params
from .result import IdentificationResult, ModelInadequacyWarning
from .shooting import DEFAULT_WEIGHTS, START_MODES, Prediction, predict

__all__ = [
    "ADEQUACY_FACTOR",
    "DEFAULT_FIELDS",
    "DEFAULT_WEIGHTS",
    "EXCITATION_KINDS",
    "LOG_COLUMNS",
    "MAX_SAMPLES",
    "START_MODES",
    "VALVE_LINE_FIELDS",
    "Excitation",
    "IdentificationResult",
    "ModelInadequacyWarning",
    "Prediction",
    "excitation",
    "identify",
    "load_log",
    "load_params",
    "predict",
    "simulate_log",
]

# ParameterError is what a refusal raises: a ValueError with .field, .value, .allowed.
assert issubclass(ParameterError, ValueError)
