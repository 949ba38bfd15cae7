//! The frame every control law shares: the input checks and the fault path, the
//! frozen-sensor check, the position conditioning (optional notch, velocity estimator), the
//! propagation over a gap, and the rollback of a step whose result is not finite. A law
//! sees a checked, conditioned `Sample` and writes its own state and the valve command.

use super::estimator::{Notch, NotchState, VelocityEstimator, VelocityState};
use super::{fault, ControllerInput, MeasuredPressure, ReferenceAhead};
use crate::checkpoint::Slot;
use crate::error::ParameterError;
use crate::params::PlantParams;
use crate::reference::RefSample;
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
    /// Applies `action` to the law's trusted estimates (`Trusted`).
    fn guard(st: &mut Self::State, action: Guard);
    /// Whether the step runs on the state in place with a backup for the rollback (a
    /// large state: one copy per step) rather than on a local copy committed when finite
    /// (a small state the compiler keeps in registers: the faster of the two there).
    const IN_PLACE: bool = false;
    /// What a plain in-place step writes (one that neither starts, restarts nor applies a
    /// guard action to the trusted estimates): saved before such a step instead of the
    /// whole state, and put back when it ends non-finite.
    type Plain: Copy;
    /// The words a plain step writes, before it.
    fn save_plain(st: &Self::State) -> Self::Plain;
    /// Puts back what [`LawStep::save_plain`] saved: the state before the plain step.
    fn restore_plain(st: &mut Self::State, saved: &Self::Plain);
    /// [`LawStep::finite`] of the words a plain step writes (the others were finite
    /// before it and it left them).
    fn finite_plain(st: &Self::State) -> bool;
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
    /// Healthy steps since the last fault or rejoin (the estimators learn from
    /// `fault::SETTLE_TIME` on).
    pub clean: u64,
    /// Consecutive samples with an unchanged pressure reading since one contradicted the
    /// valve's command (`fault::P_STUCK`).
    pub p_stale: u64,
    /// Steps the valve command has stayed on the side `contra_side` (`fault::X_CONTRADICTS`).
    pub contra: u64,
    /// That side: +1 supply, -1 exhaust, 0 neither.
    pub contra_side: f64,
    /// The position when the command took that side, m.
    pub contra_x: f64,
    /// Steps `X_CONTRADICTS` stays raised.
    pub contra_hold: u64,
    /// The rejoin's shift of the reference at its start, m (0: no rejoin).
    pub rejoin_offset: f64,
    /// Steps into the rejoin.
    pub rejoin_step: u64,
    /// The rejoin's length, steps.
    pub rejoin_len: u64,
}

impl FrameState {
    /// Words of the state in a checkpoint: `LEGACY_WORDS`, then `EXT_WORDS`.
    pub const WORDS: usize = Self::LEGACY_WORDS + Self::EXT_WORDS;
    /// Words of the state in the checkpoint formats before the plausibility monitoring
    /// (`PNEUCS03/05`, `PNEULP01/02`).
    pub const LEGACY_WORDS: usize = 18;
    /// Words of the plausibility monitoring, written after the frame's tail.
    pub const EXT_WORDS: usize = 9;
    /// Words of the state's head (counters and filters), written before the law's.
    pub(crate) const HEAD: usize = 10;

    /// The one list of the state's fields, by name, in checkpoint order: the head (the
    /// first `HEAD`), then, after the law's words, the valve command and the faults.
    pub(crate) fn slots(&mut self) -> [(&'static str, Slot<'_>); Self::LEGACY_WORDS] {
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

    /// The plausibility monitoring's fields, in checkpoint order (after everything else).
    pub(crate) fn ext_slots(&mut self) -> [(&'static str, Slot<'_>); Self::EXT_WORDS] {
        [
            ("clean", Slot::U64(&mut self.clean)),
            ("p_stale", Slot::U64(&mut self.p_stale)),
            ("contra", Slot::U64(&mut self.contra)),
            ("contra_side", Slot::F64(&mut self.contra_side)),
            ("contra_x", Slot::F64(&mut self.contra_x)),
            ("contra_hold", Slot::U64(&mut self.contra_hold)),
            ("rejoin_offset", Slot::F64(&mut self.rejoin_offset)),
            ("rejoin_step", Slot::U64(&mut self.rejoin_step)),
            ("rejoin_len", Slot::U64(&mut self.rejoin_len)),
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
            clean: 0,
            p_stale: 0,
            contra: 0,
            contra_side: 0.0,
            contra_x: 0.0,
            contra_hold: 0,
            rejoin_offset: 0.0,
            rejoin_step: 0,
            rejoin_len: 0,
        }
    }

    /// A step that cannot use its input: neutral valve, flags set, nothing else touched
    /// (the wanted flow of the last healthy step is kept for inspection).
    pub(super) fn fault_step(&mut self, faults: u32) -> f64 {
        self.steps += 1;
        self.gap += 1;
        self.fault = faults;
        self.fault_count += 1;
        self.clean = 0;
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

/// What the frame asks of a law's trusted estimates (`LawStep::guard`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Guard {
    /// Back from a fault: the estimates return to the trusted ones.
    Restore,
    /// A clean window has passed: the snapshot becomes trusted, the present estimates the
    /// new snapshot.
    Commit,
    /// The start (or a checkpoint without them): the present estimates are trusted.
    Reset,
}

/// A law's trusted estimates (`N` words: its estimates and whatever they are computed
/// from): the snapshot of a clean window becomes trusted after the next one is clean too
/// (`fault::TRUST_WINDOW`); a fault restores the trusted values. Plain data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trusted<const N: usize> {
    /// The trusted values.
    pub trusted: [f64; N],
    /// The snapshot of the last clean window, trusted after the next one.
    pub candidate: [f64; N],
}

impl<const N: usize> Trusted<N> {
    /// Both at `now`.
    pub fn new(now: [f64; N]) -> Self {
        Self {
            trusted: now,
            candidate: now,
        }
    }

    /// Applies `action` with the present estimates `now`; returns the estimates to run
    /// with.
    pub(crate) fn apply(&mut self, action: Guard, now: [f64; N]) -> [f64; N] {
        match action {
            Guard::Restore => {
                self.candidate = self.trusted;
                self.trusted
            }
            Guard::Commit => {
                self.trusted = self.candidate;
                self.candidate = now;
                now
            }
            Guard::Reset => {
                *self = Self::new(now);
                now
            }
        }
    }

    /// Whether every value is finite.
    pub(crate) fn finite(&self) -> bool {
        self.trusted
            .iter()
            .chain(&self.candidate)
            .all(|v| v.is_finite())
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
    /// Whether the estimators may learn from this sample (no fault, no rejoin, no
    /// suspicion for `fault::SETTLE_TIME`).
    pub learn: bool,
    /// The reference ahead, when the caller gives it (shifted like the present
    /// reference during a rejoin).
    pub ahead: Option<ReferenceAhead>,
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
    /// Supply and exhaust pressures, Pa (`fault::P_STUCK`).
    p_s: f64,
    p_0: f64,
    /// The chamber pressure that balances the load, `(p_b A_b + p_0 A_r)/A_a`, Pa
    /// (`fault::X_CONTRADICTS`).
    p_balance: f64,
    /// `fault::SETTLE_TIME`, `TRUST_WINDOW`, `CONTRA_TIME` and `CONTRA_HOLD` in steps.
    settle: u64,
    window: u64,
    contra_limit: u64,
    contra_hold: u64,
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
            p_s: params.p_s,
            p_0: params.p_0,
            p_balance: (params.p_b * params.A_b + params.p_0 * params.A_r) / params.A_a,
            settle: steps(fault::SETTLE_TIME, dt),
            window: steps(fault::TRUST_WINDOW, dt),
            contra_limit: steps(fault::CONTRA_TIME, dt),
            contra_hold: steps(fault::CONTRA_HOLD, dt),
        })
    }

    /// The reference checks of [`Frame::check`] on the samples ahead: 0 when usable.
    #[inline(always)]
    pub(crate) fn check_ahead(&self, a: &ReferenceAhead) -> u32 {
        let mut faults = 0;
        for r in [&a.preview, &a.friction] {
            if !(r.x.is_finite() && r.dx.is_finite() && r.ddx.is_finite()) {
                faults |= fault::REF_NON_FINITE;
            } else if r.x.abs() > self.half
                || r.dx.abs() > fault::REF_SPEED_MAX
                || r.ddx.abs() > fault::REF_ACCEL_MAX
            {
                faults |= fault::REF_OUT_OF_RANGE;
            }
        }
        faults
    }

    /// Classifies an input sample and counts the plausibility checks' evidence (an
    /// unchanged position or pressure reading, a position moving against the command); 0
    /// when the sample can be used. The pressure checked is the one the kind reads.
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
        } else if inp.x_d.abs() > half
            || inp.dx_d.abs() > fault::REF_SPEED_MAX
            || inp.ddx_d.abs() > fault::REF_ACCEL_MAX
        {
            faults |= fault::REF_OUT_OF_RANGE;
        }
        // A piston resting on an end stop legitimately reads the same value.
        let on_stop = inp.x.abs() >= half - 5e-4;
        if faults == 0 && self.stale_limit > 0 {
            if f.started && !on_stop && inp.x == f.x_prev && inp.dx_d.abs() > fault::STALE_SPEED {
                f.stale += 1;
            } else {
                f.stale = 0;
            }
            if f.stale >= self.stale_limit {
                faults |= fault::X_STALE;
            }
            // An open valve moves the port pressure unless it is at the supply or the
            // exhaust: an unchanged reading against the command of the last period is
            // stuck (and stays stuck until it changes).
            let u = f.command.u;
            let neutral = ValveCommand::NEUTRAL.u;
            let contradicts = (u > neutral + fault::VALVE_OPEN
                && p < (1.0 - fault::P_STUCK_BAND) * self.p_s)
                || (u < neutral - fault::VALVE_OPEN && p > (1.0 + fault::P_STUCK_BAND) * self.p_0);
            if f.started && p.to_bits() == f.p_prev.to_bits() && (contradicts || f.p_stale > 0) {
                f.p_stale += 1;
            } else {
                f.p_stale = 0;
            }
            if f.p_stale >= self.stale_limit {
                faults |= fault::P_STUCK;
            }
        }
        if faults & (fault::X_NON_FINITE | fault::X_OUT_OF_RANGE) == 0 {
            faults |= self.contradiction(f, inp.x, p, on_stop);
        }
        faults
    }

    /// Counts a position reading `x` moving against the valve driving it (the command of
    /// the last period, the pressure reading `p`); `X_CONTRADICTS` while it is raised.
    #[inline(always)]
    fn contradiction(&self, f: &mut FrameState, x: f64, p: f64, on_stop: bool) -> u32 {
        // The valve drives the piston one way when it is open to that side and the
        // pressure is `CONTRA_PRESSURE` beyond the one that balances the load: the net
        // force then exceeds the friction, and a piston going the other way turns within
        // millimetres (an open valve alone only sets the pressure's rate, which the
        // motion's compression can oppose for a while).
        let (u, neutral) = (f.command.u, ValveCommand::NEUTRAL.u);
        let supply = u > neutral + fault::VALVE_OPEN && p > self.p_balance + fault::CONTRA_PRESSURE;
        let exhaust =
            u < neutral - fault::VALVE_OPEN && p < self.p_balance - fault::CONTRA_PRESSURE;
        let side = match (supply, exhaust) {
            (true, _) => 1.0,
            (_, true) => -1.0,
            _ => 0.0,
        };
        if !f.started || on_stop || side == 0.0 || side != f.contra_side {
            f.contra_side = side;
            f.contra = 0;
            f.contra_x = x;
        } else {
            f.contra += 1;
            if f.contra >= self.contra_limit && side * (x - f.contra_x) < -fault::CONTRA_DISTANCE {
                f.contra_hold = self.contra_hold;
                f.contra = 0;
                f.contra_side = 0.0;
            }
        }
        if f.contra_hold > 0 {
            f.contra_hold -= 1;
            fault::X_CONTRADICTS
        } else {
            0
        }
    }

    /// The reference the law tracks: the input's, shifted during a rejoin by the blend
    /// `offset phi(t/T)` (a quintic from 1 to 0 with no slope or curvature at either
    /// end) and its derivatives. Advances the rejoin.
    #[inline(always)]
    fn rejoined(&self, f: &mut FrameState, inp: &ControllerInput) -> ControllerInput {
        if f.rejoin_len == 0 {
            return *inp;
        }
        let n = f.rejoin_len as f64;
        let s = (f.rejoin_step as f64 / n).min(1.0);
        let t = n * self.dt;
        let s2 = s * s;
        let phi = 1.0 - s2 * s * (10.0 - 15.0 * s + 6.0 * s2);
        let dphi = -30.0 * s2 * (1.0 - s) * (1.0 - s) / t;
        let ddphi = -60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (t * t);
        let off = f.rejoin_offset;
        f.rejoin_step += 1;
        if f.rejoin_step > f.rejoin_len {
            (f.rejoin_offset, f.rejoin_step, f.rejoin_len) = (0.0, 0, 0);
        }
        ControllerInput {
            x_d: inp.x_d + off * phi,
            dx_d: inp.dx_d + off * dphi,
            ddx_d: inp.ddx_d + off * ddphi,
            ..*inp
        }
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
        if f.started && f.gap > 0 {
            // Back from a fault with the piston away from the reference: rejoin it.
            let e = x - inp.x_d;
            let d = e.abs();
            if d > fault::REJOIN_ERROR {
                let t = (1.875 * d / fault::REJOIN_SPEED)
                    .max((5.7735 * d / fault::REJOIN_ACCEL).sqrt());
                (f.rejoin_offset, f.rejoin_step, f.rejoin_len) = (e, 0, steps(t, self.dt).max(1));
            } else {
                (f.rejoin_offset, f.rejoin_step, f.rejoin_len) = (0.0, 0, 0);
            }
        }
        // The estimators learn from the start, and again a settling time after a fault
        // or a rejoin, while no plausibility check is counting evidence.
        f.clean = if first {
            self.settle
        } else if f.rejoin_len > 0 {
            0
        } else {
            f.clean.saturating_add(1)
        };
        let learn = f.clean >= self.settle && f.stale == 0 && f.p_stale == 0 && f.contra_hold == 0;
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
            learn,
            ahead: None,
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
        ahead: Option<&ReferenceAhead>,
    ) -> f64 {
        let mut f = *frame;
        let back = f.started && f.gap > 0;
        let mut sample = self.begin(&mut f, inp);
        let reference = self.rejoined(&mut f, inp);
        // The rejoin's present shift moves the samples ahead too.
        sample.ahead = ahead.map(|a| {
            let shift = |r: RefSample| RefSample {
                x: r.x + (reference.x_d - inp.x_d),
                dx: r.dx + (reference.dx_d - inp.dx_d),
                ddx: r.ddx + (reference.ddx_d - inp.ddx_d),
            };
            ReferenceAhead {
                preview: shift(a.preview),
                friction: shift(a.friction),
            }
        });
        let commit = sample.learn && (f.clean - self.settle) % self.window.max(1) == 0;
        let step = |st: &mut L::State, f: &mut FrameState| {
            if back {
                L::guard(st, Guard::Restore);
            }
            let u = law.step(st, &mut f.command, &sample, &reference);
            if sample.first {
                L::guard(st, Guard::Reset);
            } else if commit {
                L::guard(st, Guard::Commit);
            }
            u
        };
        // A plain step (no start, restart or guard action) writes a small part of a large
        // state: only that part is saved for its rollback.
        if L::IN_PLACE && !(sample.first || sample.restart || back || commit) {
            let saved = L::save_plain(state);
            let u = step(state, &mut f);
            if Self::finite(&f) && L::finite_plain(state) {
                *frame = f;
                u
            } else {
                L::restore_plain(state, &saved);
                frame.fault_step(fault::NUMERIC)
            }
        } else if L::IN_PLACE {
            let backup = *state;
            let u = step(state, &mut f);
            if Self::finite(&f) && L::finite(state) {
                *frame = f;
                u
            } else {
                *state = backup;
                frame.fault_step(fault::NUMERIC)
            }
        } else {
            let mut s = *state;
            let u = step(&mut s, &mut f);
            if Self::finite(&f) && L::finite(&s) {
                (*frame, *state) = (f, s);
                u
            } else {
                frame.fault_step(fault::NUMERIC)
            }
        }
    }

    /// Whether what the frame carries over from a step is finite (the rejoin's shift
    /// is made of finite positions).
    #[inline(always)]
    pub(crate) fn finite(f: &FrameState) -> bool {
        f.command.u.is_finite() && f.command.q_d.is_finite() && f.velocity.v_hat.is_finite()
    }
}

/// `time` in control periods of `dt`, rounded (at least 0).
fn steps(time: f64, dt: f64) -> u64 {
    (time / dt).round() as u64
}
