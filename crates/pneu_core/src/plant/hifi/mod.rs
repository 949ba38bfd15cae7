//! The high-fidelity plant of docs/model.md section 10: the transmission line as an N-segment
//! RLC ladder (waves, delay, quarter-wave resonance), a polytropic chamber, a valve spool
//! with first-order lag, dead band and leakage, noisy quantized sensors and an optional
//! needle-tissue force. The controller's model stays the lumped plant of section 2
//! ([`crate::LumpedPlant`]); this plant is what a real rig resembles more closely.
//!
//! # The line
//!
//! The 1-D isothermal flow equations of the line, `(A_l/(R T_s)) dp/dt = -d mdot/dz` and
//! `(1/A_l) d mdot/dt = -dp/dz - R'(p) mdot`, are lumped into `N` segments of length
//! `dz = L_l/N`, laid out valve-first:
//!
//! ```text
//! valve ->(mdot_0)-> [p_1] ->(mdot_1)-> [p_2] -> ... -> [p_N] ->(mdot_N = mdot_a)-> [p_a]
//! ```
//!
//! - `N` nodes of volume `V_l/N`, node `i` at distance `(i-1) dz` from the valve; node 1 is
//!   the valve's work port, so the measured `p_v = p_1`.
//! - `N` links; link `j` joins node `j` to node `j+1` (link `N` to chamber A) and carries
//!   the mass flow `mdot_j`, with gas inertance `L = dz/A_l` and laminar Hagen-Poiseuille
//!   resistance `R_j = 32 mu dz / (A_l D_l^2 rho_j)` (`= 128 mu dz / (pi D_l^4 rho_j)`,
//!   written with `A_l` as Eq. 3 is), `rho_j = p_j/(R T_s)`:
//!   `L dmdot_j/dt = (p_j - p_{j+1}) - R_j mdot_j` (inertance on), or
//!   `mdot_j = (p_j - p_{j+1})/R_j` (inertance off: the RC ladder).
//! - Nodes: `dp_i/dt = (R T_s/(V_l/N)) (mdot_{i-1} - mdot_i)`, `mdot_0` the valve flow.
//!
//! The density of each link is taken at its valve-side node `p_j`: the discrete form of
//! Eq. 3's `a(p_v)`. So at `N = 1` with inertance off the ladder *is* Eq. 3-4 (the lumped
//! plant), at uniform pressure the links' total steady resistance `sum R_j` equals the
//! lumped `1/a(p)` for every `N` (`A_l D_l^2/32 = pi D_l^4/128`), and as `N` grows the
//! per-link pressure drop shrinks so that the steady flow converges to the exact
//! compressible Hagen-Poiseuille flow `pi D_l^4 (p_1^2 - p_a^2)/(256 mu R T_s L_l)`.
//! The layout is first order in `dz` (each node owns the segment downstream of it).
//!
//! With inertance on, waves travel at `c = 1/sqrt(L C) = sqrt(R T_s)` (about 293 m/s), the
//! 10 m line delays a front by `L_l/c` (about 34 ms), and `p_a/p_v` resonates at the
//! quarter-wave frequency `c/(4 L_l)` (about 7.3 Hz; the chamber's volume, worth about
//! `V_a/A_l` = 0.5 m of line at mid-stroke, lowers it to about 7 Hz). That is the response
//! to a *pressure* at the valve port. The valve itself is nearly a flow source (its flow
//! barely depends on `p_v` away from `p_s` and `p_0`), so in the time domain a valve step
//! echoes at the port every round trip `2 L_l/c`, and a closed valve rings with the
//! half-wave period `2 L_l/c`; only a valve large enough to pin `p_v` rings with `4 L_l/c`.
//!
//! # Frequency-dependent friction
//!
//! Steady laminar friction under-damps fast transients. With `friction_correction = 1`
//! each link adds Zielke's (1968) unsteady wall friction, the convolution of the flow's
//! acceleration with the laminar weighting function `W`, approximated after Trikha (1975)
//! by three exponentials `W(tau) = sum_k m_k exp(-n_k tau)`, `tau = nu t / r^2`,
//! `m = (40, 8.1, 1)`, `n = (8000, 200, 26.4)`, which turns the convolution into three
//! first-order states per link:
//! `L dmdot_j/dt = (p_j - p_{j+1}) - R_j (mdot_j + (1/2) sum_k z_jk)`,
//! `dz_jk/dt = m_k dmdot_j/dt - n_k (nu_j/r^2) z_jk`, `nu_j = mu R T_s/p_j`, `r = D_l/2`.
//! (Zielke's head-loss term `(16 nu/(g D^2)) int W dV/dt` written for mass flow with the
//! density frozen over the weighting's memory.) At low frequency it adds the laminar
//! profile's extra inertance, `sum m_k/n_k = 1/12`, i.e. `4/3 L` (which also lowers the
//! resonance somewhat); at the resonance (`omega r^2/nu ~ 30`) it raises the effective
//! resistance, and the ringing decays about twice as fast.
//!
//! # The rest
//!
//! - Chamber, Richer & Hurmuzlu (2000): `dp_a/dt = (R T_s/V_a)(alpha_in mdot_in -
//!   alpha_out mdot_out) - alpha_work (p_a/V_a) A_a v`, `mdot_in/out` the positive and
//!   negative parts of `mdot_a`. With all alphas 1 this is Eq. 2 and `p V` is conserved;
//!   otherwise `p V/(R T_s)` is not the chamber's mass (its temperature moves).
//! - Piston, Eq. 1 with the needle force (docs/model.md section 10) added to `d_f`, and the end
//!   stops of the lumped plant.
//! - Valve: the command `u` sets the spool's target position `s_cmd = clamp((u-5)/5, -1,
//!   1)`; the spool follows with a first-order lag `ds/dt = (s_cmd - s)/spool_tau`
//!   (integrated exactly, the command being held over a step), and the orifice area is
//!   `A_u = A_max db(s)` with the dead band `db(s) = sign(s) max(|s| - d, 0)/(1 - d)`. The
//!   flow is the ISO 6358 flow of [`Valve`] into node 1, plus a leakage orifice of area
//!   `leakage_area` that is always open both to the supply and to the exhaust.
//! - Sensors: position with Gaussian noise, then quantized; valve pressure `p_1` with
//!   Gaussian noise; both from a seeded xoshiro256** generator held in the state.
//!
//! # Integration
//!
//! Classical RK4 ([`crate::integrator::rk4_step_slice`], the scheme the lumped plant uses) with
//! equal substeps per control period, `n = clamp(ceil(dt lambda/h_lambda), n_min, n_max)`
//! (the run's [`Integrator`]: `Rk4Adaptive`, default `h_lambda = 2`, `n_max = 100000`, or
//! `Rk4Fixed`),
//! `lambda` the larger of a wave bound and a real-rate bound evaluated at the start of the
//! period (RK4 is stable for `|h lambda| <= 2.83` on the imaginary axis and `2.78` on the
//! negative real axis; `h_lambda = 2` keeps a margin for the rates' growth within a
//! period):
//! - wave bound (inertance on): `omega^2 <= max_j (1/L) (1/C_j + 1/C_{j+1} + [1/C_j if
//!   j > 1] + [1/C_{j+1} if j < N])` (Gershgorin on the link-space ladder), `C_i =
//!   V_i/(R T_s)` and the chamber's `C_a = V_a/(alpha R T_s)`; for the uniform ladder it is
//!   the cutoff `2c/dz`, i.e. the CFL rule `h <= (dz/c) h_lambda/2`, tightened near a small
//!   chamber;
//! - real rates: the same bound with the link conductance in place of `1/L` (inertance
//!   off), the link damping `R_j/L` and the friction correction's fastest decay
//!   `n_1 nu/r^2`, the valve's pressure sensitivity on node 1 near equal pressures, the
//!   piston's friction near zero velocity and the needle.
//!
//! No allocation on the step path: the state holds its vector and the RK4 scratch,
//! allocated once by [`HiFiPlant::rest_state`] / [`HiFiPlant::initial_state`].

//!
//! The parts live in their own modules: [`line`](mod@line) (the ladder), [`chamber`]
//! (polytropic chamber A), [`spool`] (the valve spool), [`params`] (the options); the piston and the
//! end stops are shared with the lumped plant ([`crate::plant`]), the sensors' noise is
//! [`crate::noise`].

pub mod chamber;
pub mod line;
pub mod params;
pub mod spool;
mod state;

pub use line::{TRIKHA_M, TRIKHA_N};
pub use params::HiFiParams;
pub use state::{HiFiState, HIFI_MAGIC};

use super::{check_position, end_stop, project_stroke, Measurement, Plant, StepInfo, Truth};
use crate::error::{finite, positive, ParameterError, SimulationError};
use crate::integrator::{rk4_step_slice, Integrator, SliceRhs, StageTime};
use crate::noise::{SensorModel, SensorRng};
use crate::params::{coulomb_shape, coulomb_shape_slope, PlantParams};
use crate::valve::Valve;
use chamber::Chamber;
use line::Line;
use spool::Spool;
use std::sync::atomic::{AtomicBool, Ordering};

/// The integrator of the high-fidelity plant unless a run says otherwise: RK4 with the
/// substep rule `h lambda <= 2`, at most 100000 substeps per period.
pub const DEFAULT_INTEGRATOR: Integrator = Integrator::Rk4Adaptive {
    h_lambda: 2.0,
    n_min: 1,
    n_max: 100_000,
};

/// `(n, A, B, f)` of [`HiFiPlant::linearization`]: the state's length, `A` row-major
/// `n x n`, `B` and `f` of length `n`.
pub type RhsLinearization = (usize, Vec<f64>, Vec<f64>, Vec<f64>);

/// Most states [`HiFiPlant::linearization`] linearizes (its `A` is dense).
pub const MAX_LINEAR_STATES: usize = 4000;

/// Checks that the plant can run `integrator`: RK4 with the substep rule or with a fixed
/// count (the exponential and Rosenbrock schemes are built for the lumped plant's 4-state
/// chamber and are refused here).
pub fn check_integrator(integrator: &Integrator) -> Result<(), ParameterError> {
    match integrator {
        Integrator::Rk4Adaptive { .. } | Integrator::Rk4Fixed { .. } => integrator.validate(),
        Integrator::Etd4Adaptive { .. } | Integrator::Ros2 { .. } => Err(ParameterError::other(
            "integrator",
            match integrator {
                Integrator::Etd4Adaptive { .. } => "etd4-adaptive",
                _ => "ros2",
            },
            "rk4-adaptive or rk4-fixed on the high-fidelity plant (etd4-adaptive and ros2 are \
             schemes for the lumped plant)",
        )),
    }
}

/// The high-fidelity plant. Immutable; the state lives in [`HiFiState`].
#[derive(Debug, Clone, PartialEq)]
pub struct HiFiPlant {
    params: PlantParams,
    hifi: HiFiParams,
    integrator: Integrator,
    valve: Valve,
    line: Line,
    chamber: Chamber,
    spool: Spool,
    sensors: SensorModel,
    /// Constant load `p_b A_b + p_0 A_r + d_f`, N.
    load: f64,
    inv_m: f64,
    /// Friction rate at zero velocity, 1/s.
    friction_rate: f64,
}

impl HiFiPlant {
    /// Validates both parameter sets and builds the plant with its default integrator
    /// ([`DEFAULT_INTEGRATOR`]).
    pub fn new(params: PlantParams, hifi: HiFiParams) -> Result<Self, ParameterError> {
        Self::with_integrator(params, hifi, DEFAULT_INTEGRATOR)
    }

    /// Validates the parameters and the integrator (see [`check_integrator`]) and builds
    /// the plant.
    pub fn with_integrator(
        params: PlantParams,
        hifi: HiFiParams,
        integrator: Integrator,
    ) -> Result<Self, ParameterError> {
        let plant = Self::build(params, hifi, integrator)?;
        plant.check_cost()?;
        Ok(plant)
    }

    /// The plant of validated options, without the cost check.
    fn build(
        params: PlantParams,
        hifi: HiFiParams,
        integrator: Integrator,
    ) -> Result<Self, ParameterError> {
        params.validate()?;
        hifi.validate()?;
        check_integrator(&integrator)?;
        let valve = Valve::new(&params);
        Ok(Self {
            line: Line::new(&params, &hifi),
            chamber: Chamber::new(&params, &hifi),
            spool: Spool::new(&valve, &hifi),
            sensors: SensorModel {
                x_noise: hifi.x_noise,
                x_quantum: hifi.x_quantum,
                p_noise: hifi.p_noise,
            },
            valve,
            load: params.p_b * params.A_b + params.p_0 * params.A_r + params.d_f,
            inv_m: 1.0 / params.m,
            friction_rate: (params.b + params.F_f * coulomb_shape_slope(0.0) + hifi.needle_c)
                / params.m,
            params,
            hifi,
            integrator,
        })
    }

    /// The estimated cost of simulating one second, in state-value updates (RK4 substeps
    /// x state size, per simulated second), and the substeps of a 1 ms period: the
    /// stiffest of a closed, a half-open and a full-open valve at rest mid-stroke. With an
    /// adaptive integrator the substeps follow the stiffness (`dt lambda / h_lambda`), so
    /// the cost per simulated second hardly depends on the period.
    pub fn cost_estimate(&self) -> Result<(f64, u32), ParameterError> {
        let s = self.rest_state(0.0)?;
        let n = [0.0, 5.0, 10.0]
            .into_iter()
            .map(|u| self.substeps(&s, u, 1e-3))
            .max()
            .unwrap_or(1);
        Ok((f64::from(n) * self.dim() as f64 / 1e-3, n))
    }

    /// Refuses options whose run would cost more than [`COST_BUDGET`] (with an adaptive
    /// integrator; a fixed substep count is the caller's choice), naming the option that
    /// makes it (the one whose default value lowers the estimate most: `needle_k`,
    /// `needle_c`, `leakage_area`, `n_segments`; else `n_segments`, whose line length per
    /// segment sets the wave's rate) and the estimated cost.
    fn check_cost(&self) -> Result<(), ParameterError> {
        if !matches!(
            self.integrator,
            Integrator::Rk4Adaptive { .. } | Integrator::Etd4Adaptive { .. }
        ) {
            return Ok(());
        }
        let (cost, n) = self.cost_estimate()?;
        if cost <= COST_BUDGET {
            return Ok(());
        }
        let d = HiFiParams::default();
        let h = self.hifi;
        let trials = [
            (
                "needle_k",
                h.needle_k,
                HiFiParams {
                    needle_k: d.needle_k,
                    ..h
                },
            ),
            (
                "needle_c",
                h.needle_c,
                HiFiParams {
                    needle_c: d.needle_c,
                    ..h
                },
            ),
            (
                "leakage_area",
                h.leakage_area,
                HiFiParams {
                    leakage_area: d.leakage_area,
                    ..h
                },
            ),
            (
                "n_segments",
                h.n_segments,
                HiFiParams {
                    n_segments: d.n_segments,
                    ..h
                },
            ),
        ];
        let mut best: Option<(&str, f64, f64)> = None;
        for (name, value, trial) in trials {
            if value.to_bits() == trial_default(&d, name).to_bits() {
                continue;
            }
            let Ok(pl) = Self::build(self.params, trial, self.integrator) else {
                continue;
            };
            let Ok((c, _)) = pl.cost_estimate() else {
                continue;
            };
            if c < 0.5 * cost && best.is_none_or(|(_, _, b)| c < b) {
                best = Some((name, value, c));
            }
        }
        let segment = self.params.L_l / self.line.n as f64;
        let (name, value, hint) = match best {
            Some((name, value, c)) => (
                name,
                value,
                format!("; its default value would cost {c:.2e}"),
            ),
            None => (
                "n_segments",
                h.n_segments,
                format!(
                    "; the line length per segment, L_l / n_segments = {segment:.2e} m, sets \
                     the wave's rate: fewer segments (about {:.0} at most) make it cheaper",
                    (h.n_segments * (COST_BUDGET / cost).sqrt())
                        .floor()
                        .max(1.0)
                ),
            ),
        };
        Err(ParameterError::new(
            name,
            value,
            format!(
                "options whose run costs at most {COST_BUDGET:.0e} state updates per simulated \
                 second (RK4 substeps x state size, about 10 s of computing): estimated \
                 {cost:.2e} ({n} substeps of {} values per 1 ms period){hint}",
                self.dim()
            ),
        ))
    }

    /// The physical parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The high-fidelity options.
    pub fn hifi(&self) -> &HiFiParams {
        &self.hifi
    }

    /// The integrator in use.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }

    /// The valve.
    pub fn valve(&self) -> &Valve {
        &self.valve
    }

    /// Number of line segments `N`.
    pub fn n_segments(&self) -> usize {
        self.line.n
    }

    /// Length of the state vector.
    fn dim(&self) -> usize {
        3 + self.line.n + self.line.extra_states()
    }

    /// Needle-tissue force resisting insertion, N: `max(k (x - x_e) + c v, 0)` beyond the
    /// entry `x_e`, else 0. The clamp keeps the damping from ever pulling the needle in
    /// (tissue pushes, it does not stick).
    #[inline]
    pub fn needle_force(&self, x: f64, v: f64) -> f64 {
        let h = &self.hifi;
        if x > h.needle_entry {
            (h.needle_k * (x - h.needle_entry) + h.needle_c * v).max(0.0)
        } else {
            0.0
        }
    }

    /// Spool target position for a valve voltage, `clamp((u - 5)/5, -1, 1)`.
    #[inline]
    pub fn spool_target(&self, u: f64) -> f64 {
        self.spool.target(u)
    }

    /// Orifice area of the spool at position `s`, m^2 (see [`spool`]).
    #[inline]
    pub fn spool_area(&self, s: f64) -> f64 {
        self.spool.area(s)
    }

    /// A state with piston `(x, v)`, chamber pressure `p_a` and node pressures `p_nodes`
    /// (`N` values from the valve to the cylinder), no line flow, spool closed.
    pub fn initial_state(
        &self,
        x: f64,
        v: f64,
        p_a: f64,
        p_nodes: &[f64],
    ) -> Result<HiFiState, ParameterError> {
        check_position(&self.params, "x", x)?;
        finite("v", v)?;
        positive("p_a", p_a)?;
        if p_nodes.len() != self.line.n {
            return Err(ParameterError::other(
                "p_nodes",
                format!("{} values", p_nodes.len()),
                format!("n_segments = {} node pressures", self.line.n),
            ));
        }
        for &p in p_nodes {
            positive("p_nodes", p)?;
        }
        let mut s = self.blank_state();
        for (dst, src) in s.y.iter_mut().zip([x, v, p_a].iter().chain(p_nodes.iter())) {
            *dst = *src;
        }
        self.rest_line(&mut s);
        Ok(s)
    }

    /// No line flow, the wall's thermal modes in equilibrium with the node pressures.
    fn rest_line(&self, s: &mut HiFiState) {
        if let Some((nodes, rest)) =
            s.y.get_mut(3..)
                .and_then(|t| t.split_at_mut_checked(self.line.n))
        {
            self.line.rest_extra(nodes, rest);
        }
    }

    fn blank_state(&self) -> HiFiState {
        let dim = self.dim();
        HiFiState {
            t: 0.0,
            y: vec![0.0; dim],
            spool: 0.0,
            spool_area: 0.0,
            rng: SensorRng::from_seed(self.hifi.seed as u64),
            n: self.line.n,
            work: vec![0.0; 4 * dim],
        }
    }

    /// A state from [`HiFiState::to_bytes`], checked against this plant's layout (number
    /// of segments and states), the sensor generator (never all zero) and the values
    /// (finite, positive pressures, inside the stroke).
    pub fn state_from_bytes(&self, bytes: &[u8]) -> Result<HiFiState, ParameterError> {
        if bytes.get(..8) == Some(&HIFI_MAGIC[..]) {
            crate::checkpoint::check_checksum(bytes, "state")?;
        }
        let bytes = bytes
            .get(
                ..bytes
                    .len()
                    .saturating_sub(crate::checkpoint::CHECKSUM_BYTES),
            )
            .unwrap_or(&[]);
        let words: Vec<[u8; 8]> = bytes
            .get(8..)
            .unwrap_or(&[])
            .chunks_exact(8)
            .filter_map(|c| c.try_into().ok())
            .collect();
        let bad = |what: String| {
            ParameterError::other("state", what, "bytes written by Plant.state_bytes() of a high-fidelity plant with the same options")
        };
        if bytes.get(..8) != Some(&HIFI_MAGIC[..]) || (bytes.len() - 8) % 8 != 0 {
            return Err(bad(format!(
                "{} bytes without the PNEUHF02 tag",
                bytes.len() + crate::checkpoint::CHECKSUM_BYTES
            )));
        }
        let u = |i: usize| words.get(i).map(|w| u64::from_le_bytes(*w)).unwrap_or(0);
        let f = |i: usize| {
            words
                .get(i)
                .map(|w| f64::from_le_bytes(*w))
                .unwrap_or(f64::NAN)
        };
        let (n, dim) = (u(0) as usize, u(1) as usize);
        if n != self.line.n || dim != self.dim() || words.len() != 9 + dim {
            return Err(bad(format!(
                "a state of {n} segments and {dim} values (this plant: {} and {})",
                self.line.n,
                self.dim()
            )));
        }
        let rng = SensorRng::from_state([u(5), u(6), u(7), u(8)])
            .ok_or_else(|| bad("an all-zero noise generator".into()))?;
        let mut s = self.blank_state();
        s.t = f(2);
        s.spool = f(3);
        s.spool_area = f(4);
        s.rng = rng;
        for (k, v) in s.y.iter_mut().enumerate() {
            *v = f(9 + k);
        }
        finite("t", s.t)?;
        if !(s.spool.is_finite() && s.spool.abs() <= 1.0) {
            return Err(ParameterError::new(
                "spool",
                s.spool,
                "a spool position in [-1, 1]",
            ));
        }
        finite("spool_area", s.spool_area)?;
        check_position(&self.params, "x", s.x())?;
        s.check().map_err(|e| bad(e.to_string()))?;
        Ok(s)
    }

    /// Link mass flows `mdot_1..mdot_N` of a state into `out` (states with inertance,
    /// Hagen-Poiseuille of the node pressures without), kg/s. `out` shorter than `N` gets
    /// the first links only.
    pub fn link_flows(&self, s: &HiFiState, out: &mut [f64]) {
        self.line
            .link_flows(s.pressures(), s.line_states(), s.p_a(), out);
    }

    /// Gas mass in the line and chamber A, kg: the line's (see [`line`](mod@line)) plus
    /// `p_a V_a/(R T_s)` (the chamber's mass when it is isothermal, all alphas 1). With the valve closed
    /// and no leakage an isothermal chamber keeps it constant.
    pub fn gas_mass(&self, s: &HiFiState) -> f64 {
        let p = &self.params;
        let rt = p.R * p.T_s;
        self.line.mass(s.pressures(), s.line_states(), p.V_l, rt)
            + s.p_a() * p.chamber_volume(s.x()) / rt
    }

    /// Time derivative `dy` of the state vector `y` with the spool area `area` (see the
    /// module docs for the equations): the valve's flow into node 1, the ladder, the
    /// chamber, the piston with the needle and the end stops.
    #[inline(always)]
    fn derivative(&self, valve: &Valve, area: f64, y: &[f64], dy: &mut [f64]) {
        let n = self.line.n;
        let p = &self.params;
        let Some((&[x, v, p_a], rest)) = y.split_first_chunk::<3>() else {
            return;
        };
        let Some((nodes, rest)) = rest.split_at_checked(n) else {
            return;
        };
        let Some(([dx, dv, dp_a], drest)) = dy.split_first_chunk_mut::<3>() else {
            return;
        };
        let Some((dnodes, drest)) = drest.split_at_mut_checked(n) else {
            return;
        };
        let p_1 = nodes.first().copied().unwrap_or(p_a);
        let inflow = self.spool.port_flow(valve, area, p_1);
        let mdot_a = self.line.rates(inflow, nodes, rest, p_a, dnodes, drest);
        *dp_a = self.chamber.rate(p_a, mdot_a, x, v);
        // Piston, Eq. 1 with the needle force; end stops as in the lumped plant.
        let force =
            p_a * p.A_a - self.load - p.b * v - p.F_f * coulomb_shape(v) - self.needle_force(x, v);
        *dx = v;
        *dv = end_stop(x, v, force * self.inv_m, 0.5 * p.L_c);
    }

    /// The linearization of the right-hand side at the state `s` with the valve voltage
    /// `u` held, by central differences of the right-hand side itself (not of a
    /// simulation): `(n, A, B, f)` for the state `[y, spool]` (`y` the layout of
    /// [`HiFiState`], the spool position last when the spool has a lag, `spool_tau > 0`),
    /// `A` row-major `n x n`, `B` and `f` (the derivative at the point) of length `n`.
    /// Component `j` is perturbed by `rel_step max(|z_j|, scale_j)` with the scales `L_c`
    /// (position), 1 m/s, `p_s` (pressures and thermal modes), 1e-3 kg/s (modal flows)
    /// and 1 (spool). At a kink of the right-hand side (the closed valve's charging and
    /// exhausting slopes, the chamber's `alpha_in`/`alpha_out` at zero flow) a central
    /// difference is the mean of the two one-sided derivatives. At most
    /// [`MAX_LINEAR_STATES`] states.
    pub fn linearization(
        &self,
        s: &HiFiState,
        u: f64,
        rel_step: f64,
    ) -> Result<RhsLinearization, ParameterError> {
        if !(rel_step.is_finite() && rel_step > 0.0 && rel_step <= 1e-2) {
            return Err(ParameterError::new(
                "rel_step",
                rel_step,
                "a relative step in (0, 0.01]",
            ));
        }
        finite("u", u)?;
        let dim = self.dim();
        if s.y.len() != dim || s.n != self.line.n {
            return Err(ParameterError::other(
                "state",
                format!("{} values", s.y.len()),
                format!("a state of this plant's layout ({dim} values)"),
            ));
        }
        let lag = self.spool.tau > 0.0;
        let n = dim + usize::from(lag);
        if n > MAX_LINEAR_STATES {
            return Err(ParameterError::other(
                "n_segments",
                format!("{} segments ({n} states)", self.line.n),
                format!("a line of at most {MAX_LINEAR_STATES} states to linearize"),
            ));
        }
        let p = &self.params;
        let n_nodes = self.line.n;
        let scale = |j: usize| -> f64 {
            match j {
                0 => p.L_c,
                1 => 1.0,
                j if j < 3 + n_nodes => p.p_s,
                j if j < dim => 1e-3,
                _ => 1.0,
            }
        };
        let spool0 = if lag { s.spool } else { self.spool.target(u) };
        // The augmented right-hand side at (y, spool) with the voltage w.
        let eval = |y: &[f64], spool: f64, w: f64, out: &mut [f64]| {
            let (dy, dspool) = out.split_at_mut(dim.min(out.len()));
            let spool = if lag { spool } else { self.spool.target(w) };
            self.derivative(&self.valve, self.spool.area(spool), y, dy);
            if let Some(d) = dspool.first_mut() {
                *d = (self.spool.target(w) - spool) / self.spool.tau;
            }
        };
        let mut f = vec![0.0; n];
        eval(&s.y, spool0, u, &mut f);
        let mut a = vec![0.0; n * n];
        let (mut plus, mut minus) = (vec![0.0; n], vec![0.0; n]);
        let mut y = s.y.clone();
        for j in 0..n {
            let z = if j < dim {
                y.get(j).copied().unwrap_or(0.0)
            } else {
                spool0
            };
            let h = rel_step * z.abs().max(scale(j));
            if j < dim {
                if let Some(v) = y.get_mut(j) {
                    *v = z + h;
                }
                eval(&y, spool0, u, &mut plus);
                if let Some(v) = y.get_mut(j) {
                    *v = z - h;
                }
                eval(&y, spool0, u, &mut minus);
                if let Some(v) = y.get_mut(j) {
                    *v = z;
                }
            } else {
                eval(&y, z + h, u, &mut plus);
                eval(&y, z - h, u, &mut minus);
            }
            for (dst, (fp, fm)) in a
                .iter_mut()
                .skip(j)
                .step_by(n)
                .zip(plus.iter().zip(minus.iter()))
            {
                *dst = (fp - fm) / (2.0 * h);
            }
        }
        // The voltage enters through the spool's target (scale 5 V).
        let h_u = rel_step * u.abs().max(5.0);
        eval(&y, spool0, u + h_u, &mut plus);
        eval(&y, spool0, u - h_u, &mut minus);
        let b = plus
            .iter()
            .zip(minus.iter())
            .map(|(fp, fm)| (fp - fm) / (2.0 * h_u))
            .collect();
        Ok((n, a, b, f))
    }

    /// Largest rate of the state that RK4 must resolve, 1/s (see the module docs), with the
    /// spool area moving between `area_0` and `area_1` over the period.
    pub fn stiffness(&self, s: &HiFiState, area_0: f64, area_1: f64) -> f64 {
        self.stiffness_with(&self.valve, s, area_0, area_1, 0.0)
    }

    /// `stiffness` for a period of length `dt` (which sets how far the valve can move the
    /// port's pressure within it).
    fn stiffness_with(
        &self,
        valve: &Valve,
        s: &HiFiState,
        area_0: f64,
        area_1: f64,
        dt: f64,
    ) -> f64 {
        let p = &self.params;
        let h = &self.hifi;
        let nodes = s.pressures();
        let p_a = s.p_a();
        let (p_min, p_max) = nodes
            .iter()
            .fold((p_a, p_a), |(lo, hi), &q| (lo.min(q), hi.max(q)));
        let p_min = p_min.max(1.0);
        let v_a = p.chamber_volume(s.x()).max(p.V_a0);
        let alpha_mass = self.chamber.alpha_mass();
        let k_a = alpha_mass * self.chamber.rt / v_a;
        // The largest link flow sets the turbulent friction's rate (dissipative line only).
        let mut q_max = 0.0f64;
        if self.line.modes.as_ref().is_some_and(|md| md.turbulent) {
            for j in 0..self.line.n {
                let q = self
                    .line
                    .link_flow_at(s.pressures(), s.line_states(), p_a, j);
                q_max = q_max.max(q.abs());
            }
        }
        let (wave, mut real) = self.line.stiffness(k_a, p_min, p_max, q_max);
        // The valve's pressure sensitivity on node 1 (steep near equal pressures, infinite
        // at p_d = p_u; a large orifice makes it the fastest rate of the plant well away
        // from them, so it is always taken into account).
        let p_1 = s.p_v();
        let kn1 = self.line.port_node_rate();
        let mut sl = self.spool.port_slope(valve, area_0, area_1, p_1);
        // Look ahead: the slope grows (to the laminar band's finite value) as the port
        // approaches the pressure the valve drives it to. Where one period of the valve's
        // flow could bring the port there, the slope at the band's edge sets the rate (a
        // large orifice otherwise overshoots on the first substeps).
        for area in [area_0, area_1] {
            if area == 0.0 {
                continue;
            }
            let target = if area > 0.0 { valve.p_s } else { valve.p_0 };
            let reach = dt * kn1 * self.spool.port_flow(valve, area, p_1).abs();
            let band = self.spool.band.max(1e-3) * target;
            if (target - p_1).abs() <= reach + band {
                let near = target + (p_1 - target).signum() * band;
                sl = sl.max(self.spool.port_slope(valve, area, area, near));
            }
        }
        real = real.max(kn1 * sl);
        // Piston: friction near zero velocity, needle spring, gas spring, piston work.
        let spring = ((h.needle_k + alpha_mass * p_a * p.A_a * p.A_a / v_a) * self.inv_m)
            .max(0.0)
            .sqrt();
        let work = h.alpha_work * (p.A_a * s.v()).abs() / v_a;
        real = real.max(self.friction_rate_over(s, dt)).max(work);
        wave.max(spring).max(real)
    }

    /// The piston friction's rate `(b + F_f S_f'(v) + c_needle)/m`, 1/s, that the substep
    /// rule resolves over a period of length `dt`. With `friction_lookahead = 1` it is taken
    /// at the slowest speed the period can reach, `|v| - 2 dt (|a| + |j| dt)` (at least 0),
    /// with the piston's acceleration `a` and its rate of change `j = A_a (dp_a/dt)/m` at
    /// the period's start (a margin of 2 on both): a moving piston no longer pays for the
    /// friction's stiffness at rest (3628 1/s, two substeps of a 1 ms period), a piston that
    /// stops or reverses within the period still does. With `friction_lookahead = 0` it is
    /// the rate at zero speed in every period.
    fn friction_rate_over(&self, s: &HiFiState, dt: f64) -> f64 {
        if self.hifi.friction_lookahead != 1.0 {
            return self.friction_rate;
        }
        let p = &self.params;
        let (x, v, p_a) = (s.x(), s.v(), s.p_a());
        let force =
            p_a * p.A_a - self.load - p.b * v - p.F_f * coulomb_shape(v) - self.needle_force(x, v);
        let last = self.line.n.saturating_sub(1);
        let mdot_a = self
            .line
            .link_flow_at(s.pressures(), s.line_states(), p_a, last);
        let jerk = p.A_a * self.inv_m * self.chamber.rate(p_a, mdot_a, x, v);
        let v_lo = v.abs() - 2.0 * dt * ((force * self.inv_m).abs() + jerk.abs() * dt);
        // NaN (a non-finite state) keeps the rate at rest; the step then reports the state.
        if v_lo > 0.0 {
            (p.b + p.F_f * coulomb_shape_slope(v_lo) + self.hifi.needle_c) * self.inv_m
        } else {
            self.friction_rate
        }
    }

    /// Number of RK4 substeps the next step of length `dt` with command `u` will take.
    pub fn substeps(&self, s: &HiFiState, u: f64, dt: f64) -> u32 {
        let target = self.spool.target(u);
        let end = self.spool.after(s.spool, target, dt);
        let (area_0, area_1) = (self.spool.area(s.spool), self.spool.area(end));
        let lambda = self.stiffness_with(&self.valve, s, area_0, area_1, dt);
        self.integrator.substeps(dt, lambda).substeps
    }

    /// One period (see [`Plant::step`]); `Ok(None)` when `cancel` was set during it (looked
    /// at every [`CANCEL_VALUES`] state-value updates, so a Ctrl-C lands within a few tens
    /// of milliseconds even inside a period of 100000 substeps).
    fn step_inner(
        &self,
        valve: &Valve,
        s: &mut HiFiState,
        u: f64,
        dt: f64,
        cancel: &AtomicBool,
    ) -> Result<Option<StepInfo>, SimulationError> {
        let dim = self.dim();
        if s.y.len() != dim || s.work.len() != 4 * dim || s.n != self.line.n {
            return Err(SimulationError::NonFinite {
                time: s.t,
                signal: "state_size",
                value: s.y.len() as f64,
            });
        }
        for (signal, value) in [("u", u), ("dt", dt)] {
            if !value.is_finite() {
                return Err(SimulationError::NonFinite {
                    time: s.t,
                    signal,
                    value,
                });
            }
        }
        if dt <= 0.0 {
            return Ok(Some(StepInfo {
                substeps: 0,
                capped: false,
            }));
        }
        let target = self.spool.target(u);
        // Without lag the spool is at its target for the whole period.
        let s0 = if self.spool.tau > 0.0 {
            s.spool
        } else {
            target
        };
        let s_end = self.spool.after(s0, target, dt);
        let lambda = self.stiffness_with(valve, s, self.spool.area(s0), self.spool.area(s_end), dt);
        let info = self.integrator.substeps(dt, lambda);
        let n = info.substeps;
        let h = dt / n as f64;
        let (decay_half, decay_full) = if self.spool.tau > 0.0 {
            let e = (-0.5 * h / self.spool.tau).exp();
            (e, e * e)
        } else {
            (0.0, 0.0)
        };
        let mut spool = s0;
        let params = &self.params;
        let project = |y: &mut [f64]| {
            if let Some([x, v, p_a]) = y.first_chunk_mut::<3>() {
                project_stroke(params, x, v, p_a);
            }
        };
        let look_every = (CANCEL_VALUES / dim.max(1)).max(1);
        for i in 0..n as usize {
            if i % look_every == look_every - 1 && cancel.load(Ordering::Relaxed) {
                return Ok(None);
            }
            // The spool's lag is integrated exactly: the area at each RK4 stage time.
            let s_half = target + (spool - target) * decay_half;
            let s_full = target + (spool - target) * decay_full;
            let rhs = Stages {
                plant: self,
                valve,
                areas: [
                    self.spool.area(spool),
                    self.spool.area(s_half),
                    self.spool.area(s_full),
                ],
            };
            rk4_step_slice(&mut s.y, h, &mut s.work, &rhs, project);
            spool = s_full;
        }
        s.spool = s_end;
        s.spool_area = self.spool.area(s_end);
        s.t += dt;
        s.check().map(|()| Some(info))
    }
}

/// The plant's right-hand side at the RK4 stages, with the spool areas at the substep's
/// start, middle and end.
struct Stages<'a> {
    plant: &'a HiFiPlant,
    valve: &'a Valve,
    areas: [f64; 3],
}

impl SliceRhs for Stages<'_> {
    #[inline(always)]
    fn eval(&self, at: StageTime, y: &[f64], dy: &mut [f64]) {
        let [a0, a_half, a1] = self.areas;
        let area = match at {
            StageTime::Start => a0,
            StageTime::Half => a_half,
            StageTime::End => a1,
        };
        self.plant.derivative(self.valve, area, y, dy);
    }
}

/// The high-fidelity plant in the closed loop: noisy, quantized sensors; `p_l` reported as
/// the mean of the node pressures.
impl Plant for HiFiPlant {
    type State = HiFiState;
    fn params(&self) -> &PlantParams {
        &self.params
    }
    fn valve(&self) -> &Valve {
        &self.valve
    }
    /// At rest at `x0`: every node and the chamber at the force balance pressure
    /// `(p_b A_b + p_0 A_r + d_f + F_needle(x0, 0))/A_a`, no flow, spool closed, sensor
    /// noise seeded from `seed`.
    fn rest_state(&self, x0: f64) -> Result<HiFiState, ParameterError> {
        check_position(&self.params, "x0", x0)?;
        let p_eq = (self.load + self.needle_force(x0, 0.0)) / self.params.A_a;
        if !(p_eq > self.params.p_0 && p_eq < self.params.p_s) {
            return Err(ParameterError::new(
                "x0",
                x0,
                format!(
                    "a position whose force balance pressure (with the needle) {p_eq:e} Pa lies in (p_0, p_s)"
                ),
            ));
        }
        let mut s = self.blank_state();
        s.y.iter_mut()
            .skip(2)
            .take(self.line.n + 1)
            .for_each(|p| *p = p_eq);
        if let Some(x) = s.y.first_mut() {
            *x = x0;
        }
        self.rest_line(&mut s);
        Ok(s)
    }
    /// The sensor readings of a state ([`SensorModel::read`] of the true `x` and `p_1`).
    #[inline]
    fn measure(&self, s: &mut HiFiState) -> Measurement {
        let (x, p_v) = (s.x(), s.p_v());
        let (x, p_v) = self.sensors.read(&mut s.rng, x, p_v);
        Measurement { x, p_v }
    }
    fn time(&self, s: &HiFiState) -> f64 {
        s.t
    }
    fn truth(&self, s: &HiFiState) -> Truth {
        Truth {
            x: s.x(),
            v: s.v(),
            p_a: s.p_a(),
            p_l: s.p_l(),
            p_v: s.p_v(),
        }
    }
    /// Advances the state by one control period `dt` with valve voltage `u` held. Never
    /// panics and never allocates; a non-finite or non-physical result is an error (the
    /// state is then left as computed, for inspection). A state built by a plant with
    /// another layout is refused as `NonFinite { signal: "state_size" }`.
    fn step(&self, s: &mut HiFiState, u: f64, dt: f64) -> Result<StepInfo, SimulationError> {
        self.step_inner(&self.valve, s, u, dt, &NEVER)
            .map(|info| info.unwrap_or_default())
    }
    /// `step` with the supply at `p_s` instead of the nominal `params.p_s`.
    fn step_with_supply(
        &self,
        s: &mut HiFiState,
        u: f64,
        dt: f64,
        p_s: f64,
    ) -> Result<StepInfo, SimulationError> {
        self.step_inner(&self.valve.with_supply(p_s), s, u, dt, &NEVER)
            .map(|info| info.unwrap_or_default())
    }
    /// `step` that looks at `cancel` every [`CANCEL_VALUES`] state-value updates inside the
    /// period.
    fn step_cancellable(
        &self,
        s: &mut HiFiState,
        u: f64,
        dt: f64,
        p_s: Option<f64>,
        cancel: &AtomicBool,
    ) -> Result<Option<StepInfo>, SimulationError> {
        match p_s {
            Some(p_s) => self.step_inner(&self.valve.with_supply(p_s), s, u, dt, cancel),
            None => self.step_inner(&self.valve, s, u, dt, cancel),
        }
    }
}

/// State-value updates (substeps x state size) between two looks at the cancel flag inside
/// one period of [`HiFiPlant::step_cancellable`](Plant::step_cancellable): about 20-40 ms of
/// computing.
pub const CANCEL_VALUES: usize = 20_000_000;

/// A cancel flag that is never set (the plain `step`).
static NEVER: AtomicBool = AtomicBool::new(false);

/// Largest estimated cost of a high-fidelity run with an adaptive integrator, state-value
/// updates per simulated second ([`HiFiPlant::cost_estimate`]): about 10 s of computing
/// per simulated second on one core. The default options cost about 5e5.
pub const COST_BUDGET: f64 = 1e9;

/// The default value of the option `name` (of the ones [`HiFiPlant`] checks the cost of).
fn trial_default(d: &HiFiParams, name: &str) -> f64 {
    match name {
        "needle_k" => d.needle_k,
        "needle_c" => d.needle_c,
        "leakage_area" => d.leakage_area,
        _ => d.n_segments,
    }
}
