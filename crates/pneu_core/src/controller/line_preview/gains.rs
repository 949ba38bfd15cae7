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
        /// Feedback designed from the model (extension; 0, the default, is off: `kp`, `kd`,
        /// `ki` as given): the loop's crossover `w_c` times the delay `tau` of the model's
        /// line and valve, `w_c = design_bandwidth / tau`, `tau = L_l / c + design_lag`
        /// (`c = sqrt(1.4 R T_s)`). Then `kp`, `kd`, `ki` are derived from the model's mass
        /// and damping (docs/controllers.md, "Feedback designed from the model") and may
        /// not be set.
        design_bandwidth = 0.0;
        /// The designed loop's PD corner below the crossover, `w_c / (kp/kd)` (its phase
        /// lead at the crossover is `atan(design_lead)`).
        design_lead = 2.0;
        /// The designed integral's corner below the crossover, `w_c / (ki/kp)`.
        design_integral = 10.0;
        /// The lag the design adds to the line's transit time, s: the valve's spool, the
        /// sampling and the `p_v` filter.
        design_lag = 0.01;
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
        /// Initial standard deviation of the `b` estimate, N s/m (the prior's spread: its
        /// information is `1/b_spread^2`).
        b_spread = 10.0;
        /// Initial standard deviation of the `F_f` estimate, N.
        F_f_spread = 5.0;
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
        /// the sensor is taken as frozen, s (0: off; as `DscGains::stale_time`).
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
            ("pv_filter", self.pv_filter),
        ] {
            non_negative(name, value)?;
        }
        for (name, value, lo, hi) in [
            ("design_bandwidth", self.design_bandwidth, 0.0, 3.0),
            ("design_lead", self.design_lead, 0.1, 20.0),
            ("design_integral", self.design_integral, 1.0, 1e3),
            ("design_lag", self.design_lag, 0.0, 0.1),
        ] {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                return Err(ParameterError::new(
                    name,
                    value,
                    format!("a value in [{lo}, {hi}]"),
                ));
            }
        }
        if self.design_bandwidth > 0.0 {
            let d = Self::default();
            for (name, value, default) in [
                ("kp", self.kp, d.kp),
                ("kd", self.kd, d.kd),
                ("ki", self.ki, d.ki),
            ] {
                if value.to_bits() != default.to_bits() {
                    return Err(ParameterError::new(
                        name,
                        value,
                        format!(
                            "its default {default} with design_bandwidth > 0 (the feedback is \
                             then designed from the model)"
                        ),
                    ));
                }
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

/// The feedback of the line-preview law designed from the model (extension,
/// `design_bandwidth > 0`): the position loop `L(s) = (kp + kd s + ki/s) e^{-s tau} / (m s^2 +
/// b s)` crosses over at `w_c = design_bandwidth / tau`, `tau = L_l / c + design_lag`, with
/// the PD corner `kp/kd = w_c / design_lead` (phase lead `atan(design_lead)` there), the
/// integral corner `ki/kp = w_c / design_integral`, and `|kp + j w_c kd| = |m (j w_c)^2 + j
/// w_c b|` (unit gain at the crossover). Returns `(kp, kd, ki)` in N/m, N s/m, N/(m s).
pub fn designed_feedback(
    params: &crate::params::PlantParams,
    g: &LinePreviewGains,
) -> (f64, f64, f64) {
    let c = (1.4 * params.R * params.T_s).sqrt();
    let tau = params.L_l / c + g.design_lag;
    let wc = g.design_bandwidth / tau;
    let plant = wc * (params.m * wc).hypot(params.b);
    let kd = plant / (wc * (1.0 + 1.0 / (g.design_lead * g.design_lead)).sqrt());
    let kp = kd * wc / g.design_lead;
    let ki = kp * wc / g.design_integral;
    (kp, kd, ki)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{Controller, ControllerKind};
    use crate::params::PlantParams;

    /// The designed loop has unit gain at its crossover `w_c = design_bandwidth / tau` and
    /// the stated corners, checked on the loop itself (a complex evaluation of `L(j w_c)`
    /// without the delay), for a nominal and a low-damping, long-line model; the law runs
    /// the designed gains.
    #[test]
    fn the_designed_feedback_crosses_over_where_it_says() {
        let g = LinePreviewGains {
            design_bandwidth: 1.2,
            ..LinePreviewGains::default()
        };
        for p in [
            PlantParams::default(),
            PlantParams::with_overrides([("b", 0.6), ("L_l", 14.0)]).unwrap(),
        ] {
            let (kp, kd, ki) = designed_feedback(&p, &g);
            let tau = p.L_l / (1.4 * p.R * p.T_s).sqrt() + g.design_lag;
            let wc = 1.2 / tau;
            // |kp + j wc kd| / |-m wc^2 + j wc b| = 1.
            let num = kp.hypot(wc * kd);
            let den = (p.m * wc * wc).hypot(wc * p.b);
            assert!((num / den - 1.0).abs() < 1e-12, "{num} {den}");
            assert!((wc / (kp / kd) - g.design_lead).abs() < 1e-12);
            assert!((wc / (ki / kp) - g.design_integral).abs() < 1e-9);
            let c = Controller::new(p, g, ControllerKind::LinePreview, 1e-3).unwrap();
            assert_eq!(c.line_preview_feedback(), Some((kp, kd, ki)));
        }
        // Less damping in the model: the same crossover takes less gain (a lighter-damped
        // piston has a lower mechanical impedance there).
        let low = PlantParams::with_overrides([("b", 0.6)]).unwrap();
        assert!(designed_feedback(&low, &g).1 < designed_feedback(&PlantParams::default(), &g).1);
        // Off (the default): the gains as given.
        let c = Controller::new(
            PlantParams::default(),
            LinePreviewGains::default(),
            ControllerKind::LinePreview,
            1e-3,
        )
        .unwrap();
        let d = LinePreviewGains::default();
        assert_eq!(c.line_preview_feedback(), Some((d.kp, d.kd, d.ki)));
        // A feedback gain given beside the design is refused, naming it.
        let e = LinePreviewGains { kp: 100.0, ..g }.validate().unwrap_err();
        assert_eq!(e.field, "kp");
    }
}
