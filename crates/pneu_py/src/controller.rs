//! The step API's controller: `Controller`, one call per control period, with its state
//! visible by name, checkpoints and pickling.

use crate::args::{bytes_arg, flag, gains_arg, gains_object, params_arg, real, text};
use crate::errors::{parameter_error, MeasurementError};
use crate::params::PyPlantParams;
use pneu_core as core;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// The step-by-step controller (any of the three laws: line-preview by default, the DSC,
/// the comparison law), one call per control period, for hardware-in-the-loop and
/// real-time hosts.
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
        let kind = match controller {
            Some(c) if !c.is_none() => core::ControllerKind::from_name(&text(py, "controller", c)?)
                .map_err(|e| parameter_error(py, &e))?,
            _ => core::ControllerKind::DEFAULT,
        };
        let gains = gains_arg(py, gains, kind)?;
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
        Self::build(py, model, gains, kind, dt, observer_init, strict)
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
            gains_object(py, this.ctrl.gains())?,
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
    ///
    /// `ahead`, for a law that previews the reference (`preview_steps` not None): the
    /// reference `((x, dx, ddx), (x, dx, ddx))` that many control periods after this
    /// sample (`preview_steps[0]`, then `preview_steps[1]`); the feedforward reads it
    /// instead of extrapolating the present sample (what `simulate` does, knowing the
    /// reference). Refused by the other laws.
    #[pyo3(signature = (x, p, x_d, dx_d, ddx_d=None, *, ahead=None))]
    fn step(
        slf: &Bound<'_, Self>,
        x: &Bound<'_, PyAny>,
        p: &Bound<'_, PyAny>,
        x_d: &Bound<'_, PyAny>,
        dx_d: &Bound<'_, PyAny>,
        ddx_d: Option<&Bound<'_, PyAny>>,
        ahead: Option<&Bound<'_, PyAny>>,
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
        let ahead = match ahead {
            Some(a) if !a.is_none() => Some(ahead_arg(py, a)?),
            _ => None,
        };
        let mut this = slf.try_borrow_mut().map_err(|_| {
            PyRuntimeError::new_err(
                "Controller.step: this Controller is in use by another call (another \
                 thread, or a callback inside a step); one step at a time",
            )
        })?;
        let kind = this.ctrl.kind();
        let ddx_d = match ddx_d {
            Some(v) => v,
            None if kind.requires_acceleration() => {
                return Err(parameter_error(
                    py,
                    &core::ParameterError::other(
                        "ddx_d",
                        "None",
                        format!(
                            "the reference acceleration, m/s^2: controller {} previews the \
                             reference with it",
                            kind.name()
                        ),
                    ),
                ))
            }
            None => 0.0,
        };
        if ahead.is_some() && this.ctrl.preview_steps().is_none() {
            return Err(parameter_error(
                py,
                &core::ParameterError::other(
                    "ahead",
                    "a reference ahead",
                    format!(
                        "None: controller {} does not preview the reference",
                        kind.name()
                    ),
                ),
            ));
        }
        this.step_values(py, x, p, x_d, dx_d, ddx_d, ahead.as_ref())
    }

    /// How far ahead the law reads the reference, control periods: `(preview,
    /// friction)` for `step`'s `ahead` (the line-preview law, its timing scaled to the
    /// model's line), or None for the laws that do not preview it.
    #[getter]
    fn preview_steps(&self) -> Option<(usize, usize)> {
        self.ctrl.preview_steps()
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

    /// The whole internal state as a dict: the frame's fields and the active law's, by
    /// the names of the checkpoint (one field list, `Controller::state_fields`); arrays
    /// (the line-preview law's delay line, covariance and filters) as lists.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let mut err = Ok(());
        self.ctrl.state_fields(&self.state, |name, values| {
            let set = match values {
                [v] if matches!(
                    name,
                    "steps"
                        | "fault"
                        | "fault_count"
                        | "gap"
                        | "stale"
                        | "head"
                        | "clean"
                        | "p_stale"
                        | "contra"
                        | "contra_hold"
                        | "rejoin_step"
                        | "rejoin_len"
                ) =>
                {
                    d.set_item(name, *v as u64)
                }
                [v] if matches!(name, "started" | "saturated") => d.set_item(name, *v != 0.0),
                [v] => d.set_item(name, *v),
                vs => d.set_item(name, vs.to_vec()),
            };
            if err.is_ok() {
                err = set;
            }
        });
        err?;
        Ok(d)
    }

    /// The observer's estimate of the chamber pressure, Pa (`dsc` only: the other laws
    /// have no observer; line-preview's reconstruction is `p_a_rec`).
    #[getter]
    fn p_a_hat(&self) -> PyResult<f64> {
        self.observer_state().map(|o| o.p_a)
    }
    /// The observer's estimate of the line pressure, Pa (`dsc` only).
    #[getter]
    fn p_l_hat(&self) -> PyResult<f64> {
        self.observer_state().map(|o| o.p_l)
    }
    /// The line-preview law's reconstruction of the chamber pressure `est_delay` ago, Pa
    /// (`line-preview` only).
    #[getter]
    fn p_a_rec(&self) -> PyResult<f64> {
        self.state.line_preview().map(|s| s.p_a_rec).ok_or_else(|| {
            pyo3::exceptions::PyAttributeError::new_err(format!(
                "p_a_rec: controller {} has no reconstruction (line-preview's)",
                self.ctrl.kind().name()
            ))
        })
    }
    /// Estimated velocity, m/s.
    #[getter]
    fn v_hat(&self) -> f64 {
        self.state.frame.velocity.v_hat
    }
    /// Estimate of b, N s/m.
    #[getter]
    fn b_hat(&self) -> f64 {
        self.state.estimates().0
    }
    /// Estimate of F_f, N.
    #[getter(F_f_hat)]
    fn f_f_hat(&self) -> f64 {
        self.state.estimates().1
    }
    /// Estimate of d_f, N.
    #[getter]
    fn d_f_hat(&self) -> f64 {
        self.state.estimates().2
    }
    /// Last commanded valve area, m^2.
    #[getter(A_u)]
    fn a_u(&self) -> f64 {
        self.state.frame.command.a_u
    }
    /// Fault flags of the last step (0 when healthy).
    #[getter]
    fn fault(&self) -> u32 {
        self.state.fault()
    }
    /// The law's name: `"dsc"`, `"no-line-compensation"` or `"line-preview"`.
    #[getter]
    fn controller(&self) -> &'static str {
        self.ctrl.kind().name()
    }
    /// The gains of the law (`DscGains` or `LinePreviewGains`).
    #[getter]
    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        gains_object(py, self.ctrl.gains())
    }
    /// Control period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.ctrl.dt()
    }
}

impl PyController {
    /// The observer's state (`dsc` only), else an `AttributeError` saying why.
    fn observer_state(&self) -> PyResult<core::ObserverState> {
        match self.state.dsc() {
            Some(s) if self.ctrl.kind().has_observer() => Ok(s.observer),
            _ => Err(pyo3::exceptions::PyAttributeError::new_err(format!(
                "controller {} has no pressure observer (the dsc's)",
                self.ctrl.kind().name()
            ))),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn build(
        py: Python<'_>,
        model: core::PlantParams,
        gains: core::Gains,
        kind: core::ControllerKind,
        dt: f64,
        observer_init: Option<f64>,
        strict: bool,
    ) -> PyResult<Self> {
        let pe = |e: core::ParameterError| parameter_error(py, &e);
        // `None`: the default start; a kind without an observer refuses any other value
        // (`ControllerKind::check_observer_init`, in `initial_state`).
        let observer_init = observer_init.unwrap_or(core::scenario::OBSERVER_INIT);
        let ctrl = core::Controller::new(model, gains, kind, dt).map_err(pe)?;
        let state = ctrl.initial_state(observer_init).map_err(pe)?;
        Ok(Self {
            ctrl,
            state,
            observer_init,
            strict,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn step_values(
        &mut self,
        py: Python<'_>,
        x: f64,
        p: f64,
        x_d: f64,
        dx_d: f64,
        ddx_d: f64,
        ahead: Option<&core::ReferenceAhead>,
    ) -> PyResult<f64> {
        let (p_v, p_a) = match self.ctrl.measured_pressure() {
            core::MeasuredPressure::ValvePort => (p, f64::NAN),
            core::MeasuredPressure::Chamber => (f64::NAN, p),
        };
        let input = core::ControllerInput {
            x,
            p_v,
            p_a,
            x_d,
            dx_d,
            ddx_d,
        };
        let u = match ahead {
            Some(a) => self.ctrl.step_ahead(&mut self.state, &input, a),
            None => self.ctrl.step(&mut self.state, &input),
        };
        let fault = self.state.fault();
        if self.strict && fault != 0 {
            let err = MeasurementError::new_err(format!(
                "unusable measurement (fault flags {fault:#x}): x = {x}, {} = {p}, x_d = {x_d}, dx_d = {dx_d}, ddx_d = {ddx_d}",
                self.ctrl.measured_pressure().name()
            ));
            let _ = err.value(py).setattr("fault", fault);
            return Err(err);
        }
        Ok(u)
    }
}

/// Rebuilds a pickled `Controller` (configuration + state bytes).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub(crate) fn _restore_controller(
    py: Python<'_>,
    params: PyPlantParams,
    gains: &Bound<'_, PyAny>,
    controller: &str,
    dt: f64,
    observer_init: f64,
    strict: bool,
    state: &[u8],
) -> PyResult<PyController> {
    let kind = core::ControllerKind::from_name(controller).map_err(|e| parameter_error(py, &e))?;
    let gains = gains_arg(py, Some(gains), kind)?;
    let mut c = PyController::build(
        py,
        params.inner,
        gains,
        kind,
        dt,
        Some(observer_init),
        strict,
    )?;
    c.state = c.ctrl.restore(state).map_err(|e| parameter_error(py, &e))?;
    Ok(c)
}

/// `step`'s `ahead`: two `(x, dx, ddx)` triples of reals, named in errors.
fn ahead_arg(py: Python<'_>, a: &Bound<'_, PyAny>) -> PyResult<core::ReferenceAhead> {
    let bad = || {
        parameter_error(
            py,
            &core::ParameterError::other(
                "ahead",
                a.repr().map(|r| r.to_string()).unwrap_or_default(),
                "two (x, dx, ddx) triples: the reference preview_steps[0] and \
                 preview_steps[1] periods ahead",
            ),
        )
    };
    let pair: Vec<Bound<'_, PyAny>> = a.try_iter().map_err(|_| bad())?.collect::<PyResult<_>>()?;
    let [p, f] = pair.as_slice() else {
        return Err(bad());
    };
    let triple = |t: &Bound<'_, PyAny>, which: &str| -> PyResult<core::RefSample> {
        let v: Vec<Bound<'_, PyAny>> = t.try_iter().map_err(|_| bad())?.collect::<PyResult<_>>()?;
        let [x, dx, ddx] = v.as_slice() else {
            return Err(bad());
        };
        Ok(core::RefSample {
            x: real(py, &format!("ahead[{which}][0]"), x)?,
            dx: real(py, &format!("ahead[{which}][1]"), dx)?,
            ddx: real(py, &format!("ahead[{which}][2]"), ddx)?,
        })
    };
    Ok(core::ReferenceAhead {
        preview: triple(p, "0")?,
        friction: triple(f, "1")?,
    })
}
