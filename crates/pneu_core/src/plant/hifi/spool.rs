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
    /// Relative half-width of the laminar band around equal pressures.
    pub band: f64,
}

impl Spool {
    /// The spool of `valve` with the imperfections of `hifi`.
    pub fn new(valve: &Valve, hifi: &HiFiParams) -> Self {
        Self {
            tau: hifi.spool_tau,
            dead_band: hifi.dead_band,
            a_max: valve.a_max,
            leakage_area: hifi.leakage_area,
            band: hifi.laminar_band,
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
        let b = self.band;
        let mut m = orifice_flow(valve, area, p_1, b);
        let leak = self.leakage_area;
        if leak > 0.0 {
            m += orifice_flow(valve, leak, p_1, b) + orifice_flow(valve, -leak, p_1, b);
        }
        m
    }

    /// Largest pressure sensitivity `|d mdot/d p_1|` of the port flow over the areas
    /// `area_0` and `area_1`, kg/(s Pa).
    pub fn port_slope(&self, valve: &Valve, area_0: f64, area_1: f64, p_1: f64) -> f64 {
        let slope = |a: f64| orifice(valve, a, p_1, self.band).1.abs();
        let mut sl = slope(area_0).max(slope(area_1));
        let leak = self.leakage_area;
        if leak > 0.0 {
            sl += slope(leak) + slope(-leak);
        }
        sl
    }
}

/// The valve's flow (Eq. 5 with E3) and its slope `d mdot/d p_1` at the port pressure
/// `p_1`, linearized within `band` (relative) of equal pressures (supply side for `area > 0`,
/// exhaust side for `area < 0`): the straight line through the flows at the band's edges.
/// Eq. 5's slope is infinite at equal pressures, which no explicit step can follow; the
/// band keeps it finite (a real orifice is laminar there too) and changes the flow only
/// where it is below 5 % of the choked flow.
#[inline]
fn orifice(valve: &Valve, area: f64, p_1: f64, band: f64) -> (f64, f64) {
    match band_line(valve, area, p_1, band) {
        Some(line) => line,
        None => (valve.flow(area, p_1), valve.flow_with_slope(area, p_1).1),
    }
}

/// `orifice`'s flow alone (no slope computed outside the band).
#[inline]
fn orifice_flow(valve: &Valve, area: f64, p_1: f64, band: f64) -> f64 {
    match band_line(valve, area, p_1, band) {
        Some((m, _)) => m,
        None => valve.flow(area, p_1),
    }
}

/// The linearized flow and slope within the laminar band, `None` outside it.
#[inline]
fn band_line(valve: &Valve, area: f64, p_1: f64, band: f64) -> Option<(f64, f64)> {
    let p_eq = if area >= 0.0 { valve.p_s } else { valve.p_0 };
    let half = band * p_eq;
    if area == 0.0 || (p_1 - p_eq).abs() >= half {
        return None;
    }
    let (lo, hi) = (p_eq - half, p_eq + half);
    let (m_lo, m_hi) = (valve.flow(area, lo), valve.flow(area, hi));
    let slope = (m_hi - m_lo) / (hi - lo);
    Some((m_lo + (p_1 - lo) * slope, slope))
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

    #[test]
    fn the_laminar_band_is_continuous_and_keeps_the_slope_finite() {
        const BAND: f64 = 1e-3;
        let valve = Valve::new(&PlantParams::default());
        for (area, p_eq) in [(2e-6, valve.p_s), (-2e-6, valve.p_0)] {
            let half = BAND * p_eq;
            for edge in [p_eq - half, p_eq + half] {
                let (inside, _) = orifice(&valve, area, edge + 1e-6 * (p_eq - edge).signum(), BAND);
                let outside = valve.flow(area, edge);
                assert!((inside - outside).abs() < 1e-6 * outside.abs().max(1e-12));
            }
            let (m_eq, slope) = orifice(&valve, area, p_eq, BAND);
            assert!(slope.is_finite() && slope < 0.0, "{slope}");
            // Nearly no flow at equal pressures (the band's line crosses zero there).
            assert!(
                m_eq.abs() < 0.05 * valve.flow(area, 0.5 * p_eq).abs(),
                "{m_eq}"
            );
            // Outside the band the flow is Eq. 5's.
            let p = 0.9 * p_eq + 0.1 * if area > 0.0 { 3e5 } else { 2e5 };
            assert_eq!(orifice_flow(&valve, area, p, BAND), valve.flow(area, p));
        }
    }
}
