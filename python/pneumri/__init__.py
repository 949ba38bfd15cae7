"""pneumri: pneumatic servo actuators with long transmission lines.

Simulation and control of the MRI-compatible needle-insertion cylinder of "Pressure
Observer Based Adaptive Dynamic Surface Control of Pneumatic Actuator with Long
Transmission Lines", in a Rust core (``pneumri._core``): the lumped plant (line as an
intermediate chamber) and a high-fidelity one, and three controllers. The default
controller (:data:`DEFAULT_CONTROLLER`) is ``"line-preview"``, an extension built for a
line with waves (docs/controllers.md); the paper's pressure-observer adaptive dynamic
surface controller and the comparison law of its Fig. 4 are selectable with
``controller="dsc"`` and ``controller="no-line-compensation"``.

Quick start::

    import pneumri
    res = pneumri.simulate("sine")
    print(res.metrics["max_abs_error"])      # m
    res.x, res.x_d, res.p_a, res.u           # numpy arrays, one sample per 1 ms step
    res.signals                              # the recorded signals' names
"""

from ._api import (
    FAULTS,
    FrequencyResponse,
    OpenLoopResult,
    Reference,
    SimulationResult,
    frequency_response,
    open_loop,
    simulate,
    simulate_many,
)
from ._core import (
    CONTROLLER_NAMES,
    DEFAULT_CONTROLLER,
    FAULT_FLAGS,
    HIFI_DEFAULTS,
    HIFI_FIELDS,
    LINE_PREVIEW_SIGNALS,
    PLANT_NAMES,
    REFERENCE_NAMES,
    SIGNALS,
    Controller,
    DscGains,
    LinePreviewGains,
    MeasurementError,
    ParameterError,
    Plant,
    PlantParams,
    SimulationError,
)

__all__ = [
    "CONTROLLER_NAMES",
    "DEFAULT_CONTROLLER",
    "FAULTS",
    "FAULT_FLAGS",
    "HIFI_DEFAULTS",
    "HIFI_FIELDS",
    "LINE_PREVIEW_SIGNALS",
    "PLANT_NAMES",
    "REFERENCE_NAMES",
    "SIGNALS",
    "Controller",
    "DscGains",
    "FrequencyResponse",
    "LinePreviewGains",
    "MeasurementError",
    "OpenLoopResult",
    "ParameterError",
    "Plant",
    "PlantParams",
    "Reference",
    "SimulationError",
    "SimulationResult",
    "frequency_response",
    "open_loop",
    "simulate",
    "simulate_many",
]

__version__ = "0.1.0"

# The submodules, available after ``import pneumri``. ``pneumri.sweep`` is the sweep
# package and is callable: ``pneumri.sweep(space, ...)`` is ``pneumri.sweep.sweep(space, ...)``.
from . import benchmark, identification, reproduce, scenarios, sweep, tune
from .commissioning import CommissionError, CommissionResult, commission
from .fmu import export_fmu
from .gains_file import GainsFile, load_gains, save_gains
from .identification import (
    Excitation,
    IdentificationResult,
    excitation,
    identify,
    load_params,
    simulate_log,
)
from .linear import LinearModel, linearize
from .sweep import MonteCarlo, SweepInterrupted

__all__ += [
    "CommissionError",
    "CommissionResult",
    "Excitation",
    "GainsFile",
    "IdentificationResult",
    "LinearModel",
    "MonteCarlo",
    "SweepInterrupted",
    "benchmark",
    "commission",
    "excitation",
    "export_fmu",
    "identification",
    "identify",
    "linearize",
    "load_gains",
    "load_params",
    "reproduce",
    "save_gains",
    "scenarios",
    "simulate_log",
    "sweep",
    "tune",
]


def __getattr__(name: str):
    """``pneumri.gym`` on first use: the Gymnasium environment needs the ``gym`` extra
    (``pip install 'pneumri[gym]'``), so a plain ``import pneumri`` does not import it."""
    if name == "gym":
        import importlib

        try:
            return importlib.import_module(".gym", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != "gymnasium":
                raise
            raise ModuleNotFoundError(
                "pneumri.gym needs gymnasium: pip install 'pneumri[gym]'", name="gymnasium"
            ) from exc
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
