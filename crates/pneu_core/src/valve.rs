//! Valve flow (docs/model.md section 3, Eq. 5 in the ISO 6358 form of erratum E3) and the
//! voltage map of the proportional valve.

use crate::params::PlantParams;

/// Neutral (closed) valve voltage, V.
pub const U_NEUTRAL: f64 = 5.0;
/// Lowest valve voltage, V.
pub const U_MIN: f64 = 0.0;
/// Highest valve voltage, V.
pub const U_MAX: f64 = 10.0;

/// Smallest value kept under the square root of the subsonic branch when its slope is
/// taken, so that the slope at `p_d = p_u` (infinite in exact arithmetic) stays finite.
const SLOPE_FLOOR: f64 = 1e-12;

/// The valve's constants, precomputed from `PlantParams` so that the flow needs one
/// division (the pressure ratio) and one square root. Cheap to copy; a sagging supply is
/// `valve.with_supply(p_s)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Valve {
    /// Supply pressure, Pa.
    pub p_s: f64,
    /// Exhaust (ambient) pressure, Pa.
    pub p_0: f64,
    /// Maximum orifice area, m^2.
    pub a_max: f64,
    c: f64,
    cd0: f64,
    cd1: f64,
    p_r: f64,
    inv_span: f64,
    /// `1/p_s`, `C_d1 p_s` and `C_d1/p_0` (for `flow`).
    inv_ps: f64,
    cd1_ps: f64,
    cd1_p0: f64,
}

impl Valve {
    /// The valve of `p`.
    pub fn new(p: &PlantParams) -> Self {
        Self {
            p_s: p.p_s,
            p_0: p.p_0,
            a_max: p.A_max,
            c: p.C_1 / p.T_s.sqrt(),
            cd0: p.C_d0,
            cd1: p.C_d1,
            p_r: p.p_r,
            inv_span: 1.0 / (1.0 - p.p_r),
            inv_ps: 1.0 / p.p_s,
            cd1_ps: p.C_d1 * p.p_s,
            cd1_p0: p.C_d1 / p.p_0,
        }
    }

    /// The same valve fed from a supply at `p_s`.
    pub fn with_supply(self, p_s: f64) -> Self {
        Self {
            p_s,
            inv_ps: 1.0 / p_s,
            cd1_ps: self.cd1 * p_s,
            ..self
        }
    }

    /// Discharge coefficient `C_d = C_d0 - C_d1 p_u/p_d` (Table 1) at the ratio
    /// `r = p_d/p_u`, never below 0, and its slope in `r`.
    #[inline]
    fn discharge(&self, r: f64) -> (f64, f64) {
        let inv_r = 1.0 / r;
        let cd = self.cd0 - self.cd1 * inv_r;
        if cd > 0.0 {
            (cd, self.cd1 * inv_r * inv_r)
        } else {
            (0.0, 0.0)
        }
    }

    /// Flow function `phi(r)`: 1 while choked (`r <= p_r`), `sqrt(1 - y^2)` with
    /// `y = (r - p_r)/(1 - p_r)` above; with its slope `dphi/dr`.
    #[inline]
    fn flow_function(&self, r: f64) -> (f64, f64) {
        if r <= self.p_r {
            (1.0, 0.0)
        } else {
            let y = ((r - self.p_r) * self.inv_span).min(1.0);
            let w = 1.0 - y * y;
            (w.sqrt(), -y * self.inv_span / w.max(SLOPE_FLOOR).sqrt())
        }
    }

    /// `phi(r)` alone (without its slope).
    #[inline(always)]
    fn phi(&self, r: f64) -> f64 {
        if r <= self.p_r {
            1.0
        } else {
            let y = ((r - self.p_r) * self.inv_span).min(1.0);
            (1.0 - y * y).sqrt()
        }
    }

    /// Mass flow per unit orifice area `K_q(p_u, p_d)`, kg/(s m^2), for `p_u >= p_d > 0`.
    #[inline]
    pub fn k_q(&self, p_u: f64, p_d: f64) -> f64 {
        let r = p_d / p_u;
        let cd = (self.cd0 - self.cd1 / r).max(0.0);
        cd * self.c * p_u * self.phi(r)
    }

    /// The least time, s, the valve fully open takes to move the pressure of `volume`,
    /// m^3, from `p_from` to `p_to`, Pa, at the gas constant and temperature `rt = R T_s`
    /// (J/kg): the integral of `volume dp / (1.4 rt A_max K_q)` (adiabatic filling, the
    /// fastest case; the midpoint rule over 200 steps), fed from the supply to raise it
    /// and exhausting to the atmosphere to lower it. Infinite where `p_to` is outside
    /// `(p_0, p_s)`.
    pub fn swing_time(&self, p_from: f64, p_to: f64, volume: f64, rt: f64) -> f64 {
        const N: usize = 200;
        if !(self.p_0 < p_to && p_to < self.p_s && self.p_0 < p_from && p_from < self.p_s) {
            return f64::INFINITY;
        }
        let dp = (p_to - p_from) / N as f64;
        let mut t = 0.0;
        for i in 0..N {
            let q = p_from + (i as f64 + 0.5) * dp;
            let flow = self.a_max
                * if dp > 0.0 {
                    self.k_q(self.p_s, q)
                } else {
                    self.k_q(q, self.p_0)
                };
            if flow.is_nan() || flow <= 0.0 {
                return f64::INFINITY;
            }
            t += volume * dp.abs() / (1.4 * rt * flow);
        }
        t
    }

    /// `K_q` with its partial derivatives `(K_q, dK_q/dp_u, dK_q/dp_d)`.
    #[inline]
    pub fn k_q_with_slopes(&self, p_u: f64, p_d: f64) -> (f64, f64, f64) {
        let inv_u = 1.0 / p_u;
        let r = p_d * inv_u;
        let (phi, dphi) = self.flow_function(r);
        let (cd, dcd) = self.discharge(r);
        // K = c p_u g(r), g = cd phi: dK/dp_d = c g'(r), dK/dp_u = c (g - r g'(r)).
        let g = cd * phi;
        let dg = dcd * phi + cd * dphi;
        (self.c * p_u * g, self.c * (g - r * dg), self.c * dg)
    }

    /// Signed mass flow through an orifice of area `area >= 0` from node 1 to node 2,
    /// kg/s: `area K_q(p1, p2)` when `p1 >= p2`, reversed with swapped arguments otherwise.
    #[inline]
    pub fn orifice_flow(&self, area: f64, p1: f64, p2: f64) -> f64 {
        if p1 >= p2 {
            area * self.k_q(p1, p2)
        } else {
            -area * self.k_q(p2, p1)
        }
    }

    /// Valve mass flow into the line `mdot_v(A_u, p_v)`, kg/s (Eq. 5): from the supply when
    /// `A_u > 0`, to the exhaust (negative) when `A_u < 0`. It is `orifice_flow` from the
    /// supply or to the exhaust, arranged for latency (it lies on the plants' RK4 stage
    /// chains), so the two agree to a few ulp: on the supply side the ratio `p_v/p_s` is a
    /// multiplication by `1/p_s` and `C_d1 p_u/p_d` one division by `p_v` (instead of a
    /// division for the ratio followed by a second one for `C_d1/r`); on the exhaust side
    /// `C_d1/r` is a multiplication. Flow against the valve's direction takes `k_q`.
    #[inline(always)]
    pub fn flow(&self, a_u: f64, p_v: f64) -> f64 {
        if a_u >= 0.0 {
            if p_v <= self.p_s {
                let cd = (self.cd0 - self.cd1_ps / p_v).max(0.0);
                a_u * self.c * self.p_s * cd * self.phi(p_v * self.inv_ps)
            } else {
                -a_u * self.k_q(p_v, self.p_s)
            }
        } else if p_v >= self.p_0 {
            let cd = (self.cd0 - self.cd1_p0 * p_v).max(0.0);
            a_u * self.c * p_v * cd * self.phi(self.p_0 / p_v)
        } else {
            -a_u * self.k_q(self.p_0, p_v)
        }
    }

    /// Valve flow and its slope in the port pressure, `(mdot_v, d mdot_v / d p_v)`.
    #[inline]
    pub fn flow_with_slope(&self, a_u: f64, p_v: f64) -> (f64, f64) {
        if a_u >= 0.0 {
            if self.p_s >= p_v {
                let (k, _, dk_dd) = self.k_q_with_slopes(self.p_s, p_v);
                (a_u * k, a_u * dk_dd)
            } else {
                let (k, dk_du, _) = self.k_q_with_slopes(p_v, self.p_s);
                (-a_u * k, -a_u * dk_du)
            }
        } else {
            let area = -a_u;
            if p_v >= self.p_0 {
                let (k, dk_du, _) = self.k_q_with_slopes(p_v, self.p_0);
                (-area * k, -area * dk_du)
            } else {
                let (k, _, dk_dd) = self.k_q_with_slopes(self.p_0, p_v);
                (area * k, area * dk_dd)
            }
        }
    }

    /// Effective orifice area for a valve voltage, `A_u(u) = A_max clamp((u - 5)/5, -1, 1)`.
    #[inline]
    pub fn area_from_voltage(&self, u: f64) -> f64 {
        self.a_max * ((u - U_NEUTRAL) / (U_MAX - U_NEUTRAL)).clamp(-1.0, 1.0)
    }

    /// Valve voltage for a wanted area (the inverse map of Eq. 26), saturated to [0, 10] V.
    #[inline]
    pub fn voltage_from_area(&self, a_u: f64) -> f64 {
        (U_NEUTRAL + (U_MAX - U_NEUTRAL) * a_u / self.a_max).clamp(U_MIN, U_MAX)
    }

    /// The command that makes the wanted mass flow `q_d`, kg/s, against the pressure
    /// `p_port`, Pa, at the valve's port (step 5 of the DSC, Eq. 26, and the last step of
    /// every law that commands a flow): the orifice area `A_u = q_d / K_q(p_s, p_port)` for
    /// `q_d > 0`, else `q_d / K_q(p_port, p_0)`, saturated to `[-A_max, A_max]`, and its
    /// voltage. Where the wanted direction has no pressure difference (`K_q = 0`) the
    /// valve opens fully that way; a NaN flow closes it and counts as saturated.
    #[inline(always)]
    pub fn command(&self, q_d: f64, p_port: f64) -> ValveCommand {
        let k = if q_d > 0.0 {
            self.k_q(self.p_s, p_port.min(self.p_s))
        } else {
            self.k_q(p_port.max(self.p_0), self.p_0)
        };
        let wanted = if k > 0.0 {
            q_d / k
        } else {
            q_d.signum() * f64::INFINITY
        };
        let a_u = if wanted.is_nan() {
            0.0
        } else {
            wanted.clamp(-self.a_max, self.a_max)
        };
        ValveCommand {
            q_d,
            a_u,
            u: self.voltage_from_area(a_u),
            saturated: wanted.is_nan() || wanted.abs() >= self.a_max,
        }
    }
}

/// A valve command: the wanted mass flow, the orifice area and the voltage that make it,
/// and whether the valve's limit cut it (`Valve::command`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveCommand {
    /// Wanted valve mass flow, kg/s (Eq. 25 for the DSC).
    pub q_d: f64,
    /// Commanded orifice area after saturation, m^2.
    pub a_u: f64,
    /// Valve voltage, V.
    pub u: f64,
    /// Whether the command hit the valve's limit.
    pub saturated: bool,
}

impl ValveCommand {
    /// The neutral valve: no flow, closed, 5 V.
    pub const NEUTRAL: Self = Self {
        q_d: 0.0,
        a_u: 0.0,
        u: U_NEUTRAL,
        saturated: false,
    };
}

/// `K_q(p_u, p_d)` of the valve of `p` (see `Valve::k_q`).
pub fn k_q(p: &PlantParams, p_u: f64, p_d: f64) -> f64 {
    Valve::new(p).k_q(p_u, p_d)
}

/// `(K_q, dK_q/dp_u, dK_q/dp_d)` of the valve of `p` (see `Valve::k_q_with_slopes`).
pub fn k_q_with_slopes(p: &PlantParams, p_u: f64, p_d: f64) -> (f64, f64, f64) {
    Valve::new(p).k_q_with_slopes(p_u, p_d)
}

/// Signed orifice flow of the valve of `p` (see `Valve::orifice_flow`).
pub fn orifice_flow(p: &PlantParams, area: f64, p1: f64, p2: f64) -> f64 {
    Valve::new(p).orifice_flow(area, p1, p2)
}

/// Valve mass flow into the line (see `Valve::flow`).
pub fn valve_flow(p: &PlantParams, a_u: f64, p_v: f64) -> f64 {
    Valve::new(p).flow(a_u, p_v)
}

/// Valve flow and its slope in the port pressure (see `Valve::flow_with_slope`).
pub fn valve_flow_with_slope(p: &PlantParams, a_u: f64, p_v: f64) -> (f64, f64) {
    Valve::new(p).flow_with_slope(a_u, p_v)
}

/// Effective orifice area for a valve voltage (see `Valve::area_from_voltage`).
pub fn area_from_voltage(p: &PlantParams, u: f64) -> f64 {
    Valve::new(p).area_from_voltage(u)
}

/// Valve voltage for a wanted area (see `Valve::voltage_from_area`).
pub fn voltage_from_area(p: &PlantParams, a_u: f64) -> f64 {
    Valve::new(p).voltage_from_area(a_u)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> PlantParams {
        PlantParams::default()
    }

    /// `flow` is `orifice_flow` from the supply or to the exhaust with the operations
    /// reordered: they agree to a few ulp in both directions, choked and subsonic, against
    /// the valve's direction, at the area limits and with a sagging supply (whose folded
    /// constants must follow `p_s`).
    #[test]
    fn flow_agrees_with_the_orifice_form() {
        let p = params();
        let nominal = Valve::new(&p);
        let orifice = |valve: &Valve, a_u: f64, p_v: f64| {
            if a_u >= 0.0 {
                valve.orifice_flow(a_u, valve.p_s, p_v)
            } else {
                -valve.orifice_flow(-a_u, p_v, valve.p_0)
            }
        };
        let mut checked = 0;
        for valve in [
            nominal,
            nominal.with_supply(4.2e5),
            nominal.with_supply(6.9e5),
        ] {
            for i in 0..=40 {
                let a_u = p.A_max * (i as f64 / 20.0 - 1.0);
                for j in 0..=400 {
                    let p_v = 0.4e5 + 7.0e5 * j as f64 / 400.0;
                    let (slow, fast) = (orifice(&valve, a_u, p_v), valve.flow(a_u, p_v));
                    // Rounding of C_d = C_d0 - C_d1/r is relative to its terms (C_d
                    // cancels near small ratios), so the bound is a_u c p_u C_d0 eps-scale.
                    let scale = a_u.abs() * valve.c * p_v.max(valve.p_s) * valve.cd0;
                    assert!(
                        (fast - slow).abs() <= 4e-16 * (slow.abs() + 8.0 * scale),
                        "a_u {a_u} p_v {p_v}: fast {fast} slow {slow}"
                    );
                    checked += (slow != 0.0) as usize;
                }
            }
        }
        assert!(
            checked > 30_000,
            "too few non-zero flows compared: {checked}"
        );
        // With the supply and exhaust as the port pressure both are exactly zero.
        assert_eq!(nominal.flow(p.A_max, p.p_s), 0.0);
        assert_eq!(nominal.flow(-p.A_max, p.p_0), 0.0);
    }

    #[test]
    fn closed_valve_passes_no_flow() {
        let p = params();
        for p_v in [0.5e5, 1e5, 3e5, 6e5, 7e5] {
            assert_eq!(valve_flow(&p, 0.0, p_v), 0.0);
        }
        // Continuous at A_u = 0 from both sides.
        let eps = 1e-15;
        assert!(valve_flow(&p, eps, 3e5).abs() < 1e-11);
        assert!(valve_flow(&p, -eps, 3e5).abs() < 1e-11);
    }

    #[test]
    fn flow_vanishes_continuously_at_equal_pressures() {
        let p = params();
        let a = p.A_max;
        // Charging towards p_s and exhausting towards p_0, from both sides.
        for (centre, sign) in [(p.p_s, 1.0), (p.p_0, -1.0)] {
            assert_eq!(valve_flow(&p, sign * a, centre), 0.0);
            let mut last = f64::INFINITY;
            for d in [1e3, 1e2, 1e1, 1.0, 1e-2] {
                let below = valve_flow(&p, sign * a, centre - d).abs();
                let above = valve_flow(&p, sign * a, centre + d).abs();
                assert!(below < last && above < last);
                last = below.max(above);
            }
            assert!(last < 1e-6, "flow near equality {last}");
        }
    }

    #[test]
    fn choked_and_subsonic_branches_meet_at_critical_ratio() {
        let p = params();
        let p_u = 6e5;
        let p_d = p.p_r * p_u;
        let below = k_q(&p, p_u, p_d * (1.0 - 1e-12));
        let above = k_q(&p, p_u, p_d * (1.0 + 1e-12));
        assert!((below - above).abs() < 1e-9 * below);
        // Choked value by hand: C_d(1/p_r) C_1 p_u / sqrt(T_s).
        let hand = (1.099 - 0.1075 / 0.29) * 0.0404 * 6e5 / 300f64.sqrt();
        assert!((k_q(&p, p_u, p_d) - hand).abs() < 1e-9 * hand);
    }

    #[test]
    fn reversal_swaps_arguments() {
        let p = params();
        let a = 1e-6;
        // Port above supply while charging: flow goes back into the supply.
        let back = valve_flow(&p, a, 6.5e5);
        assert!(back < 0.0);
        assert!((back + a * k_q(&p, 6.5e5, 6e5)).abs() < 1e-18);
        // Port below ambient while exhausting: air comes in from the exhaust.
        let inflow = valve_flow(&p, -a, 0.8e5);
        assert!(inflow > 0.0);
        assert!((inflow - a * k_q(&p, 1e5, 0.8e5)).abs() < 1e-18);
    }

    #[test]
    fn a_max_matches_rated_flow() {
        // MPYE-5-M5: 100 l/min (ANR, rho = 1.185 kg/m^3) from 7 to 6 bar abs; docs/model.md
        // (section 3) derives A_max = 2.0e-6 m^2 from it by Eq. 5.
        let p = params();
        let mdot = p.A_max * k_q(&p, 7e5, 6e5);
        let rated = 100.0 / 60_000.0 * 1.185;
        assert!((mdot / rated - 1.0).abs() < 0.1, "{mdot} vs {rated}");
    }

    #[test]
    fn slopes_match_finite_differences() {
        let p = params();
        for a_u in [p.A_max, 0.3 * p.A_max, -p.A_max, -0.5 * p.A_max] {
            for p_v in [0.9e5, 1.2e5, 2e5, 3e5, 4.5e5, 5.8e5, 6.2e5] {
                let (f, slope) = valve_flow_with_slope(&p, a_u, p_v);
                assert!((f - valve_flow(&p, a_u, p_v)).abs() <= 1e-14 * f.abs());
                let h = 1.0;
                let fd = (valve_flow(&p, a_u, p_v + h) - valve_flow(&p, a_u, p_v - h)) / (2.0 * h);
                assert!(
                    (fd - slope).abs() < 1e-4 * slope.abs().max(1e-12),
                    "a_u {a_u} p_v {p_v}: fd {fd} analytic {slope}"
                );
            }
        }
    }

    #[test]
    fn voltage_map_round_trips() {
        let p = params();
        for u in [0.0, 1.5, 5.0, 7.25, 10.0] {
            let a = area_from_voltage(&p, u);
            assert!((voltage_from_area(&p, a) - u).abs() < 1e-12);
        }
        assert_eq!(area_from_voltage(&p, 12.0), p.A_max);
        assert_eq!(voltage_from_area(&p, -3.0 * p.A_max), 0.0);
    }
}
