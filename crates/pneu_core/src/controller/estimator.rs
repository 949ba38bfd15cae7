//! Signal conditioning of the measured position: the velocity estimator (an alpha-beta
//! filter, the `v^` of docs/model.md section 7) and the optional notch on the position feedback
//! (extension `DscGains::notch_freq`, not in the paper). Each is an immutable model built
//! once for the control period and a plain state that its step updates in place.

use crate::error::ParameterError;

/// The velocity estimator's model: an alpha-beta filter on the sampled position with both
/// poles of its error dynamics at `rho = exp(-omega_v T)` (`alpha = 1 - rho^2`,
/// `beta = (1 - rho)^2`), so it settles like a critically damped second-order system of
/// bandwidth `omega_v`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityEstimator {
    /// Sampling period `T`, s.
    dt: f64,
    /// Position gain `alpha`.
    alpha: f64,
    /// Velocity gain over the period, `beta/T`, 1/s.
    beta_dt: f64,
}

/// The velocity estimator's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityState {
    /// Filtered position `x^`, m.
    pub x_hat: f64,
    /// Velocity estimate `v^`, m/s.
    pub v_hat: f64,
}

impl VelocityEstimator {
    /// Builds the estimator for the bandwidth `omega_v`, rad/s (`DscGains::omega_v`), and
    /// the sampling period `dt`, s; both must be finite and > 0.
    pub fn new(omega_v: f64, dt: f64) -> Result<Self, ParameterError> {
        if !(omega_v.is_finite() && omega_v > 0.0) {
            return Err(ParameterError::new(
                "omega_v",
                omega_v,
                "a finite value > 0",
            ));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ParameterError::new("dt", dt, "a finite period > 0 s"));
        }
        let rho = (-omega_v * dt).exp();
        Ok(Self {
            dt,
            alpha: 1.0 - rho * rho,
            beta_dt: (1.0 - rho) * (1.0 - rho) / dt,
        })
    }

    /// Starts (or restarts) the estimate at position `x`, m, with velocity `v`, m/s.
    #[inline(always)]
    pub fn start(&self, s: &mut VelocityState, x: f64, v: f64) {
        s.v_hat = v;
        s.x_hat = x;
    }

    /// One period: predicts with the held velocity and corrects both estimates by the
    /// residual of the new position sample `x`, m.
    #[inline(always)]
    pub fn step(&self, s: &mut VelocityState, x: f64) {
        let x_pred = s.x_hat + self.dt * s.v_hat;
        let r = x - x_pred;
        s.x_hat = x_pred + self.alpha * r;
        s.v_hat += self.beta_dt * r;
    }
}

/// A second-order notch at `freq` Hz with quality factor `q` for the period `dt`
/// (bilinear transform prewarped at `freq`): `H(z) = (b0 + b1 z^-1 + b0 z^-2) /
/// (1 + b1 z^-1 + a2 z^-2)`, unit gain at DC and at Nyquist, zero gain at `freq`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Notch {
    b0: f64,
    b1: f64,
    a2: f64,
}

/// The notch's state: its last two inputs and outputs, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NotchState {
    /// Input one sample back.
    pub x1: f64,
    /// Input two samples back.
    pub x2: f64,
    /// Output one sample back.
    pub y1: f64,
    /// Output two samples back.
    pub y2: f64,
}

impl NotchState {
    /// The state of a notch that has seen `x` forever (its output is `x`).
    pub fn at_rest(x: f64) -> Self {
        Self {
            x1: x,
            x2: x,
            y1: x,
            y2: x,
        }
    }
}

impl Notch {
    /// Builds the notch; `Ok(None)` when `freq` is 0 (no notch). `freq` must be finite and
    /// in `[0, 0.45/dt)` (the sampling cannot represent a notch nearer Nyquist), `q` finite
    /// and > 0, `dt` finite and > 0; errors name `notch_freq`, `notch_q` or `dt`.
    pub fn new(freq: f64, q: f64, dt: f64) -> Result<Option<Self>, ParameterError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ParameterError::new("dt", dt, "a finite period > 0 s"));
        }
        if !(freq.is_finite() && freq >= 0.0 && freq * dt < 0.45) {
            return Err(ParameterError::new(
                "notch_freq",
                freq,
                format!("a notch below 0.45/dt = {} Hz for dt = {dt} s", 0.45 / dt),
            ));
        }
        if !(q.is_finite() && q > 0.0) {
            return Err(ParameterError::new("notch_q", q, "a finite value > 0"));
        }
        if freq == 0.0 {
            return Ok(None);
        }
        let k = (std::f64::consts::PI * freq * dt).tan();
        let norm = 1.0 / (1.0 + k / q + k * k);
        Ok(Some(Self {
            b0: (1.0 + k * k) * norm,
            b1: 2.0 * (k * k - 1.0) * norm,
            a2: (1.0 - k / q + k * k) * norm,
        }))
    }

    /// Filters the sample `x`, m, and returns the output, m.
    #[inline(always)]
    pub fn step(&self, s: &mut NotchState, x: f64) -> f64 {
        let y = self.b0 * x + self.b1 * s.x1 + self.b0 * s.x2 - self.b1 * s.y1 - self.a2 * s.y2;
        *s = NotchState {
            x1: x,
            x2: s.x1,
            y1: y,
            y2: s.y1,
        };
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_1_SQRT_2, PI};

    /// A position moving at a constant speed is tracked exactly once the estimates are on
    /// it (the alpha-beta filter has no lag for a ramp), from any start after the
    /// transient: the residual's decay obeys the double pole at `rho`,
    /// `e_{k+2} - 2 rho e_{k+1} + rho^2 e_k = 0`.
    #[test]
    fn velocity_estimator_tracks_a_ramp_with_a_double_pole() {
        let (omega, dt, v0) = (1140.0, 1e-3, 0.05);
        let est = VelocityEstimator::new(omega, dt).unwrap();
        let rho = (-omega * dt).exp();
        let x = |k: usize| 0.01 + v0 * dt * k as f64;

        // On the ramp from the start: stays on it.
        let mut on = VelocityState {
            x_hat: x(0),
            v_hat: v0,
        };
        for k in 1..200 {
            est.step(&mut on, x(k));
            assert!((on.v_hat - v0).abs() < 1e-12 && (on.x_hat - x(k)).abs() < 1e-15);
        }

        // From rest: the velocity error follows the second-order recurrence, then vanishes.
        let mut s = VelocityState {
            x_hat: 0.0,
            v_hat: 0.0,
        };
        est.start(&mut s, x(0), 0.0);
        let mut errors = Vec::new();
        for k in 1..40 {
            est.step(&mut s, x(k));
            errors.push(s.v_hat - v0);
        }
        for w in errors.windows(3) {
            if let [e0, e1, e2] = w {
                let residual = e2 - 2.0 * rho * e1 + rho * rho * e0;
                assert!(residual.abs() < 1e-12 * v0, "{w:?}");
            }
        }
        assert!(errors.last().unwrap().abs() < 1e-9 * v0);
        assert!(
            errors.first().unwrap().abs() > 0.1 * v0,
            "a transient to decay"
        );
    }

    #[test]
    fn velocity_estimator_refuses_bad_gains() {
        for (omega, dt, field) in [
            (0.0, 1e-3, "omega_v"),
            (f64::NAN, 1e-3, "omega_v"),
            (100.0, 0.0, "dt"),
        ] {
            assert_eq!(VelocityEstimator::new(omega, dt).unwrap_err().field, field);
        }
    }

    /// The notch's frequency response from its coefficients: unit gain at DC and at
    /// Nyquist, zero at the centre, -3 dB at `f0 (sqrt(1 + 1/(4 q^2)) -+ 1/(2 q))`.
    #[test]
    fn notch_has_its_designed_response() {
        let (f0, q, dt) = (7.0, 0.7, 1e-3);
        let Notch { b0, b1, a2 } = Notch::new(f0, q, dt).unwrap().unwrap();
        let gain = |f: f64| {
            let w = 2.0 * PI * f * dt;
            // H(z) = (b0 + b1 z^-1 + b0 z^-2) / (1 + b1 z^-1 + a2 z^-2) on the unit circle.
            let (c1, s1, c2, s2) = (w.cos(), w.sin(), (2.0 * w).cos(), (2.0 * w).sin());
            let num = ((b0 + b1 * c1 + b0 * c2).powi(2) + (b1 * s1 + b0 * s2).powi(2)).sqrt();
            let den = ((1.0 + b1 * c1 + a2 * c2).powi(2) + (b1 * s1 + a2 * s2).powi(2)).sqrt();
            num / den
        };
        assert!((gain(0.0) - 1.0).abs() < 1e-12);
        assert!((gain(500.0) - 1.0).abs() < 1e-9);
        assert!(gain(f0) < 1e-9, "gain at f0 {}", gain(f0));
        let half = 1.0 / (2.0 * q);
        let root = (1.0 + half * half).sqrt();
        for edge in [f0 * (root - half), f0 * (root + half)] {
            // The analogue edges; the bilinear map moves them by under 1 % at these rates.
            assert!((gain(edge) - FRAC_1_SQRT_2).abs() < 0.01, "{edge}");
        }
    }

    /// In the time domain: a constant passes unchanged from rest, and a sine at the centre
    /// frequency is removed once the transient has decayed.
    #[test]
    fn notch_passes_dc_and_removes_its_frequency() {
        let (f0, dt) = (8.0, 1e-3);
        let notch = Notch::new(f0, 1.0, dt).unwrap().unwrap();
        let mut s = NotchState::at_rest(0.02);
        for _ in 0..100 {
            assert!((notch.step(&mut s, 0.02) - 0.02).abs() < 1e-12 * 0.02);
        }
        let mut s = NotchState::at_rest(0.0);
        let mut worst = 0.0f64;
        for k in 0..3000 {
            let x = 0.002 * (2.0 * PI * f0 * dt * k as f64).sin();
            let y = notch.step(&mut s, x);
            if k > 2000 {
                worst = worst.max(y.abs());
            }
        }
        assert!(worst < 1e-6 * 0.002, "{worst}");
    }

    /// No notch at 0 Hz; one the sampling cannot represent is refused, naming the field.
    #[test]
    fn notch_new_validates() {
        assert!(Notch::new(0.0, 0.7, 1e-3).unwrap().is_none());
        assert_eq!(
            Notch::new(100.0, 0.7, 0.005).unwrap_err().field,
            "notch_freq"
        );
        assert!(Notch::new(100.0, 0.7, 1e-3).unwrap().is_some());
        assert_eq!(Notch::new(5.0, 0.0, 1e-3).unwrap_err().field, "notch_q");
        assert_eq!(
            Notch::new(f64::NAN, 0.7, 1e-3).unwrap_err().field,
            "notch_freq"
        );
    }
}
