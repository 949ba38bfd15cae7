//! Fixed-step integration of the plant over one control period.
//!
//! The chamber is stiff: the relaxation of `p_a` towards `p_l` through the line has the rate
//! `R T_s a(p_l) (1/V_a + 1/V_l)`, about 1/(57 us) at `x = -L_c/2` and 3 bar, and the smooth
//! Coulomb term adds `F_f (2/pi) 900 / m` near zero velocity. The default scheme is the
//! classical RK4 with a substep count chosen per control period from those rates, so that
//! every substep satisfies `h lambda <= h_lambda` (RK4 is stable up to 2.78 on the negative
//! real axis; the default 2.0 keeps a 39 % margin for the rates' growth within a period,
//! and its error against a tight Radau solution is far below 1 um and 10 Pa).

use crate::error::ParameterError;
use crate::plant::StepInfo;
use nalgebra::{SVector, Vector4};

/// How the plant is advanced over one control period (command held).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Integrator {
    /// Classical RK4 with `n = clamp(ceil(T lambda / h_lambda), n_min, n_max)` equal
    /// substeps, `lambda` the largest stiff rate of the state at the start of the period.
    Rk4Adaptive {
        /// Largest `h lambda` allowed in a substep.
        h_lambda: f64,
        /// Fewest substeps per period.
        n_min: u32,
        /// Most substeps per period.
        n_max: u32,
    },
    /// Exponential RK4 (Cox and Matthews 2002, ETDRK4) with the chamber's stiff
    /// relaxation `-R T_s a(p_l) p_a / V_a` as its linear part (frozen per substep, solved
    /// exactly) and the rest explicit; `n = clamp(ceil(T lambda / h_lambda), n_min, n_max)`
    /// with `lambda` the largest NON-chamber rate (friction near a reversal, valve slope
    /// near equal pressures). With the linear part zero it is classical RK4.
    Etd4Adaptive {
        /// Largest `h lambda` allowed in a substep for the explicit rates.
        h_lambda: f64,
        /// Fewest substeps per period.
        n_min: u32,
        /// Most substeps per period.
        n_max: u32,
    },
    /// Classical RK4 with a fixed number of equal substeps per period.
    Rk4Fixed {
        /// Substeps per period.
        n: u32,
    },
    /// Linearly implicit two-stage Rosenbrock method ROS2 (Verwer et al. 1999: order 2,
    /// L-stable, `gamma = 1 + 1/sqrt(2)`) with the analytic Jacobian, `n` equal substeps per
    /// period. Stable at any step; kept for the scheme comparison (benches/README.md).
    Ros2 {
        /// Substeps per period.
        n: u32,
    },
}

impl Default for Integrator {
    fn default() -> Self {
        Integrator::Rk4Adaptive {
            h_lambda: 2.0,
            n_min: 1,
            n_max: 200,
        }
    }
}

impl Integrator {
    /// Names as the Python API and the CLI spell the schemes.
    pub const NAMES: &'static [&'static str] =
        &["rk4-adaptive", "etd4-adaptive", "rk4-fixed", "ros2"];

    /// The scheme called `name` from its parts as the front ends give them: `h`, `n_min`,
    /// `n_max` for the adaptive schemes, `n` (in `n_min`'s place) for the fixed ones; a
    /// part left out takes `default`'s value (an adaptive scheme's; a fixed scheme needs
    /// its `n`). Validated. The one parser of integrator settings (Python and the CLI
    /// pass theirs through it).
    pub fn from_parts(
        name: &str,
        h: Option<f64>,
        n_min: Option<u32>,
        n_max: Option<u32>,
        default: Integrator,
    ) -> Result<Self, ParameterError> {
        let (h0, n_min0, n_max0) = match default {
            Integrator::Rk4Adaptive {
                h_lambda,
                n_min,
                n_max,
            }
            | Integrator::Etd4Adaptive {
                h_lambda,
                n_min,
                n_max,
            } => (h_lambda, n_min, n_max),
            _ => (2.0, 1, 200),
        };
        let count = |n: Option<u32>| {
            n.ok_or_else(|| {
                ParameterError::other(
                    "integrator",
                    format!("({name}, no substep count)"),
                    format!("({name}, n) with n >= 1 substeps"),
                )
            })
        };
        let (h_lambda, lo, hi) = (
            h.unwrap_or(h0),
            n_min.unwrap_or(n_min0),
            n_max.unwrap_or(n_max0),
        );
        let integrator = match name {
            "rk4-adaptive" => Integrator::Rk4Adaptive {
                h_lambda,
                n_min: lo,
                n_max: hi,
            },
            "etd4-adaptive" => Integrator::Etd4Adaptive {
                h_lambda,
                n_min: lo,
                n_max: hi,
            },
            "rk4-fixed" => Integrator::Rk4Fixed { n: count(n_min)? },
            "ros2" => Integrator::Ros2 { n: count(n_min)? },
            _ => {
                return Err(ParameterError::other(
                    "integrator",
                    name,
                    format!("one of {}", Self::NAMES.join(", ")),
                ))
            }
        };
        integrator.validate()?;
        Ok(integrator)
    }

    /// Checks the settings.
    pub fn validate(&self) -> Result<(), ParameterError> {
        match *self {
            Integrator::Rk4Adaptive {
                h_lambda,
                n_min,
                n_max,
            }
            | Integrator::Etd4Adaptive {
                h_lambda,
                n_min,
                n_max,
            } => {
                if !(h_lambda.is_finite() && h_lambda > 0.0 && h_lambda <= 2.5) {
                    return Err(ParameterError::new(
                        "h_lambda",
                        h_lambda,
                        "a value in (0, 2.5] (RK4 is unstable beyond 2.78)",
                    ));
                }
                if n_min == 0 || n_max < n_min || n_max > 100_000 {
                    return Err(ParameterError::other(
                        "n_min/n_max",
                        format!("{n_min}/{n_max}"),
                        "1 <= n_min <= n_max <= 100000",
                    ));
                }
            }
            Integrator::Rk4Fixed { n } | Integrator::Ros2 { n } => {
                if n == 0 || n > 100_000 {
                    return Err(ParameterError::other(
                        "n",
                        format!("{n}"),
                        "1 <= n <= 100000 substeps",
                    ));
                }
            }
        }
        Ok(())
    }

    /// Substeps for a period `dt` whose stiffest rate is `lambda` (1/s), and whether the
    /// count hit the cap `n_max` (a rate too fast for `n_max` substeps, or not finite).
    #[inline]
    pub fn substeps(&self, dt: f64, lambda: f64) -> StepInfo {
        match *self {
            Integrator::Rk4Adaptive {
                h_lambda,
                n_min,
                n_max,
            }
            | Integrator::Etd4Adaptive {
                h_lambda,
                n_min,
                n_max,
            } => {
                let want = (dt * lambda / h_lambda).ceil();
                // NaN compares false and falls to n_max: the caller reports the NaN state.
                let substeps = if want <= n_min as f64 {
                    n_min
                } else if want < n_max as f64 {
                    want as u32
                } else {
                    n_max
                };
                StepInfo {
                    substeps,
                    // NaN (a non-finite rate) counts as capped.
                    capped: want.is_nan() || want > n_max as f64,
                }
            }
            Integrator::Rk4Fixed { n } | Integrator::Ros2 { n } => StepInfo {
                substeps: n,
                capped: false,
            },
        }
    }
}

/// Derivative of a 4-state system on scalars: `(x0, x1, x2, x3) -> dx/dt`.
pub type Rhs4 = (f64, f64, f64, f64);

/// The RK4 stage `y0 + c k` on scalars (the form most right-hand sides want).
#[inline(always)]
pub fn stage(y0: Rhs4, k: Rhs4, c: f64) -> Rhs4 {
    (
        y0.0 + k.0 * c,
        y0.1 + k.1 * c,
        y0.2 + k.2 * c,
        y0.3 + k.3 * c,
    )
}

/// A right-hand side evaluated at RK4 stages: `at(y0, k, c)` is the derivative at
/// `y0 + c k`. A trait rather than a closure so that the four stage evaluations are always
/// inlined into the step (a closure is inlined by heuristic, and an outlined stage costs
/// a call and the stage state through memory on the latency-bound chain).
pub trait StageRhs {
    /// Derivative at the stage `y0 + c k`.
    fn at(&self, y0: Rhs4, k: Rhs4, c: f64) -> Rhs4;

    /// Derivative at `y0` itself (the first stage).
    fn first(&self, y0: Rhs4) -> Rhs4;
}

/// One classical RK4 step of size `h` for the 4-state `y' = f(y)`, then `project` (end
/// stops). `f.at(y0, k, c)` is the derivative at the stage `y0 + c k` (`f.first(y0)` at
/// `y0`): the right-hand side forms the stage itself, so that it can form a function of
/// the stage on the shortest path (the plant's friction argument `900 v0 + (900 c) k_v`,
/// one multiplication and one addition after `k`). The stages stay scalars: the stage
/// chain is latency-bound (each derivative waits for the last), and packing the stages
/// into SIMD registers between derivative evaluations, as `Vector4` arithmetic does,
/// added latency (about 20 % on the plant).
#[inline(always)]
pub fn rk4_step(
    y: &mut Vector4<f64>,
    h: f64,
    f: &impl StageRhs,
    project: &impl Fn(&mut Vector4<f64>),
) {
    let (hh, h6) = (0.5 * h, h / 6.0);
    let y0 = (y.x, y.y, y.z, y.w);
    let k1 = f.first(y0);
    let k2 = f.at(y0, k1, hh);
    let k3 = f.at(y0, k2, hh);
    let k4 = f.at(y0, k3, h);
    *y = Vector4::new(
        y0.0 + (k1.0 + (k2.0 + k3.0) * 2.0 + k4.0) * h6,
        y0.1 + (k1.1 + (k2.1 + k3.1) * 2.0 + k4.1) * h6,
        y0.2 + (k1.2 + (k2.2 + k3.2) * 2.0 + k4.2) * h6,
        y0.3 + (k1.3 + (k2.3 + k3.3) * 2.0 + k4.3) * h6,
    );
    project(y);
}

/// Where in a substep a stage of [`rk4_step_slice`] is evaluated: its start, its middle
/// (the second and third stages) or its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageTime {
    /// `t0`.
    Start,
    /// `t0 + h/2`.
    Half,
    /// `t0 + h`.
    End,
}

/// A right-hand side of any dimension for [`rk4_step_slice`]: `eval(at, y, dy)` writes the
/// derivative at the stage state `y` into `dy`. `at` tells where in the substep the stage
/// lies, for right-hand sides with a known time dependence inside the substep (the
/// high-fidelity valve spool's exact lag).
pub trait SliceRhs {
    /// Derivative at the stage state `y`, evaluated at `at`.
    fn eval(&self, at: StageTime, y: &[f64], dy: &mut [f64]);
}

/// One classical RK4 step of size `h` on a state of any dimension, then `project`: the same
/// scheme and the same operation order as [`rk4_step`] (stages `y0 + c k`, update
/// `y0 + (k1 + (k2 + k3) 2 + k4) h/6`), so that the two agree bit for bit on a 4-state
/// system (tested). `work` is scratch of at least `4 len(y)` values (the caller owns it, so
/// the step never allocates); a shorter one leaves `y` unchanged and returns false.
#[inline]
pub fn rk4_step_slice(
    y: &mut [f64],
    h: f64,
    work: &mut [f64],
    f: &impl SliceRhs,
    project: impl Fn(&mut [f64]),
) -> bool {
    let dim = y.len();
    let (hh, h6) = (0.5 * h, h / 6.0);
    let mut chunks = work.chunks_exact_mut(dim.max(1));
    let (Some(k1), Some(k23), Some(k), Some(tmp)) =
        (chunks.next(), chunks.next(), chunks.next(), chunks.next())
    else {
        return false;
    };
    let stage = |tmp: &mut [f64], y0: &[f64], k: &[f64], c: f64| {
        for ((t, &y0), &k) in tmp.iter_mut().zip(y0).zip(k) {
            *t = y0 + k * c;
        }
    };
    f.eval(StageTime::Start, y, k1);
    stage(tmp, y, k1, hh);
    f.eval(StageTime::Half, tmp, k23);
    stage(tmp, y, k23, hh);
    f.eval(StageTime::Half, tmp, k);
    for (a, &b) in k23.iter_mut().zip(k.iter()) {
        *a += b;
    }
    stage(tmp, y, k, h);
    f.eval(StageTime::End, tmp, k);
    for (((yi, &k1), &k23), &k4) in y.iter_mut().zip(k1.iter()).zip(k23.iter()).zip(k.iter()) {
        *yi += (k1 + k23 * 2.0 + k4) * h6;
    }
    project(y);
    true
}

/// Coefficients of one ETDRK4 substep of size `h` for a scalar linear part `-lambda`: `(e^{z/2}, e^z, h phi_1(z/2)/2, h f1, 2 h f2, h f3)` with `z = -lambda h`
/// and Cox-Matthews' `f1 = phi1 - 3 phi2 + 4 phi3`, `f2 = phi2 - 2 phi3`,
/// `f3 = 4 phi3 - phi2`. For `lambda = 0` they are RK4's `(1, 1, h/2, h/6, h/3, h/6)`.
/// The `phi_k` come from the closed forms with `expm1` (their Taylor series for tiny `|z|`).
#[inline]
pub fn etd4_coefficients(lambda: f64, h: f64) -> [f64; 6] {
    let z = -lambda * h;
    let em_half = (0.5 * z).exp_m1();
    let e_half = 1.0 + em_half;
    // e^z - 1 = (e^{z/2} - 1)(e^{z/2} + 1), without cancellation.
    let em = em_half * (e_half + 1.0);
    let (phi1_half, phi1, phi2, phi3) = if z.abs() < 0.02 {
        // Tiny z (a very weak linear part): the Taylor series, 7 terms (error < 1e-16).
        (
            phi_series(0.5 * z, 1),
            phi_series(z, 1),
            phi_series(z, 2),
            phi_series(z, 3),
        )
    } else {
        // Closed forms; phi_k divides by z^k, so the relative error of phi_3 is about
        // eps/|z|^3 < 3e-11 here, which scales an update of h |f| (negligible).
        let inv_z = 1.0 / z;
        let phi1 = em * inv_z;
        let phi2 = (phi1 - 1.0) * inv_z;
        let phi3 = (phi2 - 0.5) * inv_z;
        (em_half * 2.0 * inv_z, phi1, phi2, phi3)
    };
    [
        e_half,
        1.0 + em,
        0.5 * h * phi1_half,
        h * (phi1 - 3.0 * phi2 + 4.0 * phi3),
        2.0 * h * (phi2 - 2.0 * phi3),
        h * (4.0 * phi3 - phi2),
    ]
}

/// `phi_k(z) = sum_j z^j/(j + k)!` by Horner's rule on 7 terms, `k` in 1..=3.
#[inline]
fn phi_series(z: f64, k: usize) -> f64 {
    const INV: [f64; 11] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 3.0,
        1.0 / 4.0,
        1.0 / 5.0,
        1.0 / 6.0,
        1.0 / 7.0,
        1.0 / 8.0,
        1.0 / 9.0,
        1.0 / 10.0,
    ];
    let inv = |i: usize| INV.get(i).copied().unwrap_or(0.0);
    let mut t = 1.0;
    for i in (1..=7).rev() {
        t = 1.0 + z * t * inv(k + i);
    }
    // 1/k! for k = 1, 2, 3.
    let inv_fact = match k {
        1 => 1.0,
        2 => 0.5,
        _ => 1.0 / 6.0,
    };
    t * inv_fact
}

/// One ETDRK4 substep (Cox and Matthews 2002, their Eq. 26-29) of size `h` for
/// `y' = f(y)` whose component `stiff` has the linear part `-lambda y[stiff]` (taken out
/// of `f` for the exponential, kept in `f` for the others), then `project`.
#[inline]
pub fn etd4_step<const N: usize>(
    y: &mut SVector<f64, N>,
    h: f64,
    stiff: usize,
    lambda: f64,
    f: &impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
    project: &impl Fn(&mut SVector<f64, N>),
) {
    let [e_half, e, q, w1, w2, w3] = etd4_coefficients(lambda, h);
    // The exponential coefficients on the stiff component, RK4's weights elsewhere.
    let on_stiff = |stiff_value: f64, rk: f64| {
        SVector::<f64, N>::from_fn(|r, _| if r == stiff { stiff_value } else { rk })
    };
    let (ev_half, ev, qv) = (
        on_stiff(e_half, 1.0),
        on_stiff(e, 1.0),
        on_stiff(q, 0.5 * h),
    );
    let (w1v, w2v) = (on_stiff(w1, h / 6.0), on_stiff(w2, h / 3.0));
    let (w3v, lin) = (on_stiff(w3, h / 6.0), on_stiff(lambda, 0.0));
    // Nonlinear remainder N(y) = f(y) + lambda y on the stiff component.
    let n = |y: &SVector<f64, N>| f(y) + lin.component_mul(y);
    let nu = n(y);
    let a = ev_half.component_mul(y) + qv.component_mul(&nu);
    let na = n(&a);
    let b = ev_half.component_mul(y) + qv.component_mul(&na);
    let nb = n(&b);
    let c = ev_half.component_mul(&a) + qv.component_mul(&(nb * 2.0 - nu));
    let nc = n(&c);
    *y = ev.component_mul(y)
        + w1v.component_mul(&nu)
        + w2v.component_mul(&(na + nb))
        + w3v.component_mul(&nc);
    project(y);
}

/// `gamma` of ROS2.
pub const ROS2_GAMMA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

/// One ROS2 step of size `h` for `y' = f(y)` with Jacobian `jac`, then `project`:
/// `(I - gamma h J) k1 = f(y)`, `(I - gamma h J) k2 = f(y + h k1) - 2 k1`,
/// `y += h (3 k1 + k2) / 2`. A singular matrix leaves `y` unchanged (returns false).
#[inline]
pub fn ros2_step(
    y: &mut nalgebra::Vector4<f64>,
    h: f64,
    f: &impl Fn(&nalgebra::Vector4<f64>) -> nalgebra::Vector4<f64>,
    jac: &impl Fn(&nalgebra::Vector4<f64>) -> nalgebra::Matrix4<f64>,
    project: &impl Fn(&mut nalgebra::Vector4<f64>),
) -> bool {
    let m = nalgebra::Matrix4::identity() - jac(y) * (ROS2_GAMMA * h);
    let lu = m.lu();
    let Some(k1) = lu.solve(&f(y)) else {
        return false;
    };
    let Some(k2) = lu.solve(&(f(&(*y + k1 * h)) - k1 * 2.0)) else {
        return false;
    };
    *y += (k1 * 3.0 + k2) * (0.5 * h);
    project(y);
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One test suite for every integrator (after Drake's generic integrator test): each
    /// scheme is wrapped as "advance a 4-state system by one step of size h", and the
    /// same checks run against all of them.
    type Advance = fn(&System, &mut Vector4<f64>, f64);

    /// A test system: `f(y)` on 4 states, with a stiff linear part `-lambda y[2]` that the
    /// exponential scheme treats exactly (0 when there is none) and an analytic Jacobian.
    struct System {
        f: fn(&Vector4<f64>) -> Vector4<f64>,
        jac: fn(&Vector4<f64>) -> nalgebra::Matrix4<f64>,
        lambda: f64,
    }

    struct SystemRhs<'a>(&'a System);

    impl StageRhs for SystemRhs<'_> {
        fn at(&self, y0: Rhs4, k: Rhs4, c: f64) -> Rhs4 {
            self.first(stage(y0, k, c))
        }
        fn first(&self, y0: Rhs4) -> Rhs4 {
            let d = (self.0.f)(&Vector4::new(y0.0, y0.1, y0.2, y0.3));
            (d.x, d.y, d.z, d.w)
        }
    }

    impl SliceRhs for SystemRhs<'_> {
        fn eval(&self, _at: StageTime, y: &[f64], dy: &mut [f64]) {
            let d = (self.0.f)(&Vector4::from_column_slice(y));
            dy.copy_from_slice(d.as_slice());
        }
    }

    fn rk4_scalar(sys: &System, y: &mut Vector4<f64>, h: f64) {
        rk4_step(y, h, &SystemRhs(sys), &|_| {});
    }

    fn rk4_slice(sys: &System, y: &mut Vector4<f64>, h: f64) {
        let mut work = [0.0; 16];
        let mut v = [y.x, y.y, y.z, y.w];
        assert!(rk4_step_slice(
            &mut v,
            h,
            &mut work,
            &SystemRhs(sys),
            |_| {}
        ));
        *y = Vector4::from_column_slice(&v);
    }

    fn etd4(sys: &System, y: &mut Vector4<f64>, h: f64) {
        etd4_step(y, h, 2, sys.lambda, &sys.f, &|_| {});
    }

    fn ros2(sys: &System, y: &mut Vector4<f64>, h: f64) {
        assert!(ros2_step(y, h, &sys.f, &sys.jac, &|_| {}));
    }

    /// Every integrator with its order of accuracy.
    const SCHEMES: [(&str, Advance, i32); 4] = [
        ("rk4", rk4_scalar, 4),
        ("rk4-slice", rk4_slice, 4),
        ("etd4", etd4, 4),
        ("ros2", ros2, 2),
    ];

    /// Two harmonic oscillators (1 and 2 rad/s), exact solution known.
    fn oscillators() -> System {
        System {
            f: |y| Vector4::new(y[1], -y[0], y[3], -4.0 * y[2]),
            jac: |_| {
                nalgebra::Matrix4::new(
                    0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -4.0,
                    0.0,
                )
            },
            lambda: 0.0,
        }
    }

    fn oscillators_exact(t: f64) -> Vector4<f64> {
        Vector4::new(t.cos(), -t.sin(), (2.0 * t).cos(), -2.0 * (2.0 * t).sin())
    }

    fn run(step: Advance, sys: &System, y0: Vector4<f64>, t: f64, n: u32) -> Vector4<f64> {
        let mut y = y0;
        for _ in 0..n {
            step(sys, &mut y, t / n as f64);
        }
        y
    }

    /// The global error falls as h^p with the scheme's order p (ratio 2^p for h -> h/2).
    #[test]
    fn every_scheme_converges_at_its_order() {
        let sys = oscillators();
        let y0 = oscillators_exact(0.0);
        for (name, step, order) in SCHEMES {
            let err = |n| (run(step, &sys, y0, 1.0, n) - oscillators_exact(1.0)).norm();
            let ratio = err(20) / err(40);
            let want = 2f64.powi(order);
            assert!(
                (ratio / want - 1.0).abs() < 0.15,
                "{name}: ratio {ratio}, want {want}"
            );
        }
    }

    /// A constant derivative is integrated exactly by every consistent scheme.
    #[test]
    fn every_scheme_is_exact_for_a_constant_rate() {
        let sys = System {
            f: |_| Vector4::new(1.0, -2.0, 0.5, 3.0),
            jac: |_| nalgebra::Matrix4::zeros(),
            lambda: 0.0,
        };
        for (name, step, _) in SCHEMES {
            let y = run(step, &sys, Vector4::zeros(), 0.5, 4);
            let want = Vector4::new(0.5, -1.0, 0.25, 1.5);
            assert!((y - want).norm() < 1e-14, "{name}: {y:?}");
        }
    }

    /// A stiff linear decay (`h lambda = 2`, inside RK4's stability interval) decays and
    /// stays close to the exact `exp(-lambda t)` for every scheme.
    #[test]
    fn every_scheme_is_stable_on_a_stiff_decay_within_its_step_rule() {
        let sys = System {
            f: |y| Vector4::new(0.0, 0.0, -2000.0 * y[2], 0.0),
            jac: |_| {
                let mut j = nalgebra::Matrix4::zeros();
                j[(2, 2)] = -2000.0;
                j
            },
            lambda: 2000.0,
        };
        for (name, step, _) in SCHEMES {
            let y = run(step, &sys, Vector4::new(0.0, 0.0, 1.0, 0.0), 0.01, 10);
            assert!(y[2].abs() < 1e-3, "{name}: {}", y[2]);
        }
    }

    /// The same inputs give the same bits (no hidden state), and the scalar and the slice
    /// RK4 are one scheme: bit-identical on a nonlinear system.
    #[test]
    fn schemes_are_deterministic_and_the_two_rk4_forms_agree_bit_for_bit() {
        let sys = System {
            f: |y| Vector4::new(y[1], -y[0].sin() - 0.3 * y[1], y[3] * y[0], -y[2].atan()),
            jac: |_| nalgebra::Matrix4::identity(),
            lambda: 0.0,
        };
        let y0 = Vector4::new(0.7, -0.2, 1.3, 0.4);
        for (name, step, _) in SCHEMES {
            let (a, b) = (run(step, &sys, y0, 2.0, 37), run(step, &sys, y0, 2.0, 37));
            assert_eq!(a, b, "{name}");
        }
        assert_eq!(
            run(rk4_scalar, &sys, y0, 2.0, 37),
            run(rk4_slice, &sys, y0, 2.0, 37)
        );
    }

    #[test]
    fn slice_rk4_refuses_short_scratch() {
        let sys = oscillators();
        let mut y = [1.0, 0.0, 1.0, 0.0];
        let mut work = [0.0; 15];
        assert!(!rk4_step_slice(
            &mut y,
            0.1,
            &mut work,
            &SystemRhs(&sys),
            |_| {}
        ));
        assert_eq!(y, [1.0, 0.0, 1.0, 0.0]);
    }

    #[test]
    fn substep_rule() {
        let i = Integrator::default();
        let n = |lambda: f64| i.substeps(1e-3, lambda);
        assert_eq!((n(0.0).substeps, n(0.0).capped), (1, false));
        assert_eq!((n(17_500.0).substeps, n(17_500.0).capped), (9, false));
        // Exactly at the cap (ceil(1e-3 * 4e5 / 2) = 200) is not capped; beyond it is.
        assert_eq!((n(4e5).substeps, n(4e5).capped), (200, false));
        assert_eq!((n(4.1e5).substeps, n(4.1e5).capped), (200, true));
        assert_eq!(
            (n(f64::INFINITY).substeps, n(f64::INFINITY).capped),
            (200, true)
        );
        assert_eq!((n(f64::NAN).substeps, n(f64::NAN).capped), (200, true));
        assert!(Integrator::Rk4Fixed { n: 0 }.validate().is_err());
        assert!(Integrator::Rk4Adaptive {
            h_lambda: 3.0,
            n_min: 1,
            n_max: 2
        }
        .validate()
        .is_err());
    }
}

#[cfg(test)]
mod etd_tests {
    use super::*;
    use nalgebra::Vector2;

    /// `y0' = -lambda y0 + cos(50 t)`, `t' = 1`: ETDRK4 is exact for the linear part, of
    /// fourth order in the forcing (the error ratio for h -> h/2 is about 16) and stable
    /// where explicit RK4 (h lambda = 20) is not.
    #[test]
    fn etd4_is_fourth_order_at_any_stiffness() {
        for lam in [0.0, 10.0, 3000.0, 20000.0] {
            let f = |y: &Vector2<f64>| Vector2::new(-lam * y[0] + (50.0 * y[1]).cos(), 1.0);
            let run = |n: u32| {
                let mut y = Vector2::new(1.0, 0.0);
                let h = 1e-3 / n as f64;
                for _ in 0..(10 * n) {
                    etd4_step(&mut y, h, 0, lam, &f, &|_| {});
                }
                y[0]
            };
            // Exact solution of the linear ODE at t = 10 ms.
            let t: f64 = 0.01;
            let w: f64 = 50.0;
            let exact = (-lam * t).exp() * (1.0 - lam / (lam * lam + w * w))
                + (lam * (w * t).cos() + w * (w * t).sin()) / (lam * lam + w * w);
            let (e1, e2) = ((run(1) - exact).abs(), (run(2) - exact).abs());
            assert!(e1 < 1e-9, "lambda {lam}: error {e1:e}");
            // Fourth order while h lambda is moderate; at h lambda = 20 the known order
            // reduction of ETDRK4 shows (ratio about 5.5), the error stays small.
            let want = if lam * 1e-3 <= 3.0 { 12.0 } else { 4.0 };
            assert!(
                e1 / e2 > want && e1 / e2 < 20.0,
                "lambda {lam}: ratio {}",
                e1 / e2
            );
        }
    }

    #[test]
    fn etd4_without_linear_part_has_rk4_weights() {
        let h = 1e-4;
        let c = etd4_coefficients(0.0, h);
        let want = [1.0, 1.0, h / 2.0, h / 6.0, h / 3.0, h / 6.0];
        for (a, b) in c.iter().zip(want) {
            assert!((a - b).abs() <= 1e-15 * b.abs(), "{a} vs {b}");
        }
        // Both branches of the phi functions meet at |z| = 0.02.
        let (lo, hi) = (
            etd4_coefficients(199.999_999, h),
            etd4_coefficients(200.000_001, h),
        );
        for (a, b) in lo.iter().zip(hi) {
            assert!((a - b).abs() <= 1e-9 * b.abs(), "{a} vs {b}");
        }
    }
}
