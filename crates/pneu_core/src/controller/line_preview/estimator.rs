//! The line-preview law's estimator (part 3 of the module doc of `line_preview`): the
//! chamber pressure reconstructed in the line's delayed frame, and a recursive least
//! squares fit of Eq. 1 for `b`, `F_f` and the load, excitation-aware.

use super::law::LinePreviewLaw;
use super::state::{LinePreviewState, LINE_HISTORY};
use crate::params::coulomb_shape;

/// The solution of `A x = b` for a symmetric positive definite 3x3 `A` (upper triangle
/// `(00, 01, 02, 11, 12, 22)`) by an `L D L^T` factorization (no square roots); `None`
/// when `A` is not positive definite or the result is not finite.
#[inline(always)]
fn solve3(a: &[f64; 6], b: &[f64; 3]) -> Option<[f64; 3]> {
    let d0 = a[0];
    let i0 = 1.0 / d0;
    let (l10, l20) = (a[1] * i0, a[2] * i0);
    let d1 = a[3] - l10 * a[1];
    let i1 = 1.0 / d1;
    let l21 = (a[4] - l20 * a[1]) * i1;
    let d2 = a[5] - l20 * a[2] - l21 * l21 * d1;
    if !(d0 > 0.0 && d1 > 0.0 && d2 > 0.0) {
        return None;
    }
    // L z = b, D y = z, L^T x = y.
    let z1 = b[1] - l10 * b[0];
    let z2 = b[2] - l20 * b[0] - l21 * z1;
    let x2 = z2 / d2;
    let x1 = z1 * i1 - l21 * x2;
    let x0 = b[0] * i0 - l10 * x1 - l20 * x2;
    let x = [x0, x1, x2];
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod solve_tests {
    use super::solve3;

    /// The factorization solves a symmetric positive definite system (checked by the
    /// residual `A x - b`), and refuses an indefinite one.
    #[test]
    fn solve3_solves_and_refuses() {
        let a = [4.0, 1.0, 0.5, 3.0, -0.2, 2.0];
        let b = [1.0, -2.0, 0.5];
        let x = solve3(&a, &b).unwrap();
        let ax = [
            a[0] * x[0] + a[1] * x[1] + a[2] * x[2],
            a[1] * x[0] + a[3] * x[1] + a[4] * x[2],
            a[2] * x[0] + a[4] * x[1] + a[5] * x[2],
        ];
        for (l, r) in ax.iter().zip(b) {
            assert!((l - r).abs() < 1e-14, "{ax:?}");
        }
        assert!(solve3(&[1.0, 2.0, 0.0, 1.0, 0.0, 1.0], &b).is_none());
    }
}

impl LinePreviewLaw {
    /// The estimator's step (part 3): reconstructs the chamber pressure `est_delay` ago
    /// from the measured `p_v` and the valve flow of the command held over the last
    /// period, and updates the estimates of `b`, `F_f` and the load when `learn` (the
    /// frame's plausibility gate: the filters run either way).
    #[inline(always)]
    pub(super) fn estimate(
        &self,
        st: &mut LinePreviewState,
        p_v: f64,
        v_now: f64,
        a_u: f64,
        learn: bool,
    ) {
        let p = &self.params;
        let g = &self.gains;
        let q_v = self.valve.flow(a_u, p_v);
        // The velocity `delay` samples ago, then today's into the ring.
        let oldest = (st.head + LINE_HISTORY - self.delay) % LINE_HISTORY;
        let v_old = st.history.get(oldest).copied().unwrap_or(v_now);
        if let Some(slot) = st.history.get_mut(st.head) {
            *slot = v_now;
        }
        st.head = (st.head + 1) % LINE_HISTORY;
        let q_a_old = p_v * p.A_a / self.rt * v_old;
        // The returning wave of a lossless line, less `est_line_drop` times the line's
        // laminar drop `Q_a / a(p_v)` at the chamber's flow (the drop the feedforward's
        // `1/a` term assumes): `Q_a / (k_a p_v) = A_a v / (R T_s k_a)`, a fixed multiple
        // of the speed (0 leaves the lossless reconstruction bit for bit).
        let p_a_old = p_v - self.z_c * (q_v - q_a_old) - self.drop_per_speed * v_old;
        st.p_a_rec = p_a_old;
        let sig = [p.A_a * p_a_old - self.load, v_old, coulomb_shape(v_old)];
        let k = self.lp_factor;
        for ((a, b), s) in st.lp1.iter_mut().zip(st.lp2.iter_mut()).zip(sig) {
            *a += k * (s - *a);
            *b += k * (*a - *b);
        }
        let [force, v_f, s_f] = st.lp2;
        // Inertia of the filtered velocity: its derivative is w (stage 1 - stage 2).
        let accel = (st.lp1[1] - v_f) * g.est_bandwidth;
        if !learn || v_f.abs() < g.est_v_min {
            return;
        }
        let y = force - p.m * accel;
        let phi = [v_f, s_f, 1.0];
        // The rate gate (`est_rate_gate`): while the filtered force changes fast (a valve
        // swing, a reversal) the reconstruction's timing errors dominate its data; the
        // step learns with the weight `1 / (1 + (est_rate_gate dF/dt)^2)`.
        let gate = if g.est_rate_gate > 0.0 {
            let z = g.est_rate_gate * (st.lp1[0] - force) * g.est_bandwidth;
            1.0 / (1.0 + z * z)
        } else {
            1.0
        };
        // The dead zone (`est_dead_zone`): an error the reconstruction makes by itself
        // teaches nothing; a larger one teaches with the share beyond it.
        let weight = gate
            * if g.est_dead_zone > 0.0 {
                let miss =
                    (y - phi[0] * st.b_hat - phi[1] * st.F_f_hat - phi[2] * st.d_f_hat).abs();
                if miss.is_nan() || miss <= g.est_dead_zone {
                    return;
                }
                1.0 - g.est_dead_zone / miss
            } else {
                1.0
            };
        // Least squares with exponential forgetting in information form, the prior's
        // information topped up by the share it loses to the forgetting (stabilized
        // forgetting, `est_prior`): a direction the motion does not excite (b against F_f
        // on a monotonic stroke) keeps the prior instead of drifting, and the
        // information never decays below the prior's (no covariance wind-up).
        let (lam, w) = (self.forget, self.prior_share);
        let (r0, i, iv) = (&self.prior_info, &mut st.info, &mut st.info_vec);
        let outer = [
            phi[0] * phi[0],
            phi[0] * phi[1],
            phi[0] * phi[2],
            phi[1] * phi[1],
            phi[1] * phi[2],
            phi[2] * phi[2],
        ];
        for ((a, o), r) in i.iter_mut().zip(outer).zip(r0) {
            *a = lam * *a + weight * o + w * r;
        }
        let pull = super::law::sym_mul(r0, &st.prior);
        for ((b, ph), q) in iv.iter_mut().zip(phi).zip(pull) {
            *b = lam * *b + weight * ph * y + w * q;
        }
        let Some(theta) = solve3(i, iv) else {
            return;
        };
        st.b_hat = theta[0].clamp(g.b_min, g.b_max);
        st.F_f_hat = theta[1].clamp(g.F_f_min, g.F_f_max);
        st.d_f_hat = theta[2].clamp(g.d_f_min, g.d_f_max);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::line_preview::LinePreviewGains;
    use crate::params::PlantParams;

    /// At steady flow (the valve feeding exactly what the moving piston takes) the
    /// reconstruction with `est_line_drop = 1` is the chamber pressure of the model's
    /// laminar line, `p_a = p_v - Q / a(p_v)` with `a(p_v) = k_a p_v` of Eq. 3 (the closed
    /// form, computed here from the parameters); with 0 it is `p_v`, off by that drop.
    #[test]
    fn the_line_drop_makes_the_reconstruction_exact_at_steady_flow() {
        let params = PlantParams::default();
        let dt = 1e-3;
        let rt = params.R * params.T_s;
        let k_a = params.A_l * params.D_l * params.D_l / (32.0 * rt * params.L_l * params.mu);
        let p_v = 3.2e5;
        let a_u = 0.3 * params.A_max;
        for w in [0.0, 1.0] {
            let gains = LinePreviewGains {
                est_line_drop: w,
                ..LinePreviewGains::default()
            };
            let law = LinePreviewLaw::new(&params, &gains, dt);
            let q = law.valve.flow(a_u, p_v);
            let v = q * rt / (p_v * params.A_a);
            let mut st = LinePreviewState::new(&gains);
            law.start(&mut st, p_v, v);
            for _ in 0..200 {
                law.estimate(&mut st, p_v, v, a_u, false);
            }
            let p_a = p_v - q / (k_a * p_v);
            let drop = p_v - p_a;
            assert!(drop > 1e3, "a drop of {drop} Pa tests nothing");
            let err = st.p_a_rec - p_a;
            if w == 1.0 {
                assert!(err.abs() < 1e-9 * p_a, "{err} Pa");
            } else {
                assert!((err - drop).abs() < 1e-9 * p_a, "{err} Pa against {drop}");
            }
        }
    }

    /// Fed the pressure a valve-end sensor would read on a lossless matched line, with the
    /// valve closed, for a piston moving by Eq. 1 with known friction and load, the
    /// estimator recovers all three from estimates far off, in the line's delayed frame.
    /// The data are made here from Eq. 1 (not by the law), so the test checks the
    /// regression, its filtering and its timing against the force balance itself.
    #[test]
    fn estimator_recovers_friction_and_load_from_the_force_balance() {
        let params = PlantParams::default();
        let gains = LinePreviewGains::default();
        let dt = 1e-3;
        let (b, f_f, d) = (4.0, 3.5, -1.5);
        let law = LinePreviewLaw::new(&params, &gains, dt);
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
        let mut st = LinePreviewState::new(&gains);
        law.start(&mut st, p_a(0), vel(0));
        // A prior far off the truth.
        st.prior = [12.0, 0.5, 3.0];
        st.info_vec = super::super::law::sym_mul(&st.info, &st.prior);
        (st.b_hat, st.F_f_hat, st.d_f_hat) = (12.0, 0.5, 3.0);
        for k in 1..20_000i64 {
            // With the valve closed (`a_u = 0`) the reconstruction is
            // p_v + Z_c Q_a(t - tau): choose p_v so it equals p_a(t - tau).
            let lag = k - delay as i64;
            let q = params.A_a * vel(lag) / rt;
            let p_v = p_a(lag) / (1.0 + law.z_c * q);
            law.estimate(&mut st, p_v, vel(k), 0.0, true);
        }
        assert!((st.b_hat - b).abs() < 0.05 * b, "b^ = {}", st.b_hat);
        assert!((st.F_f_hat - f_f).abs() < 0.05 * f_f, "F^ = {}", st.F_f_hat);
        assert!((st.d_f_hat - d).abs() < 0.1, "d^ = {}", st.d_f_hat);
        // Once the piston has come to rest (the filtered velocity has decayed) it learns
        // nothing, even from a pressure the force balance cannot explain: no drift
        // without excitation.
        for _ in 0..2000 {
            law.estimate(&mut st, (load + d) / params.A_a, 0.0, 0.0, true);
        }
        let held = (st.b_hat, st.F_f_hat, st.d_f_hat);
        for _ in 0..5000 {
            law.estimate(&mut st, p_a(0) + 3e4, 0.0, 0.0, true);
        }
        assert_eq!(held, (st.b_hat, st.F_f_hat, st.d_f_hat));
    }
}
