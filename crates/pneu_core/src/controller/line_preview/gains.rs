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
        /// Initial standard deviation of the `b` estimate, N s/m (start of the estimator's
        /// covariance; also bounds its growth).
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
            ("pv_filter", self.pv_filter),
        ] {
            non_negative(name, value)?;
        }
        crate::controller::check_notch(self.notch_freq, self.notch_q)?;
        check_estimate_bounds([
            ("b_min", self.b_min, "b_max", self.b_max),
            ("F_f_min", self.F_f_min, "F_f_max", self.F_f_max),
            ("d_f_min", self.d_f_min, "d_f_max", self.d_f_max),
        ])
    }
}
