//! Options of the high-fidelity plant: the line's discretization, the chamber's
//! thermodynamics, the valve's imperfections, the sensors and the needle.

use crate::error::{non_negative, ParameterError};
use crate::params::named_fields;

/// Largest number of line segments accepted.
const MAX_SEGMENTS: f64 = 10_000.0;
/// Largest number of wall modes accepted.
const MAX_WALL_MODES: f64 = 20.0;

named_fields! {
    /// Options of the high-fidelity plant (docs/model.md section 10), SI units. The physical
    /// cylinder, line and valve values come from [`PlantParams`](crate::PlantParams); these
    /// add the line's discretization, the chamber's thermodynamics, the valve's
    /// imperfections, the sensors and the needle. Integer-valued and switch fields are `f64` so that every
    /// field is addressable by name (`get`/`set`) like `PlantParams`.
    pub struct HiFiParams {
        /// Number of line segments `N`, an integer in [1, 10000].
        n_segments = 20.0;
        /// Gas inertance of the line: 1 = on (waves), 0 = off (resistive RC ladder).
        inertance = 1.0;
        /// Wall exchange modes `M` of the dissipative line, an integer in [0, 20]: the
        /// unsteady laminar wall shear and the heat exchange with the wall, each in the
        /// exact modal (Bessel-zero) form of the dissipative line model with `M` modes
        /// per segment and a quasi-static remainder (see [`super::line`]); 0 = steady
        /// laminar friction and isothermal segments (the plain ladder). Needs
        /// `inertance = 1`.
        wall_modes = 6.0;
        /// Heat exchange between the gas and the line's wall: 1 = on (the segments'
        /// compressions are adiabatic at high frequency, isothermal when slow; needs
        /// `wall_modes >= 1`), 0 = isothermal segments.
        heat_transfer = 1.0;
        /// Turbulent wall friction above the laminar range: 1 = on (Blasius friction factor
        /// blended in between Reynolds numbers 2300 and 4000; needs `wall_modes >= 1`),
        /// 0 = laminar at every flow.
        turbulence = 1.0;
        /// Heat capacity ratio of the gas in the line, in (1, 5/3] (air: 1.4).
        gamma = 1.4;
        /// Prandtl number of the gas, in (0, 10] (air: 0.71).
        prandtl = 0.71;
        /// The older frequency-dependent friction of the plain ladder: 1 = Zielke's
        /// weighting in Trikha's three-exponential form (no heat exchange; needs
        /// `inertance = 1` and `wall_modes = 0`), 0 = off.
        friction_correction = 0.0;
        /// Polytropic coefficient while charging, in [1, 5/3] (Richer & Hurmuzlu: 1.4).
        alpha_in = 1.4;
        /// Polytropic coefficient while discharging, in [1, 5/3] (1.0: isothermal).
        alpha_out = 1.0;
        /// Polytropic coefficient of the piston work term, in [1, 5/3].
        alpha_work = 1.2;
        /// Time constant of the valve spool's first-order lag, s, >= 0 (0: no lag;
        /// default 1/(2 pi 100 Hz)).
        spool_tau = 1.0 / (2.0 * std::f64::consts::PI * 100.0);
        /// Dead band (spool overlap) as a fraction of the +-5 V span, in [0, 1).
        dead_band = 0.0;
        /// Leakage orifice area, m^2, >= 0: always open from the supply to the port and
        /// from the port to the exhaust.
        leakage_area = 0.0;
        /// Half-width of the valve's laminar band, relative, in [0, 0.05]: within it of
        /// equal pressures the orifice flow is linearized (Eq. 5's slope is infinite there,
        /// which no explicit step can follow); 0 = Eq. 5 everywhere.
        laminar_band = 1e-3;
        /// The substep rule's piston friction rate: 1 = at the slowest speed the period
        /// can reach (a moving piston takes one RK4 substep per 1 ms period where the line
        /// allows it), 0 = at zero speed in every period (the rule before issue 25: two
        /// substeps per 1 ms period). A numerical option: the model is the same.
        friction_lookahead = 1.0;
        /// Position sensor resolution, m, >= 0 (0: not quantized).
        x_quantum = 1e-6;
        /// Position sensor noise, standard deviation, m, >= 0.
        x_noise = 5e-6;
        /// Valve pressure sensor noise, standard deviation, Pa, >= 0.
        p_noise = 200.0;
        /// Seed of the sensor noise, an integer in [0, 2^53].
        seed = 1.0;
        /// Position beyond which the needle is in tissue, m (finite, or +inf: no needle).
        needle_entry = f64::INFINITY;
        /// Tissue stiffness, N/m, >= 0.
        needle_k = 200.0;
        /// Tissue damping, N s/m, >= 0.
        needle_c = 5.0;
    }
}

impl HiFiParams {
    /// Defaults with `overrides` applied and validated.
    pub fn with_overrides<'a>(
        overrides: impl IntoIterator<Item = (&'a str, f64)>,
    ) -> Result<Self, ParameterError> {
        let mut h = Self::default();
        for (name, value) in overrides {
            h.set(name, value)?;
        }
        h.validate()?;
        Ok(h)
    }

    /// Every option switched to the lumped plant's physics: one segment, no inertance,
    /// isothermal chamber, no spool lag, dead band, leakage, sensor noise, quantization
    /// or needle. With these options the plant reproduces [`LumpedPlant`](crate::LumpedPlant).
    pub fn lumped_equivalent() -> Self {
        Self {
            n_segments: 1.0,
            inertance: 0.0,
            wall_modes: 0.0,
            heat_transfer: 0.0,
            turbulence: 0.0,
            friction_correction: 0.0,
            alpha_in: 1.0,
            alpha_out: 1.0,
            alpha_work: 1.0,
            spool_tau: 0.0,
            dead_band: 0.0,
            leakage_area: 0.0,
            laminar_band: 0.0,
            // The lumped plant's substep rule (friction rate at zero speed).
            friction_lookahead: 0.0,
            x_quantum: 0.0,
            x_noise: 0.0,
            p_noise: 0.0,
            needle_entry: f64::INFINITY,
            ..Self::default()
        }
    }

    /// The defaults with the plain ladder instead of the dissipative line: steady laminar
    /// friction, isothermal segments, no turbulence (the line of earlier versions; its
    /// ringing is about twice too strong, see [`super::line`]).
    pub fn laminar_ladder() -> Self {
        Self {
            wall_modes: 0.0,
            heat_transfer: 0.0,
            turbulence: 0.0,
            ..Self::default()
        }
    }

    /// Checks every field against its domain; the first violation is returned.
    pub fn validate(&self) -> Result<(), ParameterError> {
        let n = self.n_segments;
        if !(n.is_finite() && n.fract() == 0.0 && (1.0..=MAX_SEGMENTS).contains(&n)) {
            return Err(ParameterError::new(
                "n_segments",
                n,
                "an integer in [1, 10000]",
            ));
        }
        for (name, value) in [
            ("inertance", self.inertance),
            ("friction_correction", self.friction_correction),
            ("heat_transfer", self.heat_transfer),
            ("turbulence", self.turbulence),
            ("friction_lookahead", self.friction_lookahead),
        ] {
            if !(value == 0.0 || value == 1.0) {
                return Err(ParameterError::new(name, value, "0 (off) or 1 (on)"));
            }
        }
        let m = self.wall_modes;
        if !(m.is_finite() && m.fract() == 0.0 && (0.0..=MAX_WALL_MODES).contains(&m)) {
            return Err(ParameterError::new(
                "wall_modes",
                m,
                "an integer in [0, 20] (0: steady laminar friction, isothermal segments)",
            ));
        }
        if m > 0.0 && self.inertance == 0.0 {
            return Err(ParameterError::new(
                "wall_modes",
                m,
                "0 when inertance = 0 (the wall modes are the flow's own dynamics)",
            ));
        }
        if m > 0.0 && self.friction_correction == 1.0 {
            return Err(ParameterError::new(
                "friction_correction",
                1.0,
                "0 while wall_modes >= 1 (the modes already are the frequency-dependent friction)",
            ));
        }
        for (name, value) in [
            ("heat_transfer", self.heat_transfer),
            ("turbulence", self.turbulence),
        ] {
            if value == 1.0 && m == 0.0 {
                return Err(ParameterError::new(
                    name,
                    value,
                    "0 while wall_modes = 0 (it acts through the wall modes)",
                ));
            }
        }
        if !(self.laminar_band.is_finite() && (0.0..=0.05).contains(&self.laminar_band)) {
            return Err(ParameterError::new(
                "laminar_band",
                self.laminar_band,
                "a relative half-width in [0, 0.05]",
            ));
        }
        if !(self.gamma.is_finite() && self.gamma > 1.0 && self.gamma <= 5.0 / 3.0) {
            return Err(ParameterError::new(
                "gamma",
                self.gamma,
                "a heat capacity ratio in (1, 5/3]",
            ));
        }
        if !(self.prandtl.is_finite() && self.prandtl > 0.0 && self.prandtl <= 10.0) {
            return Err(ParameterError::new(
                "prandtl",
                self.prandtl,
                "a Prandtl number in (0, 10]",
            ));
        }
        if self.friction_correction == 1.0 && self.inertance == 0.0 {
            return Err(ParameterError::new(
                "friction_correction",
                self.friction_correction,
                "0 when inertance = 0 (the correction acts on the flow's acceleration)",
            ));
        }
        for (name, value) in [
            ("alpha_in", self.alpha_in),
            ("alpha_out", self.alpha_out),
            ("alpha_work", self.alpha_work),
        ] {
            if !(value.is_finite() && (1.0..=5.0 / 3.0).contains(&value)) {
                return Err(ParameterError::new(
                    name,
                    value,
                    "a polytropic coefficient in [1, 5/3] (1: isothermal, 1.4: adiabatic air)",
                ));
            }
        }
        for (name, value) in [
            ("spool_tau", self.spool_tau),
            ("leakage_area", self.leakage_area),
            ("x_quantum", self.x_quantum),
            ("x_noise", self.x_noise),
            ("p_noise", self.p_noise),
            ("needle_k", self.needle_k),
            ("needle_c", self.needle_c),
        ] {
            non_negative(name, value)?;
        }
        if !(self.dead_band.is_finite() && (0.0..1.0).contains(&self.dead_band)) {
            return Err(ParameterError::new(
                "dead_band",
                self.dead_band,
                "a fraction of the +-5 V span in [0, 1)",
            ));
        }
        let seed = self.seed;
        if !(seed.is_finite()
            && seed.fract() == 0.0
            && (0.0..=9_007_199_254_740_992.0).contains(&seed))
        {
            return Err(ParameterError::new("seed", seed, "an integer in [0, 2^53]"));
        }
        if !(self.needle_entry.is_finite() || self.needle_entry == f64::INFINITY) {
            return Err(ParameterError::new(
                "needle_entry",
                self.needle_entry,
                "a finite position, m, or +inf (no needle)",
            ));
        }
        Ok(())
    }
}
