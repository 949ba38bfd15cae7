//! The valve spool: the command sets a target position, the spool follows with a
//! first-order lag (integrated exactly, the command being held over a period), and a dead
//! band (spool overlap) maps its position to the orifice area; a leakage orifice is always
//! open to the supply and to the exhaust.

use super::HiFiParams;
use crate::valve::{Valve, U_MAX, U_NEUTRAL};

/// The spool's constants.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Spool {
    /// Time constant of the lag, s (0: no lag).
    pub tau: f64,
    /// Dead band as a fraction of the +-5 V span.
    pub dead_band: f64,
    /// Largest orifice area `A_max`, m^2.
    pub a_max: f64,
    /// Leakage orifice area, m^2.
    pub leakage_area: f64,
}

impl Spool {
    /// The spool of `valve` with the imperfections of `hifi`.
    pub fn new(valve: &Valve, hifi: &HiFiParams) -> Self {
        Self {
            tau: hifi.spool_tau,
            dead_band: hifi.dead_band,
            a_max: valve.a_max,
            leakage_area: hifi.leakage_area,
        }
    }

    /// Target position for a valve voltage, `clamp((u - 5)/5, -1, 1)`.
    #[inline]
    pub fn target(&self, u: f64) -> f64 {
        ((u - U_NEUTRAL) / (U_MAX - U_NEUTRAL)).clamp(-1.0, 1.0)
    }

    /// Orifice area at position `s`, m^2: `A_max db(s)` with the dead band `db(s) =
    /// sign(s) max(|s| - d, 0)/(1 - d)` (so that +-1 still gives +-A_max).
    #[inline]
    pub fn area(&self, s: f64) -> f64 {
        let d = self.dead_band;
        let open = ((s.abs() - d).max(0.0) / (1.0 - d)).min(1.0);
        self.a_max * open.copysign(s)
    }

    /// Position after `t` from `s0` towards `target` (exact first-order lag).
    #[inline]
    pub fn after(&self, s0: f64, target: f64, t: f64) -> f64 {
        if self.tau > 0.0 {
            target + (s0 - target) * (-t / self.tau).exp()
        } else {
            target
        }
    }

    /// Valve and leakage flow into the port at `p_1`, kg/s, with the spool area `area`.
    #[inline]
    pub fn port_flow(&self, valve: &Valve, area: f64, p_1: f64) -> f64 {
        let mut m = valve.flow(area, p_1);
        let leak = self.leakage_area;
        if leak > 0.0 {
            m += valve.flow(leak, p_1) + valve.flow(-leak, p_1);
        }
        m
    }

    /// Largest pressure sensitivity `|d mdot/d p_1|` of the port flow over the areas
    /// `area_0` and `area_1`, kg/(s Pa).
    pub fn port_slope(&self, valve: &Valve, area_0: f64, area_1: f64, p_1: f64) -> f64 {
        let slope = |a: f64| valve.flow_with_slope(a, p_1).1.abs();
        let mut sl = slope(area_0).max(slope(area_1));
        let leak = self.leakage_area;
        if leak > 0.0 {
            sl += slope(leak) + slope(-leak);
        }
        sl
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::PlantParams;

    #[test]
    fn dead_band_map() {
        let h = HiFiParams {
            dead_band: 0.2,
            ..HiFiParams::default()
        };
        let valve = Valve::new(&PlantParams::default());
        let sp = Spool::new(&valve, &h);
        let a_max = valve.a_max;
        assert_eq!(sp.area(sp.target(5.5)), 0.0);
        assert_eq!(sp.area(sp.target(4.01)), 0.0);
        assert!((sp.area(sp.target(10.0)) - a_max).abs() < 1e-20);
        assert!((sp.area(sp.target(0.0)) + a_max).abs() < 1e-20);
        // Halfway between the band's edge (6 V) and 10 V: half the area.
        assert!((sp.area(sp.target(8.0)) - 0.5 * a_max).abs() < 1e-18);
    }

    #[test]
    fn lag_is_exact() {
        let h = HiFiParams {
            spool_tau: 0.01,
            ..HiFiParams::default()
        };
        let sp = Spool::new(&Valve::new(&PlantParams::default()), &h);
        let s = sp.after(0.0, 1.0, 0.01);
        assert!((s - (1.0 - (-1.0f64).exp())).abs() < 1e-15);
        // Two half periods compose to one period.
        let half = sp.after(sp.after(0.2, -0.6, 0.004), -0.6, 0.004);
        assert!((half - sp.after(0.2, -0.6, 0.008)).abs() < 1e-15);
    }
}
