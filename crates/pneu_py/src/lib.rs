//! Python bindings of `pneu_core`: the `pneumri._core` extension module.
//!
//! Thin by design: each function converts arguments, calls one core function with the GIL
//! released where the work is long, and converts the result; errors become
//! `ParameterError` (a `ValueError`) or `SimulationError` (a `RuntimeError`) carrying the
//! structured fields of the core error. Nothing here panics.

use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1};
use pneu_core as core;
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, RecvTimeoutError};
use std::time::Duration;

create_exception!(
    _core,
    ParameterError,
    PyValueError,
    "A parameter, gain or input outside its domain; `.field`, `.value` and `.allowed` say which and what is allowed."
);
create_exception!(
    _core,
    MeasurementError,
    PyValueError,
    "A strict-mode controller was fed an unusable measurement; `.fault` holds the flags."
);
create_exception!(
    _core,
    SimulationError,
    PyRuntimeError,
    "A run that went non-finite or non-physical; `.time` (s) and `.signal` say where."
);

fn parameter_error(py: Python<'_>, e: &core::ParameterError) -> PyErr {
    let err = ParameterError::new_err(e.to_string());
    let value = err.value(py);
    let _ = value.setattr("field", e.field.as_str());
    let _ = value.setattr("value", e.value.as_str());
    let _ = value.setattr("allowed", e.allowed.as_str());
    err
}

fn simulation_error(py: Python<'_>, e: &core::SimulationError, run: Option<usize>) -> PyErr {
    let msg = match run {
        Some(i) => format!("run {i}: {e}"),
        None => e.to_string(),
    };
    let err = SimulationError::new_err(msg);
    let value = err.value(py);
    let _ = value.setattr("time", e.time());
    let _ = value.setattr("signal", e.signal());
    let _ = value.setattr("run", run);
    err
}

/// A `ParameterError` for a Python value of the wrong type or form.
fn bad_arg(py: Python<'_>, field: &str, v: &Bound<'_, PyAny>, allowed: &str) -> PyErr {
    let value = v.repr().map(|r| r.to_string()).unwrap_or_default();
    parameter_error(py, &core::ParameterError::other(field, value, allowed))
}

/// A real number argument: a Python or numpy int or float (not a bool); anything else,
/// or a number too large for a float, is a `ParameterError` naming `field`. The value is
/// not range-checked here (NaN stays NaN: the step API reports it as a fault).
fn real(py: Python<'_>, field: &str, v: &Bound<'_, PyAny>) -> PyResult<f64> {
    let type_name = v
        .get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_default();
    // numpy's bool_ is named "bool" too: neither is a number here.
    let is_bool = v.is_instance_of::<pyo3::types::PyBool>() || type_name == "bool";
    if is_bool || v.is_instance_of::<pyo3::types::PyString>() || v.is_none() {
        return Err(bad_arg(py, field, v, "a real number"));
    }
    v.extract::<f64>()
        .map_err(|_| bad_arg(py, field, v, "a real number"))
}

/// A bool argument (Python or numpy bool).
fn flag(py: Python<'_>, field: &str, v: &Bound<'_, PyAny>) -> PyResult<bool> {
    let name = v
        .get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_default();
    if v.is_instance_of::<pyo3::types::PyBool>() || name == "bool" {
        return v.is_truthy();
    }
    Err(bad_arg(py, field, v, "True or False"))
}

/// A name argument (a str).
fn text(py: Python<'_>, field: &str, v: &Bound<'_, PyAny>) -> PyResult<String> {
    v.extract::<String>()
        .map_err(|_| bad_arg(py, field, v, "a name (str)"))
}

/// `None` or a `PlantParams`.
fn params_arg(
    py: Python<'_>,
    field: &str,
    v: Option<&Bound<'_, PyAny>>,
) -> PyResult<core::PlantParams> {
    match v {
        None => Ok(core::PlantParams::default()),
        Some(v) if v.is_none() => Ok(core::PlantParams::default()),
        Some(v) => v
            .extract::<PyPlantParams>()
            .map(|p| p.inner)
            .map_err(|_| bad_arg(py, field, v, "a pneumri.PlantParams or None")),
    }
}

/// `None` or a `DscGains`.
fn gains_arg(py: Python<'_>, v: Option<&Bound<'_, PyAny>>) -> PyResult<core::DscGains> {
    match v {
        None => Ok(core::DscGains::default()),
        Some(v) if v.is_none() => Ok(core::DscGains::default()),
        Some(v) => v
            .extract::<PyDscGains>()
            .map(|g| g.inner)
            .map_err(|_| bad_arg(py, "gains", v, "a pneumri.DscGains or None")),
    }
}

/// Checkpoint bytes.
fn bytes_arg(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<Vec<u8>> {
    if let Ok(b) = v.cast::<pyo3::types::PyBytes>() {
        return Ok(b.as_bytes().to_vec());
    }
    Err(bad_arg(
        py,
        "checkpoint",
        v,
        "bytes written by state_bytes()",
    ))
}

/// Runs `work` on a helper thread while this thread waits with the GIL released, waking
/// every 50 ms to check for a pending signal with the GIL held (`Python::check_signals`
/// runs the handlers on the main thread). On Ctrl-C the work's cancel flag is set, the
/// work stops within a few hundred control steps, and the `KeyboardInterrupt` is raised.
fn interruptible<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&AtomicBool) -> T + Send,
) -> PyResult<T> {
    let cancel = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let (tx, rx) = channel::<()>();
        let flag = &cancel;
        let handle = std::thread::Builder::new()
            .name("pneumri-run".into())
            .spawn_scoped(scope, move || {
                let out = work(flag);
                let _ = tx.send(());
                out
            })
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start a run thread: {e}")))?;
        let mut rx = Some(rx);
        loop {
            let waiting = rx.take();
            let (back, finished) = py.detach(move || match waiting {
                Some(r) => {
                    let got = r.recv_timeout(Duration::from_millis(50));
                    let done = !matches!(got, Err(RecvTimeoutError::Timeout));
                    (Some(r), done)
                }
                None => (None, true),
            });
            rx = back;
            if finished {
                break;
            }
            if let Err(e) = py.check_signals() {
                cancel.store(true, Ordering::Relaxed);
                let _ = py.detach(move || handle.join());
                return Err(e);
            }
        }
        py.detach(move || handle.join())
            .map_err(|_| PyRuntimeError::new_err("a run thread panicked (a pneumri bug)"))
    })
}

fn to_py(py: Python<'_>, e: &core::PneuError, run: Option<usize>) -> PyErr {
    match e {
        core::PneuError::Parameter(p) => {
            let err = parameter_error(py, p);
            if let Some(i) = run {
                let _ = err.value(py).setattr("run", i);
            }
            err
        }
        core::PneuError::Simulation(s) => simulation_error(py, s, run),
        core::PneuError::Interrupted { .. } => {
            pyo3::exceptions::PyKeyboardInterrupt::new_err(e.to_string())
        }
    }
}

/// Reads `**kwargs` as `(name, float)` pairs; a non-number is a `ParameterError`.
fn kwargs_pairs(
    py: Python<'_>,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<Vec<(String, f64)>> {
    let mut out = Vec::new();
    if let Some(kw) = kwargs {
        for (k, v) in kw.iter() {
            let name: String = k.extract()?;
            let not_bool = if v.is_instance_of::<pyo3::types::PyBool>() {
                Err(())
            } else {
                Ok(())
            };
            let value: f64 = not_bool
                .and_then(|_| v.extract().map_err(|_| ()))
                .map_err(|_| {
                    parameter_error(
                        py,
                        &core::ParameterError::other(
                            &name,
                            v.repr().map(|r| r.to_string()).unwrap_or_default(),
                            "a real number",
                        ),
                    )
                })?;
            out.push((name, value));
        }
    }
    Ok(out)
}

/// Physical parameters of the plant (docs/model.md section 9), validated on construction.
#[pyclass(module = "pneumri._core", name = "PlantParams", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyPlantParams {
    inner: core::PlantParams,
}

#[pymethods]
impl PyPlantParams {
    #[new]
    #[pyo3(signature = (**overrides))]
    fn new(py: Python<'_>, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let pairs = kwargs_pairs(py, overrides)?;
        core::PlantParams::with_overrides(pairs.iter().map(|(k, v)| (k.as_str(), *v)))
            .map(|inner| Self { inner })
            .map_err(|e| parameter_error(py, &e))
    }

    fn __getattr__(&self, name: &str) -> PyResult<f64> {
        self.inner.get(name).ok_or_else(|| {
            pyo3::exceptions::PyAttributeError::new_err(format!(
                "PlantParams has no field {name:?}"
            ))
        })
    }

    /// A copy with some fields changed (derived line geometry follows as in the constructor).
    #[pyo3(signature = (**overrides))]
    fn replace(&self, py: Python<'_>, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let pairs = kwargs_pairs(py, overrides)?;
        self.inner
            .replaced(pairs.iter().map(|(k, v)| (k.as_str(), *v)))
            .map(|inner| Self { inner })
            .map_err(|e| parameter_error(py, &e))
    }

    /// All fields as a dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in self.inner.to_pairs() {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// Field names in order.
    #[classattr]
    fn fields() -> Vec<&'static str> {
        core::PlantParams::FIELDS.to_vec()
    }

    /// Static force balance pressure of chamber A, Pa.
    fn rest_pressure(&self) -> f64 {
        self.inner.rest_pressure()
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        let body: Vec<String> = self
            .inner
            .to_pairs()
            .iter()
            .map(|(k, v)| format!("{k}={v:?}"))
            .collect();
        format!("PlantParams({})", body.join(", "))
    }

    /// Pickles as every field's value, rebuilt exactly (no derived geometry) by
    /// `_plant_params_from_state`; the object itself is immutable.
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyDict>,))> {
        let f = py
            .import("pneumri._core")?
            .getattr("_plant_params_from_state")?;
        Ok((f, (self.to_dict(py)?,)))
    }
}

/// Rebuilds a pickled `PlantParams` from all its fields (validated).
#[pyfunction]
fn _plant_params_from_state(py: Python<'_>, state: &Bound<'_, PyDict>) -> PyResult<PyPlantParams> {
    let mut inner = core::PlantParams::default();
    for (k, v) in kwargs_pairs(py, Some(state))? {
        inner.set(&k, v).map_err(|e| parameter_error(py, &e))?;
    }
    inner.validate().map_err(|e| parameter_error(py, &e))?;
    Ok(PyPlantParams { inner })
}

/// Rebuilds a pickled `DscGains` from all its fields (validated).
#[pyfunction]
fn _dsc_gains_from_state(py: Python<'_>, state: &Bound<'_, PyDict>) -> PyResult<PyDscGains> {
    PyDscGains::from_base(py, core::DscGains::default(), Some(state))
}

/// Gains of the adaptive dynamic surface controller, validated on construction.
#[pyclass(module = "pneumri._core", name = "DscGains", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyDscGains {
    inner: core::DscGains,
}

#[pymethods]
impl PyDscGains {
    #[new]
    #[pyo3(signature = (**overrides))]
    fn new(py: Python<'_>, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Self::from_base(py, core::DscGains::default(), overrides)
    }

    /// A named set of gains: "default" or "paper-table1" (Table 1 as printed), with
    /// optional overrides.
    #[staticmethod]
    #[pyo3(signature = (name, **overrides))]
    fn preset(
        py: Python<'_>,
        name: &Bound<'_, PyAny>,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let name = text(py, "preset", name)?;
        let base = core::DscGains::preset(&name).map_err(|e| parameter_error(py, &e))?;
        Self::from_base(py, base, overrides)
    }

    /// Names accepted by `preset`.
    #[classattr]
    fn presets() -> Vec<&'static str> {
        core::gains::PRESETS.to_vec()
    }

    /// A copy with some fields changed.
    #[pyo3(signature = (**overrides))]
    fn replace(&self, py: Python<'_>, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Self::from_base(py, self.inner, overrides)
    }

    fn __getattr__(&self, name: &str) -> PyResult<f64> {
        self.inner.get(name).ok_or_else(|| {
            pyo3::exceptions::PyAttributeError::new_err(format!("DscGains has no field {name:?}"))
        })
    }

    /// All fields as a dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in self.inner.to_pairs() {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// Field names in order.
    #[classattr]
    fn fields() -> Vec<&'static str> {
        core::DscGains::FIELDS.to_vec()
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        let body: Vec<String> = self
            .inner
            .to_pairs()
            .iter()
            .map(|(k, v)| format!("{k}={v:?}"))
            .collect();
        format!("DscGains({})", body.join(", "))
    }

    /// Pickles as every field's value (rebuilt by `_dsc_gains_from_state`); the object
    /// itself is immutable.
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyDict>,))> {
        let f = py
            .import("pneumri._core")?
            .getattr("_dsc_gains_from_state")?;
        Ok((f, (self.to_dict(py)?,)))
    }
}

impl PyDscGains {
    fn from_base(
        py: Python<'_>,
        base: core::DscGains,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let pairs = kwargs_pairs(py, overrides)?;
        core::DscGains::with_overrides(base, pairs.iter().map(|(k, v)| (k.as_str(), *v)))
            .map(|inner| Self { inner })
            .map_err(|e| parameter_error(py, &e))
    }
}

/// Integrator settings from Python: `None` (the plant's default scheme) or
/// `("etd4-adaptive" | "rk4-adaptive", h_lambda, n_min, n_max)` / `("rk4-fixed" | "ros2",
/// None, n, None)`; a `None` inside takes the plant's default value.
type IntegratorArg<'a> = Option<(&'a str, Option<f64>, Option<u32>, Option<u32>)>;

fn parse_integrator(
    py: Python<'_>,
    arg: IntegratorArg<'_>,
    plant: core::PlantKind,
) -> PyResult<Option<core::Integrator>> {
    let pe = |e: core::ParameterError| parameter_error(py, &e);
    let Some((name, h, n_min, n_max)) = arg else {
        return Ok(None);
    };
    let (h0, n_min0, n_max0) = match plant.default_integrator() {
        core::Integrator::Rk4Adaptive {
            h_lambda,
            n_min,
            n_max,
        } => (h_lambda, n_min, n_max),
        _ => (2.0, 1, 200),
    };
    let raw_n = n_min;
    let (h, n_min, n_max) = (
        h.unwrap_or(h0),
        n_min.unwrap_or(n_min0),
        n_max.unwrap_or(n_max0),
    );
    let count = |n: Option<u32>| {
        n.ok_or_else(|| {
            pe(core::ParameterError::other(
                "integrator",
                format!("({name}, no substep count)"),
                format!("({name}, n) with n >= 1 substeps"),
            ))
        })
    };
    let integrator = match name {
        "rk4-adaptive" => core::Integrator::Rk4Adaptive {
            h_lambda: h,
            n_min,
            n_max,
        },
        "etd4-adaptive" => core::Integrator::Etd4Adaptive {
            h_lambda: h,
            n_min,
            n_max,
        },
        "rk4-fixed" => core::Integrator::Rk4Fixed { n: count(raw_n)? },
        "ros2" => core::Integrator::Ros2 { n: count(raw_n)? },
        _ => {
            return Err(pe(core::ParameterError::other(
                "integrator",
                name,
                "one of etd4-adaptive, rk4-adaptive, rk4-fixed, ros2",
            )))
        }
    };
    integrator.validate().map_err(pe)?;
    Ok(Some(integrator))
}

/// High-fidelity options from a dict (`None`: none given).
fn parse_hifi(
    py: Python<'_>,
    hifi: Option<&Bound<'_, PyDict>>,
) -> PyResult<Option<core::HiFiParams>> {
    let Some(d) = hifi else {
        return Ok(None);
    };
    let pairs = kwargs_pairs(py, Some(d))?;
    core::HiFiParams::with_overrides(pairs.iter().map(|(k, v)| (k.as_str(), *v)))
        .map(Some)
        .map_err(|e| parameter_error(py, &e))
}

/// A named reference of the scenarios (`pneu_core::scenario`).
fn named_reference(py: Python<'_>, name: &str) -> PyResult<core::Reference> {
    core::scenario::scenario(name)
        .map(|s| s.reference())
        .map_err(|e| parameter_error(py, &e))
}

/// A validated closed-loop run specification (built by `pneumri.simulate`).
#[pyclass(module = "pneumri._core", name = "RunSpec", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyRunSpec {
    inner: core::RunSpec,
}

#[pymethods]
impl PyRunSpec {
    #[new]
    #[pyo3(signature = (reference, *, arrays=None, sensor_step=None, dropout=None, supply_sag=None, valve_stuck=None,
                        controller="dsc", plant="lumped", hifi=None,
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
        controller: &str,
        plant: &str,
        hifi: Option<&Bound<'_, PyDict>>,
        params: Option<PyPlantParams>,
        model: Option<PyPlantParams>,
        gains: Option<PyDscGains>,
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
            controller: core::ControllerKind::from_name(controller).map_err(pe)?,
            plant,
            hifi: parse_hifi(py, hifi)?,
            params: params.map(|p| p.inner).unwrap_or_default(),
            model: model.map(|p| p.inner),
            gains: gains.map(|g| g.inner).unwrap_or_default(),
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
}

fn metrics_dict<'py>(py: Python<'py>, m: &core::Metrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("max_abs_error", m.max_abs_error)?;
    d.set_item("steady_error", m.steady_error)?;
    d.set_item("rms_error", m.rms_error)?;
    d.set_item("valve_saturation", m.valve_saturation)?;
    d.set_item("observer_error", m.observer_error)?;
    d.set_item("observer_error_p_l", m.observer_error_p_l)?;
    d.set_item("command_variation", m.command_variation)?;
    if m.steady_error_excl_edges.is_some() {
        d.set_item("steady_error_excl_edges", m.steady_error_excl_edges)?;
    }
    d.set_item("steps", m.steps)?;
    d.set_item("fault_steps", m.fault_steps)?;
    Ok(d)
}

fn warnings_dict<'py>(py: Python<'py>, w: &core::Warnings) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("substep_cap", w.substep_cap)?;
    d.set_item("max_substeps", w.max_substeps)?;
    d.set_item("total_substeps", w.total_substeps)?;
    Ok(d)
}

fn result_tuple<'py>(py: Python<'py>, r: core::RunResult) -> PyResult<Bound<'py, PyTuple>> {
    let metrics = metrics_dict(py, &r.metrics)?;
    let warnings = warnings_dict(py, &r.warnings)?;
    let trace: Option<Bound<'py, PyAny>> = match r.trace {
        Some(tr) => {
            let n = tr.len;
            let arr = tr.data.into_pyarray(py).reshape([core::SIGNALS.len(), n])?;
            Some(arr.into_any())
        }
        None => None,
    };
    PyTuple::new(
        py,
        [
            trace.into_pyobject(py)?.into_any(),
            metrics.into_any(),
            warnings.into_any(),
        ],
    )
}

/// Runs one closed loop with the GIL released; returns `(trace or None, metrics,
/// warnings)`, the trace a `(len(SIGNALS), steps)` float64 array.
#[pyfunction]
fn simulate<'py>(py: Python<'py>, spec: &PyRunSpec) -> PyResult<Bound<'py, PyTuple>> {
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
fn simulate_many<'py>(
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
fn open_loop<'py>(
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
    let kind = core::PlantKind::from_name(plant).map_err(pe)?;
    let integrator =
        parse_integrator(py, integrator, kind)?.unwrap_or_else(|| kind.default_integrator());
    let hifi = parse_hifi(py, hifi)?;
    let u = u.as_slice()?.to_vec();
    let params = params.map(|p| p.inner).unwrap_or_default();
    let tr = match kind {
        core::PlantKind::Lumped => {
            no_hifi_for_lumped(&hifi).map_err(pe)?;
            let pl = core::LumpedPlant::new(params, integrator).map_err(pe)?;
            let s0 = lumped_state0(&pl, state0, x0).map_err(pe)?;
            interruptible(py, move |cancel| {
                core::sim::open_loop_plant_cancellable(&pl, s0, &u, dt, cancel)
            })?
        }
        core::PlantKind::HighFidelity => {
            let pl = core::HiFiPlant::with_integrator(params, hifi.unwrap_or_default(), integrator)
                .map_err(pe)?;
            let s0 = hifi_state0(&pl, state0, x0).map_err(pe)?;
            interruptible(py, move |cancel| {
                core::sim::open_loop_plant_cancellable(&pl, s0, &u, dt, cancel)
            })?
        }
    }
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

/// The refusal of high-fidelity options given with the lumped plant.
fn no_hifi_for_lumped(hifi: &Option<core::HiFiParams>) -> Result<(), core::ParameterError> {
    match hifi {
        Some(_) => Err(core::ParameterError::other(
            "hifi",
            "options",
            "None with plant = lumped (high-fidelity options need plant = high-fidelity)",
        )),
        None => Ok(()),
    }
}

/// A lumped plant's start: `(x, v, p_a, p_l)` checked, or at rest at `x0`.
fn lumped_state0(
    pl: &core::LumpedPlant,
    state0: Option<(f64, f64, f64, f64)>,
    x0: f64,
) -> Result<core::PlantState, core::ParameterError> {
    match state0 {
        Some((x, v, p_a, p_l)) => {
            let s = core::PlantState {
                t: 0.0,
                x,
                v,
                p_a,
                p_l,
            };
            pl.validate_state(&s)?;
            Ok(s)
        }
        None => pl.rest_state(x0),
    }
}

/// A high-fidelity plant's start: `(x, v, p_a, p_l)` with a uniform line at `p_l`, or at
/// rest at `x0`.
fn hifi_state0(
    pl: &core::HiFiPlant,
    state0: Option<(f64, f64, f64, f64)>,
    x0: f64,
) -> Result<core::HiFiState, core::ParameterError> {
    match state0 {
        Some((x, v, p_a, p_l)) => pl.initial_state(x, v, p_a, &vec![p_l; pl.n_segments()]),
        None => pl.rest_state(x0),
    }
}

/// Two float64 arrays.
type Arrays2<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// `|p_a/p_v|` and phase (rad) at `freqs` (Hz) for a small sinusoidal valve input around
/// mid-stroke: the high-fidelity plant (`hifi` options) or, with `plant="lumped"`, the
/// paper's lumped model. Returns `(gain, phase)` arrays.
#[pyfunction]
#[pyo3(signature = (freqs, *, plant="high-fidelity", hifi=None, params=None, amplitude_u=0.3))]
fn frequency_response<'py>(
    py: Python<'py>,
    freqs: PyReadonlyArray1<'py, f64>,
    plant: &str,
    hifi: Option<&Bound<'_, PyDict>>,
    params: Option<PyPlantParams>,
    amplitude_u: f64,
) -> PyResult<Arrays2<'py>> {
    let pe = |e: core::ParameterError| parameter_error(py, &e);
    let freqs = freqs.as_slice()?.to_vec();
    let params = params.map(|p| p.inner).unwrap_or_default();
    let kind = core::PlantKind::from_name(plant).map_err(pe)?;
    let hifi = parse_hifi(py, hifi)?;
    if kind == core::PlantKind::Lumped {
        no_hifi_for_lumped(&hifi).map_err(pe)?;
    }
    let hifi = hifi.unwrap_or_default();
    let points = py
        .detach(move || match kind {
            core::PlantKind::HighFidelity => {
                core::frequency_response(params, hifi, &freqs, amplitude_u)
            }
            core::PlantKind::Lumped => core::lumped_frequency_response(
                params,
                core::Integrator::default(),
                &freqs,
                amplitude_u,
            ),
        })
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
fn reference_samples<'py>(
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

/// The step-by-step controller: observer + DSC (or the comparison law), one call per
/// control period, for hardware-in-the-loop and real-time hosts.
#[pyclass(module = "pneumri._core", name = "Controller")]
pub struct PyController {
    ctrl: core::Controller,
    state: core::ControllerState,
    observer_init: f64,
    strict: bool,
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (model=None, gains=None, *, controller=None, dt=None, observer_init=None, strict=None))]
    fn new(
        py: Python<'_>,
        model: Option<&Bound<'_, PyAny>>,
        gains: Option<&Bound<'_, PyAny>>,
        controller: Option<&Bound<'_, PyAny>>,
        dt: Option<&Bound<'_, PyAny>>,
        observer_init: Option<&Bound<'_, PyAny>>,
        strict: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let model = params_arg(py, "model", model)?;
        let gains = gains_arg(py, gains)?;
        let controller = match controller {
            Some(c) if !c.is_none() => text(py, "controller", c)?,
            _ => core::ControllerKind::DEFAULT.name().to_string(),
        };
        let dt = match dt {
            Some(v) if !v.is_none() => real(py, "dt", v)?,
            _ => core::scenario::DT,
        };
        let observer_init = match observer_init {
            Some(v) if !v.is_none() => Some(real(py, "observer_init", v)?),
            _ => None,
        };
        let strict = match strict {
            Some(v) if !v.is_none() => flag(py, "strict", v)?,
            _ => false,
        };
        Self::build(py, model, gains, &controller, dt, observer_init, strict)
    }

    /// The state as bytes (`pneu_core::checkpoint` layout, also readable from Rust),
    /// tagged with this controller's kind and `dt`.
    fn state_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, pyo3::types::PyBytes> {
        pyo3::types::PyBytes::new(py, &self.ctrl.checkpoint(&self.state))
    }

    /// Restores a state written by `state_bytes` of a controller of the same kind and
    /// `dt`; another kind, another `dt`, an older format or a non-finite estimate is a
    /// `ParameterError` (the state is then left as it was).
    fn restore(&mut self, py: Python<'_>, data: &Bound<'_, PyAny>) -> PyResult<()> {
        let data = bytes_arg(py, data)?;
        self.state = self
            .ctrl
            .restore(&data)
            .map_err(|e| parameter_error(py, &e))?;
        Ok(())
    }

    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let this = slf.borrow();
        let restore = py.import("pneumri._core")?.getattr("_restore_controller")?;
        let args = (
            PyPlantParams {
                inner: *this.ctrl.params(),
            },
            PyDscGains {
                inner: *this.ctrl.gains(),
            },
            this.ctrl.kind().name(),
            this.ctrl.dt(),
            this.observer_init,
            this.strict,
            pyo3::types::PyBytes::new(py, &this.ctrl.checkpoint(&this.state)),
        );
        Ok((restore, args.into_pyobject(py)?))
    }

    /// One control step: measured position `x` (m) and pressure `p` (Pa): the pressure
    /// `measures` names, the valve-port pressure `p_v` for `dsc`, the chamber pressure
    /// `p_a` for `no-line-compensation` (a sensor at the cylinder); reference `x_d`,
    /// `dx_d` and `ddx_d` (required by `line-preview`; the DSC uses it only in its
    /// `friction_lead` and `ref_lead` extensions, 0 when omitted). Returns the valve
    /// voltage, V. An unusable measurement returns 5 V and sets `fault`.
    ///
    /// With `strict=True` an unusable measurement raises `MeasurementError` instead (the
    /// state is left exactly as after a faulty step: estimates held).
    ///
    /// A value that is not a real number is a `ParameterError` naming the argument. The
    /// arguments are converted before the controller is touched, so an argument whose
    /// `__float__` steps this same controller runs that step first; a controller in use by
    /// another thread raises `RuntimeError` saying so.
    #[pyo3(signature = (x, p, x_d, dx_d, ddx_d=None))]
    fn step(
        slf: &Bound<'_, Self>,
        x: &Bound<'_, PyAny>,
        p: &Bound<'_, PyAny>,
        x_d: &Bound<'_, PyAny>,
        dx_d: &Bound<'_, PyAny>,
        ddx_d: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<f64> {
        let py = slf.py();
        let (x, p, x_d, dx_d) = (
            real(py, "x", x)?,
            real(py, "p", p)?,
            real(py, "x_d", x_d)?,
            real(py, "dx_d", dx_d)?,
        );
        let ddx_d = match ddx_d {
            Some(v) => Some(real(py, "ddx_d", v)?),
            None => None,
        };
        let mut this = slf.try_borrow_mut().map_err(|_| {
            PyRuntimeError::new_err(
                "Controller.step: this Controller is in use by another call (another \
                 thread, or a callback inside a step); one step at a time",
            )
        })?;
        let ddx_d = match ddx_d {
            Some(v) => v,
            // The line-preview feedforward previews the reference with its acceleration.
            None if this.ctrl.kind() == core::ControllerKind::LinePreview => {
                return Err(parameter_error(
                    py,
                    &core::ParameterError::other(
                        "ddx_d",
                        "None",
                        "the reference acceleration, m/s^2: controller line-preview previews \
                         the reference with it",
                    ),
                ))
            }
            None => 0.0,
        };
        this.step_values(py, x, p, x_d, dx_d, ddx_d)
    }

    /// The pressure `step` takes: `"p_v"` (valve port, the `dsc` law) or `"p_a"` (chamber,
    /// the `no-line-compensation` law).
    #[getter]
    fn measures(&self) -> &'static str {
        self.ctrl.measured_pressure().name()
    }

    /// Back to the initial state (a-priori estimates, observer at its initial value).
    fn reset(&mut self, py: Python<'_>) -> PyResult<()> {
        self.state = self
            .ctrl
            .initial_state(self.observer_init)
            .map_err(|e| parameter_error(py, &e))?;
        Ok(())
    }

    /// The whole internal state as a dict.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.state;
        let d = PyDict::new(py);
        d.set_item("steps", s.steps)?;
        d.set_item("x_hat", s.velocity.x_hat)?;
        d.set_item("v_hat", s.velocity.v_hat)?;
        d.set_item("p_a_hat", s.observer.p_a)?;
        d.set_item("p_l_hat", s.observer.p_l)?;
        d.set_item("x2d", s.x2d)?;
        d.set_item("sd", s.sd)?;
        d.set_item("zd", s.zd)?;
        d.set_item("b_hat", s.b_hat)?;
        d.set_item("F_f_hat", s.F_f_hat)?;
        d.set_item("d_f_hat", s.d_f_hat)?;
        d.set_item("e1", s.e1)?;
        d.set_item("s1", s.s1)?;
        d.set_item("s2", s.s2)?;
        d.set_item("s3", s.s3)?;
        d.set_item("q_d", s.q_d)?;
        d.set_item("A_u", s.a_u)?;
        d.set_item("u", s.u)?;
        d.set_item("saturated", s.saturated)?;
        d.set_item("fault", s.fault)?;
        d.set_item("fault_count", s.fault_count)?;
        Ok(d)
    }

    /// Estimated chamber pressure, Pa.
    #[getter]
    fn p_a_hat(&self) -> f64 {
        self.state.observer.p_a
    }
    /// Estimated line pressure, Pa.
    #[getter]
    fn p_l_hat(&self) -> f64 {
        self.state.observer.p_l
    }
    /// Estimated velocity, m/s.
    #[getter]
    fn v_hat(&self) -> f64 {
        self.state.velocity.v_hat
    }
    /// Estimate of b, N s/m.
    #[getter]
    fn b_hat(&self) -> f64 {
        self.state.b_hat
    }
    /// Estimate of F_f, N.
    #[getter(F_f_hat)]
    fn f_f_hat(&self) -> f64 {
        self.state.F_f_hat
    }
    /// Estimate of d_f, N.
    #[getter]
    fn d_f_hat(&self) -> f64 {
        self.state.d_f_hat
    }
    /// Last commanded valve area, m^2.
    #[getter(A_u)]
    fn a_u(&self) -> f64 {
        self.state.a_u
    }
    /// Fault flags of the last step (0 when healthy).
    #[getter]
    fn fault(&self) -> u32 {
        self.state.fault
    }
    /// Control period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.ctrl.dt()
    }
}

impl PyController {
    #[allow(clippy::too_many_arguments)]
    fn build(
        py: Python<'_>,
        model: core::PlantParams,
        gains: core::DscGains,
        controller: &str,
        dt: f64,
        observer_init: Option<f64>,
        strict: bool,
    ) -> PyResult<Self> {
        let pe = |e: core::ParameterError| parameter_error(py, &e);
        let kind = core::ControllerKind::from_name(controller).map_err(pe)?;
        let default_init = core::scenario::OBSERVER_INIT;
        if kind != core::ControllerKind::Dsc {
            if let Some(v) = observer_init.filter(|v| v.to_bits() != default_init.to_bits()) {
                return Err(pe(core::ParameterError::new(
                    "observer_init",
                    v,
                    format!(
                        "None with controller = {} (it has no observer)",
                        kind.name()
                    ),
                )));
            }
        }
        let observer_init = observer_init.unwrap_or(default_init);
        let ctrl = core::Controller::new(model, gains, kind, dt).map_err(pe)?;
        let state = ctrl.initial_state(observer_init).map_err(pe)?;
        Ok(Self {
            ctrl,
            state,
            observer_init,
            strict,
        })
    }

    fn step_values(
        &mut self,
        py: Python<'_>,
        x: f64,
        p: f64,
        x_d: f64,
        dx_d: f64,
        ddx_d: f64,
    ) -> PyResult<f64> {
        let (p_v, p_a) = match self.ctrl.measured_pressure() {
            core::MeasuredPressure::ValvePort => (p, f64::NAN),
            core::MeasuredPressure::Chamber => (f64::NAN, p),
        };
        let u = self.ctrl.step(
            &mut self.state,
            &core::ControllerInput {
                x,
                p_v,
                p_a,
                x_d,
                dx_d,
                ddx_d,
            },
        );
        if self.strict && self.state.fault != 0 {
            let err = MeasurementError::new_err(format!(
                "unusable measurement (fault flags {:#x}): x = {x}, {} = {p}, x_d = {x_d}, dx_d = {dx_d}, ddx_d = {ddx_d}",
                self.state.fault,
                self.ctrl.measured_pressure().name()
            ));
            let _ = err.value(py).setattr("fault", self.state.fault);
            return Err(err);
        }
        Ok(u)
    }
}

/// Rebuilds a pickled `Controller` (configuration + state bytes).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn _restore_controller(
    py: Python<'_>,
    params: PyPlantParams,
    gains: PyDscGains,
    controller: &str,
    dt: f64,
    observer_init: f64,
    strict: bool,
    state: &[u8],
) -> PyResult<PyController> {
    let mut c = PyController::build(
        py,
        params.inner,
        gains.inner,
        controller,
        dt,
        Some(observer_init),
        strict,
    )?;
    c.state = c.ctrl.restore(state).map_err(|e| parameter_error(py, &e))?;
    Ok(c)
}

/// A plant's model and state, of either kind.
enum PlantKindState {
    Lumped(Box<core::LumpedPlant>, core::PlantState),
    HiFi(Box<core::HiFiPlant>, core::HiFiState),
}

/// A plant stepped one control period at a time: the lumped plant or the high-fidelity one
/// (`plant="high-fidelity"`, options `hifi`).
#[pyclass(module = "pneumri._core", name = "Plant")]
pub struct PyPlant {
    inner: PlantKindState,
    dt: f64,
    warnings: core::Warnings,
}

impl PyPlant {
    fn params(&self) -> core::PlantParams {
        match &self.inner {
            PlantKindState::Lumped(p, _) => *p.params(),
            PlantKindState::HiFi(p, _) => *p.params(),
        }
    }

    fn hifi_dict<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        match &self.inner {
            PlantKindState::Lumped(..) => Ok(None),
            PlantKindState::HiFi(p, _) => {
                let d = PyDict::new(py);
                for (k, v) in p.hifi().to_pairs() {
                    d.set_item(k, v)?;
                }
                Ok(Some(d))
            }
        }
    }
}

/// Rebuilds a pickled `Plant` (configuration + state bytes).
#[pyfunction]
#[pyo3(signature = (params, dt, state, plant="lumped", hifi=None))]
fn _restore_plant(
    py: Python<'_>,
    params: PyPlantParams,
    dt: f64,
    state: &[u8],
    plant: &str,
    hifi: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyPlant> {
    let kind = core::PlantKind::from_name(plant).map_err(|e| parameter_error(py, &e))?;
    let hifi = parse_hifi(py, hifi)?;
    let mut p = PyPlant::build(py, params.inner, None, dt, kind, hifi)?;
    p.restore_bytes(py, state)?;
    Ok(p)
}

#[pymethods]
impl PyPlant {
    #[new]
    #[pyo3(signature = (params=None, state0=None, *, dt=None, plant="lumped", hifi=None))]
    fn new(
        py: Python<'_>,
        params: Option<&Bound<'_, PyAny>>,
        state0: Option<&Bound<'_, PyAny>>,
        dt: Option<&Bound<'_, PyAny>>,
        plant: &str,
        hifi: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let params = params_arg(py, "params", params)?;
        let dt = match dt {
            Some(v) if !v.is_none() => real(py, "dt", v)?,
            _ => core::scenario::DT,
        };
        let state0 = match state0 {
            Some(v) if !v.is_none() => Some(state0_arg(py, v)?),
            _ => None,
        };
        let kind = core::PlantKind::from_name(plant).map_err(|e| parameter_error(py, &e))?;
        let hifi = parse_hifi(py, hifi)?;
        Self::build(py, params, state0, dt, kind, hifi)
    }

    /// The plant's kind: `"lumped"` or `"high-fidelity"`.
    #[getter]
    fn plant(&self) -> &'static str {
        match &self.inner {
            PlantKindState::Lumped(..) => "lumped",
            PlantKindState::HiFi(..) => "high-fidelity",
        }
    }

    /// The state as bytes (`pneu_core::checkpoint` layout for the lumped plant,
    /// `HiFiState::to_bytes` for the high-fidelity one, noise generator included).
    fn state_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, pyo3::types::PyBytes> {
        match &self.inner {
            PlantKindState::Lumped(_, st) => pyo3::types::PyBytes::new(py, &st.to_bytes()),
            PlantKindState::HiFi(_, st) => pyo3::types::PyBytes::new(py, &st.to_bytes()),
        }
    }

    /// Restores a state written by `state_bytes` of a plant of the same kind and options.
    fn restore(&mut self, py: Python<'_>, data: &Bound<'_, PyAny>) -> PyResult<()> {
        let data = bytes_arg(py, data)?;
        self.restore_bytes(py, &data)
    }

    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let this = slf.borrow();
        let restore = py.import("pneumri._core")?.getattr("_restore_plant")?;
        let args = (
            PyPlantParams {
                inner: this.params(),
            },
            this.dt,
            this.state_bytes(py),
            this.plant(),
            this.hifi_dict(py)?,
        );
        Ok((restore, args.into_pyobject(py)?))
    }

    /// Advances one period with valve voltage `u` (V) held; returns the sensor readings
    /// `(x, p_v)` (on the high-fidelity plant with its sensor noise and quantization).
    fn step(&mut self, py: Python<'_>, u: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
        let u = real(py, "u", u)?;
        if !(u.is_finite() && (0.0..=10.0).contains(&u)) {
            return Err(parameter_error(
                py,
                &core::ParameterError::new("u", u, "a valve voltage in [0, 10] V"),
            ));
        }
        let dt = self.dt;
        let (info, m) = match &mut self.inner {
            PlantKindState::Lumped(pl, st) => {
                let mut s = *st;
                let info = pl
                    .step(&mut s, u, dt)
                    .map_err(|e| simulation_error(py, &e, None))?;
                *st = s;
                (info, pl.measure(&s))
            }
            PlantKindState::HiFi(pl, st) => {
                let mut s = st.clone();
                let info = pl
                    .step(&mut s, u, dt)
                    .map_err(|e| simulation_error(py, &e, None))?;
                *st = s;
                (info, pl.measure(st))
            }
        };
        self.warnings.add(info);
        Ok((m.x, m.p_v))
    }

    /// The state `(x, v, p_a, p_l)` (`p_l` the mean line pressure).
    #[getter]
    fn state(&self) -> (f64, f64, f64, f64) {
        match &self.inner {
            PlantKindState::Lumped(_, s) => (s.x, s.v, s.p_a, s.p_l),
            PlantKindState::HiFi(_, s) => (s.x(), s.v(), s.p_a(), s.p_l()),
        }
    }

    /// Simulated time, s.
    #[getter]
    fn t(&self) -> f64 {
        match &self.inner {
            PlantKindState::Lumped(_, s) => s.t,
            PlantKindState::HiFi(_, s) => s.t,
        }
    }

    /// Counters of numerical trouble since this plant was built: `substep_cap`,
    /// `max_substeps`, `total_substeps` (as a run's `warnings`).
    #[getter]
    fn warnings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        warnings_dict(py, &self.warnings)
    }

    /// The sensor readings `(x, p_v)` of the current state (on the high-fidelity plant each
    /// reading draws new sensor noise).
    fn measure(&mut self) -> (f64, f64) {
        let m = match &mut self.inner {
            PlantKindState::Lumped(pl, s) => pl.measure(s),
            PlantKindState::HiFi(pl, s) => pl.measure(s),
        };
        (m.x, m.p_v)
    }
}

/// `(x, v, p_a, p_l)` from any sequence of 4 real numbers (a tuple, a list, an array).
fn state0_arg(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<(f64, f64, f64, f64)> {
    let allowed = "a sequence (x, v, p_a, p_l) of 4 real numbers";
    let items: Vec<Bound<'_, PyAny>> = v
        .try_iter()
        .and_then(|it| it.collect::<PyResult<Vec<_>>>())
        .map_err(|_| bad_arg(py, "state0", v, allowed))?;
    if items.len() != 4 {
        return Err(bad_arg(py, "state0", v, allowed));
    }
    let names = ["state0.x", "state0.v", "state0.p_a", "state0.p_l"];
    let mut s = [0.0; 4];
    for ((slot, item), name) in s.iter_mut().zip(&items).zip(names) {
        *slot = real(py, name, item)?;
    }
    Ok((s[0], s[1], s[2], s[3]))
}

impl PyPlant {
    fn build(
        py: Python<'_>,
        params: core::PlantParams,
        state0: Option<(f64, f64, f64, f64)>,
        dt: f64,
        kind: core::PlantKind,
        hifi: Option<core::HiFiParams>,
    ) -> PyResult<Self> {
        let pe = |e: core::ParameterError| parameter_error(py, &e);
        core::scenario::check_dt("dt", dt).map_err(pe)?;
        let inner = match kind {
            core::PlantKind::Lumped => {
                no_hifi_for_lumped(&hifi).map_err(pe)?;
                let pl = core::LumpedPlant::new(params, core::Integrator::default()).map_err(pe)?;
                let st = lumped_state0(&pl, state0, 0.0).map_err(pe)?;
                PlantKindState::Lumped(Box::new(pl), st)
            }
            core::PlantKind::HighFidelity => {
                let pl = core::HiFiPlant::new(params, hifi.unwrap_or_default()).map_err(pe)?;
                let st = hifi_state0(&pl, state0, 0.0).map_err(pe)?;
                PlantKindState::HiFi(Box::new(pl), st)
            }
        };
        Ok(Self {
            inner,
            dt,
            warnings: core::Warnings::default(),
        })
    }

    fn restore_bytes(&mut self, py: Python<'_>, data: &[u8]) -> PyResult<()> {
        let pe = |e: core::ParameterError| parameter_error(py, &e);
        match &mut self.inner {
            PlantKindState::Lumped(pl, st) => {
                let s = core::PlantState::from_bytes(data).map_err(pe)?;
                pl.validate_state(&s).map_err(pe)?;
                *st = s;
            }
            PlantKindState::HiFi(pl, st) => {
                *st = pl.state_from_bytes(data).map_err(pe)?;
            }
        }
        Ok(())
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ParameterError", m.py().get_type::<ParameterError>())?;
    m.add("SimulationError", m.py().get_type::<SimulationError>())?;
    m.add("MeasurementError", m.py().get_type::<MeasurementError>())?;
    let flags = PyDict::new(m.py());
    flags.set_item("X_NON_FINITE", core::fault::X_NON_FINITE)?;
    flags.set_item("X_OUT_OF_RANGE", core::fault::X_OUT_OF_RANGE)?;
    flags.set_item("P_INVALID", core::fault::P_INVALID)?;
    flags.set_item("REF_NON_FINITE", core::fault::REF_NON_FINITE)?;
    flags.set_item("REF_OUT_OF_RANGE", core::fault::REF_OUT_OF_RANGE)?;
    flags.set_item("NUMERIC", core::fault::NUMERIC)?;
    flags.set_item("X_STALE", core::fault::X_STALE)?;
    m.add("FAULT_FLAGS", flags)?;
    m.add_function(wrap_pyfunction!(_restore_controller, m)?)?;
    m.add_function(wrap_pyfunction!(_restore_plant, m)?)?;
    m.add_function(wrap_pyfunction!(_plant_params_from_state, m)?)?;
    m.add_function(wrap_pyfunction!(_dsc_gains_from_state, m)?)?;
    let integrators = PyDict::new(m.py());
    for (name, kind) in [
        ("lumped", core::PlantKind::Lumped),
        ("high-fidelity", core::PlantKind::HighFidelity),
    ] {
        if let core::Integrator::Rk4Adaptive {
            h_lambda,
            n_min,
            n_max,
        } = kind.default_integrator()
        {
            integrators.set_item(name, ("rk4-adaptive", h_lambda, n_min, n_max))?;
        }
    }
    m.add("DEFAULT_INTEGRATORS", integrators)?;
    m.add("MAX_STEPS", core::MAX_STEPS)?;
    m.add("SIGNALS", core::SIGNALS.to_vec())?;
    m.add("REFERENCE_NAMES", core::reference::REFERENCE_NAMES.to_vec())?;
    m.add("CONTROLLER_NAMES", core::ControllerKind::NAMES.to_vec())?;
    m.add("DEFAULT_CONTROLLER", core::ControllerKind::DEFAULT.name())?;
    m.add("PLANT_NAMES", core::PlantKind::NAMES.to_vec())?;
    m.add("HIFI_FIELDS", core::hifi::HiFiParams::FIELDS.to_vec())?;
    let hifi_defaults = PyDict::new(m.py());
    for (k, v) in core::hifi::HiFiParams::default().to_pairs() {
        hifi_defaults.set_item(k, v)?;
    }
    m.add("HIFI_DEFAULTS", hifi_defaults)?;
    m.add("SCENARIOS", scenarios_dict(m.py())?)?;
    m.add_class::<PyPlantParams>()?;
    m.add_class::<PyDscGains>()?;
    m.add_class::<PyRunSpec>()?;
    m.add_class::<PyController>()?;
    m.add_class::<PyPlant>()?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_many, m)?)?;
    m.add_function(wrap_pyfunction!(open_loop, m)?)?;
    m.add_function(wrap_pyfunction!(reference_samples, m)?)?;
    m.add_function(wrap_pyfunction!(frequency_response, m)?)?;
    register_identification(m)?;
    Ok(())
}

/// The scenario definitions (`pneu_core::scenario`) as plain Python data.
fn scenarios_dict(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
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

// ------------------------------------------------------------------ identification
// Batched open-loop replays of many short windows of one log (multiple shooting in
// `pneumri.identification`): one call, the GIL released once, the windows split over
// `workers` scoped threads. (Thread-parallel calls of `open_loop` from Python serialise
// on re-acquiring the GIL after each short replay: measured 10x slower than one thread.)

/// The `(x, p_v, p_a)` float64 arrays of [`open_loop_windows`].
type WindowArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// The registration of this block's functions (one line in `_core`).
fn register_identification(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(open_loop_windows, m)?)?;
    Ok(())
}

/// Replays `window` steps of `u` from each start index of `starts`, from the matching
/// `states` (`(x, v, p_a, p_l)`, as `open_loop`'s `state0`), on the lumped plant or the
/// high-fidelity one (`hifi` options). Returns the true `(x, p_v, p_a)` at the `window`
/// samples after each start as three float64 arrays of `len(starts) * window` values
/// (window after window). `workers`: threads (None: the cores, never more than windows).
#[pyfunction]
#[pyo3(signature = (u, starts, window, states, params=None, dt=1e-3, integrator=None, *, plant="lumped", hifi=None, workers=None))]
#[allow(clippy::too_many_arguments)]
fn open_loop_windows<'py>(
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
    let pe = |e: core::ParameterError| parameter_error(py, &e);
    let kind = core::PlantKind::from_name(plant).map_err(pe)?;
    let integrator =
        parse_integrator(py, integrator, kind)?.unwrap_or_else(|| kind.default_integrator());
    let hifi = parse_hifi(py, hifi)?;
    let u = u.as_slice()?.to_vec();
    if states.len() != starts.len() {
        return Err(pe(core::ParameterError::other(
            "states",
            format!("{} states", states.len()),
            format!("one state per start ({})", starts.len()),
        )));
    }
    if window == 0 {
        return Err(pe(core::ParameterError::other(
            "window",
            "0",
            "at least 1 step",
        )));
    }
    if let Some(i) = starts
        .iter()
        .position(|&k| k.saturating_add(window) > u.len())
    {
        return Err(pe(core::ParameterError::other(
            format!("starts[{i}]"),
            format!("{}", starts.get(i).copied().unwrap_or(0)),
            format!(
                "a start with {window} samples of u after it ({} in u)",
                u.len()
            ),
        )));
    }
    let workers = match workers {
        Some(0) => {
            return Err(pe(core::ParameterError::other(
                "workers",
                "0",
                "None or an int >= 1",
            )))
        }
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    }
    .min(starts.len().max(1));
    let params = params.map(|p| p.inner).unwrap_or_default();
    let out = match kind {
        core::PlantKind::Lumped => {
            no_hifi_for_lumped(&hifi).map_err(pe)?;
            let pl = core::LumpedPlant::new(params, integrator).map_err(pe)?;
            let s0 = states
                .iter()
                .map(|&s| lumped_state0(&pl, Some(s), 0.0))
                .collect::<Result<Vec<_>, _>>()
                .map_err(pe)?;
            interruptible(py, move |cancel| {
                replay_windows(&pl, &s0, &u, &starts, window, dt, workers, cancel)
            })?
        }
        core::PlantKind::HighFidelity => {
            let pl = core::HiFiPlant::with_integrator(params, hifi.unwrap_or_default(), integrator)
                .map_err(pe)?;
            let s0 = states
                .iter()
                .map(|&s| hifi_state0(&pl, Some(s), 0.0))
                .collect::<Result<Vec<_>, _>>()
                .map_err(pe)?;
            interruptible(py, move |cancel| {
                replay_windows(&pl, &s0, &u, &starts, window, dt, workers, cancel)
            })?
        }
    }
    .map_err(|e| to_py(py, &e, None))?;
    let (x, p_v, p_a) = out;
    Ok((
        x.into_pyarray(py),
        p_v.into_pyarray(py),
        p_a.into_pyarray(py),
    ))
}

/// The three output columns of [`replay_windows`].
type WindowColumns = (Vec<f64>, Vec<f64>, Vec<f64>);

/// The windows of [`open_loop_windows`], split into `workers` contiguous chunks.
#[allow(clippy::too_many_arguments)]
fn replay_windows<P>(
    pl: &P,
    states: &[P::State],
    u: &[f64],
    starts: &[usize],
    window: usize,
    dt: f64,
    workers: usize,
    cancel: &AtomicBool,
) -> Result<WindowColumns, core::PneuError>
where
    P: core::Plant + Sync,
    P::State: Send + Sync,
{
    let one = |i: usize| -> Result<WindowColumns, core::PneuError> {
        let (Some(&k), Some(s0)) = (starts.get(i), states.get(i)) else {
            return Ok((Vec::new(), Vec::new(), Vec::new()));
        };
        let seg = u.get(k..k + window).unwrap_or(&[]);
        let tr = core::sim::open_loop_plant_cancellable(pl, s0.clone(), seg, dt, cancel)?;
        let tail = |v: Vec<f64>| v.get(1..).map(<[f64]>::to_vec).unwrap_or_default();
        Ok((tail(tr.x), tail(tr.p_v), tail(tr.p_a)))
    };
    let n = starts.len();
    let chunk = n.div_ceil(workers.max(1)).max(1);
    let parts: Vec<Result<Vec<WindowColumns>, core::PneuError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..n)
            .step_by(chunk)
            .map(|lo| {
                let one = &one;
                scope.spawn(move || (lo..(lo + chunk).min(n)).map(one).collect())
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(core::ParameterError::other("windows", "a replay", "no panic").into())
                })
            })
            .collect()
    });
    let (mut x, mut p_v, mut p_a) = (
        Vec::with_capacity(n * window),
        Vec::with_capacity(n * window),
        Vec::with_capacity(n * window),
    );
    for part in parts {
        for (a, b, c) in part? {
            x.extend(a);
            p_v.extend(b);
            p_a.extend(c);
        }
    }
    Ok((x, p_v, p_a))
}
