//! The step API's plant: `Plant`, the lumped or the high-fidelity plant (`AnyPlant`)
//! advanced one control period at a time, with checkpoints and pickling.

use crate::args::{bytes_arg, params_arg, parse_hifi, real, state0_arg};
use crate::errors::{parameter_error, simulation_error};
use crate::params::PyPlantParams;
use crate::run::warnings_dict;
use core::Plant as _;
use pneu_core as core;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// A plant stepped one control period at a time: the lumped plant or the high-fidelity one
/// (`plant="high-fidelity"`, options `hifi`).
#[pyclass(module = "pneumri._core", name = "Plant")]
pub struct PyPlant {
    plant: core::AnyPlant,
    state: core::AnyState,
    dt: f64,
    warnings: core::Warnings,
}

impl PyPlant {
    /// The plant (for `linearize`).
    pub(crate) fn core_plant(&self) -> &core::AnyPlant {
        &self.plant
    }

    /// Its current state (for `linearize`).
    pub(crate) fn core_state(&self) -> &core::AnyState {
        &self.state
    }

    fn hifi_dict<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        match self.plant.hifi() {
            None => Ok(None),
            Some(h) => {
                let d = PyDict::new(py);
                for (k, v) in h.to_pairs() {
                    d.set_item(k, v)?;
                }
                Ok(Some(d))
            }
        }
    }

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
        let plant = core::AnyPlant::new(kind, params, hifi, None).map_err(pe)?;
        let state = plant.start_state(state0, 0.0).map_err(pe)?;
        Ok(Self {
            plant,
            state,
            dt,
            warnings: core::Warnings::default(),
        })
    }
}

/// Rebuilds a pickled `Plant` (configuration + state bytes).
#[pyfunction]
#[pyo3(signature = (params, dt, state, plant="lumped", hifi=None))]
pub(crate) fn _restore_plant(
    py: Python<'_>,
    params: PyPlantParams,
    dt: f64,
    state: &[u8],
    plant: &str,
    hifi: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyPlant> {
    let pe = |e: core::ParameterError| parameter_error(py, &e);
    let kind = core::PlantKind::from_name(plant).map_err(pe)?;
    let hifi = parse_hifi(py, hifi)?;
    let mut p = PyPlant::build(py, params.inner, None, dt, kind, hifi)?;
    p.state = p.plant.state_from_bytes(state).map_err(pe)?;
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
        self.plant.kind().name()
    }

    /// The state as bytes (`pneu_core::checkpoint` layout for the lumped plant,
    /// `HiFiState::to_bytes` for the high-fidelity one, noise generator included).
    fn state_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, pyo3::types::PyBytes> {
        pyo3::types::PyBytes::new(py, &self.plant.state_bytes(&self.state))
    }

    /// Restores a state written by `state_bytes` of a plant of the same kind and options.
    fn restore(&mut self, py: Python<'_>, data: &Bound<'_, PyAny>) -> PyResult<()> {
        let data = bytes_arg(py, data)?;
        self.state = self
            .plant
            .state_from_bytes(&data)
            .map_err(|e| parameter_error(py, &e))?;
        Ok(())
    }

    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let this = slf.borrow();
        let restore = py.import("pneumri._core")?.getattr("_restore_plant")?;
        let args = (
            PyPlantParams {
                inner: *this.plant.params(),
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
        // On a copy: a step that fails leaves the state as it was.
        let mut s = self.state.clone();
        let info = self
            .plant
            .step(&mut s, u, self.dt)
            .map_err(|e| simulation_error(py, &e, None))?;
        self.state = s;
        self.warnings.add(info);
        let m = self.plant.measure(&mut self.state);
        Ok((m.x, m.p_v))
    }

    /// The state `(x, v, p_a, p_l)` (`p_l` the mean line pressure).
    #[getter]
    fn state(&self) -> (f64, f64, f64, f64) {
        let t = self.plant.truth(&self.state);
        (t.x, t.v, t.p_a, t.p_l)
    }

    /// Simulated time, s.
    #[getter]
    fn t(&self) -> f64 {
        self.plant.time(&self.state)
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
        let m = self.plant.measure(&mut self.state);
        (m.x, m.p_v)
    }
}
