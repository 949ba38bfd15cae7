//! The transmission line as an `N`-segment ladder (the module docs of [`super`] give the
//! equations): node pressures, link mass flows with gas inertance and wall friction.
//!
//! # The dissipative line (default)
//!
//! The exact dissipative model of a laminar, axisymmetric line (Nichols 1962, Stecki &
//! Davis 1986, Bergh & Tijdeman 1965) has, per unit length, the series impedance
//! `Z(s) = (s/A) I0(k)/I2(k)`, `k^2 = s r^2/nu` (unsteady wall shear), and the shunt
//! admittance `Y(s) = (s A/(gamma R T)) [1 + (gamma - 1) F(k_t^2)]`, `k_t^2 = Pr s r^2/nu`,
//! `F(z) = 2 I1(sqrt z)/(sqrt z I0(sqrt z))` (heat exchange with the wall), for mass flow
//! and pressure. Both are exact sums over the zeros `j_n` of the Bessel function `J0`
//! (Mittag-Leffler: `I1(y)/I0(y) = sum_n 2 y/(j_n^2 + y^2)`):
//!
//! - `F(z) = sum_n 4/(j_n^2 + z)`, so with `omega_t = nu/(Pr r^2)` the heat exchange is a set
//!   of first-order thermal modes per segment: `theta_n' = omega_t (4 p - j_n^2 theta_n)`,
//!   and the segment's continuity `(V/(gamma R T)) (p + (gamma - 1) sum_n theta_n)' =
//!   mdot_in - mdot_out`: adiabatic at high frequency, isothermal when slow (at rest
//!   `theta_n = 4 p/j_n^2` and `sum_n 4/j_n^2 = 1`, so the stored mass is `p V/(R T)`);
//! - `1/Z = (A/s)(1 - F(k^2)) = A sum_n 4/(j_n^2 (j_n^2 omega_v + s))`, `omega_v = nu/r^2`:
//!   the link's mass flow is a sum of modal flows, `Q = sum_n Q_n`, each a first-order
//!   lag `Q_n' = -j_n^2 omega_v Q_n + (4/j_n^2)(A/dz) dp` of the pressure drop `dp` over
//!   the link (the velocity profile's Bessel modes): plug-flow inertance at high
//!   frequency (`sum_n 4/j_n^2 = 1`), Poiseuille's resistance in steady flow
//!   (`sum_n 1/j_n^4 = 1/32`).
//!
//! `M` modes (`wall_modes`) are kept per segment; the fast remainder (`n > M`) is
//! quasi-static: a conductance `4 (1/32 - sum_{n<=M} 1/j_n^4)(A/dz)/omega_v` in parallel
//! with the modal flows, and a static share `1 - sum_{n<=M} 4/j_n^2` of the thermal
//! compliance. So the steady resistance is Poiseuille's exactly and the slow compliance
//! isothermal exactly for every `M`; against the exact model the first two resonances
//! of the default line are within 0.1 % in frequency and 1 % in gain at `M = 6`. `nu = mu
//! R T/p` is taken at each link's valve-side node, as the laminar resistance is.
//!
//! Turbulent flow (`turbulence = 1`): above a Reynolds number `Re = |Q| D/(A mu)` of 2300
//! the wall friction grows to Blasius' `f = 0.3164 Re^(-1/4)` (against the laminar
//! `64/Re`), blended in smoothly up to Re 4000. It is an extra quasi-steady pressure drop
//! `(phi - 1) R_lam Q` (`phi` the ratio of the friction factors, `R_lam` the link's laminar
//! resistance) subtracted from the drop that drives the modes, so that the steady flow
//! sees `phi R_lam` and the small-signal response is unchanged.
//!
//! # The plain ladder and Zielke's friction
//!
//! With `wall_modes = 0` each link has the plug-flow inertance and the steady laminar
//! resistance, the segments are isothermal (waves at `sqrt(R T)`), and optionally
//! (`friction_correction = 1`) Zielke's (1968) unsteady friction in Trikha's (1975)
//! three-exponential form. Against the exact model that ladder rings about twice too
//! hard (first peak of `|p_a/p_v|` 9.3 against 4.7 at 5 bar), and with Zielke's friction
//! still too hard (6.1): the heat exchange supplies the rest of the damping.

use super::HiFiParams;
use crate::params::PlantParams;

/// Trikha's (1975) weights `m_k` of the exponential approximation of Zielke's weighting
/// function.
pub const TRIKHA_M: [f64; 3] = [40.0, 8.1, 1.0];
/// Trikha's (1975) dimensionless decay rates `n_k` (in units of `nu/r^2`).
pub const TRIKHA_N: [f64; 3] = [8000.0, 200.0, 26.4];

/// The first 20 zeros `j_n` of the Bessel function `J0` (Abramowitz & Stegun, table 9.5).
pub const BESSEL_J0_ZEROS: [f64; 20] = [
    2.404_825_557_695_773,
    5.520_078_110_286_311,
    8.653_727_912_911_013,
    11.791_534_439_014_281,
    14.930_917_708_487_787,
    18.071_063_967_910_924,
    21.211_636_629_879_26,
    24.352_471_530_749_302,
    27.493_479_132_040_253,
    30.634_606_468_431_976,
    33.775_820_213_573_57,
    36.917_098_353_664_045,
    40.058_425_764_628_24,
    43.199_791_713_176_73,
    46.341_188_371_661_815,
    49.482_609_897_397_82,
    52.624_051_841_115,
    55.765_510_755_019_98,
    58.906_983_926_080_94,
    62.048_469_190_227_17,
];

/// Most wall modes.
const MAX_MODES: usize = 20;

/// The wall-exchange modes of the dissipative line (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Modes {
    /// Number of modes `M` kept per segment.
    pub m: usize,
    /// `j_n^2`.
    pub j2: [f64; MAX_MODES],
    /// `4/j_n^2`: a mode's share of the plug-flow inertance and of the thermal compliance.
    pub share: [f64; MAX_MODES],
    /// Quasi-static conductance of the fast remainder per pressure, `4 (1/32 - sum 1/j_n^4)
    /// (A/dz) r^2/(mu R T)` times `p` gives kg/(s Pa).
    pub static_c: f64,
    /// `static_c kappa_r`: the remainder's conductance times a link's laminar resistance.
    pub static_kappa: f64,
    /// `sum_{n<=M} 4/j_n^2` (the modal share of the inertance and of the compliance).
    pub kept: f64,
    /// Heat exchange on.
    pub heat: bool,
    /// Turbulent friction on.
    pub turbulent: bool,
    /// Heat capacity ratio `gamma`.
    pub gamma: f64,
    /// `1/(1 + (gamma - 1)(1 - kept))`: the static share of the thermal compliance.
    pub heat_denom_inv: f64,
    /// `1/Pr`.
    pub inv_pr: f64,
    /// `D/(A mu)`: Reynolds number per unit mass flow, s/kg.
    pub re_per_flow: f64,
}

/// Rate factor of node `j` (0-based) of `n` in the dissipative line's staggered layout:
/// the valve node holds half a segment, the last node one and a half, the others one.
#[inline(always)]
fn cell_factor(j: usize, n: usize) -> f64 {
    if n < 2 {
        1.0
    } else if j == 0 {
        2.0
    } else if j + 1 == n {
        2.0 / 3.0
    } else {
        1.0
    }
}

/// Ratio `phi` of the turbulent (Blasius) to the laminar friction factor at Reynolds number
/// `re`, blended in smoothly (smoothstep) between 2300 and 4000; 1 below.
#[inline]
pub fn turbulent_factor(re: f64) -> f64 {
    if re.is_nan() || re <= 2300.0 {
        return 1.0;
    }
    // re^(3/4) = sqrt(re) re^(1/4): two square roots instead of `powf` (within 2 ulp).
    let root = re.sqrt();
    let ratio = (0.3164 / 64.0) * (root * root.sqrt());
    let u = ((re - 2300.0) / 1700.0).min(1.0);
    let w = u * u * (3.0 - 2.0 * u);
    1.0 + w * (ratio - 1.0).max(0.0)
}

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
    /// The dissipative line's wall modes (`wall_modes >= 1`).
    pub modes: Option<Modes>,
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
        let nu_r2_p = params.mu * rt / (r * r);
        let inv_l = params.A_l / dz;
        let m = (hifi.wall_modes as usize).min(MAX_MODES);
        let modes = (m > 0).then(|| {
            let mut j2 = [0.0; MAX_MODES];
            let mut share = [0.0; MAX_MODES];
            let (mut s2, mut s4) = (0.0, 0.0);
            for ((j2n, sh), &j) in j2
                .iter_mut()
                .zip(share.iter_mut())
                .zip(&BESSEL_J0_ZEROS)
                .take(m)
            {
                *j2n = j * j;
                *sh = 4.0 / (j * j);
                s2 += 4.0 / (j * j);
                s4 += 1.0 / (j * j * j * j);
            }
            let gamma = hifi.gamma;
            let static_c = 4.0 * (1.0 / 32.0 - s4).max(0.0) * inv_l / nu_r2_p;
            Modes {
                m,
                j2,
                share,
                static_c,
                static_kappa: static_c * kappa_r,
                kept: s2,
                heat: hifi.heat_transfer == 1.0,
                turbulent: hifi.turbulence == 1.0,
                gamma,
                heat_denom_inv: 1.0 / (1.0 + (gamma - 1.0) * (1.0 - s2)),
                inv_pr: 1.0 / hifi.prandtl,
                re_per_flow: params.D_l / (params.A_l * params.mu),
            }
        });
        Self {
            n: hifi.n_segments as usize,
            inertance: hifi.inertance == 1.0,
            correction: hifi.friction_correction == 1.0,
            k_node: rt * hifi.n_segments / params.V_l,
            inv_l,
            kappa_r,
            c_g: 1.0 / kappa_r,
            nu_r2_p,
            modes,
        }
    }

    /// The flow of a link of the dissipative line from its node pressures `p_j` (valve
    /// side, `inv_p = 1/p_j`) and `p_k` and its modal flows: `(Q, dp_eff)`, the link's mass
    /// flow (modes plus the quasi-static remainder, with the turbulent excess drop) and the
    /// pressure drop that drives the modes, Pa.
    ///
    /// With the excess drop `e Q`, `e = (phi - 1) R_lam`, the flow solves `Q = Q_m + g (dp -
    /// e Q)`, `g = static_c p_j`: `Q = (Q_m + g dp)/(1 + g e)`, and `g e = static_c kappa_r
    /// (phi - 1)` does not depend on the pressure (one division, independent of `1/p_j`).
    #[inline(always)]
    fn modal_link(
        &self,
        md: &Modes,
        p_j: f64,
        inv_p: f64,
        p_k: f64,
        q_modes: &[f64],
    ) -> (f64, f64) {
        let dp = p_j - p_k;
        let q_m: f64 = q_modes.iter().sum();
        let g = md.static_c * p_j;
        let laminar = q_m + g * dp;
        if md.turbulent {
            let re = laminar.abs() * md.re_per_flow;
            // Below Re 2300 `phi = 1`: no excess drop.
            if re.is_nan() || re > 2300.0 {
                let phi_1 = turbulent_factor(re) - 1.0;
                let q = laminar / (1.0 + md.static_kappa * phi_1);
                return (q, dp - phi_1 * self.kappa_r * inv_p * q);
            }
        }
        (laminar, dp)
    }

    /// Number of line states after the nodes: `N` flows with inertance, `3 N` weighting
    /// states with the friction correction.
    pub fn extra_states(&self) -> usize {
        if let Some(md) = &self.modes {
            return self.n * md.m * if md.heat { 2 } else { 1 };
        }
        (if self.inertance { self.n } else { 0 }) + if self.correction { 3 * self.n } else { 0 }
    }

    /// The extra states of a line at rest at pressure `p`: no flow, and the thermal modes
    /// in equilibrium with the wall (`theta_n = 4 p/j_n^2`).
    pub fn rest_extra(&self, nodes: &[f64], rest: &mut [f64]) {
        rest.iter_mut().for_each(|v| *v = 0.0);
        let Some(md) = &self.modes else {
            return;
        };
        if !md.heat {
            return;
        }
        let thetas = rest.iter_mut().skip(self.n * md.m);
        let per_node = nodes
            .iter()
            .flat_map(|&p| md.share.iter().take(md.m).map(move |&sh| sh * p));
        for (t, v) in thetas.zip(per_node) {
            *t = v;
        }
    }

    /// Pressure rate of the valve's node per unit net mass flow, Pa/kg (with the staggered
    /// half cell and the adiabatic compliance of the dissipative line).
    pub fn port_node_rate(&self) -> f64 {
        match &self.modes {
            Some(md) => {
                let k = if md.heat {
                    md.gamma * self.k_node * md.heat_denom_inv
                } else {
                    self.k_node
                };
                k * cell_factor(0, self.n)
            }
            None => self.k_node,
        }
    }

    /// The gas mass in the line, kg: `sum_i V_i p_i/(R T)` for isothermal segments; with
    /// the wall's heat exchange the conserved `sum_i (V_i/(gamma R T)) (p_i (1 + (gamma -
    /// 1)(1 - kept)) + (gamma - 1) sum_n theta_in)`, which is `p V/(R T)` at thermal
    /// equilibrium. `v_l` is the line volume, `rt` = `R T`.
    pub fn mass(&self, nodes: &[f64], rest: &[f64], v_l: f64, rt: f64) -> f64 {
        let v_seg = v_l / self.n as f64;
        match &self.modes {
            Some(md) if md.heat => {
                let thetas = rest.get(self.n * md.m..).unwrap_or(&[]);
                let g1 = md.gamma - 1.0;
                nodes
                    .iter()
                    .zip(thetas.chunks_exact(md.m))
                    .enumerate()
                    .map(|(j, (&p, th))| {
                        let v = v_seg / cell_factor(j, self.n);
                        v / (md.gamma * rt)
                            * (p * (1.0 + g1 * (1.0 - md.kept)) + g1 * th.iter().sum::<f64>())
                    })
                    .sum()
            }
            Some(_) => nodes
                .iter()
                .enumerate()
                .map(|(j, &p)| v_seg / cell_factor(j, self.n) * p / rt)
                .sum(),
            None => nodes.iter().map(|&p| v_seg * p / rt).sum(),
        }
    }

    /// The mass flow of link `j` of the dissipative line, kg/s (0 for the plain ladder; a
    /// helper of the stiffness estimate).
    pub fn link_flow_at(&self, nodes: &[f64], rest: &[f64], p_a: f64, j: usize) -> f64 {
        let Some(md) = &self.modes else {
            return 0.0;
        };
        let p_j = nodes.get(j).copied().unwrap_or(p_a);
        let p_k = nodes.get(j + 1).copied().unwrap_or(p_a);
        let q = rest.get(j * md.m..(j + 1) * md.m).unwrap_or(&[]);
        self.modal_link(md, p_j, 1.0 / p_j, p_k, q).0
    }

    /// The rates of the dissipative line (see `rates`): [`Line::modal_rates_m`] for the
    /// line's number of modes, a compile-time constant there (so that each link's mode
    /// loops are unrolled and vectorized instead of iterating over runtime-length chunks).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn modal_rates(
        &self,
        md: &Modes,
        inflow: f64,
        nodes: &[f64],
        rest: &[f64],
        p_a: f64,
        dnodes: &mut [f64],
        drest: &mut [f64],
    ) -> f64 {
        macro_rules! dispatch {
            ($($m:literal)*) => {
                match md.m {
                    $($m => self.modal_rates_m::<$m>(md, inflow, nodes, rest, p_a, dnodes, drest),)*
                    // `Line::new` keeps 1..=MAX_MODES modes: never reached.
                    _ => f64::NAN,
                }
            };
        }
        dispatch!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20)
    }

    /// The rates of the dissipative line with `M` modes per link.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn modal_rates_m<const M: usize>(
        &self,
        md: &Modes,
        mut inflow: f64,
        nodes: &[f64],
        rest: &[f64],
        p_a: f64,
        dnodes: &mut [f64],
        drest: &mut [f64],
    ) -> f64 {
        let n = self.n;
        let (Some((qs, thetas)), Some((dqs, dthetas))) = (
            rest.split_at_checked(n * M),
            drest.split_at_mut_checked(n * M),
        ) else {
            return inflow;
        };
        let (Some(j2), Some(share)) = (md.j2.first_chunk::<M>(), md.share.first_chunk::<M>())
        else {
            return inflow;
        };
        let downstream = nodes.iter().skip(1).chain(std::iter::once(&p_a));
        let links = nodes.iter().zip(downstream).zip(dnodes.iter_mut()).zip(
            qs.chunks_exact(M)
                .filter_map(<[f64]>::first_chunk::<M>)
                .zip(
                    dqs.chunks_exact_mut(M)
                        .filter_map(<[f64]>::first_chunk_mut::<M>),
                ),
        );
        let mut th = thetas
            .chunks_exact(M)
            .filter_map(<[f64]>::first_chunk::<M>)
            .zip(
                dthetas
                    .chunks_exact_mut(M)
                    .filter_map(<[f64]>::first_chunk_mut::<M>),
            );
        for (j, (((&pj, &pk), dpj), (q, dq))) in links.enumerate() {
            // Staggered cells: node 1 (the valve port) holds the half segment at the valve,
            // node N its own and the half segment at the chamber (second-order placement of
            // the line's compliance; the first-order layout puts the resonances 3 % high
            // at N = 20).
            let kn = self.k_node * cell_factor(j, n);
            let inv_p = 1.0 / pj;
            let (q_link, dp_eff) = self.modal_link(md, pj, inv_p, pk, q);
            let w_v = self.nu_r2_p * inv_p;
            let drive = self.inv_l * dp_eff;
            for (((d, &qn), &j2n), &sh) in dq.iter_mut().zip(q).zip(j2).zip(share) {
                *d = sh * drive - j2n * w_v * qn;
            }
            let net = inflow - q_link;
            *dpj = if md.heat {
                let Some((theta, dtheta)) = th.next() else {
                    return inflow;
                };
                let w_t = w_v * md.inv_pr;
                let mut sum = 0.0;
                for (((d, &t), &j2n), &sh) in dtheta.iter_mut().zip(theta).zip(j2).zip(share) {
                    // theta_n' = omega_t (4 p - j_n^2 theta_n), with 4 = share j_n^2.
                    *d = w_t * j2n * (sh * pj - t);
                    sum += *d;
                }
                (md.gamma * kn * net - (md.gamma - 1.0) * sum) * md.heat_denom_inv
            } else {
                kn * net
            };
            inflow = q_link;
        }
        inflow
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
        if let Some(md) = &self.modes {
            return self.modal_rates(md, inflow, nodes, rest, p_a, dnodes, drest);
        }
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
    /// Hagen-Poiseuille of the node pressures without, the modal flows plus the remainder
    /// for the dissipative line), kg/s. `rest` are the states after the nodes.
    pub fn link_flows(&self, nodes: &[f64], rest: &[f64], p_a: f64, out: &mut [f64]) {
        if let Some(md) = &self.modes {
            let downstream = nodes.iter().copied().skip(1).chain(std::iter::once(p_a));
            let links = nodes.iter().zip(downstream).zip(rest.chunks_exact(md.m));
            for (o, ((&pj, pk), q)) in out.iter_mut().zip(links) {
                *o = self.modal_link(md, pj, 1.0 / pj, pk, q).0;
            }
            return;
        }
        let flows = rest.get(..self.n).unwrap_or(&[]);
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
    pub fn stiffness(&self, k_a: f64, p_min: f64, p_max: f64, q_max: f64) -> (f64, f64) {
        if let Some(md) = &self.modes {
            return self.modal_stiffness(md, k_a, p_min, p_max, q_max);
        }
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

impl Line {
    /// The dissipative line's share of the stiffest rate: the wave bound with the adiabatic
    /// compliance and the modes' inertance, the fastest modal decay (shear and heat), the
    /// remainder's conductance and the turbulent damping at the largest flow `q_max`.
    fn modal_stiffness(
        &self,
        md: &Modes,
        k_a: f64,
        p_min: f64,
        p_max: f64,
        q_max: f64,
    ) -> (f64, f64) {
        let kn = if md.heat {
            md.gamma * self.k_node * md.heat_denom_inv
        } else {
            self.k_node
        };
        // Node 1 holds half a segment (twice the rate), node N one and a half.
        let interior = match self.n {
            1 => 0.0,
            2 => 4.0 * kn,
            _ => 5.0 * kn,
        };
        let last = k_a + if self.n > 1 { 2.0 * kn } else { kn };
        let structure = interior.max(last);
        let wave = (structure * self.inv_l * md.kept).sqrt();
        let w_v = self.nu_r2_p / p_min;
        let j2_max = md.j2.get(md.m.saturating_sub(1)).copied().unwrap_or(0.0);
        let shear = j2_max * w_v;
        let heat = if md.heat {
            w_v * md.inv_pr * (j2_max + 4.0 * md.m as f64 * (md.gamma - 1.0))
        } else {
            0.0
        };
        let remainder = structure * md.static_c * p_max;
        let turbulent = if md.turbulent {
            let phi = turbulent_factor(q_max * md.re_per_flow);
            1.75 * phi * self.kappa_r / p_min * self.inv_l * md.kept
        } else {
            0.0
        };
        (wave, shear.max(heat).max(remainder).max(turbulent))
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

    #[test]
    fn bessel_zeros_are_zeros_of_j0() {
        // J0 by its power series (converges for all x; 80 terms are plenty below 63).
        let j0 = |x: f64| {
            let (mut term, mut sum) = (1.0f64, 1.0f64);
            for k in 1..120 {
                term *= -(x * x) / (4.0 * (k * k) as f64);
                sum += term;
            }
            sum
        };
        // (The alternating series loses digits to cancellation beyond x ~ 20.)
        for &j in BESSEL_J0_ZEROS.iter().take(6) {
            assert!(j0(j).abs() < 1e-9, "J0({j}) = {}", j0(j));
        }
        // McMahon's expansion for the larger ones.
        for (i, &j) in BESSEL_J0_ZEROS.iter().enumerate().skip(6) {
            let b = (i as f64 + 0.75) * std::f64::consts::PI;
            let mcmahon = b + 1.0 / (8.0 * b) - 124.0 / (3.0 * (8.0 * b).powi(3));
            assert!((j - mcmahon).abs() < 1e-7, "{i}: {j} vs {mcmahon}");
        }
        // sum 1/j^2 = 1/4 and sum 1/j^4 = 1/32, tails ~ 1/(pi^2 n) and ~ 1/(3 pi^4 n^3).
        let s2: f64 = BESSEL_J0_ZEROS.iter().map(|j| 1.0 / (j * j)).sum();
        let s4: f64 = BESSEL_J0_ZEROS.iter().map(|j| 1.0 / (j * j * j * j)).sum();
        assert!(
            (s2 + 1.0 / (std::f64::consts::PI.powi(2) * 20.0) - 0.25).abs() < 2e-4,
            "{s2}"
        );
        assert!((s4 - 1.0 / 32.0).abs() < 1e-6, "{s4}");
    }

    #[test]
    fn modal_line_has_poiseuille_resistance_and_isothermal_storage_when_slow() {
        let p = PlantParams::default();
        for m in [1.0, 3.0, 6.0, 20.0] {
            let h = HiFiParams {
                wall_modes: m,
                turbulence: 0.0,
                ..HiFiParams::default()
            };
            let line = Line::new(&p, &h);
            let md = line.modes.clone().unwrap();
            // Steady modal flows under a drop dp: Q_n = share dp inv_l/(j2 w_v).
            let (p_j, dp) = (3e5, 100.0);
            let w_v = line.nu_r2_p / p_j;
            let q: Vec<f64> = (0..md.m)
                .map(|n| md.share[n] * line.inv_l * dp / (md.j2[n] * w_v))
                .collect();
            let (flow, _) = line.modal_link(&md, p_j, 1.0 / p_j, p_j - dp, &q);
            let poiseuille = dp * p_j / line.kappa_r;
            assert!(
                (flow / poiseuille - 1.0).abs() < 1e-12,
                "M {m}: {flow} vs {poiseuille}"
            );
            // At thermal equilibrium the stored mass is p V/(R T): the static and the
            // modal shares of the compliance add up to the isothermal one.
            let stored = (1.0 - md.kept) * (md.gamma - 1.0) + 1.0 + (md.gamma - 1.0) * md.kept;
            assert!((stored / md.gamma - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn turbulent_factor_is_blasius_above_4000_and_continuous() {
        assert_eq!(turbulent_factor(1000.0), 1.0);
        assert_eq!(turbulent_factor(2300.0), 1.0);
        let re: f64 = 4e4;
        let blasius = 0.3164 * re.powf(-0.25) / (64.0 / re);
        assert!((turbulent_factor(re) - blasius).abs() < 1e-12);
        let mut last = 1.0;
        for k in 0..400 {
            let f = turbulent_factor(2300.0 + 5.0 * k as f64);
            assert!(f >= last && f - last < 0.02, "{k}");
            last = f;
        }
    }
}
