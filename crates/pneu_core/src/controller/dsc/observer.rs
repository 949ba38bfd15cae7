//! Pressure observer (docs/model.md section 4, Eq. 7), discretised by an exponential
//! Rosenbrock-Euler step over each control period.
//!
//! Over one period the measured position, the velocity, the valve pressure and the command
//! are held, so Eq. 7 is a 2-state system whose only nonlinearity is the valve flow. The
//! step linearises the valve flow at the start of the period and integrates the resulting
//! linear system exactly, `y1 = y0 + T phi_1(T J) f(y0)` with `phi_1(z) = (e^z - 1)/z`.
//! The stiff chamber-line coupling (time constant down to ~60 us at `x = -L_c/2`) is part
//! of the exactly integrated linear system, so the update is stable at every position for
//! any period; it costs two exponentials and one square root.

use crate::error::ParameterError;
use crate::params::PlantParams;
use crate::valve::Valve;

/// Inputs held over one observer period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverInput {
    /// Chamber A volume over the period, m^3 (from the measured position).
    pub v_a: f64,
    /// Piston velocity over the period, m/s.
    pub v: f64,
    /// Measured valve-port pressure, Pa (enters the line conductance `a(p_v)` and, with
    /// injection, the line pressure's correction).
    pub p_v: f64,
    /// Commanded valve area, m^2.
    pub a_u: f64,
}

/// Observer estimates `(p^_a, p^_l)`, Pa: the observer's mutable state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverState {
    /// Estimated chamber A pressure.
    pub p_a: f64,
    /// Estimated mean line pressure.
    pub p_l: f64,
}

/// The pressure observer's immutable model (Eq. 7): the plant constants it uses and the
/// output injection gain. Built once by `Observer::new`; `Observer::step` advances an
/// `ObserverState` in place.
#[derive(Debug, Clone, PartialEq)]
pub struct Observer {
    valve: Valve,
    /// Piston area of chamber A, `A_a`, m^2.
    a_a: f64,
    /// Line volume `V_l`, m^3.
    v_l: f64,
    /// `R T_s`, J/kg.
    rt: f64,
    /// Line conductance per unit valve pressure, `a(p_v)/p_v` (Eq. 3).
    k_a: f64,
    /// Output injection gain `L`, 1/s.
    injection: f64,
}

/// `phi_1(z) = (e^z - 1)/z`, accurate for every `z`.
#[inline]
fn phi1(z: f64) -> f64 {
    if z.abs() < 1e-8 {
        1.0 + 0.5 * z
    } else {
        z.exp_m1() / z
    }
}

/// `phi_1'(z) = (e^z (z - 1) + 1)/z^2`.
#[inline]
fn phi1_slope(z: f64) -> f64 {
    if z.abs() < 1e-3 {
        0.5 + z / 3.0 + z * z / 8.0
    } else {
        (z.exp() * (z - 1.0) + 1.0) / (z * z)
    }
}

impl Observer {
    /// Builds the observer for the model `params` (validated) with the output injection
    /// gain `injection`, 1/s (extension, not in the paper; 0 is Eq. 7, `DscGains::
    /// obs_injection`): it adds `L (p_v - p^_l)` to the line pressure's derivative, using
    /// the measured `p_v` as a measurement of the line pressure.
    pub fn new(params: &PlantParams, injection: f64) -> Result<Self, ParameterError> {
        params.validate()?;
        if !(injection.is_finite() && injection >= 0.0) {
            return Err(ParameterError::new(
                "obs_injection",
                injection,
                "a finite value >= 0",
            ));
        }
        Ok(Self {
            valve: Valve::new(params),
            a_a: params.A_a,
            v_l: params.V_l,
            rt: params.R * params.T_s,
            k_a: params.line_conductance_coeff(),
            injection,
        })
    }

    /// The output injection gain `L`, 1/s.
    pub fn injection(&self) -> f64 {
        self.injection
    }

    /// Time derivative of the estimates (Eq. 7) and the Jacobian entries of the linearised
    /// system, `J = [[j11, j12], [j21, j22]]`.
    #[inline(always)]
    fn rhs_and_jacobian(&self, inp: &ObserverInput, s: &ObserverState) -> ([f64; 2], [f64; 4]) {
        let a = self.k_a * inp.p_v;
        let alpha = self.rt * a / inp.v_a;
        let beta = self.a_a * inp.v / inp.v_a;
        let gamma = self.rt * a / self.v_l;
        let delta = self.rt / self.v_l;
        let (mdot_v, g) = self.valve.flow_with_slope(inp.a_u, s.p_l);
        let f = [
            alpha * (s.p_l - s.p_a) - beta * s.p_a,
            delta * mdot_v - gamma * (s.p_l - s.p_a) + self.injection * (inp.p_v - s.p_l),
        ];
        let j = [
            -alpha - beta,
            alpha,
            gamma,
            delta * g - gamma - self.injection,
        ];
        (f, j)
    }

    /// Advances the estimates `s` over a period `dt`, s, with `inp` held (the exponential
    /// Rosenbrock-Euler step of the module doc). Never allocates or panics; a non-finite
    /// input gives non-finite estimates, which the caller checks.
    #[inline(always)]
    pub fn step(&self, s: &mut ObserverState, inp: &ObserverInput, dt: f64) {
        let (f, j) = self.rhs_and_jacobian(inp, s);
        // Eigenvalues of M = dt J are real: j12 j21 = alpha gamma >= 0.
        let (m11, m12, m21, m22) = (dt * j[0], dt * j[1], dt * j[2], dt * j[3]);
        let half_tr = 0.5 * (m11 + m22);
        let half_diff = 0.5 * (m11 - m22);
        let root = (half_diff * half_diff + m12 * m21).max(0.0).sqrt();
        let (l1, l2) = (half_tr + root, half_tr - root);
        // phi_1(M) = c0 I + c1 M (Lagrange interpolation on the two eigenvalues).
        let (c0, c1) = if root > 1e-7 * (1.0 + half_tr.abs()) {
            let c1 = (phi1(l1) - phi1(l2)) / (l1 - l2);
            (phi1(l2) - c1 * l2, c1)
        } else {
            let c1 = phi1_slope(half_tr);
            (phi1(half_tr) - c1 * half_tr, c1)
        };
        let d0 = c0 * f[0] + c1 * (m11 * f[0] + m12 * f[1]);
        let d1 = c0 * f[1] + c1 * (m21 * f[0] + m22 * f[1]);
        s.p_a += dt * d0;
        s.p_l += dt * d1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> (PlantParams, f64, f64) {
        let p = PlantParams::default();
        (p, p.R * p.T_s, p.line_conductance_coeff())
    }

    fn observer(p: &PlantParams, injection: f64) -> Observer {
        Observer::new(p, injection).unwrap()
    }

    /// With the valve closed and the piston still, Eq. 7 is linear and its exact solution
    /// is known: the mass `p_a V_a + p_l V_l` is kept and `p_l - p_a` decays at the rate
    /// `R T_s a (1/V_a + 1/V_l)`. The exponential step must reproduce it to round-off at
    /// every position, for any period, where explicit Euler with the same period diverges.
    #[test]
    fn exact_for_the_linear_closed_valve_case_at_every_position() {
        let (p, rt, k_a) = setup();
        let half = 0.5 * p.L_c;
        for i in 0..=30 {
            let x = -half + p.L_c * i as f64 / 30.0;
            let v_a = p.chamber_volume(x);
            for p_v in [1.0e5, 3.0e5, 6.0e5] {
                let inp = ObserverInput {
                    v_a,
                    v: 0.0,
                    p_v,
                    a_u: 0.0,
                };
                let mut s = ObserverState {
                    p_a: 2.0e5,
                    p_l: 4.5e5,
                };
                let mass0 = s.p_a * v_a + s.p_l * p.V_l;
                let d0 = s.p_l - s.p_a;
                let rate = rt * k_a * p_v * (1.0 / v_a + 1.0 / p.V_l);
                let obs = observer(&p, 0.0);
                for k in 1..=50 {
                    obs.step(&mut s, &inp, 1e-3);
                    let d = d0 * (-rate * 1e-3 * k as f64).exp();
                    let mass = s.p_a * v_a + s.p_l * p.V_l;
                    assert!((mass / mass0 - 1.0).abs() < 1e-12);
                    assert!(
                        ((s.p_l - s.p_a) - d).abs() < 1e-6 * d0.abs() + 1e-9,
                        "x {x} k {k}"
                    );
                }
                // Explicit Euler at the same period is unstable where T rate > 2.
                if rate * 1e-3 > 2.0 {
                    let mut e = ObserverState {
                        p_a: 2.0e5,
                        p_l: 4.5e5,
                    };
                    for _ in 0..50 {
                        let (f, _) = obs.rhs_and_jacobian(&inp, &e);
                        e.p_a += 1e-3 * f[0];
                        e.p_l += 1e-3 * f[1];
                    }
                    assert!(
                        (e.p_l - e.p_a).is_nan() || (e.p_l - e.p_a).abs() >= d0.abs(),
                        "Euler should diverge at x {x}"
                    );
                }
            }
        }
    }

    /// Two observers fed the same inputs (one of them standing for the true plant) draw
    /// together at every position, pressure and valve opening, moving or not.
    ///
    /// The measure is `W = (V_a e_a^2 + V_l e_l^2)/2`, whose derivative along Eq. 7 is
    /// `-R T_s a (e_l - e_a)^2 + R T_s e_l (mdot_v(p_l) - mdot_v(p^_l)) - A_a v e_a^2`:
    /// never positive for `v >= 0` (the valve flow falls with its port pressure) and growing
    /// at most at the rate `2 A_a |v| / V_a` while the piston compresses the chamber. (The
    /// paper's Eq. 8 squares `e V` instead; its derivative has the sign-indefinite cross
    /// term `R T_s a (e_l - e_a)(e_a V_a - e_l V_l)`, which is why the paper's proof has to
    /// argue its second part away. This test would fail on it.)
    ///
    /// With Table 1's `C_d = 1.099 - 0.1075 p_u/p_d` the charging flow RISES with the port
    /// pressure between about 1 and 3 bar (C_d grows faster than the flow function falls),
    /// so the valve term may add growth at the rate `2 (R T_s / V_l) max(d mdot_v/d p, 0)`;
    /// the test allows exactly that, and with a constant C_d (`C_d1 = 0`) none.
    #[test]
    fn error_measure_never_grows() {
        for c_d1 in [0.0, PlantParams::default().C_d1] {
            error_measure_never_grows_with(PlantParams {
                C_d1: c_d1,
                ..PlantParams::default()
            });
        }
    }

    fn error_measure_never_grows_with(p: PlantParams) {
        let rt = p.R * p.T_s;
        let obs = observer(&p, 0.0);
        let half = 0.5 * p.L_c;
        for i in 0..=15 {
            let x = -half + p.L_c * i as f64 / 15.0;
            let v_a = p.chamber_volume(x);
            for a_u in [-p.A_max, -0.3 * p.A_max, 0.0, 0.5 * p.A_max, p.A_max] {
                for v in [-0.05, 0.0, 0.05] {
                    let inp = ObserverInput {
                        v_a,
                        v,
                        p_v: 3e5,
                        a_u,
                    };
                    let mut truth = ObserverState {
                        p_a: 3.0e5,
                        p_l: 3.1e5,
                    };
                    let mut est = ObserverState {
                        p_a: 2.0e5,
                        p_l: 2.0e5,
                    };
                    let measure = |t: &ObserverState, e: &ObserverState| {
                        0.5 * (v_a * (t.p_a - e.p_a).powi(2) + p.V_l * (t.p_l - e.p_l).powi(2))
                    };
                    let valve_rise = (0..=600)
                        .map(|i| Valve::new(&p).flow_with_slope(a_u, 1e5 + 1e3 * i as f64).1)
                        .fold(0.0f64, f64::max);
                    let rate = 2.0 * p.A_a * (-v).max(0.0) / v_a + 2.0 * rt / p.V_l * valve_rise;
                    let growth = (rate * 1e-3).exp();
                    let mut last = measure(&truth, &est);
                    for _ in 0..40 {
                        obs.step(&mut truth, &inp, 1e-3);
                        obs.step(&mut est, &inp, 1e-3);
                        let now = measure(&truth, &est);
                        assert!(
                            now <= last * growth * (1.0 + 1e-9),
                            "x {x} a_u {a_u} v {v}: {now} > {last}"
                        );
                        last = now;
                    }
                }
            }
        }
    }

    /// With injection the line estimate is pulled onto the measured `p_v` and the chamber
    /// estimate follows through the line: from 0.8 bar off, 1 % within 0.5 s, valve closed.
    #[test]
    fn injection_converges_fast() {
        let (p, _, _) = setup();
        let obs = observer(&p, 50.0);
        let v_a = p.chamber_volume(0.0);
        let truth = 2.8e5;
        let inp = ObserverInput {
            v_a,
            v: 0.0,
            p_v: truth,
            a_u: 0.0,
        };
        let mut s = ObserverState {
            p_a: 2.0e5,
            p_l: 2.0e5,
        };
        for _ in 0..500 {
            obs.step(&mut s, &inp, 1e-3);
        }
        assert!(
            (s.p_a - truth).abs() < 800.0 && (s.p_l - truth).abs() < 800.0,
            "{s:?}"
        );
    }

    /// The model refuses what Eq. 7 cannot use, naming the field.
    #[test]
    fn new_validates() {
        let p = PlantParams::default();
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(Observer::new(&p, bad).unwrap_err().field, "obs_injection");
        }
        let bad_params = PlantParams {
            V_l: -1.0,
            ..PlantParams::default()
        };
        assert!(Observer::new(&bad_params, 0.0).is_err());
        assert_eq!(observer(&p, 7.0).injection(), 7.0);
    }

    #[test]
    fn phi_functions() {
        for z in [-50.0, -1.0, -1e-4, 0.0, 1e-9, 0.3, 2.0] {
            let fd = (phi1(z + 1e-6) - phi1(z - 1e-6)) / 2e-6;
            assert!((phi1_slope(z) - fd).abs() < 1e-5, "z {z}");
        }
        assert!((phi1(1.0) - (1f64.exp() - 1.0)).abs() < 1e-15);
    }
}
