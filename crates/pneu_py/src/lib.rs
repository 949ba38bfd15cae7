//! Python bindings of `pneu_core`: the `pneumri._core` extension module.
//!
//! Thin by design: each function converts arguments, calls one core function with the GIL
//! released where the work is long, and converts the result; errors become
//! `ParameterError` (a `ValueError`) or `SimulationError` (a `RuntimeError`) carrying the
//! structured fields of the core error. Nothing here panics, and no rule lives here: the
//! defaults and refusals are the core's, so that Python, C and Rust agree. By topic:
//! `errors` (exceptions, the GIL-free runner), `args` (argument conversion), `params`
//! (`PlantParams`, `DscGains`, `LinePreviewGains`), `run` (runs, replays, responses),
//! `controller` and `plant` (the step API).

mod args;
mod controller;
mod errors;
mod linear;
mod params;
mod plant;
mod run;

use pneu_core as core;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{MeasurementError, ParameterError, SimulationError};

/// The gains of controller `controller` (a name of `CONTROLLER_NAMES`; `None`: the
/// default controller) from `gains`: `None` (its defaults), a gains object (refused if it
/// is another law's) or a dict of fields (each refused unless the law has it, named as the
/// other law's gain when it is one). Returns a `DscGains` or a `LinePreviewGains`.
#[pyfunction]
#[pyo3(signature = (controller=None, gains=None))]
fn gains_for<'py>(
    py: Python<'py>,
    controller: Option<&str>,
    gains: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let kind = match controller {
        Some(name) => {
            core::ControllerKind::from_name(name).map_err(|e| errors::parameter_error(py, &e))?
        }
        None => core::ControllerKind::DEFAULT,
    };
    args::gains_object(py, args::gains_arg(py, gains, kind)?)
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
    flags.set_item("P_STUCK", core::fault::P_STUCK)?;
    flags.set_item("X_CONTRADICTS", core::fault::X_CONTRADICTS)?;
    flags.set_item("STATE_KIND", core::fault::STATE_KIND)?;
    m.add("FAULT_FLAGS", flags)?;
    m.add_function(wrap_pyfunction!(controller::_restore_controller, m)?)?;
    m.add_function(wrap_pyfunction!(plant::_restore_plant, m)?)?;
    m.add_function(wrap_pyfunction!(params::_plant_params_from_state, m)?)?;
    m.add_function(wrap_pyfunction!(params::_dsc_gains_from_state, m)?)?;
    m.add_function(wrap_pyfunction!(params::_line_preview_gains_from_state, m)?)?;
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
    m.add(
        "LINE_PREVIEW_SIGNALS",
        core::sim::LINE_PREVIEW_SIGNALS.to_vec(),
    )?;
    m.add("INTEGRATOR_NAMES", core::Integrator::NAMES.to_vec())?;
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
    m.add("SCENARIOS", run::scenarios_dict(m.py())?)?;
    m.add_class::<params::PyPlantParams>()?;
    m.add_class::<params::PyDscGains>()?;
    m.add_class::<params::PyLinePreviewGains>()?;
    m.add_class::<run::PyRunSpec>()?;
    m.add_class::<controller::PyController>()?;
    m.add_class::<plant::PyPlant>()?;
    m.add_function(wrap_pyfunction!(run::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(run::simulate_many, m)?)?;
    m.add_function(wrap_pyfunction!(run::open_loop, m)?)?;
    m.add_function(wrap_pyfunction!(run::open_loop_windows, m)?)?;
    m.add_function(wrap_pyfunction!(run::line_state_windows, m)?)?;
    m.add_function(wrap_pyfunction!(run::reference_samples, m)?)?;
    m.add_function(wrap_pyfunction!(run::frequency_response, m)?)?;
    m.add_function(wrap_pyfunction!(linear::linearize, m)?)?;
    m.add("DEFAULT_REL_STEP", core::DEFAULT_REL_STEP)?;
    m.add_function(wrap_pyfunction!(gains_for, m)?)?;
    Ok(())
}
