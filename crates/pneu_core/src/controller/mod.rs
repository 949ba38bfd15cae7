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
pub mod line_preview;

use self::dsc::observer::Observer;
use self::dsc::DscLaw;
pub use self::dsc::{DscGains, DscState};
pub use self::frame::FrameState;
use self::frame::{Frame, FrameGains};
use self::line_preview::LinePreviewLaw;
pub use self::line_preview::{LinePreviewGains, LinePreviewState};
use crate::error::ParameterError;
use crate::params::PlantParams;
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
    /// The reference was outside the stroke (5 mm margin) or faster than 10 m/s or
    /// 10^4 m/s^2.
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
}

/// The gains of one control law: the DSC's (also the comparison law's) or the
/// line-preview controller's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gains {
    /// Gains of `ControllerKind::Dsc` and `ControllerKind::NoLineCompensation`.
    Dsc(DscGains),
    /// Gains of `ControllerKind::LinePreview`.
    LinePreview(LinePreviewGains),
}

impl From<DscGains> for Gains {
    fn from(g: DscGains) -> Self {
        Self::Dsc(g)
    }
}

impl From<LinePreviewGains> for Gains {
    fn from(g: LinePreviewGains) -> Self {
        Self::LinePreview(g)
    }
}

impl Gains {
    /// The default gains of the law `kind` runs.
    pub fn default_for(kind: ControllerKind) -> Self {
        match kind {
            ControllerKind::Dsc | ControllerKind::NoLineCompensation => {
                Self::Dsc(DscGains::default())
            }
            ControllerKind::LinePreview => Self::LinePreview(LinePreviewGains::default()),
        }
    }

    /// The name of the gains type (`"DscGains"` or `"LinePreviewGains"`).
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Dsc(_) => "DscGains",
            Self::LinePreview(_) => "LinePreviewGains",
        }
    }

    /// The field names of these gains, in declaration order.
    pub fn fields(&self) -> &'static [&'static str] {
        match self {
            Self::Dsc(_) => DscGains::FIELDS,
            Self::LinePreview(_) => LinePreviewGains::FIELDS,
        }
    }

    /// The value of a field, or `None` for a name these gains do not have.
    pub fn get(&self, name: &str) -> Option<f64> {
        match self {
            Self::Dsc(g) => g.get(name),
            Self::LinePreview(g) => g.get(name),
        }
    }

    /// All fields as `(name, value)` pairs, in declaration order.
    pub fn to_pairs(&self) -> Vec<(&'static str, f64)> {
        match self {
            Self::Dsc(g) => g.to_pairs(),
            Self::LinePreview(g) => g.to_pairs(),
        }
    }

    /// Checks every field against its domain.
    pub fn validate(&self) -> Result<(), ParameterError> {
        match self {
            Self::Dsc(g) => g.validate(),
            Self::LinePreview(g) => g.validate(),
        }
    }

    /// Whether these gains are of the law `kind` runs.
    pub fn is_for(&self, kind: ControllerKind) -> bool {
        matches!(
            (self, kind),
            (
                Self::Dsc(_),
                ControllerKind::Dsc | ControllerKind::NoLineCompensation
            ) | (Self::LinePreview(_), ControllerKind::LinePreview)
        )
    }

    /// Refuses gains of another law than the one `kind` runs, naming both.
    pub fn check_for(&self, kind: ControllerKind) -> Result<(), ParameterError> {
        if self.is_for(kind) {
            return Ok(());
        }
        Err(ParameterError::other(
            "gains",
            self.type_name(),
            format!(
                "{} with controller = {}",
                Self::default_for(kind).type_name(),
                kind.name()
            ),
        ))
    }

    /// These gains with the fields `overrides` set by name, validated. A name these gains
    /// do not have is refused: named as another law's gain when it is one (so that no gain
    /// is accepted and silently ignored), with the list of this law's fields otherwise.
    pub fn with_overrides<'a>(
        self,
        kind: ControllerKind,
        overrides: impl IntoIterator<Item = (&'a str, f64)>,
    ) -> Result<Self, ParameterError> {
        self.check_for(kind)?;
        let mut g = self;
        for (name, value) in overrides {
            let set = match &mut g {
                Self::Dsc(d) if DscGains::FIELDS.contains(&name) => d.set(name, value),
                Self::LinePreview(l) if LinePreviewGains::FIELDS.contains(&name) => {
                    l.set(name, value)
                }
                _ => Err(Self::refusal(kind, g.fields(), name, value)),
            };
            set?;
        }
        g.validate()?;
        Ok(g)
    }

    /// The refusal of a gain `name` the law of `kind` (fields `own`) does not have.
    fn refusal(kind: ControllerKind, own: &[&str], name: &str, value: f64) -> ParameterError {
        let other = |fields: &[&str]| fields.contains(&name);
        let lp = name.strip_prefix("lp_");
        let allowed = if kind == ControllerKind::LinePreview
            && lp.is_some_and(|n| LinePreviewGains::FIELDS.contains(&n))
        {
            format!(
                "a gain of the line-preview controller: they are named without the lp_ \
                 prefix, here {}",
                lp.unwrap_or(name)
            )
        } else if kind == ControllerKind::LinePreview && other(DscGains::FIELDS) {
            format!(
                "a gain of controller = line-preview (LinePreviewGains); {name} is a gain of \
                 the DSC (controller = dsc or no-line-compensation), which line-preview does \
                 not use"
            )
        } else if kind != ControllerKind::LinePreview && other(LinePreviewGains::FIELDS) {
            format!(
                "a gain of controller = {} (DscGains); {name} is a gain of the line-preview \
                 controller, which {} does not use",
                kind.name(),
                kind.name()
            )
        } else {
            format!(
                "a gain of controller = {}: one of {}",
                kind.name(),
                own.join(", ")
            )
        };
        ParameterError::other(name, format!("{value}"), allowed)
    }
}

/// Checks the notch's settings: a frequency in [0, 200] Hz (0: off), a quality factor in
/// [0.1, 20] (the frequency is checked against the control period by `Notch::new`).
pub(crate) fn check_notch(freq: f64, q: f64) -> Result<(), ParameterError> {
    if !(freq.is_finite() && (0.0..=200.0).contains(&freq)) {
        return Err(ParameterError::new(
            "notch_freq",
            freq,
            "a frequency in [0, 200] Hz (0: no notch), below 0.45/dt",
        ));
    }
    if !(q.is_finite() && (0.1..=20.0).contains(&q)) {
        return Err(ParameterError::new(
            "notch_q",
            q,
            "a quality factor in [0.1, 20]",
        ));
    }
    Ok(())
}

/// Checks the projection bounds of the estimates `(lo name, lo, hi name, hi)` of `b`,
/// `F_f` and `d_f`: finite, ordered, and the friction bounds >= 0.
pub(crate) fn check_estimate_bounds(
    bounds: [(&str, f64, &str, f64); 3],
) -> Result<(), ParameterError> {
    for (lo, vmin, hi, vmax) in bounds {
        for (name, value) in [(lo, vmin), (hi, vmax)] {
            if !value.is_finite() {
                return Err(ParameterError::new(name, value, "a finite value"));
            }
        }
        if vmin > vmax {
            return Err(ParameterError::new(
                lo,
                vmin,
                format!("{lo} <= {hi} = {vmax}"),
            ));
        }
    }
    let [(b_lo, b_min, ..), (f_lo, f_min, ..), _] = bounds;
    if b_min < 0.0 {
        return Err(ParameterError::new(
            b_lo,
            b_min,
            "a viscous friction bound >= 0",
        ));
    }
    if f_min < 0.0 {
        return Err(ParameterError::new(
            f_lo,
            f_min,
            "a Coulomb friction bound >= 0",
        ));
    }
    Ok(())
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
                FrameGains {
                    omega_v: g.omega_v,
                    notch_freq: g.notch_freq,
                    notch_q: g.notch_q,
                    stale_time: g.stale_time,
                },
                Law::Dsc(DscLaw::new(&params, &g, dt, kind.has_observer())?),
            ),
            Gains::LinePreview(g) => {
                LinePreviewLaw::check(&g, dt)?;
                (
                    FrameGains {
                        omega_v: g.omega_v,
                        notch_freq: g.notch_freq,
                        notch_q: g.notch_q,
                        stale_time: g.stale_time,
                    },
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
        let faults = self.frame.check(&mut st.frame, inp);
        if faults != 0 {
            return st.frame.fault_step(faults);
        }
        match (&self.law, &mut st.law) {
            (Law::Dsc(law), LawState::Dsc(s)) => self.frame.run(law, &mut st.frame, s, inp),
            (Law::LinePreview(law), LawState::LinePreview(s)) => {
                self.frame.run(law, &mut st.frame, s, inp)
            }
            _ => st.frame.fault_step(fault::STATE_KIND),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::valve::U_NEUTRAL;

    fn dsc(st: &ControllerState) -> &DscState {
        st.dsc().unwrap()
    }

    fn controller(kind: ControllerKind) -> Controller {
        Controller::new(PlantParams::default(), Gains::default_for(kind), kind, 1e-3).unwrap()
    }

    /// A notch the sampling cannot represent is refused, naming the field.
    #[test]
    fn a_notch_above_the_sampling_limit_is_refused() {
        let gains = DscGains {
            notch_freq: 100.0,
            ..DscGains::default()
        };
        let err =
            Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 0.005).unwrap_err();
        assert_eq!(err.field, "notch_freq");
        assert!(Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 1e-3).is_ok());
    }

    /// With the notch on, a position oscillating at the notch frequency about the
    /// reference leaves (after the transient) almost no tracking error; without it the
    /// error is the oscillation. The observer still sees the raw position (its volume).
    #[test]
    fn notch_removes_its_frequency_from_the_feedback_only() {
        let f0 = 8.0;
        let run = |notch_freq: f64| {
            let gains = DscGains {
                notch_freq,
                notch_q: 1.0,
                ..DscGains::default()
            };
            let c =
                Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 1e-3).unwrap();
            let mut st = c.initial_state(2.8e5).unwrap();
            let mut worst = 0.0f64;
            for k in 0..3000 {
                let t = k as f64 * 1e-3;
                let x = 0.01 + 0.002 * (2.0 * std::f64::consts::PI * f0 * t).sin();
                let inp = ControllerInput {
                    x,
                    p_v: 2.8e5,
                    p_a: f64::NAN,
                    x_d: 0.01,
                    dx_d: 0.0,
                    ddx_d: 0.0,
                };
                c.step(&mut st, &inp);
                assert_eq!(st.frame.x_prev, x, "the observer's position is the raw one");
                if k > 2000 {
                    worst = worst.max(dsc(&st).e1.abs());
                }
            }
            worst
        };
        let (off, on) = (run(0.0), run(f0));
        assert!(off > 0.0019, "without the notch: {off}");
        assert!(on < 0.02 * off, "with the notch: {on} vs {off}");
    }

    /// A step whose result is not finite is undone: the state is the one before the step
    /// but for the fault bookkeeping and the neutral command, and the next usable step
    /// continues from it exactly as if the faulty one had been an input fault.
    #[test]
    fn a_non_finite_step_is_undone() {
        let c = controller(ControllerKind::Dsc);
        let inp = |k: usize| ControllerInput {
            x: 0.01 + 1e-5 * k as f64,
            p_v: 3.0e5,
            p_a: f64::NAN,
            x_d: 0.012,
            dx_d: 0.01,
            ddx_d: 0.0,
        };
        let mut st = c.initial_state(2.8e5).unwrap();
        for k in 0..20 {
            c.step(&mut st, &inp(k));
        }
        assert_eq!(st.fault(), 0);
        // An estimate at the edge of the f64 range overflows in the observer's update.
        st.dsc_mut().unwrap().observer.p_a = f64::MAX;
        let before = st;
        let u = c.step(&mut st, &inp(20));
        assert_eq!(u, U_NEUTRAL);
        assert_eq!(st.fault(), fault::NUMERIC);
        let f = before.frame;
        let expected = ControllerState {
            frame: FrameState {
                steps: f.steps + 1,
                gap: f.gap + 1,
                fault: fault::NUMERIC,
                fault_count: f.fault_count + 1,
                command: crate::valve::ValveCommand {
                    a_u: 0.0,
                    u: U_NEUTRAL,
                    saturated: false,
                    ..f.command
                },
                ..f
            },
            law: before.law,
        };
        assert_eq!(st, expected);
        // The same state after an input fault instead: the continuations are identical.
        let mut other = before;
        let bad = ControllerInput {
            x: f64::NAN,
            ..inp(20)
        };
        c.step(&mut other, &bad);
        other.frame.fault = fault::NUMERIC;
        assert_eq!(other, st);
    }

    /// The rollback of a non-finite step and the fault path hold for the line-preview law
    /// too: a step whose result overflows leaves its state as it was, an unusable input
    /// touches neither the law's state nor the filters, and the next usable step goes on.
    #[test]
    fn line_preview_steps_roll_back_and_hold_on_faults() {
        let c = controller(ControllerKind::LinePreview);
        let inp = |k: usize| ControllerInput {
            x: 0.01 + 1e-5 * k as f64,
            p_v: 3.0e5,
            p_a: f64::NAN,
            x_d: 0.012,
            dx_d: 0.01,
            ddx_d: 0.1,
        };
        let mut st = c.initial_state(OBSERVER_INIT).unwrap();
        for k in 0..20 {
            c.step(&mut st, &inp(k));
        }
        assert_eq!(st.fault(), 0);
        // An integral at the edge of the f64 range overflows the wanted pressure.
        st.line_preview_mut().unwrap().force_i = f64::MAX;
        let before = st;
        assert_eq!(c.step(&mut st, &inp(20)), U_NEUTRAL);
        assert_eq!(st.fault(), fault::NUMERIC);
        assert_eq!(st.law, before.law);
        assert_eq!(st.frame.velocity, before.frame.velocity);
        assert_eq!(st.frame.steps, before.frame.steps + 1);
        // Unusable inputs: neutral, flagged, nothing else touched.
        st.line_preview_mut().unwrap().force_i = 0.0;
        c.step(&mut st, &inp(21));
        assert_eq!(st.fault(), 0);
        let held = st;
        for bad in [
            ControllerInput {
                x: f64::NAN,
                ..inp(22)
            },
            ControllerInput {
                p_v: 1e9,
                ..inp(22)
            },
            ControllerInput {
                ddx_d: f64::INFINITY,
                ..inp(22)
            },
        ] {
            assert_eq!(c.step(&mut st, &bad), U_NEUTRAL);
            assert_ne!(st.fault(), 0);
            assert_eq!(st.law, held.law);
            assert_eq!(st.frame.velocity, held.frame.velocity);
        }
        // Back from the gap it steps again, from the held state.
        let u = c.step(&mut st, &inp(25));
        assert_eq!(st.fault(), 0);
        assert!(u.is_finite() && st.frame.gap == 0);
    }

    /// A state of another law is refused by the step (`STATE_KIND`), untouched.
    #[test]
    fn a_state_of_another_law_is_refused() {
        let (dsc, lp) = (
            controller(ControllerKind::Dsc),
            controller(ControllerKind::LinePreview),
        );
        let mut st = dsc.initial_state(OBSERVER_INIT).unwrap();
        let before = st;
        let inp = ControllerInput {
            x: 0.0,
            p_v: 3e5,
            p_a: f64::NAN,
            x_d: 0.0,
            dx_d: 0.0,
            ddx_d: 0.0,
        };
        assert_eq!(lp.step(&mut st, &inp), U_NEUTRAL);
        assert_eq!(st.fault(), fault::STATE_KIND);
        assert_eq!(st.law, before.law);
    }

    /// The one gains rule: each law takes its own gains type or a flat list of its own
    /// fields; another law's gain is refused as such, an old lp_ name with its new name.
    #[test]
    fn gains_are_the_laws_own() {
        use ControllerKind as K;
        for kind in [K::Dsc, K::NoLineCompensation, K::LinePreview] {
            let g = Gains::default_for(kind);
            assert!(g.is_for(kind));
            assert!(Controller::new(PlantParams::default(), g, kind, 1e-3).is_ok());
        }
        let e = Controller::new(
            PlantParams::default(),
            DscGains::default(),
            K::LinePreview,
            1e-3,
        )
        .unwrap_err();
        assert_eq!(e.field, "gains");
        let lp = Gains::default_for(K::LinePreview);
        let g = lp.with_overrides(K::LinePreview, [("kp", 100.0)]).unwrap();
        assert_eq!(g.get("kp"), Some(100.0));
        let e = lp
            .with_overrides(K::LinePreview, [("k1", 20.0)])
            .unwrap_err();
        assert!(e.field == "k1" && e.allowed.contains("DSC"), "{e}");
        let e = lp
            .with_overrides(K::LinePreview, [("lp_kp", 20.0)])
            .unwrap_err();
        assert!(e.allowed.contains("here kp"), "{e}");
        let dsc = Gains::default_for(K::Dsc);
        let e = dsc.with_overrides(K::Dsc, [("kp", 20.0)]).unwrap_err();
        assert!(e.field == "kp" && e.allowed.contains("line-preview"), "{e}");
        let e = dsc.with_overrides(K::Dsc, [("bogus", 1.0)]).unwrap_err();
        assert!(e.allowed.contains("k1"), "{e}");
        // A name both laws have is each law's own.
        assert!(dsc.with_overrides(K::Dsc, [("notch_q", 2.0)]).is_ok());
        assert!(lp
            .with_overrides(K::LinePreview, [("notch_q", 2.0)])
            .is_ok());
    }

    /// `ref_lead` is exactly the velocity feedforward previewed by `ref_lead ddx_d`: a
    /// controller with the lead equals one without it fed `dx_d + ref_lead ddx_d`, bit for
    /// bit (the acceleration is otherwise unused with `friction_ref = 0`).
    #[test]
    fn ref_lead_previews_the_velocity_feedforward() {
        let lead = 0.03;
        let base = DscGains {
            friction_ref: 0.0,
            friction_lead: 0.0,
            ..DscGains::default()
        };
        let make = |g: DscGains| {
            Controller::new(PlantParams::default(), g, ControllerKind::Dsc, 1e-3).unwrap()
        };
        let (with, without) = (
            make(DscGains {
                ref_lead: lead,
                ..base
            }),
            make(base),
        );
        let (mut a, mut b) = (
            with.initial_state(2e5).unwrap(),
            without.initial_state(2e5).unwrap(),
        );
        for k in 0..500 {
            let t = k as f64 * 1e-3;
            let (x_d, dx_d, ddx_d) = (0.03 * t.sin(), 0.03 * t.cos(), -0.03 * t.sin());
            let inp = ControllerInput {
                x: 0.9 * x_d,
                p_v: 2.5e5,
                p_a: f64::NAN,
                x_d,
                dx_d,
                ddx_d,
            };
            let ua = with.step(&mut a, &inp);
            let ub = without.step(
                &mut b,
                &ControllerInput {
                    dx_d: dx_d + lead * ddx_d,
                    ..inp
                },
            );
            assert_eq!(ua.to_bits(), ub.to_bits(), "step {k}");
        }
        assert_eq!(a, b);
    }

    #[test]
    fn projection_keeps_estimates_in_bounds() {
        // Large adaptation rates and wild errors: estimates must stay within bounds.
        let gains = DscGains {
            gamma1: 1e6,
            gamma2: 1e6,
            gamma3: 1e6,
            ..DscGains::default()
        };
        let c = Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 1e-3).unwrap();
        let mut st = c.initial_state(2e5).unwrap();
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut lo_b, mut hi_b) = (false, false);
        for _ in 0..5000 {
            let inp = ControllerInput {
                x: 0.07 * (2.0 * next() - 1.0),
                p_v: 1e5 + 5e5 * next(),
                p_a: f64::NAN,
                x_d: 0.07 * (2.0 * next() - 1.0),
                dx_d: 0.5 * (2.0 * next() - 1.0),
                ddx_d: 0.0,
            };
            let u = c.step(&mut st, &inp);
            assert!((0.0..=10.0).contains(&u));
            let (b, f_f, d_f) = st.estimates();
            let g = gains;
            assert!(g.b_min <= b && b <= g.b_max);
            assert!(g.F_f_min <= f_f && f_f <= g.F_f_max);
            assert!(g.d_f_min <= d_f && d_f <= g.d_f_max);
            lo_b |= b == g.b_min;
            hi_b |= b == g.b_max;
        }
        assert!(
            lo_b && hi_b,
            "the test must drive the estimates onto both bounds"
        );
    }

    #[test]
    fn bad_measurements_give_neutral_and_hold_state() {
        let c = controller(ControllerKind::Dsc);
        let mut st = c.initial_state(2e5).unwrap();
        let good = ControllerInput {
            x: 0.01,
            p_v: 3e5,
            p_a: f64::NAN,
            x_d: 0.0,
            dx_d: 0.0,
            ddx_d: 0.0,
        };
        c.step(&mut st, &good);
        let before = st;
        for (bad, flag) in [
            (
                ControllerInput {
                    x: f64::NAN,
                    ..good
                },
                fault::X_NON_FINITE,
            ),
            (ControllerInput { x: 0.5, ..good }, fault::X_OUT_OF_RANGE),
            (ControllerInput { p_v: -1.0, ..good }, fault::P_INVALID),
            (
                ControllerInput {
                    x_d: f64::INFINITY,
                    ..good
                },
                fault::REF_NON_FINITE,
            ),
        ] {
            let u = c.step(&mut st, &bad);
            assert_eq!(u, U_NEUTRAL);
            assert_eq!(st.fault(), flag);
            assert_eq!(st.law, before.law);
            assert_eq!(st.frame.velocity, before.frame.velocity);
        }
        c.step(&mut st, &good);
        assert_eq!(st.fault(), 0);
        assert_eq!(st.frame.fault_count, 4);
    }

    /// Each kind reads exactly one pressure: the other may be NaN, and the range check
    /// applies to the one read.
    #[test]
    fn each_kind_reads_its_own_pressure() {
        for (kind, name) in [
            (ControllerKind::Dsc, "p_v"),
            (ControllerKind::NoLineCompensation, "p_a"),
            (ControllerKind::LinePreview, "p_v"),
        ] {
            let c = controller(kind);
            assert_eq!(c.measured_pressure().name(), name);
            let read = ControllerInput {
                x: 0.01,
                p_v: 3e5,
                p_a: 3e5,
                x_d: 0.0,
                dx_d: 0.0,
                ddx_d: 0.0,
            };
            let (ignored, checked) = match kind {
                ControllerKind::Dsc | ControllerKind::LinePreview => (
                    ControllerInput {
                        p_a: f64::NAN,
                        ..read
                    },
                    ControllerInput { p_v: 1e9, ..read },
                ),
                ControllerKind::NoLineCompensation => (
                    ControllerInput {
                        p_v: f64::NAN,
                        ..read
                    },
                    ControllerInput { p_a: 1e9, ..read },
                ),
            };
            let (mut a, mut b) = (c.initial_state(2e5).unwrap(), c.initial_state(2e5).unwrap());
            for _ in 0..20 {
                let ua = c.step(&mut a, &read);
                let ub = c.step(&mut b, &ignored);
                assert_eq!(ua.to_bits(), ub.to_bits());
            }
            assert_eq!(a, b);
            assert_eq!(a.fault(), 0);
            c.step(&mut a, &checked);
            assert_eq!(a.fault(), fault::P_INVALID, "{name}");
        }
    }

    #[test]
    fn kind_names_round_trip() {
        for name in ControllerKind::NAMES {
            assert_eq!(ControllerKind::from_name(name).unwrap().name(), *name);
        }
        assert!(ControllerKind::from_name("pid")
            .unwrap_err()
            .allowed
            .contains("dsc"));
        let _ = controller(ControllerKind::NoLineCompensation);
    }
}
