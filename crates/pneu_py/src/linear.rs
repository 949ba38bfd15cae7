//! `linearize`: a step-API plant's right-hand side linearized about its current state
//! (the rules, the exact lumped Jacobians and the high-fidelity central differences, are
//! the core's `pneu_core::linearize`).

use crate::errors::parameter_error;
use crate::plant::PyPlant;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pneu_core as core;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Linearizes `plant` (a `Plant`) about its current state with the valve voltage `u`
/// held. Returns a dict: `states` (names), `z0`, `a` (n x n), `b` (n), `f` (n), `c` (one
/// row per name of `outputs`), `outputs`, `method`.
#[pyfunction]
#[pyo3(signature = (plant, u, rel_step=core::DEFAULT_REL_STEP))]
pub(crate) fn linearize<'py>(
    py: Python<'py>,
    plant: PyRef<'py, PyPlant>,
    u: f64,
    rel_step: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let lin = core::linearize(plant.core_plant(), plant.core_state(), u, rel_step)
        .map_err(|e| parameter_error(py, &e))?;
    let n = lin.states.len();
    let d = PyDict::new(py);
    d.set_item("states", lin.states)?;
    d.set_item("z0", lin.z0.into_pyarray(py))?;
    let a: Bound<'py, PyArray1<f64>> = lin.a.into_pyarray(py);
    let a: Bound<'py, PyArray2<f64>> = a.reshape([n, n])?;
    d.set_item("a", a)?;
    d.set_item("b", lin.b.into_pyarray(py))?;
    d.set_item("f", lin.f.into_pyarray(py))?;
    let rows = lin.c.len();
    let c: Vec<f64> = lin.c.into_iter().flatten().collect();
    let c: Bound<'py, PyArray2<f64>> = c.into_pyarray(py).reshape([rows, n])?;
    d.set_item("c", c)?;
    d.set_item("outputs", core::LINEAR_OUTPUTS.to_vec())?;
    d.set_item("method", lin.method.name())?;
    Ok(d)
}
