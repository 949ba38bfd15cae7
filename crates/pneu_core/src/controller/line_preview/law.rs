//! The line-preview law's model and its step: parts 1-2 (preview, matched valve) and the
//! position feedback of part 3 (module doc of `line_preview`).

use super::state::{prior_info, LinePreviewState, LINE_HISTORY};
use super::LinePreviewGains;
use crate::controller::frame::{LawStep, Sample};
use crate::controller::{ControllerInput, ReferenceAhead};
use crate::error::ParameterError;
use crate::params::{coulomb_shape, PlantParams};
use crate::valve::{Valve, ValveCommand};

/// `A x` for a symmetric 3x3 `A` given by its upper triangle `(00, 01, 02, 11, 12, 22)`.
#[inline(always)]
pub(super) fn sym_mul(a: &[f64; 6], x: &[f64; 3]) -> [f64; 3] {
    [
        a[0] * x[0] + a[1] * x[1] + a[2] * x[2],
        a[1] * x[0] + a[3] * x[1] + a[4] * x[2],
        a[2] * x[0] + a[4] * x[1] + a[5] * x[2],
    ]
}

/// Heat capacity ratio of air, for the line's (adiabatic) wave speed.
const GAMMA_AIR: f64 = 1.4;

/// The line-preview law's immutable part.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LinePreviewLaw {
    pub(super) params: PlantParams,
    pub(super) gains: LinePreviewGains,
    pub(super) valve: Valve,
    pub(super) dt: f64,
    /// `R T_s`, J/kg.
    pub(super) rt: f64,
    /// Characteristic impedance of the line for mass flow, `c / A_l`, Pa s/kg.
    pub(super) z_c: f64,
    /// Line conductance per unit valve pressure, `a(p_v)/p_v`.
    pub(super) k_a: f64,
    /// Constant load `p_b A_b + p_0 A_r`, N.
    pub(super) load: f64,
    /// Estimator delay in samples, in [1, LINE_HISTORY].
    pub(crate) delay: usize,
    /// Estimator low-pass factor `1 - exp(-w T)`.
    pub(super) lp_factor: f64,
    /// Forgetting factor `exp(-T / est_memory)`.
    pub(super) forget: f64,
    /// The prior's information `diag(1/b_spread^2, ...)`, its share `(1 - forget)
    /// est_prior` added at each update (stabilized forgetting).
    pub(super) prior_info: [f64; 6],
    /// `(1 - forget) est_prior`.
    pub(super) prior_share: f64,
    /// Factor of the valve loop's low-pass on `p_v`, `1 - exp(-2 pi f T)` (1: off).
    pub(super) pv_factor: f64,
    /// Position feedback `kp`, `kd`, `ki`: the gains' rescaled to the model
    /// (`gains::model_feedback`).
    pub(super) kp: f64,
    pub(super) kd: f64,
    pub(super) ki: f64,
    /// The feedforward's preview and the Coulomb switch's, s (`preview` scaled to the
    /// model's line, `gains::model_timing`, and `tp` plus the switch's lead,
    /// `gains::model_friction_preview`).
    pub(super) tp: f64,
    pub(super) tf: f64,
    /// The estimator's line drop per unit piston speed, `est_line_drop A_a / (R T_s
    /// k_a)`, Pa s/m.
    pub(super) drop_per_speed: f64,
    /// The design of the feedback, kept to redo it with the estimate `b^`
    /// (`feedback_estimate > 0`).
    pub(super) design: Option<super::gains::FeedbackDesign>,
}

impl LinePreviewLaw {
    /// The law for the model `params`, the gains `gains` (validated by the caller,
    /// `check` below) and the period `dt`, s.
    pub(crate) fn new(params: &PlantParams, gains: &LinePreviewGains, dt: f64) -> Self {
        let rt = params.R * params.T_s;
        let (kp, kd, ki) = super::gains::model_feedback(params, gains);
        let r = super::gains::model_timing(params, gains);
        let tp = r * gains.preview;
        Self {
            kp,
            kd,
            ki,
            tp,
            tf: tp + super::gains::model_friction_preview(params, gains),
            drop_per_speed: gains.est_line_drop * params.A_a
                / (rt * params.line_conductance_coeff()),
            design: super::gains::FeedbackDesign::new(params, gains)
                .filter(|_| gains.feedback_estimate > 0.0),
            valve: Valve::new(params),
            rt,
            z_c: (GAMMA_AIR * rt).sqrt() / params.A_l,
            k_a: params.line_conductance_coeff(),
            load: params.p_b * params.A_b + params.p_0 * params.A_r,
            delay: ((r * gains.est_delay / dt).round() as usize).clamp(1, LINE_HISTORY),
            lp_factor: -(-dt * gains.est_bandwidth).exp_m1(),
            forget: (-dt / gains.est_memory).exp(),
            prior_info: prior_info(gains),
            prior_share: -(-dt / gains.est_memory).exp_m1() * gains.est_prior,
            pv_factor: if gains.pv_filter > 0.0 {
                -(-std::f64::consts::TAU * gains.pv_filter * dt).exp_m1()
            } else {
                1.0
            },
            params: *params,
            gains: *gains,
            dt,
        }
    }

    /// The estimator's delay at the period `dt` must fit its history.
    pub(crate) fn check(gains: &LinePreviewGains, dt: f64) -> Result<(), ParameterError> {
        let n = (gains.est_delay / dt).round();
        if !(n >= 1.0 && n <= LINE_HISTORY as f64) {
            return Err(ParameterError::new(
                "est_delay",
                gains.est_delay,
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
    pub(super) fn start(&self, st: &mut LinePreviewState, p_v: f64, v: f64) {
        let g = &self.gains;
        *st = LinePreviewState::new(g);
        st.b_hat = self.params.b.clamp(g.b_min, g.b_max);
        st.F_f_hat = self.params.F_f.clamp(g.F_f_min, g.F_f_max);
        st.d_f_hat = (self.params.A_a * p_v - self.load).clamp(g.d_f_min, g.d_f_max);
        // The prior: the start estimates, with the information of the start spreads.
        st.prior = [st.b_hat, st.F_f_hat, st.d_f_hat];
        st.info_vec = sym_mul(&st.info, &st.prior);
        self.restart(st, p_v, v);
    }

    /// Restarts the filters after a gap (or at the start): delay line and low-pass at the
    /// present velocity and the force the measured `p_v` shows.
    fn restart(&self, st: &mut LinePreviewState, p_v: f64, v: f64) {
        st.history = [v; LINE_HISTORY];
        let f = self.params.A_a * p_v - self.load;
        let s = coulomb_shape(v);
        st.lp1 = [f, v, s];
        st.lp2 = [f, v, s];
    }

    /// How far ahead the feedforward and the Coulomb switch read the reference, control
    /// periods (`tp`, `tf` rounded).
    pub(crate) fn preview_steps(&self) -> (usize, usize) {
        let n = |t: f64| (t / self.dt).round() as usize;
        (n(self.tp), n(self.tf))
    }

    /// The gains.
    pub(crate) fn gains(&self) -> &LinePreviewGains {
        &self.gains
    }

    /// The position feedback `(kp, kd, ki)` the law runs (rescaled to the model).
    pub(crate) fn feedback(&self) -> (f64, f64, f64) {
        (self.kp, self.kd, self.ki)
    }

    /// One healthy step: start or restart, the estimator on the measured `p_v`, then the
    /// wanted valve flow and its command (Eq. 26 at `p_v`). Writes the law's state and the
    /// valve command; returns the voltage, V.
    #[inline(always)]
    fn healthy_step(
        &self,
        st: &mut LinePreviewState,
        cmd: &mut ValveCommand,
        s: &Sample,
        inp: &ControllerInput,
    ) -> f64 {
        let p_v = s.p;
        if s.first {
            self.start(st, p_v, s.v);
        } else if s.restart {
            self.restart(st, p_v, s.v);
        }
        self.estimate(st, p_v, s.v, s.a_u_prev, s.learn);
        let q_d = self.valve_flow(st, s.x_fb, p_v, s.v, inp, s.ahead.as_ref(), s.restart);
        *cmd = self.valve.command(q_d, p_v);
        cmd.u
    }

    /// Parts 1 and 2 and the feedback of part 3: the wanted valve flow, kg/s, for the
    /// feedback position `x`, m, valve pressure `p_v`, Pa, velocity estimate `v`, m/s, and
    /// the reference of `inp` (and `ahead`, when given); `restart` on the first step after
    /// a start or a gap (no jerk, no pressure rate yet). Sets `e` and the state's pressures
    /// and force.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn valve_flow(
        &self,
        st: &mut LinePreviewState,
        x: f64,
        p_v: f64,
        v: f64,
        inp: &ControllerInput,
        ahead: Option<&ReferenceAhead>,
        restart: bool,
    ) -> f64 {
        let (x_d, dx_d, ddx_d) = (inp.x_d, inp.dx_d, inp.ddx_d);
        let p = &self.params;
        let g = &self.gains;
        let dt = self.dt;
        // Part 1: the reference previewed by `preview` (jerk from the sampled
        // acceleration; none on the first step after a start).
        let jerk = if restart {
            0.0
        } else {
            (ddx_d - st.a_prev) / dt
        };
        st.a_prev = ddx_d;
        // The reference where the pressure will act, `tp` ahead: given, or extrapolated
        // from the present sample. The Coulomb term switches at `tf`, earlier still, over
        // the velocity width `friction_width`.
        let (x_p, v_p, a_p, v_f) = match ahead {
            Some(a) => (a.preview.x, a.preview.dx, a.preview.ddx, a.friction.dx),
            None => {
                let (tp, tf) = (self.tp, self.tf);
                (
                    x_d + tp * (dx_d + tp * (0.5 * ddx_d + tp * jerk / 6.0)),
                    dx_d + tp * (ddx_d + 0.5 * tp * jerk),
                    ddx_d + tp * jerk,
                    dx_d + tf * (ddx_d + 0.5 * tf * jerk),
                )
            }
        };
        let shape = std::f64::consts::FRAC_2_PI * (v_f / g.friction_width).atan();
        let force = p.m * a_p + st.b_hat * v_p + st.F_f_hat * shape + st.d_f_hat;
        let p_star = (self.load + force + st.force_i) / p.A_a;
        let dp_star = if restart {
            0.0
        } else {
            (p_star - st.p_star) / dt
        };
        st.p_star = p_star;
        let x_pv = x_p.clamp(-0.5 * p.L_c, 0.5 * p.L_c);
        let q_a = (p.chamber_volume(x_pv) * dp_star + p_star * p.A_a * v_p) / self.rt;
        let a_line = self.k_a * p_v;
        let mut p_src =
            p_star + g.preview_lag * dp_star + g.flow_ff * (self.z_c + 1.0 / a_line) * q_a;
        // Part 3's feedback, in force units.
        let e = x - x_d;
        st.e = e;
        let (kp, kd, ki) = match &self.design {
            // The design redone for the damping the estimator has learnt.
            Some(d) => {
                let w = g.feedback_estimate;
                d.gains(g, (1.0 - w) * p.b + w * st.b_hat)
            }
            None => (self.kp, self.kd, self.ki),
        };
        let f_pd = -(kp * e + kd * (v - dx_d));
        st.force_i -= ki * e * dt;
        st.f_fb = f_pd + st.force_i;
        p_src += f_pd / p.A_a;
        st.p_src = p_src;
        // Part 2: the valve as a flow source matched to the line (its p_v low-passed
        // above the resonances that matter, against the loop's sampling and spool delay).
        if restart {
            st.p_v_filtered = p_v;
        } else {
            st.p_v_filtered += self.pv_factor * (p_v - st.p_v_filtered);
        }
        g.impedance * (p_src - st.p_v_filtered) / self.z_c
    }
}

impl LawStep for LinePreviewLaw {
    type State = LinePreviewState;
    const IN_PLACE: bool = true;

    #[inline(always)]
    fn step(
        &self,
        st: &mut LinePreviewState,
        cmd: &mut ValveCommand,
        s: &Sample,
        inp: &ControllerInput,
    ) -> f64 {
        self.healthy_step(st, cmd, s, inp)
    }

    #[inline(always)]
    fn finite(st: &LinePreviewState) -> bool {
        st.finite()
    }

    fn guard(st: &mut LinePreviewState, action: crate::controller::frame::Guard) {
        st.guard(action);
    }

    type Plain = super::state::PlainStep;

    #[inline(always)]
    fn save_plain(st: &LinePreviewState) -> super::state::PlainStep {
        st.save_plain()
    }

    #[inline(always)]
    fn restore_plain(st: &mut LinePreviewState, saved: &super::state::PlainStep) {
        st.restore_plain(saved);
    }

    #[inline(always)]
    fn finite_plain(st: &LinePreviewState) -> bool {
        st.finite_plain()
    }
}

#[cfg(test)]
mod tests {
    use crate::controller::{Controller, ControllerKind, DscGains, LinePreviewGains};
    use crate::params::PlantParams;

    /// An estimator delay the history cannot hold is refused, naming the field.
    #[test]
    fn a_delay_beyond_the_history_is_refused() {
        let err = Controller::new(
            PlantParams::default(),
            LinePreviewGains::default(),
            ControllerKind::LinePreview,
            1e-4,
        )
        .unwrap_err();
        assert_eq!(err.field, "est_delay");
        // The other kinds do not have it.
        let dsc = DscGains::default();
        assert!(Controller::new(PlantParams::default(), dsc, ControllerKind::Dsc, 1e-4).is_ok());
    }
}
