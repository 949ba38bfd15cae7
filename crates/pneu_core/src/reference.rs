//! Reference trajectories of docs/scenarios.md, each with analytic derivatives, and sampled
//! user references.

use crate::error::ParameterError;
use std::f64::consts::PI;
use std::sync::Arc;

/// A reference sample: position, velocity, acceleration (m, m/s, m/s^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefSample {
    /// `x_d`.
    pub x: f64,
    /// `dx_d/dt`.
    pub dx: f64,
    /// `d^2 x_d/dt^2`.
    pub ddx: f64,
}

/// A reference trajectory.
#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    /// `-amplitude cos(2 pi freq t)`.
    Sine {
        /// m.
        amplitude: f64,
        /// Hz.
        freq: f64,
    },
    /// Period `period`: quintic rise from -A to +A over the first quarter, hold, quintic
    /// fall over the third quarter, hold.
    SmoothSquare {
        /// A, m.
        amplitude: f64,
        /// s.
        period: f64,
    },
    /// `-0.040 cos(2 pi t/4) - 0.015 cos(2 pi 3t/4)` m.
    Periodic4s,
    /// Samples at the control period, starting at t = 0 (shared, cheap to clone).
    Sampled {
        /// Positions, m.
        x: Arc<[f64]>,
        /// Velocities, m/s.
        dx: Arc<[f64]>,
        /// Accelerations, m/s^2.
        ddx: Arc<[f64]>,
    },
}

/// Named references of docs/scenarios.md (the `disturbance` scenario is `sine` plus a sensor
/// step; see `Scenario`).
pub const REFERENCE_NAMES: &[&str] = &["sine", "smooth-square", "periodic-4s", "disturbance"];

/// Quintic `q(u) = 10u^3 - 15u^4 + 6u^5` and its first two derivatives.
fn quintic(u: f64) -> (f64, f64, f64) {
    let u2 = u * u;
    (
        u2 * u * (10.0 - 15.0 * u + 6.0 * u2),
        30.0 * u2 * (1.0 - 2.0 * u + u2),
        60.0 * u * (1.0 - 3.0 * u + 2.0 * u2),
    )
}

impl Reference {
    /// The paper's 0.5 Hz, 62.5 mm sine.
    pub fn sine() -> Self {
        Reference::Sine {
            amplitude: 0.0625,
            freq: 0.5,
        }
    }

    /// The paper's smooth square, 50 mm, period 4 s.
    pub fn smooth_square() -> Self {
        Reference::SmoothSquare {
            amplitude: 0.050,
            period: 4.0,
        }
    }

    /// Builds a sampled reference; all arrays must have the same non-zero length and be
    /// finite.
    pub fn sampled(x: Vec<f64>, dx: Vec<f64>, ddx: Vec<f64>) -> Result<Self, ParameterError> {
        if x.is_empty() {
            return Err(ParameterError::other(
                "x_d",
                "an empty array",
                "at least one sample",
            ));
        }
        for (name, arr) in [("dx_d", &dx), ("ddx_d", &ddx)] {
            if arr.len() != x.len() {
                return Err(ParameterError::other(
                    name,
                    format!("length {}", arr.len()),
                    format!("the length of x_d, {}", x.len()),
                ));
            }
        }
        for (name, arr) in [("x_d", &x), ("dx_d", &dx), ("ddx_d", &ddx)] {
            if let Some(i) = arr.iter().position(|v| !v.is_finite()) {
                return Err(ParameterError::other(
                    format!("{name}[{i}]"),
                    format!("{}", arr.get(i).copied().unwrap_or(f64::NAN)),
                    "finite values",
                ));
            }
        }
        Ok(Reference::Sampled {
            x: x.into(),
            dx: dx.into(),
            ddx: ddx.into(),
        })
    }

    /// Number of samples of a sampled reference (`None` for analytic ones).
    pub fn len(&self) -> Option<usize> {
        match self {
            Reference::Sampled { x, .. } => Some(x.len()),
            _ => None,
        }
    }

    /// Whether a sampled reference has no samples (never true once built).
    pub fn is_empty(&self) -> bool {
        self.len() == Some(0)
    }

    /// The reference at step `k` (time `k dt`).
    #[inline]
    pub fn at(&self, k: usize, dt: f64) -> RefSample {
        let t = k as f64 * dt;
        match self {
            Reference::Sine { amplitude, freq } => {
                let w = 2.0 * PI * freq;
                let (s, c) = (w * t).sin_cos();
                RefSample {
                    x: -amplitude * c,
                    dx: amplitude * w * s,
                    ddx: amplitude * w * w * c,
                }
            }
            Reference::SmoothSquare { amplitude, period } => {
                let a = *amplitude;
                let q = period / 4.0;
                let tau = t.rem_euclid(*period);
                if tau < q {
                    let (y, dy, ddy) = quintic(tau / q);
                    RefSample {
                        x: -a + 2.0 * a * y,
                        dx: 2.0 * a * dy / q,
                        ddx: 2.0 * a * ddy / (q * q),
                    }
                } else if tau < 2.0 * q {
                    RefSample {
                        x: a,
                        dx: 0.0,
                        ddx: 0.0,
                    }
                } else if tau < 3.0 * q {
                    let (y, dy, ddy) = quintic((tau - 2.0 * q) / q);
                    RefSample {
                        x: a - 2.0 * a * y,
                        dx: -2.0 * a * dy / q,
                        ddx: -2.0 * a * ddy / (q * q),
                    }
                } else {
                    RefSample {
                        x: -a,
                        dx: 0.0,
                        ddx: 0.0,
                    }
                }
            }
            Reference::Periodic4s => {
                let w1 = 2.0 * PI / 4.0;
                let w3 = 3.0 * w1;
                let (s1, c1) = (w1 * t).sin_cos();
                let (s3, c3) = (w3 * t).sin_cos();
                RefSample {
                    x: -0.040 * c1 - 0.015 * c3,
                    dx: 0.040 * w1 * s1 + 0.015 * w3 * s3,
                    ddx: 0.040 * w1 * w1 * c1 + 0.015 * w3 * w3 * c3,
                }
            }
            Reference::Sampled { x, dx, ddx } => {
                // Past the end the last sample is held (callers check the length first).
                let last = x.len().saturating_sub(1);
                let i = k.min(last);
                RefSample {
                    x: x.get(i).copied().unwrap_or(0.0),
                    dx: dx.get(i).copied().unwrap_or(0.0),
                    ddx: ddx.get(i).copied().unwrap_or(0.0),
                }
            }
        }
    }

    /// Checks that the first `n` samples at period `dt` stay inside `[-half, half]`.
    pub fn check_inside(&self, n: usize, dt: f64, half: f64) -> Result<(), ParameterError> {
        // The analytic references are bounded by their amplitude: no need to sample them.
        let bound = match self {
            Reference::Sine { amplitude, .. } | Reference::SmoothSquare { amplitude, .. } => {
                Some(amplitude.abs())
            }
            Reference::Periodic4s => Some(0.055),
            Reference::Sampled { .. } => None,
        };
        if let Some(b) = bound {
            if b <= half {
                return Ok(());
            }
        }
        for k in 0..n {
            let r = self.at(k, dt);
            if r.x.is_nan() || r.x.abs() > half {
                return Err(ParameterError::other(
                    "reference",
                    format!("x_d = {} m at t = {} s", r.x, k as f64 * dt),
                    format!("positions inside the stroke [-{half}, {half}] m"),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Derivatives agree with central differences of the positions.
    #[test]
    fn analytic_derivatives() {
        let h = 1e-5;
        for r in [
            Reference::sine(),
            Reference::smooth_square(),
            Reference::Periodic4s,
        ] {
            for k in 1..4000 {
                let t = k as f64 * 2.5e-3 + 1e-4;
                let at = |t: f64| r.at(1, t);
                let (m, c, p) = (at(t - h), at(t), at(t + h));
                let dx = (p.x - m.x) / (2.0 * h);
                let ddx = (p.dx - m.dx) / (2.0 * h);
                assert!((dx - c.dx).abs() < 1e-6, "{r:?} t {t}");
                assert!(
                    (ddx - c.ddx).abs() < 1e-4,
                    "{r:?} t {t}: {ddx} vs {}",
                    c.ddx
                );
            }
        }
    }

    #[test]
    fn named_references_start_where_the_paper_says() {
        let s = Reference::sine().at(0, 1e-3);
        assert_eq!((s.x, s.dx), (-0.0625, 0.0));
        let q = Reference::smooth_square();
        assert_eq!(q.at(0, 1e-3).x, -0.05);
        assert!((q.at(1500, 1e-3).x - 0.05).abs() < 1e-15);
        assert!((q.at(3500, 1e-3).x + 0.05).abs() < 1e-15);
        assert!((q.at(500, 1e-3).x).abs() < 1e-15); // half way up
        let p = Reference::Periodic4s.at(0, 1e-3);
        assert!((p.x + 0.055).abs() < 1e-15 && p.dx == 0.0);
        assert!(Reference::sine().check_inside(10_000, 1e-3, 0.075).is_ok());
        assert!(Reference::Sine {
            amplitude: 0.08,
            freq: 0.5
        }
        .check_inside(10, 1e-3, 0.075)
        .is_err());
    }

    #[test]
    fn sampled_validation() {
        assert!(Reference::sampled(vec![], vec![], vec![]).is_err());
        let e = Reference::sampled(vec![0.0; 3], vec![0.0; 2], vec![0.0; 3]).unwrap_err();
        assert_eq!(e.field, "dx_d");
        let e = Reference::sampled(vec![0.0, f64::NAN], vec![0.0; 2], vec![0.0; 2]).unwrap_err();
        assert_eq!(e.field, "x_d[1]");
    }
}
