"""Type stub of the Rust extension module ``pneumri._core``."""

from typing import Any, TypeAlias, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "CONTROLLER_NAMES",
    "DEFAULT_CONTROLLER",
    "DEFAULT_INTEGRATORS",
    "DEFAULT_REL_STEP",
    "FAULT_FLAGS",
    "HIFI_DEFAULTS",
    "HIFI_FIELDS",
    "INTEGRATOR_NAMES",
    "LINE_PREVIEW_SIGNALS",
    "MAX_STEPS",
    "PLANT_NAMES",
    "REFERENCE_NAMES",
    "SCENARIOS",
    "SIGNALS",
    "Controller",
    "DscGains",
    "LinePreviewGains",
    "MeasurementError",
    "ParameterError",
    "Plant",
    "PlantParams",
    "RunSpec",
    "SimulationError",
    "_dsc_gains_from_state",
    "_line_preview_gains_from_state",
    "_plant_params_from_state",
    "_restore_controller",
    "_restore_plant",
    "frequency_response",
    "gains_for",
    "line_state_windows",
    "linearize",
    "open_loop",
    "open_loop_windows",
    "reference_samples",
    "simulate",
    "simulate_many",
]

#: Plant-period warning counters: substep_cap, max_substeps, total_substeps.
_Warnings: TypeAlias = dict[str, int]
#: ``(kind, h_lambda, n_min, n_max)``; ``None`` entries take the plant's defaults.
_IntegratorArg: TypeAlias = tuple[str, float | None, int | None, int | None]

#: The signals a run of the DSC or the comparison law records, in row order.
SIGNALS: list[str]
#: The signals a run of the line-preview law records (``p_a_rec`` for the estimates).
LINE_PREVIEW_SIGNALS: list[str]
#: The integrator schemes by name.
INTEGRATOR_NAMES: list[str]
REFERENCE_NAMES: list[str]
CONTROLLER_NAMES: list[str]
DEFAULT_CONTROLLER: str
PLANT_NAMES: list[str]
#: The controller's fault flags, name -> bit (all 8).
FAULT_FLAGS: dict[str, int]
#: Plant name -> its default integrator ``(kind, h_lambda, n_min, n_max)``.
DEFAULT_INTEGRATORS: dict[str, tuple[str, float, int, int]]
#: Default relative step of the high-fidelity plant's central differences (``linearize``).
DEFAULT_REL_STEP: float
#: Most control steps a run may take.
MAX_STEPS: int
HIFI_FIELDS: list[str]
HIFI_DEFAULTS: dict[str, float]
#: The scenario definitions: ``references`` (name -> title, duration, sensor_step, paper),
#: ``dt``, ``observer_init``, ``steady_start``, ``observer_start``, ``edge_exclusion``,
#: ``saturation_limit``.
SCENARIOS: dict[str, Any]

class ParameterError(ValueError):
    field: str
    value: str
    allowed: str

class MeasurementError(ValueError):
    fault: int

class SimulationError(RuntimeError):
    time: float
    signal: str
    run: int | None

@final
class PlantParams:
    fields: list[str]
    m: float
    A_a: float
    A_b: float
    A_r: float
    R: float
    T_s: float
    p_s: float
    p_0: float
    p_b: float
    V_a0: float
    L_c: float
    V_l: float
    A_l: float
    D_l: float
    L_l: float
    mu: float
    C_1: float
    C_d0: float
    C_d1: float
    p_r: float
    A_max: float
    b: float
    F_f: float
    d_f: float
    def __new__(cls, **overrides: float) -> PlantParams: ...
    def replace(self, **overrides: float) -> PlantParams: ...
    def to_dict(self) -> dict[str, float]: ...
    def rest_pressure(self) -> float: ...

@final
class DscGains:
    fields: list[str]
    presets: list[str]
    k1: float
    tau1: float
    k2: float
    h1: float
    eta1: float
    tau2: float
    k3: float
    tau3: float
    k4: float
    gamma1: float
    gamma2: float
    gamma3: float
    b_hat0: float
    b_min: float
    b_max: float
    F_f_hat0: float
    F_f_min: float
    F_f_max: float
    d_f_hat0: float
    d_f_min: float
    d_f_max: float
    omega_v: float
    friction_ref: float
    friction_lead: float
    obs_injection: float
    ref_lead: float
    notch_freq: float
    notch_q: float
    stale_time: float
    def __new__(cls, **overrides: float) -> DscGains: ...
    @staticmethod
    def preset(name: str, **overrides: float) -> DscGains: ...
    def replace(self, **overrides: float) -> DscGains: ...
    def to_dict(self) -> dict[str, float]: ...

@final
class LinePreviewGains:
    fields: list[str]
    preview: float
    preview_lag: float
    friction_preview: float
    friction_width: float
    impedance: float
    pv_filter: float
    flow_ff: float
    kp: float
    kd: float
    ki: float
    model_scaling: float
    model_lag: float
    feedback_estimate: float
    omega_v: float
    est_delay: float
    est_bandwidth: float
    est_memory: float
    est_v_min: float
    est_prior: float
    est_dead_zone: float
    est_line_drop: float
    est_rate_gate: float
    b_spread: float
    F_f_spread: float
    d_f_spread: float
    b_min: float
    b_max: float
    F_f_min: float
    F_f_max: float
    d_f_min: float
    d_f_max: float
    notch_freq: float
    notch_q: float
    stale_time: float
    def __new__(cls, **overrides: float) -> LinePreviewGains: ...
    def replace(self, **overrides: float) -> LinePreviewGains: ...
    def to_dict(self) -> dict[str, float]: ...

_Gains: TypeAlias = DscGains | LinePreviewGains

@final
class RunSpec:
    @property
    def steps(self) -> int: ...
    @property
    def controller(self) -> str: ...
    def __new__(
        cls,
        reference: str,
        *,
        arrays: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]
        | None = None,
        sensor_step: tuple[float, float, float] | None = None,
        dropout: tuple[float, float] | None = None,
        supply_sag: tuple[float, float, float] | None = None,
        valve_stuck: tuple[float, float] | None = None,
        controller: str | None = None,
        plant: str = "lumped",
        hifi: dict[str, float] | None = None,
        params: PlantParams | None = None,
        model: PlantParams | None = None,
        gains: _Gains | dict[str, float] | None = None,
        duration: float = 10.0,
        observer_init: float = 2.0e5,
        dt: float = 1e-3,
        record: bool = True,
        integrator: _IntegratorArg | None = None,
    ) -> RunSpec: ...

@final
class Controller:
    p_a_hat: float
    p_l_hat: float
    p_a_rec: float
    v_hat: float
    b_hat: float
    F_f_hat: float
    d_f_hat: float
    A_u: float
    fault: int
    dt: float
    state: dict[str, Any]
    @property
    def controller(self) -> str: ...
    @property
    def gains(self) -> _Gains: ...
    def __new__(
        cls,
        model: PlantParams | None = None,
        gains: _Gains | dict[str, float] | None = None,
        *,
        controller: str | None = None,
        dt: float | None = None,
        observer_init: float | None = None,
        strict: bool | None = None,
    ) -> Controller: ...
    @property
    def measures(self) -> str: ...
    @property
    def preview_steps(self) -> tuple[int, int] | None: ...
    def step(
        self,
        x: float,
        p: float,
        x_d: float,
        dx_d: float,
        ddx_d: float | None = None,
        *,
        ahead: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None,
    ) -> float: ...
    def reset(self) -> None: ...
    def state_bytes(self) -> bytes: ...
    def restore(self, data: bytes) -> None: ...

@final
class Plant:
    state: tuple[float, float, float, float]
    t: float
    def __new__(
        cls,
        params: PlantParams | None = None,
        state0: tuple[float, float, float, float] | None = None,
        *,
        dt: float | None = None,
        plant: str = "lumped",
        hifi: dict[str, float] | None = None,
    ) -> Plant: ...
    @property
    def plant(self) -> str: ...
    @property
    def warnings(self) -> dict[str, int]: ...
    def step(self, u: float) -> tuple[float, float]: ...
    def measure(self) -> tuple[float, float]: ...
    def state_bytes(self) -> bytes: ...
    def restore(self, data: bytes) -> None: ...

#: ``(trace or None, metrics, warnings, signals or None)``.
_RunResult: TypeAlias = tuple[
    npt.NDArray[np.float64] | None, dict[str, Any], _Warnings, list[str] | None
]

def simulate(spec: RunSpec) -> _RunResult: ...
def simulate_many(
    specs: list[RunSpec], workers: int | None = None, return_errors: bool = False
) -> list[_RunResult | Exception]: ...
def gains_for(
    controller: str | None = None, gains: _Gains | dict[str, float] | None = None
) -> _Gains: ...
def open_loop(
    u: npt.NDArray[np.float64],
    params: PlantParams | None = None,
    state0: tuple[float, float, float, float] | None = None,
    dt: float = 1e-3,
    integrator: _IntegratorArg | None = None,
    *,
    plant: str = "lumped",
    hifi: dict[str, float] | None = None,
    x0: float = 0.0,
) -> dict[str, Any]: ...
def frequency_response(
    freqs: npt.NDArray[np.float64],
    *,
    plant: str = "high-fidelity",
    hifi: dict[str, float] | None = None,
    params: PlantParams | None = None,
    amplitude_u: float = 0.3,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
def linearize(plant: Plant, u: float, rel_step: float = ...) -> dict[str, Any]: ...
def reference_samples(
    name: str, n: int, dt: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
def _plant_params_from_state(state: dict[str, float]) -> PlantParams: ...
def _dsc_gains_from_state(state: dict[str, float]) -> DscGains: ...
def _line_preview_gains_from_state(state: dict[str, float]) -> LinePreviewGains: ...
def _restore_controller(
    params: PlantParams,
    gains: _Gains,
    controller: str,
    dt: float,
    observer_init: float,
    strict: bool,
    state: bytes,
) -> Controller: ...
def _restore_plant(
    params: PlantParams,
    dt: float,
    state: bytes,
    plant: str = "lumped",
    hifi: dict[str, float] | None = None,
) -> Plant: ...
def line_state_windows(
    u: npt.NDArray[np.float64],
    x: npt.NDArray[np.float64],
    v: npt.NDArray[np.float64],
    p_v: npt.NDArray[np.float64],
    starts: list[int],
    window: int,
    init: list[tuple[float, float, float, float]],
    params: PlantParams | None = None,
    dt: float = 1e-3,
    integrator: _IntegratorArg | None = None,
    *,
    plant: str = "lumped",
    hifi: dict[str, float] | None = None,
    workers: int | None = None,
    burn_in: int | None = None,
    offsets: list[float] | None = None,
    tau: float = 0.0,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
def open_loop_windows(
    u: npt.NDArray[np.float64],
    starts: list[int],
    window: int,
    states: list[tuple[float, float, float, float]],
    params: PlantParams | None = None,
    dt: float = 1e-3,
    integrator: _IntegratorArg | None = None,
    *,
    plant: str = "lumped",
    hifi: dict[str, float] | None = None,
    workers: int | None = None,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
