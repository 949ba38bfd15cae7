//! The frame every control law shares: the input checks and the fault path, the
//! frozen-sensor check, the position conditioning (optional notch, velocity estimator), the
//! propagation over a gap, and the rollback of a step whose result is not finite. A law
//! sees a checked, conditioned `Sample` and writes its own state and the valve command.

use super::estimator::{Notch, NotchState, VelocityEstimator, VelocityState};
use super::{fault, ControllerInput, MeasuredPressure};
use crate::checkpoint::Slot;
use crate::error::ParameterError;
use crate::params::PlantParams;
use crate::valve::ValveCommand;

/// What the frame needs of a control law: one healthy step on a conditioned sample, and
/// whether the state it carries over is finite.
pub(crate) trait LawStep {
    /// The law's mutable state.
    type State: Copy;
    /// One healthy step: writes the law's state and the valve command; returns the
    /// voltage, V.
    fn step(
        &self,
        st: &mut Self::State,
        cmd: &mut ValveCommand,
        s: &Sample,
        inp: &ControllerInput,
    ) -> f64;
    /// Whether the values `st` carries to the next step are finite.
    fn finite(st: &Self::State) -> bool;
    /// Whether the step runs on the state in place with a backup for the rollback (a
    /// large state: one copy per step) rather than on a local copy committed when finite
    /// (a small state the compiler keeps in registers: the faster of the two there).
    const IN_PLACE: bool = false;
}

/// The frame's mutable state: counters, the last valid sample, the position filters, the
/// valve command of the last step and the fault bookkeeping. Plain data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameState {
    /// Control steps taken (including faulty ones).
    pub steps: u64,
    /// Whether the filters have been initialised (on the first valid step).
    pub started: bool,
    /// Last valid position sample, m.
    pub x_prev: f64,
    /// Last valid sample of the measured pressure (`p_v` or `p_a` by kind), Pa.
    pub p_prev: f64,
    /// Position notch (extension `notch_freq`): its last two inputs and outputs.
    pub notch: NotchState,
    /// Velocity estimator: filtered position `x^` and velocity `v^`.
    pub velocity: VelocityState,
    /// The valve command of the last step (wanted flow, area, voltage, saturation).
    pub command: ValveCommand,
    /// Fault flags of the last step (see `fault`), 0 when healthy.
    pub fault: u32,
    /// Faulty steps since the start.
    pub fault_count: u64,
    /// Control periods since the last valid sample (0 while healthy).
    pub gap: u64,
    /// Consecutive samples with an unchanged position reading while the reference moved.
    pub stale: u64,
}

impl FrameState {
    /// Words of the state in a checkpoint.
    pub const WORDS: usize = 18;
    /// Words of the state's head (counters and filters), written before the law's.
    pub(crate) const HEAD: usize = 10;

    /// The one list of the state's fields, by name, in checkpoint order: the head (the
    /// first `HEAD`), then, after the law's words, the valve command and the faults.
    pub(crate) fn slots(&mut self) -> [(&'static str, Slot<'_>); Self::WORDS] {
        [
            ("steps", Slot::U64(&mut self.steps)),
            ("started", Slot::Bool(&mut self.started)),
            ("x_prev", Slot::F64(&mut self.x_prev)),
            ("p_prev", Slot::F64(&mut self.p_prev)),
            ("x_hat", Slot::F64(&mut self.velocity.x_hat)),
            ("notch.x1", Slot::F64(&mut self.notch.x1)),
            ("notch.x2", Slot::F64(&mut self.notch.x2)),
            ("notch.y1", Slot::F64(&mut self.notch.y1)),
            ("notch.y2", Slot::F64(&mut self.notch.y2)),
            ("v_hat", Slot::F64(&mut self.velocity.v_hat)),
            ("q_d", Slot::F64(&mut self.command.q_d)),
            ("A_u", Slot::F64(&mut self.command.a_u)),
            ("u", Slot::F64(&mut self.command.u)),
            ("saturated", Slot::Bool(&mut self.command.saturated)),
            ("fault", Slot::U32(&mut self.fault)),
            ("fault_count", Slot::U64(&mut self.fault_count)),
            ("gap", Slot::U64(&mut self.gap)),
            ("stale", Slot::U64(&mut self.stale)),
        ]
    }

    /// The state before the first step: valve neutral, filters not started.
    pub fn new() -> Self {
        Self {
            steps: 0,
            started: false,
            x_prev: 0.0,
            p_prev: 0.0,
            notch: NotchState::at_rest(0.0),
            velocity: VelocityState {
                x_hat: 0.0,
                v_hat: 0.0,
            },
            command: ValveCommand::NEUTRAL,
            fault: 0,
            fault_count: 0,
            gap: 0,
            stale: 0,
        }
    }

    /// A step that cannot use its input: neutral valve, flags set, nothing else touched
    /// (the wanted flow of the last healthy step is kept for inspection).
    pub(super) fn fault_step(&mut self, faults: u32) -> f64 {
        self.steps += 1;
        self.gap += 1;
        self.fault = faults;
        self.fault_count += 1;
        self.command.a_u = 0.0;
        self.command.u = ValveCommand::NEUTRAL.u;
        self.command.saturated = false;
        self.command.u
    }
}

impl Default for FrameState {
    fn default() -> Self {
        Self::new()
    }
}

/// What the frame hands a law on a usable input: the conditioned measurements and the
/// previous sample (for a law that integrates over the last period).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Sample {
    /// The measured position clamped to the stroke, m.
    pub x: f64,
    /// The feedback position (`x`, or its notch-filtered value), m.
    pub x_fb: f64,
    /// The measured pressure of the kind (`p_v` or `p_a`), Pa.
    pub p: f64,
    /// The velocity estimate at this sample, m/s.
    pub v: f64,
    /// The first valid step since the start.
    pub first: bool,
    /// The first valid step since the start or after a gap: filters restart on their
    /// inputs.
    pub restart: bool,
    /// Time since the last valid sample, s (one period, more after faulty steps).
    pub elapsed: f64,
    /// The last valid position sample before this one, m.
    pub x_prev: f64,
    /// The last valid pressure sample before this one, Pa.
    pub p_prev: f64,
    /// The orifice area commanded over the last period, m^2.
    pub a_u_prev: f64,
}

/// The frame's immutable part: the input ranges, the frozen-sensor limit, and the position
/// conditioning built for the control period.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Frame {
    dt: f64,
    measured: MeasuredPressure,
    /// Half the stroke, m.
    half: f64,
    /// Plausible measured pressures `[0.1 p_0, 2 p_s]`, Pa.
    p_lo: f64,
    p_hi: f64,
    velocity: VelocityEstimator,
    /// The position notch, when on.
    notch: Option<Notch>,
    /// Samples of an unchanged reading that make it stale (0: detection off).
    stale_limit: u64,
}

/// The frame's settings a law's gains carry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FrameGains {
    pub omega_v: f64,
    pub notch_freq: f64,
    pub notch_q: f64,
    pub stale_time: f64,
}

impl Frame {
    pub(crate) fn new(
        params: &PlantParams,
        g: FrameGains,
        measured: MeasuredPressure,
        dt: f64,
    ) -> Result<Self, ParameterError> {
        Ok(Self {
            dt,
            measured,
            half: 0.5 * params.L_c,
            p_lo: 0.1 * params.p_0,
            p_hi: 2.0 * params.p_s,
            velocity: VelocityEstimator::new(g.omega_v, dt)?,
            notch: Notch::new(g.notch_freq, g.notch_q, dt)?,
            stale_limit: (g.stale_time / dt).round() as u64,
        })
    }

    /// Classifies an input sample and counts an unchanged position reading; 0 when the
    /// sample can be used. The pressure checked is the one the kind reads.
    #[inline(always)]
    pub(crate) fn check(&self, f: &mut FrameState, inp: &ControllerInput) -> u32 {
        let half = self.half;
        let p = self.measured.read(inp);
        let mut faults = 0;
        if !inp.x.is_finite() {
            faults |= fault::X_NON_FINITE;
        } else if inp.x.abs() > half + 0.005 {
            faults |= fault::X_OUT_OF_RANGE;
        }
        if !(p.is_finite() && p >= self.p_lo && p <= self.p_hi) {
            faults |= fault::P_INVALID;
        }
        if !(inp.x_d.is_finite() && inp.dx_d.is_finite() && inp.ddx_d.is_finite()) {
            faults |= fault::REF_NON_FINITE;
        } else if inp.x_d.abs() > half + 0.005 || inp.dx_d.abs() > 10.0 || inp.ddx_d.abs() > 1e4 {
            faults |= fault::REF_OUT_OF_RANGE;
        }
        if faults == 0 && self.stale_limit > 0 {
            // A piston resting on an end stop legitimately reads the same value.
            let on_stop = inp.x.abs() >= half - 5e-4;
            if f.started && !on_stop && inp.x == f.x_prev && inp.dx_d.abs() > fault::STALE_SPEED {
                f.stale += 1;
            } else {
                f.stale = 0;
            }
            if f.stale >= self.stale_limit {
                faults = fault::X_STALE;
            }
        }
        faults
    }

    /// Starts a healthy step: counts it, conditions the position (notch, velocity over the
    /// last period or the gap), and takes this sample as the last valid one. Returns what
    /// the law needs.
    #[inline(always)]
    pub(crate) fn begin(&self, f: &mut FrameState, inp: &ControllerInput) -> Sample {
        f.steps += 1;
        f.fault = 0;
        let x = inp.x.clamp(-self.half, self.half);
        let p = self.measured.read(inp);
        // After a gap the filters restart on their inputs (as at t = 0): their held
        // outputs would otherwise turn the jump of the inputs into a derivative spike.
        let restart = !f.started || f.gap > 0;
        let first = !f.started;
        let x_fb = match &self.notch {
            None => x,
            Some(notch) => {
                if restart {
                    f.notch = NotchState::at_rest(x);
                }
                notch.step(&mut f.notch, x)
            }
        };
        let elapsed = self.dt * (f.gap + 1) as f64;
        if first {
            self.velocity.start(&mut f.velocity, x_fb, 0.0);
        } else if f.gap > 0 {
            // Back from a fault: restart the velocity estimate on the chord over the gap.
            self.velocity
                .start(&mut f.velocity, x_fb, (x - f.x_prev) / elapsed);
        } else {
            self.velocity.step(&mut f.velocity, x_fb);
        }
        let sample = Sample {
            x,
            x_fb,
            p,
            v: f.velocity.v_hat,
            first,
            restart,
            elapsed,
            x_prev: f.x_prev,
            p_prev: f.p_prev,
            a_u_prev: f.command.a_u,
        };
        f.x_prev = x;
        f.p_prev = p;
        f.gap = 0;
        f.started = true;
        sample
    }

    /// One healthy step of `law` on local copies of the frame's and the law's state,
    /// committed only when every output is finite (an unusable result leaves the state as
    /// it was and flags `NUMERIC`). On locals the compiler keeps the state in registers,
    /// and only the active law's state is copied.
    #[inline(always)]
    pub(crate) fn run<L: LawStep>(
        &self,
        law: &L,
        frame: &mut FrameState,
        state: &mut L::State,
        inp: &ControllerInput,
    ) -> f64 {
        let mut f = *frame;
        let sample = self.begin(&mut f, inp);
        if L::IN_PLACE {
            let backup = *state;
            let u = law.step(state, &mut f.command, &sample, inp);
            if Self::finite(&f) && L::finite(state) {
                *frame = f;
                u
            } else {
                *state = backup;
                frame.fault_step(fault::NUMERIC)
            }
        } else {
            let mut s = *state;
            let u = law.step(&mut s, &mut f.command, &sample, inp);
            if Self::finite(&f) && L::finite(&s) {
                (*frame, *state) = (f, s);
                u
            } else {
                frame.fault_step(fault::NUMERIC)
            }
        }
    }

    /// Whether what the frame carries over from a step is finite.
    #[inline(always)]
    pub(crate) fn finite(f: &FrameState) -> bool {
        f.command.u.is_finite() && f.command.q_d.is_finite() && f.velocity.v_hat.is_finite()
    }
}
