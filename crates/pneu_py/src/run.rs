//! Runs: the run specification, closed loops and batches, open-loop replays (one and the
//! windows of identification), frequency responses, reference samples and the scenario
//! definitions. Each function converts its arguments, calls one core function with the
//! GIL released where the work is long, and converts the result.

use crate::args::{
    bad_arg, gains_arg, named_reference, parse_hifi, parse_integrator, IntegratorArg,
};
use crate::errors::{interruptible, parameter_error, to_py};
use crate::params::PyPlantParams;
use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1};
use pneu_core as core;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

/// A validated closed-loop run specification (built by `pneumri.simulate`).
#[pyclass(module = "pneumri._core", name = "RunSpec", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyRunSpec {
    pub(crate) inner: core::RunSpec,
}

#[pymethods]
impl PyRunSpec {
    #[new]
    #[pyo3(signature = (reference, *, arrays=None, sensor_step=None, dropout=None, supply_sag=None, valve_stuck=None,
                        controller=None, plant="lumped", hifi=None,
                        params=None, model=None, gains=None, duration=10.0, observer_init=2.0e5, dt=1e-3,
                        record=true, integrator=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        reference: &str,
        arrays: Option<(
            PyReadonlyArray1<'_, f64>,
            PyReadonlyArray1<'_, f64>,
            PyReadonlyArray1<'_, f64>,
        )>,
        sensor_step: Option<(f64, f64, f64)>,
        dropout: Option<(f64, f64)>,
        supply_sag: Option<(f64, f64, f64)>,
        valve_stuck: Option<(f64, f64)>,
        controller: Option<&str>,
        plant: &str,
        hifi: Option<&Bound<'_, PyDict>>,
        params: Option<PyPlantParams>,
        model: Option<PyPlantParams>,
        gains: Option<&Bound<'_, PyAny>>,
        duration: f64,
        observer_init: f64,
        dt: f64,
        record: bool,
        integrator: IntegratorArg<'_>,
    ) -> PyResult<Self> {
        let pe = |e: core::ParameterError| parameter_error(py, &e);
        let reference = match (reference, arrays) {
            ("arrays", Some((x, dx, ddx))) => core::Reference::sampled(
                x.as_slice()?.to_vec(),
                dx.as_slice()?.to_vec(),
                ddx.as_slice()?.to_vec(),
            )
            .map_err(pe)?,
            (name, None) => named_reference(py, name)?,
            (name, Some(_)) => {
                return Err(pe(core::ParameterError::other(
                    "reference",
                    name,
                    "arrays with the name \"arrays\"",
                )))
            }
        };
        let plant = core::PlantKind::from_name(plant).map_err(pe)?;
        let integrator = parse_integrator(py, integrator, plant)?;
        // `None`: the core's default controller (`DEFAULT_CONTROLLER`).
        let controller = match controller {
            Some(name) => core::ControllerKind::from_name(name).map_err(pe)?,
            None => core::ControllerKind::DEFAULT,
        };
        let gains = gains_arg(py, gains, controller)?;
        let spec = core::RunSpec {
            reference,
            faults: core::Faults {
                sensor_step: sensor_step.map(|(start, end, offset)| core::SensorStep {
                    start,
                    end,
                    offset,
                }),
                dropout: dropout.map(|(start, end)| core::Window { start, end }),
                supply_sag: supply_sag.map(|(start, end, p_s)| (core::Window { start, end }, p_s)),
                valve_stuck: valve_stuck.map(|(start, end)| core::Window { start, end }),
            },
            controller,
            plant,
            hifi: parse_hifi(py, hifi)?,
            params: params.map(|p| p.inner).unwrap_or_default(),
            model: model.map(|p| p.inner),
            gains,
            integrator,
            duration,
            observer_init,
            dt,
            record,
        };
        spec.validate().map_err(pe)?;
        Ok(Self { inner: spec })
    }

    /// Number of control steps of the run.
    #[getter]
    fn steps(&self) -> usize {
        self.inner.steps()
    }

    /// The controller the run uses (the core's default when none was given).
    #[getter]
    fn controller(&self) -> &'static str {
        self.inner.controller.name()
    }
}

fn metrics_dict<'py>(py: Python<'py>, m: &core::Metrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("max_abs_error", m.max_abs_error)?;
    d.set_item("steady_error", m.steady_error)?;
    d.set_item("rms_error", m.rms_error)?;
    d.set_item("valve_saturation", m.valve_saturation)?;
    d.set_item("observer_error", m.observer_error)?;
    d.set_item("observer_error_p_l", m.observer_error_p_l)?;
    d.set_item("reconstruction_error", m.reconstruction_error)?;
    d.set_item("command_variation", m.command_variation)?;
    if m.steady_error_excl_edges.is_some() {
        d.set_item("steady_error_excl_edges", m.steady_error_excl_edges)?;
    }
    d.set_item("steps", m.steps)?;
    d.set_item("fault_steps", m.fault_steps)?;
    Ok(d)
}

pub(crate) fn warnings_dict<'py>(
    py: Python<'py>,
    w: &core::Warnings,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("substep_cap", w.substep_cap)?;
    d.set_item("max_substeps", w.max_substeps)?;
    d.set_item("total_substeps", w.total_substeps)?;
    Ok(d)
}

fn result_tuple<'py>(py: Python<'py>, r: core::RunResult) -> PyResult<Bound<'py, PyTuple>> {
    let metrics = metrics_dict(py, &r.metrics)?;
    let warnings = warnings_dict(py, &r.warnings)?;
    let (trace, signals): (Option<Bound<'py, PyAny>>, Option<Vec<&str>>) = match r.trace {
        Some(tr) => {
            let (n, signals) = (tr.len, tr.signals);
            let arr = tr.data.into_pyarray(py).reshape([signals.len(), n])?;
            (Some(arr.into_any()), Some(signals.to_vec()))
        }
        None => (None, None),
    };
    PyTuple::new(
        py,
        [
            trace.into_pyobject(py)?.into_any(),
            metrics.into_any(),
            warnings.into_any(),
            signals.into_pyobject(py)?.into_any(),
        ],
    )
}

/// Runs one closed loop with the GIL released; returns `(trace or None, metrics,
/// warnings, signals or None)`, the trace a `(len(signals), steps)` float64 array whose
/// rows `signals` names (`SIGNALS`, or `LINE_PREVIEW_SIGNALS` for line-preview).
#[pyfunction]
pub(crate) fn simulate<'py>(py: Python<'py>, spec: &PyRunSpec) -> PyResult<Bound<'py, PyTuple>> {
    let s = spec.inner.clone();
    let r = interruptible(py, move |cancel| core::simulate_cancellable(&s, cancel))?
        .map_err(|e| to_py(py, &e, None))?;
    result_tuple(py, r)
}

/// Runs many closed loops in parallel (rayon, at most `workers` threads: never more than
/// runs or cores) with the GIL released. `return_errors`: a failed run's exception takes
/// its place in the list instead of being raised.
#[pyfunction]
#[pyo3(signature = (specs, workers=None, return_errors=false))]
pub(crate) fn simulate_many<'py>(
    py: Python<'py>,
    specs: Vec<PyRunSpec>,
    workers: Option<&Bound<'py, PyAny>>,
    return_errors: bool,
) -> PyResult<Bound<'py, PyList>> {
    let workers = match workers {
        Some(w) if !w.is_none() => match w.extract::<usize>() {
            Ok(n) if n >= 1 && !w.is_instance_of::<pyo3::types::PyBool>() => Some(n),
            _ => return Err(bad_arg(py, "workers", w, "None (all cores) or an int >= 1")),
        },
        _ => None,
    };
    let specs: Vec<core::RunSpec> = specs.into_iter().map(|s| s.inner).collect();
    let results = interruptible(py, move |cancel| {
        core::simulate_many_cancellable(&specs, workers, cancel)
    })?;
    let out = PyList::empty(py);
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(r) => out.append(result_tuple(py, r)?)?,
            Err(e) if return_errors => out.append(to_py(py, &e, Some(i)).into_value(py))?,
            Err(e) => return Err(to_py(py, &e, Some(i))),
        }
    }
    Ok(out)
}

/// Drives a plant open loop (the lumped one, or the high-fidelity one with `hifi`
/// options) from `state0` (`(x, v, p_a, p_l)`; a uniform line at `p_l` on the
/// high-fidelity plant) or at rest at `x0`; returns a dict of float64 arrays `t, x, v,
/// p_a, p_l, p_v, x_sensor, p_v_sensor` and the `warnings`.
#[pyfunction]
#[pyo3(signature = (u, params=None, state0=None, dt=1e-3, integrator=None, *, plant="lumped", hifi=None, x0=0.0))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn open_loop<'py>(
    py: Python<'py>,
    u: PyReadonlyArray1<'py, f64>,
    params: Option<PyPlantParams>,
    state0: Option<(f64, f64, f64, f64)>,
    dt: f64,
    integrator: IntegratorArg<'_>,
    plant: &str,
    hifi: Option<&Bound<'_, PyDict>>,
    x0: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let pe = |e: core::ParameterError| parameter_error(py, &e);
    let pl = any_plant(py, plant, params, hifi, integrator)?;
    let s0 = pl.start_state(state0, x0).map_err(pe)?;
    let u = u.as_slice()?.to_vec();
    let tr = interruptible(py, move |cancel| {
        core::sim::open_loop_plant_cancellable(&pl, s0, &u, dt, cancel)
    })?
    .map_err(|e| to_py(py, &e, None))?;
    let d = PyDict::new(py);
    d.set_item("t", tr.t.into_pyarray(py))?;
    d.set_item("x", tr.x.into_pyarray(py))?;
    d.set_item("v", tr.v.into_pyarray(py))?;
    d.set_item("p_a", tr.p_a.into_pyarray(py))?;
    d.set_item("p_l", tr.p_l.into_pyarray(py))?;
    d.set_item("p_v", tr.p_v.into_pyarray(py))?;
    d.set_item("x_sensor", tr.x_sensor.into_pyarray(py))?;
    d.set_item("p_v_sensor", tr.p_v_sensor.into_pyarray(py))?;
    d.set_item("warnings", warnings_dict(py, &tr.warnings)?)?;
    Ok(d)
}

/// The plant of the arguments `plant`, `params`, `hifi`, `integrator` (`AnyPlant::new`).
fn any_plant(
    py: Python<'_>,
    plant: &str,
    params: Option<PyPlantParams>,
    hifi: Option<&Bound<'_, PyDict>>,
    integrator: IntegratorArg<'_>,
) -> PyResult<core::AnyPlant> {
    let pe = |e: core::ParameterError| parameter_error(py, &e);
    let kind = core::PlantKind::from_name(plant).map_err(pe)?;
    let integrator = parse_integrator(py, integrator, kind)?;
    let hifi = parse_hifi(py, hifi)?;
    let params = params.map(|p| p.inner).unwrap_or_default();
    core::AnyPlant::new(kind, params, hifi, integrator).map_err(pe)
}

/// The `(x, p_v, p_a)` float64 arrays of [`open_loop_windows`].
type WindowArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// Replays `window` steps of `u` from each start index of `starts`, from the matching
/// `states` (`(x, v, p_a, p_l)`, as `open_loop`'s `state0`), on the lumped plant or the
/// high-fidelity one (`hifi` options): `pneu_core::sim::open_loop_windows`, the batched
/// replay of multiple shooting (`pneumri.identify`), with the GIL released once. Returns
/// the true `(x, p_v, p_a)` at the `window` samples after each start as three float64
/// arrays of `len(starts) * window` values (window after window). `workers`: threads
/// (None: the cores, never more than windows).
#[pyfunction]
#[pyo3(signature = (u, starts, window, states, params=None, dt=1e-3, integrator=None, *, plant="lumped", hifi=None, workers=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn open_loop_windows<'py>(
    py: Python<'py>,
    u: PyReadonlyArray1<'py, f64>,
    starts: Vec<usize>,
    window: usize,
    states: Vec<(f64, f64, f64, f64)>,
    params: Option<PyPlantParams>,
    dt: f64,
    integrator: IntegratorArg<'_>,
    plant: &str,
    hifi: Option<&Bound<'_, PyDict>>,
    workers: Option<usize>,
) -> PyResult<WindowArrays<'py>> {
    let pl = any_plant(py, plant, params, hifi, integrator)?;
    let u = u.as_slice()?.to_vec();
    let columns = interruptible(py, move |cancel| {
        core::sim::open_loop_windows(&pl, &states, &u, &starts, window, dt, workers, cancel)
    })?
    .map_err(|e| to_py(py, &e, None))?;
    Ok(window_arrays(py, columns))
}

/// The three columns of a windows replay as float64 arrays.
fn window_arrays(py: Python<'_>, (x, p_v, p_a): core::sim::WindowColumns) -> WindowArrays<'_> {
    (
        x.into_pyarray(py),
        p_v.into_pyarray(py),
        p_a.into_pyarray(py),
    )
}

/// The windows of a log started from the kinematic replay's state (the model's line and
/// chamber driven by the logged `u` with the piston moved along the logged `x`, `v`: one
/// more sample each than `u`): `pneu_core::sim::line_state_windows`. `burn_in`: None for
/// one pass over the whole log from `init[0]`, or the samples of a burn-in before each
/// window from `init[i]`; `offsets`: per-window chamber-pressure corrections (Pa) or None;
/// `tau`: the time constant (s) of the replay's correction toward the logged `p_v` (0: none).
/// Returns the `(x, p_v, p_a)` arrays of [`open_loop_windows`].
#[pyfunction]
#[pyo3(signature = (u, x, v, p_v, starts, window, init, params=None, dt=1e-3, integrator=None, *, plant="lumped", hifi=None, workers=None, burn_in=None, offsets=None, tau=0.0))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn line_state_windows<'py>(
    py: Python<'py>,
    u: PyReadonlyArray1<'py, f64>,
    x: PyReadonlyArray1<'py, f64>,
    v: PyReadonlyArray1<'py, f64>,
    p_v: PyReadonlyArray1<'py, f64>,
    starts: Vec<usize>,
    window: usize,
    init: Vec<(f64, f64, f64, f64)>,
    params: Option<PyPlantParams>,
    dt: f64,
    integrator: IntegratorArg<'_>,
    plant: &str,
    hifi: Option<&Bound<'_, PyDict>>,
    workers: Option<usize>,
    burn_in: Option<usize>,
    offsets: Option<Vec<f64>>,
    tau: f64,
) -> PyResult<WindowArrays<'py>> {
    let pl = any_plant(py, plant, params, hifi, integrator)?;
    let (u, x, v, p_v) = (
        u.as_slice()?.to_vec(),
        x.as_slice()?.to_vec(),
        v.as_slice()?.to_vec(),
        p_v.as_slice()?.to_vec(),
    );
    let replay = burn_in.map_or(core::sim::Replay::Continuous, core::sim::Replay::BurnIn);
    let offsets = offsets.unwrap_or_default();
    let columns = interruptible(py, move |cancel| {
        core::sim::line_state_windows(
            &pl, &u, &x, &v, &p_v, tau, &starts, window, &init, replay, &offsets, dt, workers,
            cancel,
        )
    })?
    .map_err(|e| to_py(py, &e, None))?;
    Ok(window_arrays(py, columns))
}

/// Two float64 arrays.
type Arrays2<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// `|p_a/p_v|` and phase (rad) at `freqs` (Hz) for a small sinusoidal valve input around
/// mid-stroke: the high-fidelity plant (`hifi` options) or, with `plant="lumped"`, the
/// paper's lumped model. Returns `(gain, phase)` arrays.
#[pyfunction]
#[pyo3(signature = (freqs, *, plant="high-fidelity", hifi=None, params=None, amplitude_u=0.3))]
pub(crate) fn frequency_response<'py>(
    py: Python<'py>,
    freqs: PyReadonlyArray1<'py, f64>,
    plant: &str,
    hifi: Option<&Bound<'_, PyDict>>,
    params: Option<PyPlantParams>,
    amplitude_u: f64,
) -> PyResult<Arrays2<'py>> {
    let freqs = freqs.as_slice()?.to_vec();
    let pl = any_plant(py, plant, params, hifi, None)?;
    let points = py
        .detach(move || core::plant_frequency_response(&pl, &freqs, amplitude_u))
        .map_err(|e| to_py(py, &e, None))?;
    let gain: Vec<f64> = points.iter().map(|p| p.gain).collect();
    let phase: Vec<f64> = points.iter().map(|p| p.phase).collect();
    Ok((gain.into_pyarray(py), phase.into_pyarray(py)))
}

/// Three float64 arrays.
type Arrays3<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// Samples a named reference: `(x_d, dx_d, ddx_d)` arrays of `n` samples at period `dt`.
#[pyfunction]
pub(crate) fn reference_samples<'py>(
    py: Python<'py>,
    name: &str,
    n: usize,
    dt: f64,
) -> PyResult<Arrays3<'py>> {
    let r = named_reference(py, name)?;
    let pe = |e: core::ParameterError| parameter_error(py, &e);
    core::scenario::check_dt("dt", dt).map_err(pe)?;
    let too_big = || {
        pe(core::ParameterError::other(
            "duration",
            format!("{n} samples"),
            format!(
                "at most {:e} samples that fit in memory (duration / dt)",
                core::MAX_STEPS
            ),
        ))
    };
    if n > core::MAX_STEPS {
        return Err(too_big());
    }
    let (mut x, mut dx, mut ddx) = (Vec::new(), Vec::new(), Vec::new());
    for v in [&mut x, &mut dx, &mut ddx] {
        v.try_reserve_exact(n).map_err(|_| too_big())?;
    }
    for k in 0..n {
        let s = r.at(k, dt);
        x.push(s.x);
        dx.push(s.dx);
        ddx.push(s.ddx);
    }
    Ok((
        x.into_pyarray(py),
        dx.into_pyarray(py),
        ddx.into_pyarray(py),
    ))
}

/// The scenario definitions (`pneu_core::scenario`) as plain Python data.
pub(crate) fn scenarios_dict(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    use core::scenario as sc;
    let refs = PyDict::new(py);
    for s in sc::SCENARIOS {
        let d = PyDict::new(py);
        d.set_item("title", s.title)?;
        d.set_item("duration", s.duration)?;
        d.set_item(
            "sensor_step",
            s.sensor_step.map(|st| (st.start, st.end, st.offset)),
        )?;
        let paper = match s.paper {
            Some(p) => {
                let pd = PyDict::new(py);
                pd.set_item("max_abs_error", p.max_abs_error)?;
                pd.set_item("steady_error", p.steady_error)?;
                Some(pd)
            }
            None => None,
        };
        d.set_item("paper", paper)?;
        refs.set_item(s.name, d)?;
    }
    let out = PyDict::new(py);
    out.set_item("references", refs)?;
    out.set_item("dt", sc::DT)?;
    out.set_item("observer_init", sc::OBSERVER_INIT)?;
    out.set_item("steady_start", sc::STEADY_START)?;
    out.set_item("observer_start", sc::OBSERVER_START)?;
    out.set_item("edge_exclusion", sc::EDGE_EXCLUSION)?;
    out.set_item("saturation_limit", sc::SATURATION_LIMIT)?;
    out.set_item("command_variation_limit", sc::COMMAND_VARIATION_LIMIT)?;
    out.set_item("hifi_target_factor", sc::HIFI_TARGET_FACTOR)?;
    out.set_item("mismatch_target_factor", sc::MISMATCH_TARGET_FACTOR)?;
    Ok(out)
}
