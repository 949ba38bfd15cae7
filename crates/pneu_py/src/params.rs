//! The parameter and gains classes: `PlantParams`, `DscGains` (the DSC and the comparison
//! law) and `LinePreviewGains`, immutable and validated on construction by the core.

use crate::args::kwargs_pairs;
use crate::errors::parameter_error;
use pneu_core as core;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Physical parameters of the plant (docs/model.md section 9), validated on construction.
#[pyclass(module = "pneumri._core", name = "PlantParams", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyPlantParams {
    pub(crate) inner: core::PlantParams,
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
pub(crate) fn _plant_params_from_state(
    py: Python<'_>,
    state: &Bound<'_, PyDict>,
) -> PyResult<PyPlantParams> {
    let mut inner = core::PlantParams::default();
    for (k, v) in kwargs_pairs(py, Some(state))? {
        inner.set(&k, v).map_err(|e| parameter_error(py, &e))?;
    }
    inner.validate().map_err(|e| parameter_error(py, &e))?;
    Ok(PyPlantParams { inner })
}

/// A frozen gains class over a core gains type: construction from keyword overrides of
/// the defaults, `replace`, field access, `to_dict`, `fields`, equality, `repr` and
/// pickling by value (`$restore` rebuilds it).
macro_rules! gains_class {
    ($py_ty:ident, $core_ty:ty, $name:literal, $restore:ident, $doc:literal, { $($extra:tt)* }) => {
        #[doc = $doc]
        #[pyclass(module = "pneumri._core", name = $name, frozen, from_py_object)]
        #[derive(Clone)]
        pub struct $py_ty {
            pub(crate) inner: $core_ty,
        }

        #[pymethods]
        impl $py_ty {
            #[new]
            #[pyo3(signature = (**overrides))]
            fn new(py: Python<'_>, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                Self::from_base(py, <$core_ty>::default(), overrides)
            }

            /// A copy with some fields changed.
            #[pyo3(signature = (**overrides))]
            fn replace(
                &self,
                py: Python<'_>,
                overrides: Option<&Bound<'_, PyDict>>,
            ) -> PyResult<Self> {
                Self::from_base(py, self.inner, overrides)
            }

            fn __getattr__(&self, name: &str) -> PyResult<f64> {
                self.inner.get(name).ok_or_else(|| {
                    pyo3::exceptions::PyAttributeError::new_err(format!(
                        "{} has no field {name:?}",
                        $name
                    ))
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
                <$core_ty>::FIELDS.to_vec()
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
                format!("{}({})", $name, body.join(", "))
            }

            /// Pickles as every field's value; the object itself is immutable.
            fn __reduce__<'py>(
                &self,
                py: Python<'py>,
            ) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyDict>,))> {
                let f = py.import("pneumri._core")?.getattr(stringify!($restore))?;
                Ok((f, (self.to_dict(py)?,)))
            }

            $($extra)*
        }

        impl $py_ty {
            pub(crate) fn from_base(
                py: Python<'_>,
                base: $core_ty,
                overrides: Option<&Bound<'_, PyDict>>,
            ) -> PyResult<Self> {
                let pairs = kwargs_pairs(py, overrides)?;
                <$core_ty>::with_overrides(base, pairs.iter().map(|(k, v)| (k.as_str(), *v)))
                    .map(|inner| Self { inner })
                    .map_err(|e| parameter_error(py, &e))
            }
        }

        /// Rebuilds a pickled gains object from all its fields (validated).
        #[pyfunction]
        pub(crate) fn $restore(py: Python<'_>, state: &Bound<'_, PyDict>) -> PyResult<$py_ty> {
            $py_ty::from_base(py, <$core_ty>::default(), Some(state))
        }
    };
}

gains_class!(
    PyDscGains,
    core::DscGains,
    "DscGains",
    _dsc_gains_from_state,
    "Gains of the adaptive dynamic surface controller and the comparison law, validated on construction.",
    {
    /// A named set of gains: "default", "two-plant", "paper-table1" (Table 1 as printed)
    /// or "tuned-paper-law", with optional overrides.
    #[staticmethod]
    #[pyo3(signature = (name, **overrides))]
    fn preset(
        py: Python<'_>,
        name: &Bound<'_, PyAny>,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let name = crate::args::text(py, "preset", name)?;
        let base = core::DscGains::preset(&name).map_err(|e| parameter_error(py, &e))?;
        Self::from_base(py, base, overrides)
    }

    /// Names accepted by `preset`.
    #[classattr]
    fn presets() -> Vec<&'static str> {
        core::controller::dsc::PRESETS.to_vec()
    }
}
);

gains_class!(
    PyLinePreviewGains,
    core::LinePreviewGains,
    "LinePreviewGains",
    _line_preview_gains_from_state,
    "Gains of the line-preview controller (the default), validated on construction.",
    {}
);
