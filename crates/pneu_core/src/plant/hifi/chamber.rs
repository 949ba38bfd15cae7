//! Chamber A with polytropic charging, discharging and piston work (Richer & Hurmuzlu
//! 2000): `dp_a/dt = (R T_s/V_a)(alpha_in mdot_in - alpha_out mdot_out) - alpha_work
//! (p_a/V_a) A_a v`, `mdot_in/out` the positive and negative parts of the line's flow into
//! the chamber. With all alphas 1 it is the paper's Eq. 2 and `p V` is conserved.

use super::HiFiParams;
use crate::params::PlantParams;

/// The chamber's constants.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Chamber {
    /// `R T_s`, J/kg.
    pub rt: f64,
    /// `V_a0 + A_a L_c/2`, so that `V_a(x) = v_a_mid + A_a x`, m^3.
    pub v_a_mid: f64,
    /// Piston area `A_a`, m^2.
    pub a_a: f64,
    /// Polytropic coefficients of charging, discharging and the piston work.
    pub alpha_in: f64,
    /// See `alpha_in`.
    pub alpha_out: f64,
    /// See `alpha_in`.
    pub alpha_work: f64,
}

impl Chamber {
    /// The chamber of `params` with the polytropic coefficients of `hifi`.
    pub fn new(params: &PlantParams, hifi: &HiFiParams) -> Self {
        Self {
            rt: params.R * params.T_s,
            v_a_mid: params.V_a0 + 0.5 * params.A_a * params.L_c,
            a_a: params.A_a,
            alpha_in: hifi.alpha_in,
            alpha_out: hifi.alpha_out,
            alpha_work: hifi.alpha_work,
        }
    }

    /// Largest polytropic coefficient of the mass terms.
    pub fn alpha_mass(&self) -> f64 {
        self.alpha_in.max(self.alpha_out)
    }

    /// `dp_a/dt`, Pa/s, with `mdot_a` the line's flow into the chamber, at piston `(x, v)`.
    #[inline(always)]
    pub fn rate(&self, p_a: f64, mdot_a: f64, x: f64, v: f64) -> f64 {
        let v_a = self.v_a_mid + self.a_a * x;
        let mass = if mdot_a >= 0.0 {
            self.alpha_in * mdot_a
        } else {
            self.alpha_out * mdot_a
        };
        (self.rt * mass - self.alpha_work * self.a_a * p_a * v) / v_a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The chamber law of Richer & Hurmuzlu, term by term: charging scales the mass term by
    /// `alpha_in`, discharging by `alpha_out`, the piston work by `alpha_work`.
    #[test]
    fn polytropic_chamber_terms() {
        let p = PlantParams::default();
        let c = Chamber::new(&p, &HiFiParams::default());
        let rt = p.R * p.T_s;
        let v_a = p.chamber_volume(0.01);
        for (mdot, p_a, v) in [(1e-4, 3.0e5, 0.0), (-1e-4, 3.0e5, 0.0), (0.0, 3.0e5, 0.2)] {
            let alpha = if mdot > 0.0 { 1.4 } else { 1.0 };
            let want = (alpha * rt * mdot - 1.2 * p_a * p.A_a * v) / v_a;
            let got = c.rate(p_a, mdot, 0.01, v);
            assert!(
                (got - want).abs() < 1e-9 * want.abs().max(1.0),
                "{got} {want}"
            );
        }
        // Isothermal, no motion: p V is conserved, dp/dt = R T mdot / V.
        let iso = Chamber::new(&p, &HiFiParams::lumped_equivalent());
        let got = iso.rate(3e5, 1e-4, 0.01, 0.0);
        assert!((got - rt * 1e-4 / v_a).abs() < 1e-9 * got.abs());
    }
}
