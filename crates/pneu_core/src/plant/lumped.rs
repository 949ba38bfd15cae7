//! The paper's lumped plant (Eq. 1-6 with the corrections of the paper's printing errors:
//! the project's model documentation lists them), with end stops: piston (Eq. 1), chamber
//! A (Eq. 2), the line as an intermediate chamber of volume `V_l` behind a laminar
//! resistance (Eq. 3-4), and the ISO 6358 valve (Eq. 5).

use super::{check_position, end_stop, project_stroke, Plant, StepInfo, Truth};
use crate::error::{ParameterError, SimulationError};
use crate::integrator::{etd4_step, rk4_step, ros2_step, stage, Integrator, Rhs4, StageRhs};
use crate::params::{coulomb_shape, coulomb_shape_slope, PlantParams};
use crate::valve::Valve;
use nalgebra::{Matrix4, Vector4};

/// State of the lumped plant. Positions in m, velocity in m/s, pressures in Pa (absolute).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Simulated time, s.
    pub t: f64,
    /// Piston position `x`, in [-L_c/2, L_c/2].
    pub x: f64,
    /// Piston velocity `v = dx/dt`.
    pub v: f64,
    /// Chamber A pressure `p_a`.
    pub p_a: f64,
    /// Mean line pressure `p_l` (= valve port pressure `p_v` in the lumped model).
    pub p_l: f64,
}

impl PlantState {
    fn vector(&self) -> Vector4<f64> {
        Vector4::new(self.x, self.v, self.p_a, self.p_l)
    }

    fn set_vector(&mut self, y: &Vector4<f64>) {
        self.x = y[0];
        self.v = y[1];
        self.p_a = y[2];
        self.p_l = y[3];
    }

    /// Checks the state is finite and the pressures positive; names the first bad signal.
    pub fn check(&self) -> Result<(), SimulationError> {
        for (signal, value) in [
            ("x", self.x),
            ("v", self.v),
            ("p_a", self.p_a),
            ("p_l", self.p_l),
        ] {
            if !value.is_finite() {
                return Err(SimulationError::NonFinite {
                    time: self.t,
                    signal,
                    value,
                });
            }
        }
        for (signal, value) in [("p_a", self.p_a), ("p_l", self.p_l)] {
            if value <= 0.0 {
                return Err(SimulationError::NonPhysical {
                    time: self.t,
                    signal,
                    value,
                });
            }
        }
        Ok(())
    }
}

/// What the controller can measure on the lumped plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Piston position, m.
    pub x: f64,
    /// Valve work-port pressure `p_v`, Pa.
    pub p_v: f64,
}

/// The paper's lumped plant: piston (Eq. 1), chamber (Eq. 2), line as an intermediate
/// chamber (Eq. 3-4) and valve (Eq. 5). Immutable; the state lives in `PlantState`.
#[derive(Debug, Clone, PartialEq)]
pub struct LumpedPlant {
    params: PlantParams,
    integrator: Integrator,
    valve: Valve,
    rt: f64,
    k_a: f64,
    /// Constant load `p_b A_b + p_0 A_r + d_f`, N.
    load: f64,
    inv_m: f64,
    /// `R T_s / V_l`.
    rt_vl: f64,
    /// `1 / V_l`.
    inv_vl: f64,
    /// `V_a0 + A_a L_c / 2`, so that `V_a(x) = v_a_mid + A_a x`.
    v_a_mid: f64,
    /// Friction rate at zero velocity, `(b + F_f (2/pi) 900)/m`, 1/s.
    friction_rate_zero: f64,
    /// Coulomb factor of the acceleration, `F_f (2/pi) / m`, m/s^2.
    friction_acc: f64,
}

impl LumpedPlant {
    /// Validates `params` and `integrator` and builds the plant.
    pub fn new(params: PlantParams, integrator: Integrator) -> Result<Self, ParameterError> {
        params.validate()?;
        integrator.validate()?;
        Ok(Self {
            valve: Valve::new(&params),
            rt: params.R * params.T_s,
            k_a: params.line_conductance_coeff(),
            load: params.p_b * params.A_b + params.p_0 * params.A_r + params.d_f,
            inv_m: 1.0 / params.m,
            rt_vl: params.R * params.T_s / params.V_l,
            inv_vl: 1.0 / params.V_l,
            v_a_mid: params.V_a0 + 0.5 * params.A_a * params.L_c,
            friction_rate_zero: (params.b + params.F_f * coulomb_shape_slope(0.0)) / params.m,
            friction_acc: params.F_f * std::f64::consts::FRAC_2_PI / params.m,
            params,
            integrator,
        })
    }

    /// The plant's parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The plant's valve.
    pub fn valve(&self) -> &Valve {
        &self.valve
    }

    /// The integrator in use.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }

    /// Checks a user-given state: finite, inside the stroke, positive pressures.
    pub fn validate_state(&self, s: &PlantState) -> Result<(), ParameterError> {
        check_position(&self.params, "x", s.x)?;
        if !s.v.is_finite() {
            return Err(ParameterError::new("v", s.v, "a finite velocity"));
        }
        for (name, value) in [("p_a", s.p_a), ("p_l", s.p_l)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParameterError::new(name, value, "a finite pressure > 0 Pa"));
            }
        }
        if !s.t.is_finite() {
            return Err(ParameterError::new("t", s.t, "a finite time"));
        }
        Ok(())
    }

    /// Time derivative of `(x, v, p_a, p_l)` with the valve area `a_u` held (Eq. 6).
    #[inline]
    pub fn derivative(&self, y: &Vector4<f64>, a_u: f64) -> Vector4<f64> {
        self.derivative_with(&self.valve, y, a_u)
    }

    /// `derivative` with the valve `valve` (the plant's own, or with a sagging supply).
    #[inline(always)]
    fn derivative_with(&self, valve: &Valve, y: &Vector4<f64>, a_u: f64) -> Vector4<f64> {
        let (dx, dv, dp_a, dp_l) =
            self.derivative_scalar(valve, (y.x, y.y, y.z, y.w), 900.0 * y.y, a_u);
        Vector4::new(dx, dv, dp_a, dp_l)
    }

    /// Time derivative of `y = (x, v, p_a, p_l)` on scalars, with `z = 900 v` the friction
    /// shape's argument (the RK4 stages form it on a shorter path than `900 v`).
    #[inline(always)]
    fn derivative_scalar(&self, valve: &Valve, y: Rhs4, z: f64, a_u: f64) -> Rhs4 {
        let p = &self.params;
        let (x, v, p_a, p_l) = y;
        let half = 0.5 * p.L_c;
        let acc = end_stop(
            x,
            v,
            (p_a * p.A_a - self.load - p.b * v) * self.inv_m - self.friction_acc * z.atan(),
            half,
        );
        let v_a = self.v_a_mid + p.A_a * x;
        let mdot_a = self.k_a * p_l * (p_l - p_a);
        let dp_a = (self.rt * mdot_a - p.A_a * p_a * v) / v_a;
        let dp_l = self.rt_vl * (valve.flow(a_u, p_l) - mdot_a);
        (v, acc, dp_a, dp_l)
    }

    /// Jacobian of `derivative_with` (for the Rosenbrock scheme and [`Self::linearization`]),
    /// end-stop logic ignored.
    fn jacobian_with(&self, valve: &Valve, y: &Vector4<f64>, a_u: f64) -> Matrix4<f64> {
        let p = &self.params;
        let (x, v, p_a, p_l) = (y[0], y[1], y[2], y[3]);
        let v_a = self.v_a_mid + p.A_a * x;
        let inv_va = 1.0 / v_a;
        let mdot_a = self.k_a * p_l * (p_l - p_a);
        let dp_a = (self.rt * mdot_a - p.A_a * p_a * v) * inv_va;
        let g = valve.flow_with_slope(a_u, p_l).1;
        let dma_dpl = self.k_a * (2.0 * p_l - p_a);
        let dma_dpa = -self.k_a * p_l;
        Matrix4::new(
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            -(p.b + p.F_f * coulomb_shape_slope(v)) * self.inv_m,
            p.A_a * self.inv_m,
            0.0,
            -dp_a * p.A_a * inv_va,
            -p.A_a * p_a * inv_va,
            (self.rt * dma_dpa - p.A_a * v) * inv_va,
            self.rt * dma_dpl * inv_va,
            0.0,
            0.0,
            -self.rt_vl * dma_dpa,
            self.rt_vl * (g - dma_dpl),
        )
    }

    /// The exact linearization of the right-hand side (Eq. 6) at the state `s` with the
    /// valve voltage `u` held: `(A, B, f)` with `A = df/dy` (the analytic
    /// Jacobian, the end stops' switching ignored), `B = df/du` and `f` the derivative
    /// itself (zero at an equilibrium). `A_u(u)` and the valve flow are piecewise linear
    /// in `u`, with kinks at 0, 5 (closed valve: charging against exhausting slope) and 10 V;
    /// at a kink `B` is the mean of the two one-sided derivatives.
    pub fn linearization(
        &self,
        s: &PlantState,
        u: f64,
    ) -> (Matrix4<f64>, Vector4<f64>, Vector4<f64>) {
        let y = s.vector();
        let valve = &self.valve;
        let a_u = valve.area_from_voltage(u);
        let p_l = s.p_l;
        // The valve flow is linear in A_u on each side of 0: mdot_v = A_u K(side, p_l).
        let charge = valve.flow(1.0, p_l);
        let exhaust = -valve.flow(-1.0, p_l);
        let dflow_da = if a_u > 0.0 {
            charge
        } else if a_u < 0.0 {
            exhaust
        } else {
            0.5 * (charge + exhaust)
        };
        let span = crate::valve::U_MAX - crate::valve::U_NEUTRAL;
        let slope = valve.a_max / span;
        let da_du = if u > crate::valve::U_MIN && u < crate::valve::U_MAX {
            slope
        } else if u == crate::valve::U_MIN || u == crate::valve::U_MAX {
            0.5 * slope
        } else {
            0.0
        };
        let b = Vector4::new(0.0, 0.0, 0.0, self.rt_vl * dflow_da * da_du);
        (
            self.jacobian_with(valve, &y, a_u),
            b,
            self.derivative_with(valve, &y, a_u),
        )
    }

    /// Clamps the position to the stroke and removes the velocity into a stop. The chamber
    /// pressure is rescaled with the volume so that the clamp keeps the chamber's mass
    /// `p_a V_a` (the overshoot it removes is integration error, not a leak).
    #[inline]
    fn project(&self, y: &mut Vector4<f64>) {
        let (mut x, mut v, mut p_a) = (y.x, y.y, y.z);
        project_stroke(&self.params, &mut x, &mut v, &mut p_a);
        (y.x, y.y, y.z) = (x, v, p_a);
    }

    /// Largest stiff rate of the state, 1/s: chamber-line relaxation, friction near zero
    /// velocity, and the valve's pressure sensitivity.
    #[inline]
    pub fn stiffness(&self, s: &PlantState, a_u: f64, dt: f64) -> f64 {
        self.stiffness_with(&self.valve, s, a_u, dt)
    }

    #[inline]
    fn stiffness_with(&self, valve: &Valve, s: &PlantState, a_u: f64, dt: f64) -> f64 {
        let p = &self.params;
        let v_a = p.chamber_volume(s.x).max(p.V_a0);
        let g = self.k_a * s.p_l.max(0.0);
        let inv_va = 1.0 / v_a;
        let chamber = self.rt * g * (inv_va + self.inv_vl) + (p.A_a * s.v).abs() * inv_va;
        // The valve's slope is large only near equal pressures (it is infinite at p_d = p_u).
        let near = |a: f64, b: f64| (a - b).abs() < 0.05 * a.max(b);
        let valve_rate = if a_u != 0.0 && (near(valve.p_s, s.p_l) || near(s.p_l, valve.p_0)) {
            self.rt_vl * valve.flow_with_slope(a_u, s.p_l).1.abs()
        } else {
            0.0
        };
        if let Integrator::Etd4Adaptive { .. } = self.integrator {
            // The chamber's own relaxation is the exponential's linear part; what stays
            // explicit is friction (at the speed the period can reach), the valve and the
            // line's side of the exchange.
            self.friction_rate(s, dt)
                .max(valve_rate)
                .max(self.rt * g / p.V_l)
        } else {
            // RK4: the zero-speed friction rate is kept as a floor. It costs a second
            // substep mid-stroke, which is what keeps h lambda <= 1 on the chamber there:
            // with the speed-dependent friction rate instead (one substep away from
            // reversals), a valve closing mid-stroke leaves 45 Pa of p_a error against the
            // Radau reference (the 10 Pa target fails; measured, benches/README.md).
            chamber.max(self.friction_rate_zero).max(valve_rate)
        }
    }

    /// Linear part of the chamber equation, `-d(dp_a/dt)/dp_a = (R T_s a(p_l) + A_a v)/V_a`
    /// (the exponential scheme's `lambda`), at `y`.
    #[inline]
    fn chamber_rate(&self, y: &Vector4<f64>) -> f64 {
        let p = &self.params;
        let v_a = self.v_a_mid + p.A_a * y[0];
        (self.rt * self.k_a * y[3] + p.A_a * y[1]) / v_a
    }

    /// Friction rate `(b + F_f S_f'(v))/m` at the smallest speed the piston can reach in
    /// the period: `|v|` less twice the speed the start acceleration adds over `dt` (the
    /// Coulomb slope is steep only within a few mm/s of zero, so away from a reversal the
    /// period needs no friction-limited substeps; near one it gets the zero-speed rate).
    #[inline]
    fn friction_rate(&self, s: &PlantState, dt: f64) -> f64 {
        let p = &self.params;
        let acc = (s.p_a * p.A_a - self.load - p.b * s.v - p.F_f * coulomb_shape(s.v)) * self.inv_m;
        let reach = s.v.abs() - 2.0 * acc.abs() * dt;
        if reach <= 0.0 {
            self.friction_rate_zero
        } else {
            (p.b + p.F_f * coulomb_shape_slope(reach)) * self.inv_m
        }
    }

    #[inline]
    fn step_inner(
        &self,
        valve: &Valve,
        s: &mut PlantState,
        u: f64,
        dt: f64,
    ) -> Result<StepInfo, SimulationError> {
        let a_u = valve.area_from_voltage(u);
        let info = self
            .integrator
            .substeps(dt, self.stiffness_with(valve, s, a_u, dt));
        let n = info.substeps;
        let h = dt / n as f64;
        let mut y = s.vector();
        let f = |y: &Vector4<f64>| self.derivative_with(valve, y, a_u);
        let project = |y: &mut Vector4<f64>| self.project(y);
        if let Integrator::Ros2 { .. } = self.integrator {
            let jac = |y: &Vector4<f64>| self.jacobian_with(valve, y, a_u);
            for _ in 0..n {
                if !ros2_step(&mut y, h, &f, &jac, &project) {
                    return Err(SimulationError::NonFinite {
                        time: s.t,
                        signal: "jacobian",
                        value: f64::NAN,
                    });
                }
            }
        } else if let Integrator::Etd4Adaptive { .. } = self.integrator {
            for _ in 0..n {
                let lambda = self.chamber_rate(&y);
                etd4_step(&mut y, h, 2, lambda, &f, &project);
            }
        } else {
            let d = Stages {
                plant: self,
                valve,
                a_u,
            };
            for _ in 0..n {
                rk4_step(&mut y, h, &d, &project);
            }
        }
        s.set_vector(&y);
        s.t += dt;
        s.check().map(|()| info)
    }
}

impl Plant for LumpedPlant {
    type State = PlantState;
    fn params(&self) -> &PlantParams {
        &self.params
    }
    fn valve(&self) -> &Valve {
        &self.valve
    }
    fn rest_state(&self, x0: f64) -> Result<PlantState, ParameterError> {
        check_position(&self.params, "x0", x0)?;
        let p = self.params.rest_pressure();
        Ok(PlantState {
            t: 0.0,
            x: x0,
            v: 0.0,
            p_a: p,
            p_l: p,
        })
    }
    /// The sensor readings of a state (exact on this plant): `x` and `p_v = p_l`.
    #[inline(always)]
    fn measure(&self, s: &mut PlantState) -> Measurement {
        Measurement { x: s.x, p_v: s.p_l }
    }
    fn time(&self, s: &PlantState) -> f64 {
        s.t
    }
    #[inline(always)]
    fn truth(&self, s: &PlantState) -> Truth {
        Truth {
            x: s.x,
            v: s.v,
            p_a: s.p_a,
            p_l: s.p_l,
            p_v: s.p_l,
        }
    }
    #[inline(always)]
    fn step(&self, s: &mut PlantState, u: f64, dt: f64) -> Result<StepInfo, SimulationError> {
        self.step_inner(&self.valve, s, u, dt)
    }
    fn step_with_supply(
        &self,
        s: &mut PlantState,
        u: f64,
        dt: f64,
        p_s: f64,
    ) -> Result<StepInfo, SimulationError> {
        self.step_inner(&self.valve.with_supply(p_s), s, u, dt)
    }
}

/// The plant's right-hand side at the RK4 stages, with the friction argument of the
/// stage `900 (v0 + c k_v)` formed as `900 v0 + (900 c) k_v`: one multiplication and one
/// addition after `k_v` on the stage chain, where `900 (v0 + c k_v)` needs a third.
struct Stages<'a> {
    plant: &'a LumpedPlant,
    valve: &'a Valve,
    a_u: f64,
}

impl StageRhs for Stages<'_> {
    #[inline(always)]
    fn at(&self, y0: Rhs4, k: Rhs4, c: f64) -> Rhs4 {
        let z = 900.0 * y0.1 + k.1 * (900.0 * c);
        self.plant
            .derivative_scalar(self.valve, stage(y0, k, c), z, self.a_u)
    }

    #[inline(always)]
    fn first(&self, y0: Rhs4) -> Rhs4 {
        self.plant
            .derivative_scalar(self.valve, y0, 900.0 * y0.1, self.a_u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant() -> LumpedPlant {
        LumpedPlant::new(PlantParams::default(), Integrator::default()).unwrap()
    }

    /// Mass `(p_a V_a + p_l V_l)/(R T_s)` with the valve closed, from an unbalanced,
    /// moving start; returns the largest relative drift and how far the piston moved.
    fn closed_valve_mass_drift(integrator: Integrator) -> (f64, f64) {
        let pl = LumpedPlant::new(PlantParams::default(), integrator).unwrap();
        let p = *pl.params();
        let mut s = PlantState {
            t: 0.0,
            x: -0.02,
            v: 0.05,
            p_a: 2.5e5,
            p_l: 4e5,
        };
        let mass = |s: &PlantState| (s.p_a * p.chamber_volume(s.x) + s.p_l * p.V_l) / (p.R * p.T_s);
        let m0 = mass(&s);
        let (mut drift, mut moved) = (0.0f64, 0.0f64);
        for _ in 0..3000 {
            pl.step(&mut s, 5.0, 1e-3).unwrap();
            moved = moved.max((s.x + 0.02).abs());
            drift = drift.max((mass(&s) / m0 - 1.0).abs());
        }
        (drift, moved)
    }

    /// The model conserves mass with the valve closed: the drift of the shipped
    /// integrator is tiny, and it is integration error (it falls as h^4 with the substep),
    /// not a leak in the equations.
    #[test]
    fn closed_valve_conserves_mass() {
        let (drift, moved) = closed_valve_mass_drift(Integrator::default());
        assert!(moved > 0.01, "the test must move the piston ({moved})");
        // 1e-6 of the mass is 0.3 Pa at 3 bar: far below the 10 Pa accuracy target.
        assert!(drift < 1e-6, "drift {drift}");
        let (d10, _) = closed_valve_mass_drift(Integrator::Rk4Fixed { n: 20 });
        let (d20, _) = closed_valve_mass_drift(Integrator::Rk4Fixed { n: 40 });
        assert!(d20 < 1e-10 && d10 / d20 > 10.0, "drift {d10} -> {d20}");
    }

    /// The analytic Jacobian of the Rosenbrock scheme matches central differences.
    #[test]
    fn jacobian_matches_finite_differences() {
        let pl = plant();
        let valve = *pl.valve();
        for (y, a_u) in [
            (Vector4::new(-0.07, 0.05, 2.5e5, 3.0e5), 1e-6),
            (Vector4::new(0.03, -0.1, 3.2e5, 2.9e5), -1.5e-6),
            (Vector4::new(0.0, 1e-3, 2.8e5, 2.8e5), 0.0),
        ] {
            let j = pl.jacobian_with(&valve, &y, a_u);
            for c in 0..4 {
                let h = [1e-7, 1e-7, 1.0, 1.0][c];
                let mut yp = y;
                let mut ym = y;
                yp[c] += h;
                ym[c] -= h;
                let fd = (pl.derivative(&yp, a_u) - pl.derivative(&ym, a_u)) / (2.0 * h);
                for r in 0..4 {
                    let (a, b) = (j[(r, c)], fd[r]);
                    assert!(
                        (a - b).abs() <= 1e-5 * b.abs().max(1e-3),
                        "J[{r},{c}] {a} vs {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn end_stops_hold_the_piston() {
        let pl = plant();
        let half = 0.5 * pl.params().L_c;
        let mut s = pl.rest_state(0.0).unwrap();
        let mut hit = false;
        for _ in 0..3000 {
            pl.step(&mut s, 0.0, 1e-3).unwrap();
            assert!(s.x >= -half);
            if s.x == -half {
                hit = true;
                assert!(s.v >= 0.0);
            }
        }
        assert!(hit && s.x == -half && s.v == 0.0);
        // Exhausted chamber: p_a close to ambient, pressures keep running.
        assert!(s.p_a < 1.2e5);
        let mut hit_top = false;
        for _ in 0..3000 {
            pl.step(&mut s, 10.0, 1e-3).unwrap();
            assert!(s.x <= half);
            hit_top |= s.x == half;
        }
        assert!(hit_top && s.x == half && s.v == 0.0);
        assert!(s.p_a > 5.5e5);
    }

    #[test]
    fn rejects_bad_states() {
        let pl = plant();
        assert!(pl.rest_state(0.2).is_err());
        let bad = PlantState {
            t: 0.0,
            x: 0.0,
            v: 0.0,
            p_a: -1.0,
            p_l: 3e5,
        };
        assert_eq!(pl.validate_state(&bad).unwrap_err().field, "p_a");
    }
}
