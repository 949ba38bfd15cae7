//! Conversion and checking of Python arguments into core values: numbers, flags, names,
//! bytes, keyword overrides, the plant parameters and gains, the integrator, the
//! high-fidelity options and references. Every refusal is a `ParameterError` naming the
//! argument; the rules themselves live in the core.

use crate::errors::parameter_error;
use crate::params::{PyDscGains, PyLinePreviewGains, PyPlantParams};
use pneu_core as core;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A `ParameterError` for a Python value of the wrong type or form.
pub(crate) fn bad_arg(py: Python<'_>, field: &str, v: &Bound<'_, PyAny>, allowed: &str) -> PyErr {
    let value = v.repr().map(|r| r.to_string()).unwrap_or_default();
    parameter_error(py, &core::ParameterError::other(field, value, allowed))
}

/// A real number argument: a Python or numpy int or float (not a bool); anything else,
/// or a number too large for a float, is a `ParameterError` naming `field`. The value is
/// not range-checked here (NaN stays NaN: the step API reports it as a fault).
pub(crate) fn real(py: Python<'_>, field: &str, v: &Bound<'_, PyAny>) -> PyResult<f64> {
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
pub(crate) fn flag(py: Python<'_>, field: &str, v: &Bound<'_, PyAny>) -> PyResult<bool> {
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
pub(crate) fn text(py: Python<'_>, field: &str, v: &Bound<'_, PyAny>) -> PyResult<String> {
    v.extract::<String>()
        .map_err(|_| bad_arg(py, field, v, "a name (str)"))
}

/// `None` or a `PlantParams`.
pub(crate) fn params_arg(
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

/// The gains of the law `kind` runs: `None` (its defaults), a `DscGains` or a
/// `LinePreviewGains` (the other law's is refused), or a dict of fields over the defaults
/// (a name the law does not have is refused, named as the other law's gain when it is
/// one: `Gains::with_overrides`).
pub(crate) fn gains_arg(
    py: Python<'_>,
    v: Option<&Bound<'_, PyAny>>,
    kind: core::ControllerKind,
) -> PyResult<core::Gains> {
    let pe = |e: core::ParameterError| parameter_error(py, &e);
    let gains = match v {
        None => core::Gains::default_for(kind),
        Some(v) if v.is_none() => core::Gains::default_for(kind),
        Some(v) => {
            if let Ok(g) = v.extract::<PyDscGains>() {
                core::Gains::Dsc(g.inner)
            } else if let Ok(g) = v.extract::<PyLinePreviewGains>() {
                core::Gains::LinePreview(g.inner)
            } else if let Ok(d) = v.cast::<PyDict>() {
                let pairs = kwargs_pairs(py, Some(d))?;
                core::Gains::default_for(kind)
                    .with_overrides(kind, pairs.iter().map(|(k, v)| (k.as_str(), *v)))
                    .map_err(pe)?
            } else {
                return Err(bad_arg(
                    py,
                    "gains",
                    v,
                    "a pneumri.DscGains, a pneumri.LinePreviewGains, a dict of fields, or None",
                ));
            }
        }
    };
    gains.check_for(kind).map_err(pe)?;
    Ok(gains)
}

/// A gains object for Python: `DscGains` or `LinePreviewGains`.
pub(crate) fn gains_object(py: Python<'_>, g: core::Gains) -> PyResult<Bound<'_, PyAny>> {
    Ok(match g {
        core::Gains::Dsc(inner) => Bound::new(py, PyDscGains { inner })?.into_any(),
        core::Gains::LinePreview(inner) => Bound::new(py, PyLinePreviewGains { inner })?.into_any(),
    })
}

/// Checkpoint bytes.
pub(crate) fn bytes_arg(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<Vec<u8>> {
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

/// Reads `**kwargs` as `(name, float)` pairs; a non-number is a `ParameterError`.
pub(crate) fn kwargs_pairs(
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

/// Integrator settings from Python: `None` (the plant's default scheme) or
/// `("etd4-adaptive" | "rk4-adaptive", h_lambda, n_min, n_max)` / `("rk4-fixed" | "ros2",
/// None, n, None)`; a `None` inside takes the plant's default value.
pub(crate) type IntegratorArg<'a> = Option<(&'a str, Option<f64>, Option<u32>, Option<u32>)>;

pub(crate) fn parse_integrator(
    py: Python<'_>,
    arg: IntegratorArg<'_>,
    plant: core::PlantKind,
) -> PyResult<Option<core::Integrator>> {
    let Some((name, h, n_min, n_max)) = arg else {
        return Ok(None);
    };
    core::Integrator::from_parts(name, h, n_min, n_max, plant.default_integrator())
        .map(Some)
        .map_err(|e| parameter_error(py, &e))
}

/// High-fidelity options from a dict (`None`: none given).
pub(crate) fn parse_hifi(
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
pub(crate) fn named_reference(py: Python<'_>, name: &str) -> PyResult<core::Reference> {
    core::scenario::scenario(name)
        .map(|s| s.reference())
        .map_err(|e| parameter_error(py, &e))
}

/// `(x, v, p_a, p_l)` from any sequence of 4 real numbers (a tuple, a list, an array).
pub(crate) fn state0_arg(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<(f64, f64, f64, f64)> {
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
