//! Adaptive dynamic surface controller with the pressure observer (docs/model.md sections 4-5,
//! Eq. 7, 11-26 with errata E4, E5) and the comparison controller without line
//! compensation (section 6, paper Fig. 4).
//!
//! `Controller` is the immutable model (the law of `dsc`, the `Observer`, the position
//! conditioning of `estimator`), `ControllerState` the data one `Controller::step` updates.
//! This module holds the step's frame: input checks and the fault path, the propagation
//! of the estimates over the last period, and the sequence of the design's steps.

mod dsc;
pub mod estimator;
mod line;

use self::dsc::DscLaw;
use self::estimator::{Notch, NotchState, VelocityEstimator, VelocityState};
use self::line::LineLaw;
pub use self::line::{LineState, LINE_HISTORY, LINE_WORDS};
use crate::error::ParameterError;
use crate::gains::DscGains;
use crate::observer::{Observer, ObserverInput, ObserverState};
use crate::params::PlantParams;
use crate::valve::U_NEUTRAL;

/// Which control law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    /// The paper's proposed controller: observer + 4-step DSC through the line (section 6).
    Dsc,
    /// The same algorithm with the line counted as dead volume of chamber A and `p_a`
    /// measured (section 7).
    NoLineCompensation,
    /// The line-preview controller (extension, `line` module): feedforward previewed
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
    /// conductance `a(p_v)`); ignored by `NoLineCompensation`.
    pub p_v: f64,
    /// Measured chamber A pressure `p_a`, Pa: read by `NoLineCompensation` (section 7);
    /// ignored by `Dsc`.
    pub p_a: f64,
    /// Reference position `x_d`, m.
    pub x_d: f64,
    /// Reference velocity `dx_d/dt`, m/s.
    pub dx_d: f64,
    /// Reference acceleration, m/s^2. The paper's law does not use it (DSC needs no
    /// derivatives of the reference beyond `dx_d`); only the `friction_lead` extension does.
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
    /// The position reading has not changed for `DscGains::stale_time` while the
    /// reference moves faster than `STALE_SPEED` and the piston is off the end stops: the
    /// sensor is taken as frozen.
    pub const X_STALE: u32 = 64;
    /// Reference speed above which an unchanging position reading counts as stale, m/s.
    pub const STALE_SPEED: f64 = 0.005;
}

#[allow(non_snake_case)]
/// Mutable state of the controller: velocity estimator, notch, observer, DSC filters,
/// adaptive estimates and the last command. Plain data, updated in place by
/// `Controller::step`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerState {
    /// Control steps taken (including faulty ones).
    pub steps: u64,
    /// Whether the filters have been initialised (`y(0) = ybar(0)`).
    pub started: bool,
    /// Last valid position sample, m.
    pub x_prev: f64,
    /// Last valid sample of the measured pressure (`p_v` or `p_a` by kind), Pa.
    pub p_prev: f64,
    /// Position notch (extension `notch_freq`): its last two inputs and outputs.
    pub notch: NotchState,
    /// Velocity estimator: filtered position `x^` and velocity `v^`.
    pub velocity: VelocityState,
    /// Observer estimates `p^_a`, `p^_l` (Eq. 7), Pa.
    pub observer: ObserverState,
    /// Filtered virtual velocity `x_2d` (Eq. 13), m/s.
    pub x2d: f64,
    /// Filtered virtual chamber pressure `zeta_d` (Eq. 20), Pa.
    pub sd: f64,
    /// Filtered virtual line pressure (Eq. 23), Pa.
    pub zd: f64,
    /// Estimate `b^` (Eq. 16), N s/m.
    pub b_hat: f64,
    /// Estimate `F^_f` (Eq. 17), N.
    pub F_f_hat: f64,
    /// Estimate `d^_f` (Eq. 18), N.
    pub d_f_hat: f64,
    /// Surface errors of the last step: `e_1`, `s_1`, `s_2`, `s_3`.
    pub e1: f64,
    /// See `e1`.
    pub s1: f64,
    /// See `e1`.
    pub s2: f64,
    /// See `e1`.
    pub s3: f64,
    /// Wanted valve mass flow `q_d` of the last step (Eq. 25), kg/s.
    pub q_d: f64,
    /// Commanded valve area after saturation, m^2.
    pub a_u: f64,
    /// Commanded valve voltage, V.
    pub u: f64,
    /// Whether the last command hit the valve's limit.
    pub saturated: bool,
    /// Fault flags of the last step (see `fault`), 0 when healthy.
    pub fault: u32,
    /// Faulty steps since the start.
    pub fault_count: u64,
    /// Control periods since the last valid sample (0 while healthy).
    pub gap: u64,
    /// Consecutive samples with an unchanged position reading while the reference moved.
    pub stale: u64,
    /// The line-preview law's state (`LinePreview` only; inert for the other kinds).
    pub line: LineState,
}

/// The controller's immutable part: model parameters it believes in, gains, control
/// period and kind, and the models built from them (the DSC law, the observer, the
/// velocity estimator and the optional notch). All mutable data lives in
/// `ControllerState`.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    params: PlantParams,
    gains: DscGains,
    kind: ControllerKind,
    dt: f64,
    law: DscLaw,
    /// The line-preview law (built for every kind, used by `LinePreview`).
    line: LineLaw,
    observer: Observer,
    velocity: VelocityEstimator,
    /// The position notch, when on.
    notch: Option<Notch>,
    /// Samples of an unchanged reading that make it stale (0: detection off).
    stale_limit: u64,
}

impl Controller {
    /// Builds a controller. `params` is the model the controller believes in; its true
    /// friction and disturbance fields (`b`, `F_f`, `d_f`) are NOT used (the controller
    /// adapts its own estimates from `gains`). `dt` is the control period, s.
    pub fn new(
        params: PlantParams,
        gains: DscGains,
        kind: ControllerKind,
        dt: f64,
    ) -> Result<Self, ParameterError> {
        params.validate()?;
        gains.validate()?;
        gains.check_used_by(kind)?;
        crate::scenario::check_dt("dt", dt)?;
        let omega_v = match kind {
            ControllerKind::LinePreview => {
                LineLaw::check(&gains, dt)?;
                gains.lp_omega_v
            }
            _ => gains.omega_v,
        };
        Ok(Self {
            notch: Notch::new(gains.notch_freq, gains.notch_q, dt)?,
            velocity: VelocityEstimator::new(omega_v, dt)?,
            line: LineLaw::new(&params, &gains, dt),
            observer: Observer::new(&params, gains.obs_injection)?,
            law: DscLaw::new(&params, &gains, dt),
            stale_limit: (gains.stale_time / dt).round() as u64,
            params,
            gains,
            kind,
            dt,
        })
    }

    /// The model parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The gains.
    pub fn gains(&self) -> &DscGains {
        &self.gains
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
    pub fn observer(&self) -> &Observer {
        &self.observer
    }

    /// A fresh state: a-priori estimates, observer at `observer_init` Pa (both pressures),
    /// valve neutral. The filters start on the first valid step.
    pub fn initial_state(&self, observer_init: f64) -> Result<ControllerState, ParameterError> {
        if !(observer_init.is_finite() && observer_init > 0.0) {
            return Err(ParameterError::new(
                "observer_init",
                observer_init,
                "a finite pressure > 0 Pa",
            ));
        }
        Ok(ControllerState {
            steps: 0,
            started: false,
            x_prev: 0.0,
            p_prev: 0.0,
            notch: NotchState::at_rest(0.0),
            velocity: VelocityState {
                x_hat: 0.0,
                v_hat: 0.0,
            },
            observer: ObserverState {
                p_a: observer_init,
                p_l: observer_init,
            },
            x2d: 0.0,
            sd: 0.0,
            zd: 0.0,
            b_hat: self.gains.b_hat0,
            F_f_hat: self.gains.F_f_hat0,
            d_f_hat: self.gains.d_f_hat0,
            e1: 0.0,
            s1: 0.0,
            s2: 0.0,
            s3: 0.0,
            q_d: 0.0,
            a_u: 0.0,
            u: U_NEUTRAL,
            saturated: false,
            fault: 0,
            fault_count: 0,
            gap: 0,
            stale: 0,
            line: LineState::new(&self.gains),
        })
    }

    /// Classifies an input sample; 0 when it can be used. The pressure checked is the one
    /// this kind reads.
    fn input_faults(&self, inp: &ControllerInput) -> u32 {
        let half = 0.5 * self.params.L_c;
        let p = self.measured_pressure().read(inp);
        let mut f = 0;
        if !inp.x.is_finite() {
            f |= fault::X_NON_FINITE;
        } else if inp.x.abs() > half + 0.005 {
            f |= fault::X_OUT_OF_RANGE;
        }
        if !(p.is_finite() && p >= 0.1 * self.params.p_0 && p <= 2.0 * self.params.p_s) {
            f |= fault::P_INVALID;
        }
        if !(inp.x_d.is_finite() && inp.dx_d.is_finite() && inp.ddx_d.is_finite()) {
            f |= fault::REF_NON_FINITE;
        } else if inp.x_d.abs() > half + 0.005 || inp.dx_d.abs() > 10.0 || inp.ddx_d.abs() > 1e4 {
            f |= fault::REF_OUT_OF_RANGE;
        }
        f
    }

    /// One control step at the sampling instant of `inp`: propagates the velocity
    /// estimator and the observer over the last period (with the command that was held
    /// over it), then runs the control law and the adaptation. Returns the valve voltage,
    /// V. Never allocates or panics; an unusable input returns the neutral voltage and sets
    /// `state.fault` without touching any other state.
    pub fn step(&self, st: &mut ControllerState, inp: &ControllerInput) -> f64 {
        let mut faults = self.input_faults(inp);
        if faults == 0 && self.stale_limit > 0 {
            // A piston resting on an end stop legitimately reads the same value.
            let on_stop = inp.x.abs() >= 0.5 * self.params.L_c - 5e-4;
            if st.started && !on_stop && inp.x == st.x_prev && inp.dx_d.abs() > fault::STALE_SPEED {
                st.stale += 1;
            } else {
                st.stale = 0;
            }
            if st.stale >= self.stale_limit {
                faults = fault::X_STALE;
            }
        }
        if faults != 0 {
            return Self::fault_step(st, faults);
        }
        // The step runs on a local copy, committed only when every output is finite (an
        // unusable result leaves the state as it was). On a local the compiler keeps the
        // state in registers; a saved copy for a rollback cost a fifth of the step
        // (measured: 144 vs 112 ns).
        let mut next = *st;
        let u = self.healthy_step(&mut next, inp);
        let o = &next.observer;
        if u.is_finite()
            && next.q_d.is_finite()
            && o.p_a.is_finite()
            && o.p_l.is_finite()
            && next.x2d.is_finite()
            && next.sd.is_finite()
            && next.zd.is_finite()
            && next.velocity.v_hat.is_finite()
            && next.b_hat.is_finite()
            && next.F_f_hat.is_finite()
            && next.d_f_hat.is_finite()
            && (self.kind != ControllerKind::LinePreview || next.line.carried_finite())
        {
            *st = next;
            u
        } else {
            Self::fault_step(st, fault::NUMERIC)
        }
    }

    /// A step that cannot use its input: neutral valve, flags set, nothing else touched.
    fn fault_step(st: &mut ControllerState, faults: u32) -> f64 {
        st.steps += 1;
        st.gap += 1;
        st.fault = faults;
        st.fault_count += 1;
        st.a_u = 0.0;
        st.u = U_NEUTRAL;
        st.saturated = false;
        U_NEUTRAL
    }

    /// A step on a usable input: the estimates over the last period, then the design's
    /// steps 1-5 (`dsc`). Returns the voltage, V.
    #[inline(always)]
    fn healthy_step(&self, st: &mut ControllerState, inp: &ControllerInput) -> f64 {
        st.steps += 1;
        st.fault = 0;
        let half = 0.5 * self.params.L_c;
        let x = inp.x.clamp(-half, half);
        let p_meas = self.measured_pressure().read(inp);
        // After a gap the DSC filters restart on their inputs (as at t = 0): their held
        // outputs would otherwise turn the jump of the inputs into a derivative spike.
        let restart = !st.started || st.gap > 0;
        let first = !st.started;
        let x_fb = self.feedback_position(st, x, restart);
        self.propagate_estimates(st, x, x_fb, p_meas);
        st.x_prev = x;
        st.p_prev = p_meas;
        st.gap = 0;
        st.started = true;
        if self.kind == ControllerKind::LinePreview {
            return self.line_step(st, inp, x_fb, p_meas, restart, first);
        }

        let law = &self.law;
        let v = st.velocity.v_hat;
        // Steps 1-2 (Eq. 11-20): virtual velocity, adaptation, virtual chamber pressure.
        let x2d = law.virtual_velocity(st, x_fb, inp.x_d, inp.dx_d, inp.ddx_d, restart);
        let sd = law.virtual_chamber_pressure(st, v, x2d, inp.ddx_d, restart);
        // Steps 3-4 (Eq. 21-25): the wanted valve flow through the line, or into the one
        // volume of section 7, and the pressure the valve works against.
        let v_a = self.params.chamber_volume(x);
        let (q_d, p_port) = match self.kind {
            ControllerKind::Dsc => {
                let ObserverState { p_a, p_l } = st.observer;
                let zd = law.virtual_line_pressure(st, p_a, p_meas, v, v_a, sd, restart);
                (law.line_flow(st, p_a, p_l, p_meas, zd), p_l)
            }
            ControllerKind::NoLineCompensation | ControllerKind::LinePreview => {
                (law.lumped_flow(st, p_meas, v, v_a, sd), p_meas)
            }
        };
        // Step 5 (Eq. 26): orifice area and voltage.
        law.valve_command(st, q_d, p_port)
    }

    /// The line-preview step (`line` module): start or restart, the estimator on the
    /// measured `p_v`, then the wanted valve flow and its command (Eq. 26 at `p_v`).
    #[inline(always)]
    fn line_step(
        &self,
        st: &mut ControllerState,
        inp: &ControllerInput,
        x_fb: f64,
        p_v: f64,
        restart: bool,
        first: bool,
    ) -> f64 {
        if first {
            self.line.start(st, p_v);
        } else if restart {
            self.line.restart(st, p_v);
        }
        self.line.estimate(st, p_v);
        let q_d = self
            .line
            .valve_flow(st, x_fb, p_v, inp.x_d, inp.dx_d, inp.ddx_d, restart);
        self.law.valve_command(st, q_d, p_v)
    }

    /// The feedback position: the clamped measurement `x`, m, or (extension `notch_freq`)
    /// its notch-filtered value; the notch restarts on its input with the other filters.
    #[inline(always)]
    fn feedback_position(&self, st: &mut ControllerState, x: f64, restart: bool) -> f64 {
        match &self.notch {
            None => x,
            Some(notch) => {
                if restart {
                    st.notch = NotchState::at_rest(x);
                }
                notch.step(&mut st.notch, x)
            }
        }
    }

    /// Propagates the velocity estimate and (for `Dsc`) the observer from the last valid
    /// sample to this one: one period, or more after faulty steps. `x` is the clamped
    /// position, `x_fb` the feedback position, m; `p_meas` the measured pressure, Pa.
    #[inline(always)]
    fn propagate_estimates(&self, st: &mut ControllerState, x: f64, x_fb: f64, p_meas: f64) {
        let elapsed = self.dt * (st.gap + 1) as f64;
        if !st.started {
            self.velocity.start(&mut st.velocity, x_fb, 0.0);
            return;
        }
        if st.gap > 0 {
            // Back from a fault: restart the velocity estimate on the chord over the gap.
            self.velocity
                .start(&mut st.velocity, x_fb, (x - st.x_prev) / elapsed);
        } else {
            self.velocity.step(&mut st.velocity, x_fb);
        }
        if self.kind == ControllerKind::Dsc {
            // Observer over the last period (or the gap since the last valid sample,
            // during which the valve was held neutral): the chord of the sampled position
            // is its exact mean velocity, and the midpoint its mean volume; the work term
            // then telescopes, so position noise cannot drift it.
            let obs_in = ObserverInput {
                v_a: self.params.chamber_volume(0.5 * (x + st.x_prev)),
                v: (x - st.x_prev) / elapsed,
                p_v: 0.5 * (p_meas + st.p_prev),
                a_u: st.a_u,
            };
            self.observer.step(&mut st.observer, &obs_in, elapsed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn controller(kind: ControllerKind) -> Controller {
        Controller::new(PlantParams::default(), DscGains::default(), kind, 1e-3).unwrap()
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
                assert_eq!(st.x_prev, x, "the observer's position is the raw one");
                if k > 2000 {
                    worst = worst.max(st.e1.abs());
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
        assert_eq!(st.fault, 0);
        // An estimate at the edge of the f64 range overflows in the observer's update.
        st.observer.p_a = f64::MAX;
        let before = st;
        let u = c.step(&mut st, &inp(20));
        assert_eq!(u, U_NEUTRAL);
        assert_eq!(st.fault, fault::NUMERIC);
        let expected = ControllerState {
            steps: before.steps + 1,
            gap: before.gap + 1,
            fault: fault::NUMERIC,
            fault_count: before.fault_count + 1,
            a_u: 0.0,
            u: U_NEUTRAL,
            saturated: false,
            ..before
        };
        assert_eq!(st, expected);
        // The same state after an input fault instead: the continuations are identical.
        let mut other = before;
        let bad = ControllerInput {
            x: f64::NAN,
            ..inp(20)
        };
        c.step(&mut other, &bad);
        other.fault = fault::NUMERIC;
        assert_eq!(other, st);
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
            let g = c.gains();
            assert!(g.b_min <= st.b_hat && st.b_hat <= g.b_max);
            assert!(g.F_f_min <= st.F_f_hat && st.F_f_hat <= g.F_f_max);
            assert!(g.d_f_min <= st.d_f_hat && st.d_f_hat <= g.d_f_max);
            lo_b |= st.b_hat == g.b_min;
            hi_b |= st.b_hat == g.b_max;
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
            assert_eq!(st.fault, flag);
            assert_eq!(st.observer, before.observer);
            assert_eq!(
                (st.b_hat, st.x2d, st.sd, st.zd),
                (before.b_hat, before.x2d, before.sd, before.zd)
            );
        }
        c.step(&mut st, &good);
        assert_eq!(st.fault, 0);
        assert_eq!(st.fault_count, 4);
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
            assert_eq!(a.fault, 0);
            c.step(&mut a, &checked);
            assert_eq!(a.fault, fault::P_INVALID, "{name}");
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
