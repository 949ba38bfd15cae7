//! The line-preview controller (`ControllerKind::LinePreview`; an extension, not in the
//! paper; docs/controllers.md): a controller built for a line with waves rather than the
//! lumped line of the paper's design. Three parts:
//!
//! 1. **Previewed feedforward through the line.** The reference is extrapolated by the
//!    preview `lp_preview` (about the line's delay) from its position, velocity,
//!    acceleration and the jerk of the sampled acceleration. The force balance of Eq. 1 at
//!    the previewed reference gives the chamber pressure `p*` the reference needs (with the
//!    estimates of `b`, `F_f` and the load), the flow into the chamber that makes it, and the
//!    valve-end source pressure `P = p* + lp_preview_lag dp*/dt + lp_flow_ff (Z_c + 1/a)
//!    Q_a*`: for a valve that is a source matched to the line (below), `p_a(t) = P(t - tau) -
//!    Z_c Q_a(t)` on a lossless line, so the preview cancels the delay `tau` and the flow
//!    term the drop the moving piston causes; the rate term inverts a lag (on the lumped
//!    line, whose matched response is a first-order lag of `Z_c V_l/(R T_s)`, about 40 ms).
//! 2. **A valve matched to the line.** The wanted valve flow is `(P - p_v) lp_impedance /
//!    Z_c` with the measured `p_v` and the line's characteristic impedance (mass-flow form)
//!    `Z_c = c / A_l`: a source of internal impedance `Z_c` absorbs the waves the chamber
//!    reflects, which damps the line's resonances instead of ringing them. The flow is
//!    inverted through the valve model (Eq. 5, 26) at the measured `p_v`.
//! 3. **Position feedback and an estimator that sees through the line.** A PID in force
//!    units (`lp_kp`, `lp_kd`, `lp_ki`) adds to `P`; its integrator starts from the load the
//!    pressure at rest shows. The friction and load estimates come from a recursive least
//!    squares fit of Eq. 1 in the line's delayed frame: the wave leaving the line at the valve,
//!    `g = (p_v - Z_c q_v)/2` with the valve flow `q_v` of the last command, is the wave the
//!    chamber reflected `tau` earlier, so `p_v - Z_c (q_v - Q_a(t - tau))` reconstructs
//!    `p_a(t - tau)` (on the lumped line, where `Z_c C_l` is about the same 40 ms, it is
//!    `p_a` delayed to first order). The force it gives is regressed on the velocity
//!    `lp_est_delay` ago, both through the same second-order low-pass `lp_est_bandwidth`
//!    (which also supplies the inertia term without differentiating twice), with
//!    exponential forgetting `lp_est_memory` only while the piston moves faster than
//!    `lp_est_v_min` (excitation-aware: no drift at rest), the covariance bounded by its
//!    start `diag(lp_b_spread^2, lp_F_spread^2, lp_d_spread^2)` and the estimates projected
//!    onto `[b_min, b_max]` etc.
//!
//! The estimates start from the controller's model (`PlantParams::b`, `F_f`; the load from
//! the measured `p_v` at the first step, the piston taken at rest), not from the DSC's
//! a-priori `b_hat0`, `F_f_hat0`: through the line's delay a friction error at the first
//! motion costs centimetres, so this controller needs the plant's friction to about a
//! newton (identified from a log: `pneumri.identify`) and refines it online.

use super::ControllerState;
use crate::gains::DscGains;
use crate::params::PlantParams;
use crate::valve::Valve;

/// Capacity of the estimator's delay line, samples: `lp_est_delay / dt` may not exceed it.
pub const LINE_HISTORY: usize = 64;

/// Heat capacity ratio of air, for the line's (adiabatic) wave speed.
const GAMMA_AIR: f64 = 1.4;

/// Words of `LineState` in a checkpoint.
pub const LINE_WORDS: usize = LINE_HISTORY + 19;

/// The mutable part of the line-preview law (plain data, in `ControllerState::line`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineState {
    /// Velocity estimates of the last `LINE_HISTORY` steps (ring buffer), m/s.
    pub history: [f64; LINE_HISTORY],
    /// Index of the oldest sample in `history`.
    pub head: usize,
    /// Estimator covariance, upper triangle `(bb, bF, bd, FF, Fd, dd)`.
    pub cov: [f64; 6],
    /// First stage of the estimator's low-pass: force, velocity, friction shape.
    pub lp1: [f64; 3],
    /// Second stage (the filtered signals).
    pub lp2: [f64; 3],
    /// Integral part of the position feedback, N.
    pub force_i: f64,
    /// Reference acceleration of the last step (for the jerk), m/s^2.
    pub a_prev: f64,
    /// Wanted chamber pressure `p*` of the last step, Pa.
    pub p_star: f64,
    /// Valve-end source pressure `P` of the last step, Pa.
    pub p_src: f64,
    /// Feedback force of the last step (proportional, derivative and integral), N.
    pub f_fb: f64,
    /// The valve loop's low-passed `p_v` (`lp_pv_filter`), Pa.
    pub p_v_filtered: f64,
}

impl LineState {
    /// The state before the first step.
    pub fn new(gains: &DscGains) -> Self {
        Self {
            history: [0.0; LINE_HISTORY],
            head: 0,
            cov: initial_cov(gains),
            lp1: [0.0; 3],
            lp2: [0.0; 3],
            force_i: 0.0,
            a_prev: 0.0,
            p_star: 0.0,
            p_src: 0.0,
            f_fb: 0.0,
            p_v_filtered: 0.0,
        }
    }

    /// The state as checkpoint words (`head` as an exact small integer).
    pub fn to_words(&self) -> [f64; LINE_WORDS] {
        let mut w = [0.0; LINE_WORDS];
        let tail = [
            self.head as f64,
            self.cov[0],
            self.cov[1],
            self.cov[2],
            self.cov[3],
            self.cov[4],
            self.cov[5],
            self.lp1[0],
            self.lp1[1],
            self.lp1[2],
            self.lp2[0],
            self.lp2[1],
            self.lp2[2],
            self.force_i,
            self.a_prev,
            self.p_star,
            self.p_src,
            self.f_fb,
            self.p_v_filtered,
        ];
        for (slot, v) in w.iter_mut().zip(self.history.iter().chain(tail.iter())) {
            *slot = *v;
        }
        w
    }

    /// The state from checkpoint words; `None` when `head` is not a valid index.
    pub fn from_words(w: &[f64; LINE_WORDS]) -> Option<Self> {
        let mut history = [0.0; LINE_HISTORY];
        history.copy_from_slice(w.get(..LINE_HISTORY)?);
        let t = w.get(LINE_HISTORY..)?;
        let head = *t.first()?;
        if !(head >= 0.0 && head < LINE_HISTORY as f64 && head.fract() == 0.0) {
            return None;
        }
        let g = |i: usize| t.get(i).copied();
        Some(Self {
            history,
            head: head as usize,
            cov: [g(1)?, g(2)?, g(3)?, g(4)?, g(5)?, g(6)?],
            lp1: [g(7)?, g(8)?, g(9)?],
            lp2: [g(10)?, g(11)?, g(12)?],
            force_i: g(13)?,
            a_prev: g(14)?,
            p_star: g(15)?,
            p_src: g(16)?,
            f_fb: g(17)?,
            p_v_filtered: g(18)?,
        })
    }

    /// Whether the values a step carries over (covariance, filters, integral, pressures)
    /// are finite; the delay line holds velocity estimates, checked where they are made.
    #[inline(always)]
    pub fn carried_finite(&self) -> bool {
        self.cov
            .iter()
            .chain(&self.lp1)
            .chain(&self.lp2)
            .all(|v| v.is_finite())
            && (self.force_i
                + self.a_prev
                + self.p_star
                + self.p_src
                + self.f_fb
                + self.p_v_filtered)
                .is_finite()
    }
}

fn initial_cov(g: &DscGains) -> [f64; 6] {
    [
        g.lp_b_spread * g.lp_b_spread,
        0.0,
        0.0,
        g.lp_F_spread * g.lp_F_spread,
        0.0,
        g.lp_d_spread * g.lp_d_spread,
    ]
}

/// The line-preview law's immutable part.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct LineLaw {
    params: PlantParams,
    gains: DscGains,
    valve: Valve,
    dt: f64,
    /// `R T_s`, J/kg.
    rt: f64,
    /// Characteristic impedance of the line for mass flow, `c / A_l`, Pa s/kg.
    z_c: f64,
    /// Line conductance per unit valve pressure, `a(p_v)/p_v`.
    k_a: f64,
    /// Constant load `p_b A_b + p_0 A_r`, N.
    load: f64,
    /// Estimator delay in samples, in [1, LINE_HISTORY].
    delay: usize,
    /// Estimator low-pass factor `1 - exp(-w T)`.
    lp_factor: f64,
    /// Forgetting factor `exp(-T / lp_est_memory)`.
    forget: f64,
    /// Its inverse `1 / forget` (the covariance update's divisor).
    inv_forget: f64,
    /// Bound on the covariance's trace (its start).
    cov_trace: f64,
    /// Factor of the valve loop's low-pass on `p_v`, `1 - exp(-2 pi f T)` (1: off).
    pv_factor: f64,
}

impl LineLaw {
    /// The law for the model `params`, the gains `gains` (validated by the caller,
    /// `check` below) and the period `dt`, s.
    pub(super) fn new(params: &PlantParams, gains: &DscGains, dt: f64) -> Self {
        let rt = params.R * params.T_s;
        let c0 = initial_cov(gains);
        Self {
            valve: Valve::new(params),
            rt,
            z_c: (GAMMA_AIR * rt).sqrt() / params.A_l,
            k_a: params.line_conductance_coeff(),
            load: params.p_b * params.A_b + params.p_0 * params.A_r,
            delay: ((gains.lp_est_delay / dt).round() as usize).clamp(1, LINE_HISTORY),
            lp_factor: -(-dt * gains.lp_est_bandwidth).exp_m1(),
            forget: (-dt / gains.lp_est_memory).exp(),
            inv_forget: 1.0 / (-dt / gains.lp_est_memory).exp(),
            cov_trace: c0[0] + c0[3] + c0[5],
            pv_factor: if gains.lp_pv_filter > 0.0 {
                -(-std::f64::consts::TAU * gains.lp_pv_filter * dt).exp_m1()
            } else {
                1.0
            },
            params: *params,
            gains: *gains,
            dt,
        }
    }

    /// The estimator's delay at the period `dt` must fit its history.
    pub(super) fn check(gains: &DscGains, dt: f64) -> Result<(), crate::error::ParameterError> {
        let n = (gains.lp_est_delay / dt).round();
        if !(n >= 1.0 && n <= LINE_HISTORY as f64) {
            return Err(crate::error::ParameterError::new(
                "lp_est_delay",
                gains.lp_est_delay,
                format!(
                    "a delay of 1 to {LINE_HISTORY} control periods (dt = {dt:e} s): \
                     [{:e}, {:e}] s",
                    dt,
                    dt * LINE_HISTORY as f64
                ),
            ));
        }
        Ok(())
    }

    /// Starts the law at the first valid step: the estimates at the model's friction and
    /// the load shown by the measured pressure `p_v` (piston at rest), the estimator's
    /// filters and delay line at the present signals.
    pub(super) fn start(&self, st: &mut ControllerState, p_v: f64) {
        let g = &self.gains;
        st.b_hat = self.params.b.clamp(g.b_min, g.b_max);
        st.F_f_hat = self.params.F_f.clamp(g.F_f_min, g.F_f_max);
        st.d_f_hat = (self.params.A_a * p_v - self.load).clamp(g.d_f_min, g.d_f_max);
        st.line = LineState::new(g);
        self.restart(st, p_v);
    }

    /// Restarts the filters after a gap (or at the start): delay line and low-pass at the
    /// present velocity and the force the measured `p_v` shows.
    pub(super) fn restart(&self, st: &mut ControllerState, p_v: f64) {
        let v = st.velocity.v_hat;
        let l = &mut st.line;
        l.history = [v; LINE_HISTORY];
        let f = self.params.A_a * p_v - self.load;
        let s = crate::params::coulomb_shape(v);
        l.lp1 = [f, v, s];
        l.lp2 = [f, v, s];
    }

    /// The estimator's step (part 3): reconstructs the chamber pressure `lp_est_delay` ago
    /// from the measured `p_v` and the valve flow of the command held over the last
    /// period, and updates the estimates of `b`, `F_f` and the load.
    #[inline(always)]
    pub(super) fn estimate(&self, st: &mut ControllerState, p_v: f64) {
        let p = &self.params;
        let g = &self.gains;
        let v_now = st.velocity.v_hat;
        let q_v = self.valve.flow(st.a_u, p_v);
        let l = &mut st.line;
        // The velocity `delay` samples ago, then today's into the ring.
        let oldest = (l.head + LINE_HISTORY - self.delay) % LINE_HISTORY;
        let v_old = l.history.get(oldest).copied().unwrap_or(v_now);
        if let Some(slot) = l.history.get_mut(l.head) {
            *slot = v_now;
        }
        l.head = (l.head + 1) % LINE_HISTORY;
        let q_a_old = p_v * p.A_a / self.rt * v_old;
        let p_a_old = p_v - self.z_c * (q_v - q_a_old);
        st.observer.p_a = p_a_old;
        st.observer.p_l = p_a_old;
        let sig = [
            p.A_a * p_a_old - self.load,
            v_old,
            crate::params::coulomb_shape(v_old),
        ];
        let k = self.lp_factor;
        for ((a, b), s) in l.lp1.iter_mut().zip(l.lp2.iter_mut()).zip(sig) {
            *a += k * (s - *a);
            *b += k * (*a - *b);
        }
        let [force, v_f, s_f] = l.lp2;
        // Inertia of the filtered velocity: its derivative is w (stage 1 - stage 2).
        let accel = (l.lp1[1] - v_f) * g.lp_est_bandwidth;
        if v_f.abs() < g.lp_est_v_min {
            return;
        }
        let y = force - p.m * accel;
        let phi = [v_f, s_f, 1.0];
        let c = &l.cov;
        // P phi with P symmetric (upper triangle).
        let pphi = [
            c[0] * phi[0] + c[1] * phi[1] + c[2] * phi[2],
            c[1] * phi[0] + c[3] * phi[1] + c[4] * phi[2],
            c[2] * phi[0] + c[4] * phi[1] + c[5] * phi[2],
        ];
        let denom = self.forget + phi[0] * pphi[0] + phi[1] * pphi[1] + phi[2] * pphi[2];
        let gain = [pphi[0] / denom, pphi[1] / denom, pphi[2] / denom];
        let resid = y - (st.b_hat * phi[0] + st.F_f_hat * phi[1] + st.d_f_hat);
        let inv = self.inv_forget;
        let mut n = [
            (c[0] - gain[0] * pphi[0]) * inv,
            (c[1] - gain[0] * pphi[1]) * inv,
            (c[2] - gain[0] * pphi[2]) * inv,
            (c[3] - gain[1] * pphi[1]) * inv,
            (c[4] - gain[1] * pphi[2]) * inv,
            (c[5] - gain[2] * pphi[2]) * inv,
        ];
        let trace = n[0] + n[3] + n[5];
        if trace > self.cov_trace {
            let s = self.cov_trace / trace;
            for v in n.iter_mut() {
                *v *= s;
            }
        }
        l.cov = n;
        st.b_hat = (st.b_hat + gain[0] * resid).clamp(g.b_min, g.b_max);
        st.F_f_hat = (st.F_f_hat + gain[1] * resid).clamp(g.F_f_min, g.F_f_max);
        st.d_f_hat = (st.d_f_hat + gain[2] * resid).clamp(g.d_f_min, g.d_f_max);
    }

    /// Parts 1 and 2 and the feedback of part 3: the wanted valve flow, kg/s, for the
    /// measured (clamped) position `x`, m, valve pressure `p_v`, Pa, and the reference
    /// `x_d`, `dx_d`, `ddx_d`; `restart` on the first step after a start or a gap (no
    /// jerk, no pressure rate yet). Sets `e1` and the line state's pressures and force.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) fn valve_flow(
        &self,
        st: &mut ControllerState,
        x: f64,
        p_v: f64,
        x_d: f64,
        dx_d: f64,
        ddx_d: f64,
        restart: bool,
    ) -> f64 {
        let p = &self.params;
        let g = &self.gains;
        let dt = self.dt;
        // Part 1: the reference previewed by `lp_preview` (jerk from the sampled
        // acceleration; none on the first step after a start).
        let jerk = if restart {
            0.0
        } else {
            (ddx_d - st.line.a_prev) / dt
        };
        st.line.a_prev = ddx_d;
        let tp = g.lp_preview;
        let x_p = x_d + tp * (dx_d + tp * (0.5 * ddx_d + tp * jerk / 6.0));
        let v_p = dx_d + tp * (ddx_d + 0.5 * tp * jerk);
        let a_p = ddx_d + tp * jerk;
        // The Coulomb term switches `lp_friction_preview` earlier still, over the velocity
        // width `lp_friction_width`.
        let tf = tp + g.lp_friction_preview;
        let v_f = dx_d + tf * (ddx_d + 0.5 * tf * jerk);
        let shape = std::f64::consts::FRAC_2_PI * (v_f / g.lp_friction_width).atan();
        let force = p.m * a_p + st.b_hat * v_p + st.F_f_hat * shape + st.d_f_hat;
        let p_star = (self.load + force + st.line.force_i) / p.A_a;
        let dp_star = if restart {
            0.0
        } else {
            (p_star - st.line.p_star) / dt
        };
        st.line.p_star = p_star;
        let x_pv = x_p.clamp(-0.5 * p.L_c, 0.5 * p.L_c);
        let q_a = (p.chamber_volume(x_pv) * dp_star + p_star * p.A_a * v_p) / self.rt;
        let a_line = self.k_a * p_v;
        let mut p_src =
            p_star + g.lp_preview_lag * dp_star + g.lp_flow_ff * (self.z_c + 1.0 / a_line) * q_a;
        // Part 3's feedback, in force units.
        let e = x - x_d;
        st.e1 = e;
        let f_pd = -(g.lp_kp * e + g.lp_kd * (st.velocity.v_hat - dx_d));
        st.line.force_i -= g.lp_ki * e * dt;
        st.line.f_fb = f_pd + st.line.force_i;
        p_src += f_pd / p.A_a;
        st.line.p_src = p_src;
        // Part 2: the valve as a flow source matched to the line (its p_v low-passed
        // above the resonances that matter, against the loop's sampling and spool delay).
        let l = &mut st.line;
        if restart {
            l.p_v_filtered = p_v;
        } else {
            l.p_v_filtered += self.pv_factor * (p_v - l.p_v_filtered);
        }
        g.lp_impedance * (p_src - l.p_v_filtered) / self.z_c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{Controller, ControllerKind};
    use crate::params::coulomb_shape;

    /// Fed the pressure a valve-end sensor would read on a lossless matched line, with the
    /// valve closed, for a piston moving by Eq. 1 with known friction and load, the
    /// estimator recovers all three from estimates far off, in the line's delayed frame.
    /// The data are made here from Eq. 1 (not by the law), so the test checks the
    /// regression, its filtering and its timing against the force balance itself.
    #[test]
    fn estimator_recovers_friction_and_load_from_the_force_balance() {
        let params = PlantParams::default();
        let gains = DscGains::default();
        let dt = 1e-3;
        let (b, f_f, d) = (4.0, 3.5, -1.5);
        let c = Controller::new(params, gains, ControllerKind::LinePreview, dt).unwrap();
        let law = LineLaw::new(&params, &gains, dt);
        let delay = law.delay;
        let rt = params.R * params.T_s;
        let load = params.p_b * params.A_b + params.p_0 * params.A_r;
        let (amp, w) = (0.15, std::f64::consts::PI);
        let vel = |k: i64| amp * (w * k as f64 * dt).sin();
        let p_a = |k: i64| {
            let t = k as f64 * dt;
            let (v, a) = (amp * (w * t).sin(), amp * w * (w * t).cos());
            (load + params.m * a + b * v + f_f * coulomb_shape(v) + d) / params.A_a
        };
        let mut st = c.initial_state(2e5).unwrap();
        st.velocity.v_hat = vel(0);
        law.start(&mut st, p_a(0));
        st.b_hat = 12.0;
        st.F_f_hat = 0.5;
        st.d_f_hat = 3.0;
        for k in 1..20_000i64 {
            st.velocity.v_hat = vel(k);
            // With the valve closed (`a_u = 0`) the reconstruction is
            // p_v + Z_c Q_a(t - tau): choose p_v so it equals p_a(t - tau).
            let lag = k - delay as i64;
            let q = params.A_a * vel(lag) / rt;
            let p_v = p_a(lag) / (1.0 + law.z_c * q);
            st.a_u = 0.0;
            law.estimate(&mut st, p_v);
        }
        assert!((st.b_hat - b).abs() < 0.05 * b, "b^ = {}", st.b_hat);
        assert!((st.F_f_hat - f_f).abs() < 0.05 * f_f, "F^ = {}", st.F_f_hat);
        assert!((st.d_f_hat - d).abs() < 0.1, "d^ = {}", st.d_f_hat);
        // Once the piston has come to rest (the filtered velocity has decayed) it learns
        // nothing, even from a pressure the force balance cannot explain: no drift
        // without excitation.
        for _ in 0..2000 {
            st.velocity.v_hat = 0.0;
            law.estimate(&mut st, (load + d) / params.A_a);
        }
        let held = (st.b_hat, st.F_f_hat, st.d_f_hat);
        for _ in 0..5000 {
            st.velocity.v_hat = 0.0;
            law.estimate(&mut st, p_a(0) + 3e4);
        }
        assert_eq!(held, (st.b_hat, st.F_f_hat, st.d_f_hat));
    }

    /// The checkpoint words round-trip, and a delay-line index out of range is refused.
    #[test]
    fn line_state_words_round_trip() {
        let mut s = LineState::new(&DscGains::default());
        for (i, v) in s.history.iter_mut().enumerate() {
            *v = i as f64 * 1e-3;
        }
        s.head = 17;
        s.force_i = -0.25;
        s.p_src = 3.1e5;
        let w = s.to_words();
        assert_eq!(LineState::from_words(&w), Some(s));
        let mut bad = w;
        bad[LINE_HISTORY] = LINE_HISTORY as f64;
        assert_eq!(LineState::from_words(&bad), None);
        bad[LINE_HISTORY] = 2.5;
        assert_eq!(LineState::from_words(&bad), None);
    }

    /// An estimator delay the history cannot hold is refused, naming the field.
    #[test]
    fn a_delay_beyond_the_history_is_refused() {
        let gains = DscGains::default();
        let err = Controller::new(
            PlantParams::default(),
            gains,
            ControllerKind::LinePreview,
            1e-4,
        )
        .unwrap_err();
        assert_eq!(err.field, "lp_est_delay");
        // The other kinds do not use it.
        assert!(Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 1e-4).is_ok());
    }
}
