"""The simulation API over the Rust core: references, faults, ``simulate``,
``simulate_many``, ``open_loop``, ``frequency_response`` and their results (the
argument checks are :mod:`pneumri.validation`'s)."""

from __future__ import annotations

import inspect
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from . import _core
from ._core import DscGains, LinePreviewGains, ParameterError, PlantParams
from .results import (  # re-exported: they are part of this module's API
    FrequencyResponse,
    OpenLoopResult,
    SimulationResult,
)
from .scenarios import DISTURBANCE_STEP, DT, OBSERVER_INIT
from .scenarios import DURATIONS as DEFAULT_DURATIONS
from .validation import (
    TRACE_BYTES_PER_STEP,
    check_memory,
    controller_model,
    error,
    float_array,
    hifi_options,
    integrator_spec,
    plant_params_arg,
    real,
    worker_count,
)


class Reference:
    """A reference trajectory: one of the named references of docs/scenarios.md
    (``"sine"``, ``"smooth-square"``, ``"periodic-4s"``, ``"disturbance"``), or sampled
    arrays (:meth:`from_arrays`). Named references have analytic derivatives."""

    NAMES = tuple(_core.REFERENCE_NAMES)

    def __init__(self, name: str):
        if not isinstance(name, str) or name not in self.NAMES:
            raise error(
                "reference", name, f"one of {', '.join(self.NAMES)} (or Reference.from_arrays)"
            )
        self.name = name
        self._arrays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._dt: float | None = None

    @classmethod
    def from_arrays(cls, t, x_d, dx_d=None, ddx_d=None) -> Reference:
        """A reference sampled at the control period: ``t`` must start at 0 and be evenly
        spaced; missing derivatives are computed by second-order finite differences."""
        t = float_array("t", t)
        x = float_array("x_d", x_d)
        if t.shape != x.shape:
            raise error("x_d", f"length {x.size}", f"the length of t, {t.size}")
        if t.size < 2:
            raise error("t", f"length {t.size}", "at least 2 samples")
        dt = float(t[1] - t[0])
        if not dt > 0:
            raise error("t", f"step {dt}", "increasing, evenly spaced times")
        if abs(t[0]) > 1e-9 * dt:
            raise error("t[0]", float(t[0]), "0 (references start at t = 0)")
        steps = np.diff(t)
        worst = int(np.argmax(np.abs(steps - dt)))
        if abs(steps[worst] - dt) > 1e-6 * dt:
            raise error(
                f"t[{worst + 1}]", float(t[worst + 1]), f"evenly spaced samples (step {dt} s)"
            )
        edge = 2 if x.size >= 3 else 1
        with np.errstate(over="ignore", invalid="ignore"):  # refused below if not finite
            dx = np.gradient(x, dt, edge_order=edge) if dx_d is None else float_array("dx_d", dx_d)
            ddx = (
                np.gradient(dx, dt, edge_order=edge)
                if ddx_d is None
                else float_array("ddx_d", ddx_d)
            )
        for name, arr in (("dx_d", dx), ("ddx_d", ddx)):
            if arr.shape != x.shape:
                raise error(name, f"length {arr.size}", f"the length of x_d, {x.size}")
            if not np.all(np.isfinite(arr)):
                # Finite differences of huge positions overflow (x_d of 1e305 m).
                bad = int(np.argmax(~np.isfinite(arr)))
                raise error(
                    f"{name}[{bad}]",
                    float(arr[bad]),
                    "finite: the finite differences of x_d overflow; a reference in metres",
                )
        ref = cls.__new__(cls)
        ref.name = "arrays"
        ref._arrays = (x, np.ascontiguousarray(dx), np.ascontiguousarray(ddx))
        ref._dt = dt
        return ref

    @property
    def default_duration(self) -> float:
        """Run length used when ``simulate`` is given none, s."""
        if self._arrays is not None:
            return self._arrays[0].size * self._dt
        return DEFAULT_DURATIONS[self.name]

    @property
    def sensor_step(self) -> tuple[float, float, float] | None:
        """``(start, end, offset)`` of the position-sensor step of this scenario, if any."""
        return DISTURBANCE_STEP if self.name == "disturbance" else None

    def sample(self, duration: float | None = None, dt: float = DT):
        """``(t, x_d, dx_d, ddx_d)`` at the control instants of a run (``dt`` in (0, 0.01]
        s, at most ``MAX_STEPS`` samples)."""
        dt = real("dt", dt, "a control period in (0, 0.01] s")
        if not 0 < dt <= 0.01:
            raise error("dt", dt, "a control period in (0, 0.01] s")
        duration = (
            self.default_duration
            if duration is None
            else real("duration", duration, "a run length in s")
        )
        if duration < 0:
            raise error("duration", duration, "a run length >= 0 s")
        ratio = duration / dt
        if not ratio <= _core.MAX_STEPS:
            raise error(
                "duration",
                duration,
                f"at most {_core.MAX_STEPS:.0e} samples (duration / dt, dt = {dt} s)",
            )
        steps = round(ratio)
        check_memory("duration", duration, 4 * 8 * steps, "a sample")
        n = steps
        if self._arrays is not None:
            x, dx, ddx = (a[:n] for a in self._arrays)
        else:
            x, dx, ddx = _core.reference_samples(self.name, n, dt)
        return np.arange(len(x)) * dt, x, dx, ddx

    def __repr__(self) -> str:
        if self._arrays is None:
            return f"Reference({self.name!r})"
        return f"Reference.from_arrays(<{self._arrays[0].size} samples at {self._dt} s>)"


#: Fault options of ``simulate(faults=...)``: name -> the tuple it takes.
FAULTS = {
    "sensor_step": "(start, end, offset): offset in m added to the position reading",
    "dropout": "(start, end): the position reading freezes at its last value",
    "supply_sag": "(start, end, p_s): the supply falls to p_s Pa (the controller is not told)",
    "valve_stuck": "(start, end): the valve keeps the voltage it had when the window opened",
}


def _faults(faults, reference: Reference) -> dict[str, tuple | None]:
    out: dict[str, tuple | None] = dict.fromkeys(FAULTS)
    out["sensor_step"] = reference.sensor_step
    if faults is None:
        return out
    if not isinstance(faults, Mapping):
        raise error("faults", faults, "a dict with keys " + ", ".join(FAULTS))
    sizes = {"sensor_step": 3, "dropout": 2, "supply_sag": 3, "valve_stuck": 2}
    for name, value in faults.items():
        if name not in FAULTS:
            raise error(f"faults.{name}", value, "one of " + ", ".join(FAULTS))
        if value is None:
            out[name] = None
            continue
        try:
            tup = tuple(float(v) for v in value)
        except (TypeError, ValueError) as exc:
            raise error(f"faults.{name}", value, FAULTS[name]) from exc
        if len(tup) != sizes[name] or not all(math.isfinite(v) for v in tup):
            raise error(f"faults.{name}", value, FAULTS[name])
        out[name] = tup
    return out


def run_spec(
    reference: str | Reference,
    *,
    controller: str = _core.DEFAULT_CONTROLLER,
    plant: str = "lumped",
    params: PlantParams | Mapping[str, float] | None = None,
    model: PlantParams | Mapping[str, float] | None = None,
    gains: DscGains | LinePreviewGains | Mapping[str, float] | None = None,
    duration: float | None = None,
    observer_init: float = OBSERVER_INIT,
    dt: float = DT,
    record: bool = True,
    integrator=None,
    faults=None,
    hifi=None,
):
    """The checked arguments of :func:`simulate` as a core ``RunSpec``, with the labels
    ``(reference, controller, plant)`` of its result (``ParameterError`` naming the field)."""
    if isinstance(reference, str):
        reference = Reference(reference)
    elif not isinstance(reference, Reference):
        raise error(
            "reference", type(reference).__name__, "a reference name or a pneumri.Reference"
        )
    params = plant_params_arg("params", params)
    model = controller_model(model, params)
    if not isinstance(controller, str):
        raise error("controller", controller, f"one of {', '.join(_core.CONTROLLER_NAMES)}")
    if isinstance(gains, Mapping):
        # The law's gains by name, each refused unless the chosen law has it (core rule).
        gains = _core.gains_for(controller, dict(gains))
    elif gains is not None and not isinstance(gains, (DscGains, LinePreviewGains)):
        raise error(
            "gains",
            type(gains).__name__,
            "a pneumri.DscGains (dsc, no-line-compensation), a pneumri.LinePreviewGains "
            "(line-preview), a dict of fields, or None",
        )
    dt = real("dt", dt)
    observer_init = real("observer_init", observer_init)
    if duration is None:
        duration = reference.default_duration
    else:
        duration = real("duration", duration, "a run length in s")
    if isinstance(record, (bool, np.bool_)):
        record = bool(record)
    else:
        raise error("record", record, "True or False")
    if reference._dt is not None and abs(reference._dt - dt) > 1e-9 * dt:
        raise error(
            "reference",
            f"sampled every {reference._dt} s",
            f"samples at the control period dt = {dt} s",
        )
    if not isinstance(controller, str):
        raise error("controller", controller, f"one of {', '.join(_core.CONTROLLER_NAMES)}")
    if not isinstance(plant, str):
        raise error("plant", plant, f"one of {', '.join(_core.PLANT_NAMES)}")
    spec = _core.RunSpec(
        reference.name,
        arrays=reference._arrays,
        hifi=hifi_options(hifi),
        **_faults(faults, reference),
        controller=controller,
        plant=plant,
        params=params,
        model=model,
        gains=gains,
        duration=float(duration),
        observer_init=float(observer_init),
        dt=float(dt),
        record=record,
        integrator=integrator_spec(integrator),
    )
    if record:
        check_memory(
            "duration", duration, TRACE_BYTES_PER_STEP * spec.steps, "a recorded run (record=True)"
        )
    return spec, (reference.name, controller, plant)


def _result(raw, labels) -> SimulationResult:
    trace, metrics, warnings, signals = raw
    return SimulationResult(
        metrics=metrics,
        trace=trace,
        reference=labels[0],
        controller=labels[1],
        plant=labels[2],
        warnings=warnings,
        signals=tuple(
            signals
            if signals is not None
            else _core.LINE_PREVIEW_SIGNALS
            if labels[1] == "line-preview"
            else _core.SIGNALS
        ),
    )


def simulate(
    reference: str | Reference,
    *,
    controller: str = _core.DEFAULT_CONTROLLER,
    plant: str = "lumped",
    params: PlantParams | Mapping[str, float] | None = None,
    model: PlantParams | Mapping[str, float] | None = None,
    gains: DscGains | LinePreviewGains | Mapping[str, float] | None = None,
    duration: float | None = None,
    observer_init: float = OBSERVER_INIT,
    dt: float = DT,
    record: bool = True,
    integrator=None,
    faults=None,
    hifi=None,
) -> SimulationResult:
    """Runs one closed loop in Rust (GIL released).

    ``reference`` is a name of ``Reference.NAMES`` or a :class:`Reference`; ``controller``
    ``"line-preview"`` (the default: an extension built for a line with waves, see
    docs/controllers.md), ``"dsc"`` (the paper's) or ``"no-line-compensation"`` (paper
    Fig. 4); ``params`` (the true plant) and ``gains`` default to the model documentation's
    values (``gains`` is the chosen law's: a :class:`DscGains` for ``"dsc"`` and
    ``"no-line-compensation"``, a :class:`LinePreviewGains` for ``"line-preview"``, or a dict
    of that law's fields; a field the law does not have is refused, named as the other
    law's gain when it is one); ``model`` is the controller's model of the plant: ``None`` (it knows the
    truth), a ``PlantParams``, or a dict of the fields that differ from ``params``
    (``{"L_l": 11.0}``: the controller believes in a 10 % longer line; the DSC never uses
    its ``b``, ``F_f``, ``d_f`` and adapts its own estimates from ``gains``, the
    line-preview controller starts its estimates of ``b`` and ``F_f`` from them);
    ``duration`` defaults to the scenario's (10 s, 40 s for ``"disturbance"``);
    ``observer_init`` is the DSC observer's start for both pressures, Pa (the other
    controllers have no observer: a value other than the default is refused for them); ``dt`` the control period, s. ``record=False`` computes the metrics only.
    ``integrator`` selects the plant scheme (default RK4 with the stiffness substep rule;
    ``("rk4-fixed", n)`` for n equal substeps per period; the high-fidelity plant takes
    RK4 only). The result's ``warnings`` count the periods whose substep count hit the cap. ``faults`` injects rig faults,
    a dict of :data:`FAULTS` entries, e.g. ``{"dropout": (4.0, 4.2), "supply_sag": (5.0,
    7.0, 4e5), "valve_stuck": (6.0, 6.1), "sensor_step": (3.0, 4.0, 0.01)}``.
    ``plant="high-fidelity"`` runs the plant of docs/model.md section 10 (distributed line,
    polytropic chamber, spool lag, sensor noise); ``hifi`` overrides its options
    (``pneumri.HIFI_DEFAULTS``), e.g. ``{"n_segments": 40, "turbulence": 0}``.

    Raises :class:`ParameterError` for bad input (naming the field: a value of the wrong
    type, out of range, a run of more than ``10**9`` steps, or a recorded trace larger
    than the memory), :class:`SimulationError` if the run goes non-finite (naming the time
    and the signal), and ``KeyboardInterrupt`` on Ctrl-C (checked every few hundred
    steps)."""
    spec, labels = run_spec(
        reference,
        controller=controller,
        plant=plant,
        params=params,
        model=model,
        gains=gains,
        duration=duration,
        observer_init=observer_init,
        dt=dt,
        record=record,
        integrator=integrator,
        faults=faults,
        hifi=hifi,
    )
    return _result(_core.simulate(spec), labels)


def simulate_many(
    runs: Iterable[Mapping[str, Any]], *, workers: int | None = None, errors: str = "raise"
) -> list[Any]:
    """Runs many closed loops in parallel in Rust (rayon, GIL released).

    ``runs`` is a sequence of dicts of :func:`simulate` keyword arguments (``reference``
    included). Every run is validated before any starts. The results, in order, equal
    those of calling :func:`simulate` one by one, bit for bit, for any ``workers``
    (``None``: all cores; an int in ``[1, 2**32]``; never more threads than runs or cores
    are started).

    ``errors="raise"`` (default): the first failed run's :class:`ParameterError` or
    :class:`SimulationError` is raised (naming the run) and no result is returned.
    ``errors="return"``: every run is kept; a run that failed, in validation or while
    running, has its exception (with ``.run`` = its index) in its place in the list."""
    workers = worker_count(workers)
    if not isinstance(errors, str) or errors not in ("raise", "return"):
        raise error("errors", errors, "'raise' or 'return'")
    if isinstance(runs, (str, bytes, Mapping)) or not isinstance(runs, Iterable):
        raise error("runs", type(runs).__name__, "a list of dicts of simulate() arguments")
    specs, labels, recorded = [], [], 0
    failed: dict[int, Exception] = {}
    for i, run in enumerate(runs):
        try:
            spec, lab = _many_run_spec(i, run)
        except ParameterError as exc:
            if errors == "raise":
                raise
            exc.run = i
            failed[i] = exc
            continue
        specs.append(spec)
        labels.append(lab)
        recorded += spec.steps if run.get("record", True) else 0
    if recorded:
        check_memory(
            "runs", f"{len(specs)} runs", TRACE_BYTES_PER_STEP * recorded, "recorded traces"
        )
    raws = iter(_core.simulate_many(specs, workers, errors == "return"))
    labs = iter(labels)
    out: list[Any] = []
    for i in range(len(specs) + len(failed)):
        if i in failed:
            out.append(failed[i])
            continue
        raw, lab = next(raws), next(labs)
        if isinstance(raw, BaseException):
            raw.run = i
            if raw.args:
                raw.args = (f"run {i}: {raw.args[0]}".replace(f"run {i}: run ", "run ", 1),)
            out.append(raw)
        else:
            out.append(_result(raw, lab))
    return out


def _many_run_spec(i: int, run: Any):
    """The spec of run ``i`` of :func:`simulate_many` (``ParameterError`` naming it)."""
    if not isinstance(run, Mapping):
        raise error(f"runs[{i}]", type(run).__name__, "a dict of simulate() keyword arguments")
    unknown = sorted((k for k in run if k not in SIM_KEYS), key=repr)
    if unknown:
        raise error(
            f"runs[{i}].{unknown[0]}",
            run[unknown[0]],
            f"a keyword of simulate(): {', '.join(SIM_KEYS)}",
        )
    if "reference" not in run:
        raise error(f"runs[{i}].reference", None, "a reference name or pneumri.Reference")
    kwargs = dict(run)
    try:
        return run_spec(kwargs.pop("reference"), **kwargs)
    except ParameterError as exc:
        exc.args = (f"runs[{i}]: {exc.args[0] if exc.args else exc}",)
        raise


def open_loop(
    u: Sequence[float] | np.ndarray,
    *,
    params: PlantParams | Mapping[str, float] | None = None,
    state0: Sequence[float] | None = None,
    x0: float = 0.0,
    plant: str = "lumped",
    hifi: Mapping[str, float] | None = None,
    dt: float = DT,
    integrator=None,
) -> OpenLoopResult:
    """Drives a plant with valve voltages ``u`` (V, each held for one period ``dt``, s), the
    way a voltage log recorded on a rig is replayed. ``plant`` is ``"lumped"`` or
    ``"high-fidelity"`` (with its options ``hifi``, as in :func:`simulate`, sensor noise
    included). ``state0 = (x, v, p_a, p_l)`` (m, m/s, Pa, Pa; on the high-fidelity plant a
    uniform line at ``p_l``) or, when None, at rest in force balance at ``x0`` (m). Returns
    :class:`OpenLoopResult` at ``len(u) + 1`` samples; the sensors are read once per
    sample, as the closed loop reads them, so replaying a run's ``u`` from its start state
    reproduces its plant trajectory."""
    if not isinstance(plant, str) or plant not in _core.PLANT_NAMES:
        raise error("plant", plant, f"one of {', '.join(_core.PLANT_NAMES)}")
    u = float_array("u", u)
    params = plant_params_arg("params", params)
    dt = real("dt", dt)
    if state0 is not None:
        try:
            s = np.asarray(state0, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise error("state0", state0, "a tuple (x, v, p_a, p_l) of real numbers") from None
        if s.shape != (4,):
            raise error("state0", state0, "a tuple (x, v, p_a, p_l)")
        state0 = tuple(float(v) for v in s)
    x0 = real("x0", x0)
    check_memory("u", f"{u.size} samples", 8 * 8 * (u.size + 1), "a replay")
    out = _core.open_loop(
        u,
        params,
        state0,
        dt,
        integrator_spec(integrator),
        plant=plant,
        hifi=hifi_options(hifi),
        x0=x0,
    )
    return OpenLoopResult(**out, u=u.copy(), plant=plant)


def frequency_response(
    freqs: Sequence[float] | np.ndarray,
    *,
    plant: str = "high-fidelity",
    params: PlantParams | Mapping[str, float] | None = None,
    hifi: Mapping[str, float] | None = None,
    amplitude_u: float = 0.3,
) -> FrequencyResponse:
    """Measures the line's frequency response ``p_a/p_v`` on a plant, in simulation, the way
    one would on a rig: for each frequency ``f`` in ``freqs`` (Hz, in [0.05, 1000], at most
    10000 of them) the plant
    starts at rest at mid-stroke and the valve is driven with ``u = 5 + amplitude_u
    w(sin(2 pi f t))`` V (``amplitude_u`` in (0, 5] V; the exhaust half of the swing is
    scaled so that the mean valve flow is zero), and after ``max(3, ceil(f * 1 s))``
    settling periods the fundamentals of the true ``p_a`` and ``p_v`` are fitted by least
    squares over ``max(3, ceil(f * 0.5 s))`` periods. ``plant`` is ``"high-fidelity"``
    (options ``hifi``) or ``"lumped"`` (where ``p_v = p_l``). To compare with a line model
    that closes the line with a fixed volume, hold the piston still with a very large
    ``m`` in ``params``."""
    f = float_array("freqs", freqs)
    if not isinstance(plant, str) or plant not in _core.PLANT_NAMES:
        raise error("plant", plant, f"one of {', '.join(_core.PLANT_NAMES)}")
    if isinstance(amplitude_u, bool) or not isinstance(amplitude_u, (int, float)):
        raise error("amplitude_u", amplitude_u, "a voltage amplitude in (0, 5] V")
    gain, phase = _core.frequency_response(
        f,
        plant=plant,
        hifi=hifi_options(hifi),
        params=plant_params_arg("params", params),
        amplitude_u=float(amplitude_u),
    )
    return FrequencyResponse(freqs=f, gain=gain, phase=phase, plant=plant)


#: The keyword arguments of :func:`simulate` (what a run dict of :func:`simulate_many` and a
#: sweep's fixed options may hold), read off its signature: the one list.
SIM_KEYS = tuple(inspect.signature(simulate).parameters)
