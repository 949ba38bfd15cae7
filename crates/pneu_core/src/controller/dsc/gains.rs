//! Gains of the adaptive dynamic surface controller and of the comparison law (docs/model.md
//! section 5, Table 1, E7).

use crate::error::{non_negative, positive, ParameterError};
use crate::params::named_fields;

named_fields! {
    /// Controller gains, filter constants (s), adaptation rates, a-priori estimates and
    /// their projection bounds, and the velocity estimator's bandwidth.
    ///
    /// The defaults were found by the project's tuner (`pneumri.tune`, a seeded evolution
    /// strategy over `simulate_many`) on the lumped plant: the nominal plant must meet the
    /// paper's experimental figures with the valve saturated on well under a quarter of the
    /// steps; nine corner plants (`tune.DEFAULT_CORNERS`: other `b`, `F_f`, `d_f`, `p_b`,
    /// low-damping ones included) may miss them by at most 10x. They use the
    /// desired-compensation extension (`friction_ref`, `friction_lead`); the paper's law
    /// tuned the same way misses the targets (preset `"tuned-paper-law"`). Table 1's
    /// a-priori estimates and bounds are kept. `DscGains::preset("paper-table1")` gives
    /// Table 1 as printed.
    pub struct DscGains {
        /// Position error gain `k_1`, 1/s (Eq. 12).
        k1 = 15.3;
        /// Filter constant `tau_1` of the virtual velocity, s (Eq. 13).
        tau1 = 0.000379;
        /// Velocity surface gain `k_2`, 1/s (Eq. 15).
        k2 = 1000.0;
        /// Robust term bound `h_1` (Eq. 15, 34), used as a constant.
        h1 = 8.34;
        /// Robust term smoothing `eta_1` (Eq. 15, 35).
        eta1 = 0.4;
        /// Filter constant `tau_2` of the virtual chamber pressure, s (Eq. 20).
        tau2 = 0.000902;
        /// Chamber pressure surface gain `k_3`, 1/s (Eq. 22).
        k3 = 269.0;
        /// Filter constant `tau_3` of the virtual line pressure, s (Eq. 23).
        tau3 = 0.00233;
        /// Line pressure surface gain `k_4`, 1/s (Eq. 25).
        k4 = 339.0;
        /// Adaptation rate of `b`, `gamma_1` (Eq. 16).
        gamma1 = 2.3;
        /// Adaptation rate of `F_f`, `gamma_2` (Eq. 17).
        gamma2 = 49.9;
        /// Adaptation rate of `d_f`, `gamma_3` (Eq. 18).
        gamma3 = 27.2;
        /// Initial estimate of `b`, N s/m.
        b_hat0 = 9.0;
        /// Lower projection bound of `b`, N s/m.
        b_min = 0.0;
        /// Upper projection bound of `b`, N s/m.
        b_max = 15.0;
        /// Initial estimate of `F_f`, N.
        F_f_hat0 = 6.0;
        /// Lower projection bound of `F_f`, N.
        F_f_min = 0.0;
        /// Upper projection bound of `F_f`, N.
        F_f_max = 20.0;
        /// Initial estimate of `d_f`, N.
        d_f_hat0 = 0.0;
        /// Lower projection bound of `d_f`, N.
        d_f_min = -10.0;
        /// Upper projection bound of `d_f`, N.
        d_f_max = 10.0;
        /// Bandwidth of the velocity estimator, rad/s (both poles of the alpha-beta filter
        /// at `exp(-omega_v T)`; very large values tend to the backward difference).
        omega_v = 1140.0;
        /// Argument of the friction regressor `S_f` in Eq. 15 and 17, as a blend
        /// `(1 - w) v^ + w x_2d`: 0 is the paper's `S_f(v^)`; 1 uses the virtual velocity
        /// `x_2d` (desired compensation, an extension not in the paper), which switches the
        /// Coulomb feedforward when the reference reverses instead of after the piston does.
        friction_ref = 0.96;
        /// Preview of the friction regressor's argument, s: with `friction_ref > 0` the
        /// virtual velocity is extrapolated by `friction_lead ddx_d` (extension), so the
        /// Coulomb feedforward switches before the reference reverses, giving the valve time
        /// to swing the line pressure. 0 (the default) is no preview.
        friction_lead = 0.0954;
        /// Observer output injection from the measured valve pressure, 1/s (extension,
        /// docs/model.md section 4: not in the paper; 0, the default, is the paper's Eq. 7).
        obs_injection = 0.0;
        /// Reference preview of the velocity feedforward, s (extension, not in the paper):
        /// the virtual velocity of Eq. 12 uses `dx_d + ref_lead ddx_d`, the reference
        /// velocity `ref_lead` ahead, while the position error stays the present one. It
        /// offsets a transport delay between the valve and the piston (the distributed
        /// line's ~34 ms, which the lumped model does not have); 0 is the paper's law.
        ref_lead = 0.0;
        /// Centre frequency of a notch filter on the position feedback, Hz (extension, not
        /// in the paper; 0, the default, is off): the position used for the tracking error
        /// and the velocity estimate (not the observer's volume) passes a second-order
        /// notch, so that the loop does not feed back, and so does not pump, a lightly
        /// damped resonance the controller's model lacks (the piston on the distributed
        /// line's gas column, 5-10 Hz on a 10 m line).
        notch_freq = 0.0;
        /// Quality factor of the notch (`notch_freq / bandwidth`); lower is wider.
        notch_q = 0.7;
        /// Time an unchanged position reading may last while the reference moves before
        /// the sensor is taken as frozen (fault `X_STALE`: neutral valve until the reading
        /// changes), and an unchanged pressure reading against the valve's command before
        /// it is taken as stuck (`P_STUCK`), s; 0 disables both checks.
        stale_time = 0.02;
    }
}

/// Names accepted by `DscGains::preset`.
pub const PRESETS: &[&str] = &["default", "two-plant", "paper-table1", "tuned-paper-law"];

impl DscGains {
    /// A named set of gains: `"default"` (the project's tuned defaults),
    /// `"paper-table1"` (Table 1 of the paper as printed, filter constants read as seconds;
    /// erratum E7: in simulation that loop fails to track), or `"tuned-paper-law"` (the
    /// paper's law, friction regressor on the estimated velocity and no preview, tuned by
    /// the same tool on five corner plants with a 3x allowance; it misses the targets), or
    /// `"two-plant"` (tuned by the same tool on the lumped AND the high-fidelity plant at
    /// once, with the `ref_lead` and `obs_injection` extensions: about 1.6x its targets on
    /// both plants (the paper's figures on the lumped plant, twice them on the
    /// high-fidelity one), for rigs with a long line; it gives up the paper's figures on
    /// the lumped plant, which is why it is not the default).
    pub fn preset(name: &str) -> Result<Self, ParameterError> {
        match name {
            "default" => Ok(Self::default()),
            "paper-table1" => Ok(Self {
                k1: 40.0,
                tau1: 0.5,
                k2: 50.0,
                h1: 40.0,
                eta1: 0.4,
                tau2: 0.75,
                k3: 50.0,
                tau3: 1.2,
                k4: 90.0,
                gamma1: 100.0,
                gamma2: 10.0,
                gamma3: 10.0,
                omega_v: 2000.0,
                friction_ref: 0.0,
                friction_lead: 0.0,
                obs_injection: 0.0,
                ref_lead: 0.0,
                notch_freq: 0.0,
                ..Self::default()
            }),
            "two-plant" => Ok(Self {
                k1: 17.99,
                tau1: 0.01228,
                k2: 59.4,
                h1: 15.99,
                eta1: 0.4,
                tau2: 0.0003259,
                k3: 388.0,
                tau3: 0.003733,
                k4: 239.4,
                gamma1: 1599.0,
                gamma2: 42.99,
                gamma3: 22.05,
                omega_v: 4971.0,
                friction_ref: 0.3001,
                friction_lead: 0.1141,
                obs_injection: 358.4,
                ref_lead: 0.052,
                notch_freq: 0.0,
                ..Self::default()
            }),
            "tuned-paper-law" => Ok(Self {
                k1: 18.1,
                tau1: 0.000383,
                k2: 219.0,
                h1: 21.7,
                eta1: 0.4,
                tau2: 0.00249,
                k3: 267.0,
                tau3: 0.00328,
                k4: 67.9,
                gamma1: 2600.0,
                gamma2: 15.6,
                gamma3: 33.3,
                omega_v: 385.0,
                friction_ref: 0.0,
                friction_lead: 0.0,
                obs_injection: 0.0,
                ref_lead: 0.0,
                notch_freq: 0.0,
                ..Self::default()
            }),
            _ => Err(ParameterError::other(
                "preset",
                name,
                format!("one of {}", PRESETS.join(", ")),
            )),
        }
    }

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

    /// Checks every field against its domain; the first violation is returned.
    pub fn validate(&self) -> Result<(), ParameterError> {
        for (name, value) in [
            ("k1", self.k1),
            ("tau1", self.tau1),
            ("k2", self.k2),
            ("eta1", self.eta1),
            ("tau2", self.tau2),
            ("k3", self.k3),
            ("tau3", self.tau3),
            ("k4", self.k4),
            ("omega_v", self.omega_v),
        ] {
            positive(name, value)?;
        }
        for (name, value, lo, hi, allowed) in [
            (
                "friction_lead",
                self.friction_lead,
                0.0,
                0.5,
                "a preview time in [0, 0.5] s",
            ),
            (
                "ref_lead",
                self.ref_lead,
                0.0,
                0.2,
                "a preview time in [0, 0.2] s",
            ),
        ] {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                return Err(ParameterError::new(name, value, allowed));
            }
        }
        if !(0.0..=1.0).contains(&self.friction_ref) {
            return Err(ParameterError::new(
                "friction_ref",
                self.friction_ref,
                "a blend weight in [0, 1]",
            ));
        }
        for (name, value) in [
            ("h1", self.h1),
            ("gamma1", self.gamma1),
            ("gamma2", self.gamma2),
            ("gamma3", self.gamma3),
            ("obs_injection", self.obs_injection),
            ("stale_time", self.stale_time),
        ] {
            non_negative(name, value)?;
        }
        crate::controller::check_notch(self.notch_freq, self.notch_q)?;
        crate::controller::check_estimate_bounds([
            ("b_min", self.b_min, "b_max", self.b_max),
            ("F_f_min", self.F_f_min, "F_f_max", self.F_f_max),
            ("d_f_min", self.d_f_min, "d_f_max", self.d_f_max),
        ])?;
        // The a-priori estimates inside their bounds.
        for (hat, lo, hi, v, vmin, vmax) in [
            (
                "b_hat0",
                "b_min",
                "b_max",
                self.b_hat0,
                self.b_min,
                self.b_max,
            ),
            (
                "F_f_hat0",
                "F_f_min",
                "F_f_max",
                self.F_f_hat0,
                self.F_f_min,
                self.F_f_max,
            ),
            (
                "d_f_hat0",
                "d_f_min",
                "d_f_max",
                self.d_f_hat0,
                self.d_f_min,
                self.d_f_max,
            ),
        ] {
            if !v.is_finite() {
                return Err(ParameterError::new(hat, v, "a finite value"));
            }
            if !(vmin <= v && v <= vmax) {
                return Err(ParameterError::new(
                    hat,
                    v,
                    format!("{lo} <= {hat} <= {hi}, here [{vmin}, {vmax}]"),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_and_validation() {
        DscGains::default().validate().unwrap();
        let t = DscGains::preset("paper-table1").unwrap();
        assert_eq!(
            (t.k1, t.tau1, t.k2, t.h1, t.eta1),
            (40.0, 0.5, 50.0, 40.0, 0.4)
        );
        assert_eq!((t.tau2, t.k3, t.tau3, t.k4), (0.75, 50.0, 1.2, 90.0));
        assert_eq!((t.gamma1, t.gamma2, t.gamma3), (100.0, 10.0, 10.0));
        assert_eq!((t.b_hat0, t.b_min, t.b_max), (9.0, 0.0, 15.0));
        assert_eq!((t.F_f_hat0, t.F_f_min, t.F_f_max), (6.0, 0.0, 20.0));
        assert_eq!((t.d_f_hat0, t.d_f_min, t.d_f_max), (0.0, -10.0, 10.0));
        assert!(DscGains::preset("fast")
            .unwrap_err()
            .allowed
            .contains("paper-table1"));
        let e = DscGains::with_overrides(DscGains::default(), [("b_hat0", 20.0)]).unwrap_err();
        assert_eq!(e.field, "b_hat0");
        let e = DscGains::with_overrides(DscGains::default(), [("tau2", 0.0)]).unwrap_err();
        assert_eq!(e.field, "tau2");
        let e = DscGains::with_overrides(DscGains::default(), [("d_f_min", 11.0)]).unwrap_err();
        assert_eq!(e.field, "d_f_min");
    }
}
