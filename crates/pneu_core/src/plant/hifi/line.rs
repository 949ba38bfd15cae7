//! The transmission line as an `N`-segment ladder (the module docs of [`super`] give the
//! equations): node pressures, link mass flows with gas inertance and laminar wall
//! friction, and the optional frequency-dependent friction (Zielke 1968, Trikha 1975).

use super::HiFiParams;
use crate::params::PlantParams;

/// Trikha's (1975) weights `m_k` of the exponential approximation of Zielke's weighting
/// function.
pub const TRIKHA_M: [f64; 3] = [40.0, 8.1, 1.0];
/// Trikha's (1975) dimensionless decay rates `n_k` (in units of `nu/r^2`).
pub const TRIKHA_N: [f64; 3] = [8000.0, 200.0, 26.4];

/// The line's constants, built once from the plant parameters and the options.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Line {
    /// Number of segments `N`.
    pub n: usize,
    /// Gas inertance on (link flows are states).
    pub inertance: bool,
    /// Frequency-dependent friction on (three weighting states per link).
    pub correction: bool,
    /// `R T_s / (V_l/N)`, Pa/kg: a node's pressure rate per unit net mass flow.
    pub k_node: f64,
    /// `1/L = A_l/dz`, 1/m.
    pub inv_l: f64,
    /// Link resistance times pressure, `R_j p_j = 32 mu dz R T_s/(A_l D_l^2)`, Pa^2 s/kg.
    pub kappa_r: f64,
    /// Link conductance per pressure, `1/(R_j p_j)`, kg/(s Pa^2).
    pub c_g: f64,
    /// `nu/r^2` times pressure, `mu R T_s / r^2`, Pa/s.
    pub nu_r2_p: f64,
}

impl Line {
    /// The line of `params` discretized as `hifi` says (both already validated).
    pub fn new(params: &PlantParams, hifi: &HiFiParams) -> Self {
        let dz = params.L_l / hifi.n_segments;
        let rt = params.R * params.T_s;
        // Eq. 3's form A_l D_l^2/32 of the Hagen-Poiseuille pi D_l^4/128, so that the
        // ladder's total resistance equals the lumped one also when A_l != pi D_l^2/4.
        let kappa_r = 32.0 * params.mu * dz * rt / (params.A_l * params.D_l * params.D_l);
        let r = 0.5 * params.D_l;
        Self {
            n: hifi.n_segments as usize,
            inertance: hifi.inertance == 1.0,
            correction: hifi.friction_correction == 1.0,
            k_node: rt * hifi.n_segments / params.V_l,
            inv_l: params.A_l / dz,
            kappa_r,
            c_g: 1.0 / kappa_r,
            nu_r2_p: params.mu * rt / (r * r),
        }
    }

    /// Number of line states after the nodes: `N` flows with inertance, `3 N` weighting
    /// states with the friction correction.
    pub fn extra_states(&self) -> usize {
        (if self.inertance { self.n } else { 0 }) + if self.correction { 3 * self.n } else { 0 }
    }

    /// Rates of the ladder: `dnodes` (node pressures) and `drest` (link flows and
    /// weighting states) from `nodes` and `rest`, with `inflow` the valve's flow into node
    /// 1 and `p_a` the chamber downstream of link `N`. Returns the flow of link `N` into
    /// the chamber, `mdot_a`, kg/s.
    #[inline(always)]
    pub fn rates(
        &self,
        mut inflow: f64,
        nodes: &[f64],
        rest: &[f64],
        p_a: f64,
        dnodes: &mut [f64],
        drest: &mut [f64],
    ) -> f64 {
        let n = self.n;
        let downstream = nodes.iter().skip(1).chain(std::iter::once(&p_a));
        let links = nodes.iter().zip(downstream).zip(dnodes.iter_mut());
        if !self.inertance {
            // RC ladder: each link's flow is algebraic.
            for ((&pj, &pk), dpj) in links {
                let m = self.c_g * pj * (pj - pk);
                *dpj = self.k_node * (inflow - m);
                inflow = m;
            }
        } else if !self.correction {
            let (Some((flows, _)), Some((dflows, _))) =
                (rest.split_at_checked(n), drest.split_at_mut_checked(n))
            else {
                return inflow;
            };
            for (((&pj, &pk), dpj), (&m, dm)) in links.zip(flows.iter().zip(dflows.iter_mut())) {
                *dm = (pj - pk - self.kappa_r / pj * m) * self.inv_l;
                *dpj = self.k_node * (inflow - m);
                inflow = m;
            }
        } else {
            let (Some((flows, z)), Some((dflows, dz))) =
                (rest.split_at_checked(n), drest.split_at_mut_checked(n))
            else {
                return inflow;
            };
            let zs = z.chunks_exact(3).zip(dz.chunks_exact_mut(3));
            for ((((&pj, &pk), dpj), (&m, dm)), (zj, dzj)) in
                links.zip(flows.iter().zip(dflows.iter_mut())).zip(zs)
            {
                let inv_p = 1.0 / pj;
                let zsum: f64 = zj.iter().sum();
                let acc = (pj - pk - self.kappa_r * inv_p * (m + 0.5 * zsum)) * self.inv_l;
                *dm = acc;
                let decay = self.nu_r2_p * inv_p;
                for (((&zk, dzk), &mk), &nk) in
                    zj.iter().zip(dzj.iter_mut()).zip(&TRIKHA_M).zip(&TRIKHA_N)
                {
                    *dzk = mk * acc - nk * decay * zk;
                }
                *dpj = self.k_node * (inflow - m);
                inflow = m;
            }
        }
        inflow
    }

    /// Link mass flows `mdot_1..mdot_N` into `out` (the states with inertance,
    /// Hagen-Poiseuille of the node pressures without), kg/s.
    pub fn link_flows(&self, nodes: &[f64], flows: &[f64], p_a: f64, out: &mut [f64]) {
        if self.inertance {
            for (o, &m) in out.iter_mut().zip(flows) {
                *o = m;
            }
        } else {
            let downstream = nodes.iter().copied().skip(1).chain(std::iter::once(p_a));
            for ((o, &pj), pk) in out.iter_mut().zip(nodes).zip(downstream) {
                *o = self.c_g * pj * (pj - pk);
            }
        }
    }

    /// The line's share of the stiffest rate (1/s): the wave bound (Gershgorin on the
    /// link-space ladder, with `k_a` the chamber's pressure rate per unit mass flow) and
    /// the real rates (link damping and the weighting's fastest decay with inertance; the
    /// RC ladder's relaxation without), at the pressure range `[p_min, p_max]`.
    pub fn stiffness(&self, k_a: f64, p_min: f64, p_max: f64) -> (f64, f64) {
        let kn = self.k_node;
        let interior = match self.n {
            1 => 0.0,
            2 => 3.0 * kn,
            _ => 4.0 * kn,
        };
        let last = k_a + if self.n > 1 { 2.0 * kn } else { kn };
        let structure = interior.max(last);
        if self.inertance {
            let wave = (structure * self.inv_l).sqrt();
            let damping = self.kappa_r / p_min * self.inv_l;
            let real = if self.correction {
                let m_sum: f64 = TRIKHA_M.iter().sum();
                damping * (1.0 + 0.5 * m_sum) + TRIKHA_N[0] * self.nu_r2_p / p_min
            } else {
                damping
            };
            (wave, real)
        } else {
            let g = self.c_g * (2.0 * p_max - p_min).max(p_max);
            (0.0, 0.0f64.max(structure * g))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trikha_weights_give_the_laminar_four_thirds_inertance() {
        // int_0^inf W(tau) dtau = 1/12 for Zielke's laminar weighting function (the
        // parabolic profile's momentum makes the low-frequency inertance 4/3 of plug flow).
        let integral: f64 = TRIKHA_M.iter().zip(&TRIKHA_N).map(|(m, n)| m / n).sum();
        assert!((integral - 1.0 / 12.0).abs() < 2e-3 / 12.0, "{integral}");
    }

    #[test]
    fn total_resistance_matches_lumped_conductance() {
        let p = PlantParams::default();
        for n in [1.0, 7.0, 20.0] {
            let h = HiFiParams {
                n_segments: n,
                ..HiFiParams::default()
            };
            let line = Line::new(&p, &h);
            let pr = 3e5;
            let total = n * line.kappa_r / pr;
            let lumped = 1.0 / (p.line_conductance_coeff() * pr);
            assert!((total / lumped - 1.0).abs() < 1e-12);
        }
    }
}
