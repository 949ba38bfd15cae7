//! Gains of the line-preview controller (extension, docs/controllers.md): the preview and
//! the valve loop (parts 1-2), the position feedback and the friction estimator (part 3),
//! and the frame's settings it uses (estimate bounds, notch, frozen-sensor check).

use crate::controller::check_estimate_bounds;
use crate::error::{non_negative, positive, ParameterError};
use crate::params::named_fields;

named_fields! {
    /// Line-preview controller gains (`controller = "line-preview"`, an extension, not in
    /// the paper). The defaults were tuned on the nominal plant (lumped and high-fidelity,
    /// `benches/tune_line_preview.py`).
    pub struct LinePreviewGains {
        /// Preview of the reference, s: about the delay from the valve's command to the
        /// chamber pressure through the matched line.
        preview = 0.04292;
        /// Lag the feedforward inverts, s (`P` gains `preview_lag dp*/dt`: the part of the
        /// line's response that is a lag rather than a delay).
        preview_lag = 0.0004585;
        /// Extra preview of the Coulomb feedforward, s (its switch starts this much earlier
        /// than the rest of the feedforward).
        friction_preview = 0.02696;
        /// Velocity width of the Coulomb feedforward's switch, m/s (`(2/pi) atan(v /
        /// width)`; 1/900 is Eq. 1's shape).
        friction_width = 0.0004087;
        /// Gain of the valve loop on the measured `p_v` relative to the line's
        /// characteristic admittance `1/Z_c` (1: a source matched to the line).
        impedance = 0.9898;
        /// Corner frequency of a first-order low-pass on the `p_v` the valve loop feeds
        /// back, Hz (0 = off): it keeps the loop's gain below one where the sampling and the
        /// spool's lag turn its phase.
        pv_filter = 67.16;
        /// Weight of the flow term `(Z_c + 1/a) Q_a*` of the feedforward.
        flow_ff = 1.484;
        /// Position feedback stiffness, N/m.
        kp = 178.2;
        /// Velocity feedback, N s/m.
        kd = 27.04;
        /// Integral feedback, N/(m s).
        ki = 42.79;
        /// The feedback follows the model (0: off, `kp`, `kd`, `ki` as given): `kp`, `kd`,
        /// `ki` are the nominal plant's feedback, rescaled to the model's mechanical
        /// impedance at the crossover `w_c = model_scaling / tau` its line's delay `tau =
        /// L_l / c + model_lag` allows, and moved with `w_c` (docs/controllers.md,
        /// "Feedback that follows the model"). On the nominal model the gains are `kp`,
        /// `kd`, `ki` exactly.
        model_scaling = 0.6;
        /// The lag the scaling adds to the line's transit time, s: the valve's spool, the
        /// sampling and the `p_v` filter.
        model_lag = 0.01;
        /// Weight of the estimate `b^` in the damping the feedback's design uses (0: the
        /// model's `b`; 1: `b^`, the design redone at every step as the estimate moves;
        /// opt-in, docs/controllers.md). With a model whose `b` is far off, the feedback
        /// then follows what the estimator learns instead of the model's mistake.
        feedback_estimate = 0.0;
        /// Bandwidth of the velocity estimator, rad/s (both poles of the alpha-beta filter
        /// at `exp(-omega_v T)`).
        omega_v = 615.4;
        /// Delay of the estimator's frame, s: the time the wave takes from the chamber back
        /// to the valve (10 m of line: about 30 ms); 1 to 64 control periods.
        est_delay = 0.02354;
        /// Bandwidth of the estimator's second-order low-pass, rad/s.
        est_bandwidth = 35.92;
        /// Memory of the estimator (exponential forgetting), s.
        est_memory = 24.11;
        /// The estimator learns only while the filtered velocity exceeds this, m/s (no drift
        /// at rest).
        est_v_min = 0.002421;
        /// Weight of the prior in the estimator (stabilized forgetting): the share of the
        /// prior's information the forgetting removes is added back times this (1: the
        /// prior's information is kept, a direction the motion does not excite stays at
        /// its prior; 0: plain exponential forgetting).
        est_prior = 1.0;
        /// Dead zone of the estimator, N (0: off): a step whose prediction error `|y -
        /// phi theta^|` (the filtered force balance against today's estimates) is within
        /// this learns nothing and forgets nothing, and a larger one learns with the weight
        /// `1 - est_dead_zone / |y - phi theta^|`. It is the size of the force error the
        /// pressure reconstruction makes by itself (the line's losses and the lumped
        /// chamber are not the lossless line it assumes): errors of that size say nothing
        /// about `b` or `F_f`, and would bias them (robust adaptation's dead zone).
        est_dead_zone = 0.0;
        /// Weight of the line's laminar pressure drop in the estimator's reconstruction (0:
        /// the lossless line, 1: the model's drop `Q_a / a(p_v)` at the chamber's flow,
        /// the drop the feedforward's `1/a` term assumes; opt-in, docs/controllers.md).
        est_line_drop = 0.0;
        /// Rate gate of the estimator, s/N (0: off; opt-in, docs/controllers.md): a step
        /// learns with the weight `1 / (1 + (est_rate_gate dF/dt)^2)`, `dF/dt` the rate of
        /// the filtered reconstructed force, so that the fast swings of a reversal (where
        /// the reconstruction's timing errors are largest) teach little.
        est_rate_gate = 0.0;
        /// Initial standard deviation of the `b` estimate, N s/m (the prior's spread: its
        /// information is `1/b_spread^2`).
        b_spread = 3.0;
        /// Initial standard deviation of the `F_f` estimate, N.
        F_f_spread = 0.5;
        /// Initial standard deviation of the load estimate `d_f`, N.
        d_f_spread = 5.0;
        /// Lower projection bound of the `b` estimate, N s/m.
        b_min = 0.0;
        /// Upper projection bound of the `b` estimate, N s/m.
        b_max = 15.0;
        /// Lower projection bound of the `F_f` estimate, N.
        F_f_min = 0.0;
        /// Upper projection bound of the `F_f` estimate, N.
        F_f_max = 20.0;
        /// Lower projection bound of the load estimate `d_f`, N.
        d_f_min = -10.0;
        /// Upper projection bound of the load estimate `d_f`, N.
        d_f_max = 10.0;
        /// Centre frequency of a notch on the position feedback, Hz (0: off; as
        /// `DscGains::notch_freq`).
        notch_freq = 0.0;
        /// Quality factor of the notch.
        notch_q = 0.7;
        /// Time an unchanged position reading may last while the reference moves before
        /// the sensor is taken as frozen, and an unchanged pressure reading against the
        /// valve's command before it is taken as stuck, s (0: both off; as
        /// `DscGains::stale_time`).
        stale_time = 0.02;
    }
}

impl LinePreviewGains {
    /// `base` with `overrides` applied, validated.
    pub fn with_overrides<'a>(
        base: Self,
        overrides: impl IntoIterator<Item = (&'a str, f64)>,
    ) -> Result<Self, ParameterError> {
        let mut g = base;
        for (name, value) in overrides {
            g.set(name, value)?;
        }
        g.validate()?;
        Ok(g)
    }

    /// The frame's settings these gains carry.
    pub(crate) fn frame_gains(&self) -> crate::controller::frame::FrameGains {
        crate::controller::frame::FrameGains {
            omega_v: self.omega_v,
            notch_freq: self.notch_freq,
            notch_q: self.notch_q,
            stale_time: self.stale_time,
        }
    }

    /// Checks every field against its domain; the first violation is returned. The
    /// estimator's delay is checked against the control period by `Controller::new`.
    pub fn validate(&self) -> Result<(), ParameterError> {
        for (name, value) in [
            ("friction_width", self.friction_width),
            ("impedance", self.impedance),
            ("omega_v", self.omega_v),
            ("est_delay", self.est_delay),
            ("est_bandwidth", self.est_bandwidth),
            ("est_memory", self.est_memory),
            ("b_spread", self.b_spread),
            ("F_f_spread", self.F_f_spread),
            ("d_f_spread", self.d_f_spread),
        ] {
            positive(name, value)?;
        }
        for (name, value) in [
            ("preview", self.preview),
            ("friction_preview", self.friction_preview),
            ("preview_lag", self.preview_lag),
        ] {
            if !(value.is_finite() && (0.0..=0.2).contains(&value)) {
                return Err(ParameterError::new(
                    name,
                    value,
                    "a preview time in [0, 0.2] s",
                ));
            }
        }
        for (name, value) in [
            ("stale_time", self.stale_time),
            ("flow_ff", self.flow_ff),
            ("kp", self.kp),
            ("kd", self.kd),
            ("ki", self.ki),
            ("est_v_min", self.est_v_min),
            ("est_prior", self.est_prior),
            ("est_dead_zone", self.est_dead_zone),
            ("est_rate_gate", self.est_rate_gate),
            ("pv_filter", self.pv_filter),
        ] {
            non_negative(name, value)?;
        }
        for (name, value, lo, hi) in [
            ("model_scaling", self.model_scaling, 0.0, 3.0),
            ("model_lag", self.model_lag, 0.0, 0.1),
            ("est_line_drop", self.est_line_drop, 0.0, 2.0),
            ("feedback_estimate", self.feedback_estimate, 0.0, 1.0),
        ] {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                return Err(ParameterError::new(
                    name,
                    value,
                    format!("a value in [{lo}, {hi}]"),
                ));
            }
        }
        crate::controller::check_notch(self.notch_freq, self.notch_q)?;
        check_estimate_bounds([
            ("b_min", self.b_min, "b_max", self.b_max),
            ("F_f_min", self.F_f_min, "F_f_max", self.F_f_max),
            ("d_f_min", self.d_f_min, "d_f_max", self.d_f_max),
        ])
    }
}

/// The line-preview law's position feedback `(kp, kd, ki)` for the model `params`
/// (`model_scaling > 0`; else the gains as given). The position loop is, through the matched
/// line, `L(s) = (kp + kd s + ki/s) e^{-s tau} / (m s^2 + b s)` with the line's delay `tau =
/// L_l / c + model_lag`, `c = sqrt(1.4 R T_s)`. The gains `kp`, `kd`, `ki` make the nominal
/// plant's loop (`PlantParams::default()`); for another model its crossover region moves to
/// `w_c = model_scaling / tau` (from the nominal `w_0`) and the gains are rescaled so that
/// the loop has the same shape in `w / w_c`: with `k = |P^-1(j w_c)| / |P_0^-1(j w_0)|` (the
/// ratio of the mechanical impedances `|m (j w)^2 + j w b|`) and `q = w_c / w_0`,
/// `kp' = k kp`, `kd' = k kd / q`, `ki' = k ki q`. Returns N/m, N s/m, N/(m s).
pub fn model_feedback(
    params: &crate::params::PlantParams,
    g: &LinePreviewGains,
) -> (f64, f64, f64) {
    match FeedbackDesign::new(params, g) {
        Some(d) => d.gains(g, params.b),
        None => (g.kp, g.kd, g.ki),
    }
}

/// The parts of [`model_feedback`]'s design that do not depend on the damping: the model's
/// crossover `w_c`, the nominal loop's impedance there `|P_0^-1(j w_0)|`, the frequency
/// ratio `q` and the mass. `None` when the feedback does not follow the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FeedbackDesign {
    wc: f64,
    z0: f64,
    q: f64,
    m: f64,
}

impl FeedbackDesign {
    pub(crate) fn new(params: &crate::params::PlantParams, g: &LinePreviewGains) -> Option<Self> {
        if g.model_scaling <= 0.0 {
            return None;
        }
        let crossover = |p: &crate::params::PlantParams| {
            let c = (1.4 * p.R * p.T_s).sqrt();
            g.model_scaling / (p.L_l / c + g.model_lag)
        };
        let nominal = crate::params::PlantParams::default();
        let (w0, wc) = (crossover(&nominal), crossover(params));
        Some(Self {
            wc,
            z0: w0 * (nominal.m * w0).hypot(nominal.b),
            q: wc / w0,
            m: params.m,
        })
    }

    /// `(kp, kd, ki)` for the damping `b`, N s/m.
    #[inline(always)]
    pub(crate) fn gains(&self, g: &LinePreviewGains, b: f64) -> (f64, f64, f64) {
        let k = self.wc * (self.m * self.wc).hypot(b) / self.z0;
        (g.kp * k, g.kd * k / self.q, g.ki * k * self.q)
    }
}

/// The factor the line-preview law's timing (`preview`, `friction_preview`, `est_delay`)
/// is scaled by for the model `params`: the line's transit time `L_l / c` (`c = sqrt(1.4 R
/// T_s)`) over the nominal plant's, when the loop follows the model (`model_scaling > 0`;
/// else 1). The delay from the valve's command to the chamber pressure is this transit on
/// the distributed line and, on the lumped line charged through the matched valve, the
/// lag `1.4 L_l / c`: both in proportion to it.
pub fn model_timing(params: &crate::params::PlantParams, g: &LinePreviewGains) -> f64 {
    if g.model_scaling <= 0.0 {
        return 1.0;
    }
    let transit = |p: &crate::params::PlantParams| p.L_l / (1.4 * p.R * p.T_s).sqrt();
    transit(params) / transit(&crate::params::PlantParams::default())
}

/// The Coulomb switch's lead `friction_preview` for the model `params`, s: the gains'
/// value (tuned on the nominal plant) scaled by the model's reversal swing time over the
/// nominal plant's, when the loop follows the model (`model_scaling > 0`; else as given).
/// The swing time is the mean of the two legs of a reversal at the static balance pressure
/// `p_r = (p_b A_b + p_0 A_r + d_f)/A_a`: the valve fully open moving the line and the
/// chamber at mid-stroke (`V_l + V_a0 + A_a L_c/2`) between `p_r - F_f/A_a` and `p_r +
/// F_f/A_a` ([`crate::valve::Valve::swing_time`]) through the nominal plant's valve
/// size (the model's `A_max` is left out: on the benchmark's tuning set it changed nothing
/// measurable, and a model whose valve is 20 % too large then keeps the 2x mismatch
/// target); the ends are kept inside the supply range (2 % of it from either end), the
/// lead at most 0.2 s.
pub fn model_friction_preview(params: &crate::params::PlantParams, g: &LinePreviewGains) -> f64 {
    if g.model_scaling <= 0.0 {
        return g.friction_preview;
    }
    let nominal_valve = crate::params::PlantParams::default().A_max;
    let swing = |p: &crate::params::PlantParams| {
        let valve = crate::valve::Valve::new(&crate::params::PlantParams {
            A_max: nominal_valve,
            ..*p
        });
        let margin = 0.02 * (p.p_s - p.p_0);
        let (lo, hi) = (p.p_0 + margin, p.p_s - margin);
        let balance = ((p.p_b * p.A_b + p.p_0 * p.A_r + p.d_f) / p.A_a).clamp(lo, hi);
        let dp = p.F_f / p.A_a;
        let (a, b) = ((balance - dp).max(lo), (balance + dp).min(hi));
        let volume = p.V_l + p.V_a0 + 0.5 * p.A_a * p.L_c;
        let rt = p.R * p.T_s;
        0.5 * (valve.swing_time(a, b, volume, rt) + valve.swing_time(b, a, volume, rt))
    };
    let s0 = swing(&crate::params::PlantParams::default());
    let s = swing(params);
    if !s.is_finite() {
        return 0.2;
    }
    (g.friction_preview * s / s0).min(0.2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{Controller, ControllerKind};
    use crate::params::PlantParams;

    /// On the nominal model the feedback is the gains' exactly; on another model the
    /// controller's response is the nominal one's scaled by `k` in magnitude and `q` in
    /// frequency (`C(j q w) = k C_0(j w)`), so the loop gain `|L|` at the model's crossover
    /// is the nominal loop's at its own (checked on the loop itself by complex
    /// arithmetic), and the law runs the rescaled gains.
    #[test]
    fn the_feedback_follows_the_model() {
        let g = LinePreviewGains::default();
        let nominal = PlantParams::default();
        assert_eq!(model_feedback(&nominal, &g), (g.kp, g.kd, g.ki));
        let tau = |p: &PlantParams| p.L_l / (1.4 * p.R * p.T_s).sqrt() + g.model_lag;
        // C(j w) = kp + j w kd + ki/(j w) as (re, im), and |L(j w)| without the delay.
        let ctrl = |(kp, kd, ki): (f64, f64, f64), w: f64| (kp, w * kd - ki / w);
        let z = |q: &PlantParams, w: f64| (q.m * w * w).hypot(w * q.b);
        let gain = |p: &PlantParams, fb, w: f64| {
            let (cr, ci) = ctrl(fb, w);
            cr.hypot(ci) / z(p, w)
        };
        let w0 = g.model_scaling / tau(&nominal);
        let nominal_fb = (g.kp, g.kd, g.ki);
        let (c0, l0) = (ctrl(nominal_fb, w0), gain(&nominal, nominal_fb, w0));
        for p in [
            PlantParams::with_overrides([("b", 0.6), ("L_l", 14.0)]).unwrap(),
            PlantParams::with_overrides([("b", 14.0), ("L_l", 5.0)]).unwrap(),
        ] {
            let fb = model_feedback(&p, &g);
            let wc = g.model_scaling / tau(&p);
            let k = z(&p, wc) / z(&nominal, w0);
            let c = ctrl(fb, wc);
            assert!((c.0 / (k * c0.0) - 1.0).abs() < 1e-12, "{c:?} {c0:?}");
            assert!((c.1 / (k * c0.1) - 1.0).abs() < 1e-12, "{c:?} {c0:?}");
            assert!((gain(&p, fb, wc) / l0 - 1.0).abs() < 1e-12);
            let c = Controller::new(p, g, ControllerKind::LinePreview, 1e-3).unwrap();
            assert_eq!(c.line_preview_feedback(), Some(fb));
        }
        // Off: the gains as given on any model.
        let off = LinePreviewGains {
            model_scaling: 0.0,
            ..g
        };
        let low = PlantParams::with_overrides([("b", 0.6)]).unwrap();
        assert_eq!(model_feedback(&low, &off), (g.kp, g.kd, g.ki));
    }
}
