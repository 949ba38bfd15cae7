//! The controllers: the frame every control law shares (`frame`: kinds, inputs, fault
//! flags, the frozen-sensor check, rollback; `estimator`: the velocity estimator and the
//! notch) and one folder per law, each with its law, state and gains:
//!
//! - [`dsc`]: the paper's adaptive dynamic surface controller with the pressure observer
//!   (docs/model.md sections 4-5, Eq. 7, 11-26 with errata E4, E5) and the comparison law
//!   without line compensation (section 6, paper Fig. 4);
//! - [`line_preview`]: the line-preview controller (extension, docs/controllers.md).
//!
//! `Controller` is the immutable model (the frame and the active law), `ControllerState` the
//! data one `Controller::step` updates: the frame's state and the active law's, an enum, so
//! that a step copies (for its rollback) only its own. A new law is a folder, a variant of
//! `Gains`, `LawState` and the private `Law`, and a line in the kind list.

pub mod dsc;
pub mod estimator;
pub mod frame;
mod gains;
pub mod line_preview;

use self::dsc::observer::Observer;
use self::dsc::DscLaw;
pub use self::dsc::{DscGains, DscState};
use self::frame::Frame;
pub use self::frame::FrameState;
pub use self::gains::Gains;
pub(crate) use self::gains::{check_estimate_bounds, check_notch};
use self::line_preview::LinePreviewLaw;
pub use self::line_preview::{LinePreviewGains, LinePreviewState};
use crate::error::ParameterError;
use crate::params::PlantParams;
use crate::reference::RefSample;
use crate::scenario::OBSERVER_INIT;

/// Which control law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    /// The paper's proposed controller: observer + 4-step DSC through the line (section 6).
    Dsc,
    /// The same algorithm with the line counted as dead volume of chamber A and `p_a`
    /// measured (section 7).
    NoLineCompensation,
    /// The line-preview controller (extension, `line_preview`): feedforward previewed
    /// through the line, the valve as a source matched to the line's impedance on the
    /// measured `p_v`, position PID and a friction estimator in the line's delayed frame.
    LinePreview,
}

impl ControllerKind {
    /// The default controller: the line-preview controller, the one built for a line with
    /// waves (the DSC stays selectable as `"dsc"`).
    pub const DEFAULT: Self = Self::LinePreview;

    /// Names as the Python API and the CLI spell them.
    pub const NAMES: &'static [&'static str] = &["dsc", "no-line-compensation", "line-preview"];

    /// Parses a name of `NAMES`.
    pub fn from_name(name: &str) -> Result<Self, ParameterError> {
        match name {
            "dsc" => Ok(Self::Dsc),
            "no-line-compensation" => Ok(Self::NoLineCompensation),
            "line-preview" => Ok(Self::LinePreview),
            _ => Err(ParameterError::other(
                "controller",
                name,
                format!("one of {}", Self::NAMES.join(", ")),
            )),
        }
    }

    /// The name of this kind.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Dsc => "dsc",
            Self::NoLineCompensation => "no-line-compensation",
            Self::LinePreview => "line-preview",
        }
    }

    /// Whether this kind's law needs the reference acceleration `ddx_d` (the line-preview
    /// feedforward previews the reference with it; the DSC uses it only in extensions, 0
    /// when a front end has none). A front end without it refuses this kind.
    pub fn requires_acceleration(&self) -> bool {
        *self == Self::LinePreview
    }

    /// Whether this kind runs the pressure observer (the DSC through the line only).
    pub fn has_observer(&self) -> bool {
        *self == Self::Dsc
    }

    /// Checks the observer's initial pressure: a finite pressure > 0 Pa, and the
    /// default `OBSERVER_INIT` for a kind without an observer (a value it would ignore).
    pub fn check_observer_init(&self, observer_init: f64) -> Result<(), ParameterError> {
        if !(observer_init.is_finite() && observer_init > 0.0) {
            return Err(ParameterError::new(
                "observer_init",
                observer_init,
                "a finite pressure > 0 Pa",
            ));
        }
        if !self.has_observer() && observer_init.to_bits() != OBSERVER_INIT.to_bits() {
            return Err(ParameterError::new(
                "observer_init",
                observer_init,
                format!(
                    "the default {OBSERVER_INIT:e} Pa with controller = {} (it has no \
                     observer)",
                    self.name()
                ),
            ));
        }
        Ok(())
    }

    /// The pressure this kind measures: `p_v` for `Dsc` and `LinePreview`, `p_a` for
    /// `NoLineCompensation`.
    pub fn measured_pressure(&self) -> MeasuredPressure {
        match self {
            Self::Dsc | Self::LinePreview => MeasuredPressure::ValvePort,
            Self::NoLineCompensation => MeasuredPressure::Chamber,
        }
    }
}

/// Which pressure a control law measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MeasuredPressure {
    /// The valve-port pressure `p_v` (`ControllerInput::p_v`): the line-aware law.
    ValvePort,
    /// The chamber A pressure `p_a` (`ControllerInput::p_a`): a sensor at the cylinder.
    Chamber,
}

impl MeasuredPressure {
    /// The input field's name: `"p_v"` or `"p_a"`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::ValvePort => "p_v",
            Self::Chamber => "p_a",
        }
    }

    /// The measured pressure this kind reads from `inp`, Pa.
    #[inline(always)]
    pub fn read(&self, inp: &ControllerInput) -> f64 {
        match self {
            Self::ValvePort => inp.p_v,
            Self::Chamber => inp.p_a,
        }
    }
}

/// One sample of the controller's inputs. Each kind reads one of the two pressures
/// (`ControllerKind::measured_pressure`) and ignores the other, which may be NaN.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerInput {
    /// Measured piston position, m.
    pub x: f64,
    /// Measured valve-port pressure `p_v`, Pa: read by `Dsc` (the observer and the line
    /// conductance `a(p_v)`) and `LinePreview`; ignored by `NoLineCompensation`.
    pub p_v: f64,
    /// Measured chamber A pressure `p_a`, Pa: read by `NoLineCompensation` (section 7);
    /// ignored by `Dsc`.
    pub p_a: f64,
    /// Reference position `x_d`, m.
    pub x_d: f64,
    /// Reference velocity `dx_d/dt`, m/s.
    pub dx_d: f64,
    /// Reference acceleration, m/s^2. The paper's law does not use it (DSC needs no
    /// derivatives of the reference beyond `dx_d`); the DSC's `friction_lead` and
    /// `ref_lead` extensions and the line-preview law's feedforward do.
    pub ddx_d: f64,
}

/// The reference ahead of the sampling instant, for a law that previews it (the
/// line-preview law; [`Controller::preview_steps`] says how far): with it the law's
/// feedforward reads the reference where its pressure will act instead of extrapolating
/// the present sample (a short move that comes to rest is then not taken for a reversal).
/// Checked like the present reference (`REF_NON_FINITE`, `REF_OUT_OF_RANGE`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceAhead {
    /// The reference `preview_steps().0` control periods ahead (the feedforward's).
    pub preview: RefSample,
    /// The reference `preview_steps().1` control periods ahead (the Coulomb switch's).
    pub friction: RefSample,
}

/// Fault flags of the last step (bit set). A faulty step commands the neutral valve and
/// leaves every internal state untouched.
pub mod fault {
    /// The position measurement was not finite.
    pub const X_NON_FINITE: u32 = 1;
    /// The position measurement was outside the stroke (with a 5 mm margin).
    pub const X_OUT_OF_RANGE: u32 = 2;
    /// The pressure measurement the kind reads (`ControllerKind::measured_pressure`) was
    /// not finite or not in [0.1 p_0, 2 p_s].
    pub const P_INVALID: u32 = 4;
    /// The reference was not finite.
    pub const REF_NON_FINITE: u32 = 8;
    /// The reference was outside the envelope a rig can follow: beyond the end stops
    /// (`|x_d| > L_c/2`), faster than `REF_SPEED_MAX` or accelerating harder than
    /// `REF_ACCEL_MAX`.
    pub const REF_OUT_OF_RANGE: u32 = 16;
    /// The step produced a non-finite command or estimate (the step is undone).
    pub const NUMERIC: u32 = 32;
    /// The state was not made by a controller of this kind (`Controller::initial_state`
    /// or `Controller::restore` of the same controller): nothing is touched.
    pub const STATE_KIND: u32 = 128;
    /// The position reading has not changed for the gains' `stale_time` while the
    /// reference moves faster than `STALE_SPEED` and the piston is off the end stops: the
    /// sensor is taken as frozen.
    pub const X_STALE: u32 = 64;
    /// Reference speed above which an unchanging position reading counts as stale, m/s.
    pub const STALE_SPEED: f64 = 0.005;
    /// The pressure reading has not changed (bit for bit) for the gains' `stale_time`
    /// while the valve's command contradicts it: the valve open to the supply (`u > 5 +
    /// VALVE_OPEN`) with the reading below `(1 - P_STUCK_BAND) p_s`, or open to the
    /// exhaust (`u < 5 - VALVE_OPEN`) with it above `(1 + P_STUCK_BAND) p_0`: an open
    /// valve moves the port pressure unless it sits at the supply or the exhaust. Raised
    /// until the reading changes. (At an end stop the lumped plant's `p_v` settles at
    /// exactly `p_s` with the valve open to the supply: that is no contradiction.)
    pub const P_STUCK: u32 = 256;
    /// The position has moved against the valve driving it: for `CONTRA_TIME` the valve
    /// has stayed open to one side (`|u - 5| > VALVE_OPEN`) with the measured pressure
    /// more than `CONTRA_PRESSURE` beyond the one that balances the load (`(p_b A_b + p_0
    /// A_r)/A_a`) that way, while the position reading moved the other way by more than
    /// `CONTRA_DISTANCE`, off the end stops. (The net force then exceeds the friction: a
    /// piston going the other way turns within millimetres.) Raised for `CONTRA_HOLD`,
    /// then the law retries.
    pub const X_CONTRADICTS: u32 = 512;
    /// The envelope of `REF_OUT_OF_RANGE`: the largest reference speed, m/s (5 times the
    /// paper's and the benchmark's 0.2 m/s, twice the fastest excitation's 0.5 m/s).
    pub const REF_SPEED_MAX: f64 = 1.0;
    /// The largest reference acceleration, m/s^2: above the nominal plant's largest
    /// pressure-driven acceleration (`(p_s A_a - p_b A_b - p_0 A_r)/m`, 81 m/s^2); the
    /// paper's and the benchmark's references stay within 1 m/s^2, the excitations within
    /// 50.
    pub const REF_ACCEL_MAX: f64 = 100.0;
    /// The valve counts as open to the supply or the exhaust beyond `5 +- VALVE_OPEN` V.
    pub const VALVE_OPEN: f64 = 0.5;
    /// Relative band around `p_s` and `p_0` within which a stuck reading agrees with a
    /// valve open to that side (`P_STUCK`).
    pub const P_STUCK_BAND: f64 = 0.01;
    /// Time the valve drives the piston one way before a position moving against it
    /// counts (`X_CONTRADICTS`), s.
    pub const CONTRA_TIME: f64 = 0.3;
    /// Distance against the command that contradicts it (`X_CONTRADICTS`), m.
    pub const CONTRA_DISTANCE: f64 = 0.01;
    /// Pressure beyond the load's balance that drives the piston (`X_CONTRADICTS`), Pa:
    /// 1 bar is 7.9 N on the nominal piston, more than its friction at 0.2 m/s (4 N).
    pub const CONTRA_PRESSURE: f64 = 1e5;
    /// Time `X_CONTRADICTS` stays raised (neutral valve) before the law retries, s.
    pub const CONTRA_HOLD: f64 = 0.5;
    /// Time after a fault (or a rejoin) before the estimators learn again, s: the
    /// filters restarted on their inputs settle meanwhile.
    pub const SETTLE_TIME: f64 = 0.25;
    /// The trusted estimates: a snapshot taken every `TRUST_WINDOW` of clean steps
    /// becomes trusted once the next window has been clean too (so the trusted values
    /// are `TRUST_WINDOW` to twice that old, older than any detection delay). A fault
    /// restores them.
    pub const TRUST_WINDOW: f64 = 0.5;
    /// After a fault, an error `|x - x_d|` above `REJOIN_ERROR` is not fed to the law
    /// at once: the law tracks the reference shifted to the measured position, the shift
    /// blended to 0 by a quintic over the time it takes at `REJOIN_SPEED` and
    /// `REJOIN_ACCEL` (the paper's envelope: a bumpless return), m.
    pub const REJOIN_ERROR: f64 = 0.005;
    /// Peak speed of the rejoin's shift, m/s.
    pub const REJOIN_SPEED: f64 = 0.2;
    /// Peak acceleration of the rejoin's shift, m/s^2.
    pub const REJOIN_ACCEL: f64 = 2.0;
}

/// The active law's mutable state. Plain data without a heap allocation (so that a state
/// is copied, checkpointed and restored in real time): the variants differ in size, and a
/// step copies only the active one's fields for its rollback.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LawState {
    /// The DSC's and the comparison law's state.
    Dsc(DscState),
    /// The line-preview law's state.
    LinePreview(LinePreviewState),
}

impl LawState {
    /// Applies `action` to the active law's trusted estimates.
    pub(crate) fn guard(&mut self, action: frame::Guard) {
        match self {
            Self::Dsc(s) => s.guard(action),
            Self::LinePreview(s) => s.guard(action),
        }
    }
}

/// Mutable state of the controller: the frame's (counters, filters, valve command, faults)
/// and the active law's. Plain data, updated in place by `Controller::step`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerState {
    /// The frame's state.
    pub frame: FrameState,
    /// The active law's state.
    pub law: LawState,
}

impl ControllerState {
    /// Fault flags of the last step (see `fault`), 0 when healthy.
    pub fn fault(&self) -> u32 {
        self.frame.fault
    }

    /// The DSC's (or the comparison law's) state, when that law runs.
    pub fn dsc(&self) -> Option<&DscState> {
        match &self.law {
            LawState::Dsc(s) => Some(s),
            LawState::LinePreview(_) => None,
        }
    }

    /// The DSC's state, mutable.
    pub fn dsc_mut(&mut self) -> Option<&mut DscState> {
        match &mut self.law {
            LawState::Dsc(s) => Some(s),
            LawState::LinePreview(_) => None,
        }
    }

    /// The line-preview law's state, when that law runs.
    pub fn line_preview(&self) -> Option<&LinePreviewState> {
        match &self.law {
            LawState::LinePreview(s) => Some(s),
            LawState::Dsc(_) => None,
        }
    }

    /// The line-preview law's state, mutable.
    pub fn line_preview_mut(&mut self) -> Option<&mut LinePreviewState> {
        match &mut self.law {
            LawState::LinePreview(s) => Some(s),
            LawState::Dsc(_) => None,
        }
    }

    /// The estimates `(b^, F^_f, d^_f)` of the active law (N s/m, N, N).
    pub fn estimates(&self) -> (f64, f64, f64) {
        match &self.law {
            LawState::Dsc(s) => (s.b_hat, s.F_f_hat, s.d_f_hat),
            LawState::LinePreview(s) => (s.b_hat, s.F_f_hat, s.d_f_hat),
        }
    }
}

/// The active law's immutable model.
#[derive(Debug, Clone, PartialEq)]
enum Law {
    Dsc(DscLaw),
    LinePreview(LinePreviewLaw),
}

/// The controller's immutable part: the model parameters it believes in, its kind and
/// control period, the frame and the active law (with its gains). All mutable data lives
/// in `ControllerState`.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    params: PlantParams,
    kind: ControllerKind,
    dt: f64,
    frame: Frame,
    law: Law,
}

impl Controller {
    /// Builds a controller. `params` is the model the controller believes in; `gains` the
    /// gains of the law `kind` runs (`DscGains` for the DSC and the comparison law,
    /// `LinePreviewGains` for line-preview; another law's gains are refused). The DSC
    /// adapts its own estimates of `b`, `F_f`, `d_f` from the gains' a-priori values; the
    /// line-preview law starts them at the model's. `dt` is the control period, s.
    pub fn new(
        params: PlantParams,
        gains: impl Into<Gains>,
        kind: ControllerKind,
        dt: f64,
    ) -> Result<Self, ParameterError> {
        let gains = gains.into();
        params.validate()?;
        gains.check_for(kind)?;
        gains.validate()?;
        crate::scenario::check_dt("dt", dt)?;
        let measured = kind.measured_pressure();
        let (frame_gains, law) = match gains {
            Gains::Dsc(g) => (
                g.frame_gains(),
                Law::Dsc(DscLaw::new(&params, &g, dt, kind.has_observer())?),
            ),
            Gains::LinePreview(g) => {
                LinePreviewLaw::check(&g, dt)?;
                (
                    g.frame_gains(),
                    Law::LinePreview(LinePreviewLaw::new(&params, &g, dt)),
                )
            }
        };
        Ok(Self {
            frame: Frame::new(&params, frame_gains, measured, dt)?,
            law,
            params,
            kind,
            dt,
        })
    }

    /// The model parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The gains of the active law.
    pub fn gains(&self) -> Gains {
        match &self.law {
            Law::Dsc(l) => Gains::Dsc(*l.gains()),
            Law::LinePreview(l) => Gains::LinePreview(*l.gains()),
        }
    }

    /// The control law.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    /// The pressure this controller reads from `ControllerInput` (`p_v` or `p_a`).
    pub fn measured_pressure(&self) -> MeasuredPressure {
        self.kind.measured_pressure()
    }

    /// The control period, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The pressure observer (Eq. 7) this controller runs (`Dsc` only).
    pub fn observer(&self) -> Option<&Observer> {
        match &self.law {
            Law::Dsc(l) => l.observer(),
            Law::LinePreview(_) => None,
        }
    }

    /// The line-preview law's position feedback `(kp, kd, ki)` as it runs: its gains,
    /// rescaled to its model (`LinePreviewGains::model_scaling`); `None` for the other laws.
    pub fn line_preview_feedback(&self) -> Option<(f64, f64, f64)> {
        match &self.law {
            Law::LinePreview(l) => Some(l.feedback()),
            Law::Dsc(_) => None,
        }
    }

    /// The delay of the line-preview law's frame, control periods: its reconstruction
    /// `p_a_rec` estimates the chamber pressure this many samples ago (`None` for the
    /// other laws).
    pub fn reconstruction_delay(&self) -> Option<usize> {
        match &self.law {
            Law::LinePreview(l) => Some(l.delay),
            Law::Dsc(_) => None,
        }
    }

    /// A fresh state: the frame before its first step (valve neutral) and the law's start
    /// (the DSC's a-priori estimates and its observer at `observer_init` Pa, both
    /// pressures). `observer_init` must be the default for a kind without an observer.
    /// The filters start on the first valid step.
    pub fn initial_state(&self, observer_init: f64) -> Result<ControllerState, ParameterError> {
        self.kind.check_observer_init(observer_init)?;
        let law = match &self.law {
            Law::Dsc(l) => LawState::Dsc(DscState::new(l.gains(), observer_init)),
            Law::LinePreview(l) => LawState::LinePreview(LinePreviewState::new(l.gains())),
        };
        Ok(ControllerState {
            frame: FrameState::new(),
            law,
        })
    }

    /// One control step at the sampling instant of `inp`: the frame checks the input and
    /// conditions the position, then the active law runs (the DSC propagates its observer
    /// over the last period with the command held over it). Returns the valve voltage, V.
    /// Never allocates or panics; an unusable input returns the neutral voltage and sets
    /// `state.frame.fault` without touching any other state.
    pub fn step(&self, st: &mut ControllerState, inp: &ControllerInput) -> f64 {
        self.step_with(st, inp, None)
    }

    /// How far ahead the law reads the reference, control periods: `(preview, friction)`
    /// for [`Controller::step_ahead`]'s [`ReferenceAhead`] (the line-preview law; `None`
    /// for the laws that do not preview the reference).
    pub fn preview_steps(&self) -> Option<(usize, usize)> {
        match &self.law {
            Law::LinePreview(l) => Some(l.preview_steps()),
            Law::Dsc(_) => None,
        }
    }

    /// [`Controller::step`] with the reference ahead (`ahead`, the samples
    /// [`Controller::preview_steps`] periods later): the line-preview law's feedforward
    /// reads them instead of extrapolating the present sample. The laws without a preview
    /// check `ahead` and do not use it (the bindings refuse it for them).
    pub fn step_ahead(
        &self,
        st: &mut ControllerState,
        inp: &ControllerInput,
        ahead: &ReferenceAhead,
    ) -> f64 {
        self.step_with(st, inp, Some(ahead))
    }

    #[inline(always)]
    fn step_with(
        &self,
        st: &mut ControllerState,
        inp: &ControllerInput,
        ahead: Option<&ReferenceAhead>,
    ) -> f64 {
        let mut faults = self.frame.check(&mut st.frame, inp);
        if let Some(a) = ahead {
            faults |= self.frame.check_ahead(a);
        }
        if faults != 0 {
            return st.frame.fault_step(faults);
        }
        match (&self.law, &mut st.law) {
            (Law::Dsc(law), LawState::Dsc(s)) => self.frame.run(law, &mut st.frame, s, inp, None),
            (Law::LinePreview(law), LawState::LinePreview(s)) => {
                self.frame.run(law, &mut st.frame, s, inp, ahead)
            }
            _ => st.frame.fault_step(fault::STATE_KIND),
        }
    }
}

#[cfg(test)]
mod tests;
