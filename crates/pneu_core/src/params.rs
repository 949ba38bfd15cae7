//! Plant parameters (docs/model.md section 9, Table 1 with errata E1, E6).

use crate::error::{finite, non_negative, positive, ParameterError};

/// Declares a struct of named `f64` fields with a by-name table (`FIELDS`, `get`, `set`), so
/// that bindings and sweeps address every parameter by the paper's symbol.
macro_rules! named_fields {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[doc = $doc:literal])* $field:ident = $default:expr ; )*
        }
    ) => {
        $(#[$meta])*
        #[allow(non_snake_case)]
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $name {
            $( $(#[doc = $doc])* pub $field: f64, )*
        }

        impl Default for $name {
            fn default() -> Self {
                Self { $( $field: $default, )* }
            }
        }

        impl $name {
            /// Every field name, in declaration order.
            pub const FIELDS: &'static [&'static str] = &[ $( stringify!($field), )* ];

            /// The value of the field called `name`, or `None` for an unknown name.
            pub fn get(&self, name: &str) -> Option<f64> {
                match name {
                    $( stringify!($field) => Some(self.$field), )*
                    _ => None,
                }
            }

            /// Sets the field called `name`; an unknown name is an error listing the valid
            /// ones. The value is not validated here (see `validate`).
            pub fn set(&mut self, name: &str, value: f64) -> Result<(), ParameterError> {
                match name {
                    $( stringify!($field) => { self.$field = value; Ok(()) } )*
                    _ => Err(ParameterError::other(
                        name,
                        format!("{value}"),
                        format!("a field of {}: one of {}", stringify!($name), Self::FIELDS.join(", ")),
                    )),
                }
            }

            /// All fields as `(name, value)` pairs, in declaration order.
            pub fn to_pairs(&self) -> Vec<(&'static str, f64)> {
                vec![ $( (stringify!($field), self.$field), )* ]
            }
        }
    };
}
pub(crate) use named_fields;

named_fields! {
    /// Physical parameters of the lumped plant, SI units. Immutable once a model is built
    /// from them: `Plant::new` and `Controller::new` validate and keep their own copy.
    ///
    /// Fields `b`, `F_f`, `d_f` are the TRUE plant values, unknown to the controller (which
    /// adapts its own estimates, see `DscGains`).
    pub struct PlantParams {
        /// Mass of piston, rod and needle, kg.
        m = 0.32;
        /// Piston area on the chamber A side, m^2 (10 mm bore).
        A_a = 7.854e-5;
        /// Piston area on the chamber B side, m^2 (erratum E1: = A_a - A_r).
        A_b = 6.597e-5;
        /// Rod cross-section, m^2 (4 mm rod).
        A_r = 1.257e-5;
        /// Gas constant of air, J/(kg K).
        R = 287.0;
        /// Supply, ambient and upstream temperature, K.
        T_s = 300.0;
        /// Supply pressure, Pa (absolute).
        p_s = 6e5;
        /// Ambient (exhaust) pressure, Pa.
        p_0 = 1e5;
        /// Chamber B pressure held by the tank, Pa.
        p_b = 3e5;
        /// Dead volume of chamber A, m^3.
        V_a0 = 6e-7;
        /// Stroke, m (erratum E6); the piston moves in [-L_c/2, L_c/2].
        L_c = 0.150;
        /// Volume of the transmission line, m^3 (= A_l L_l).
        V_l = 1.257e-4;
        /// Cross-section of the line, m^2 (= pi D_l^2 / 4).
        A_l = 1.257e-5;
        /// Inner diameter of the line, m.
        D_l = 0.004;
        /// Length of the line, m.
        L_l = 10.0;
        /// Dynamic viscosity of air, Pa s.
        mu = 1.79e-5;
        /// Flow constant of Eq. 5, sqrt(K) s/m.
        C_1 = 0.0404;
        /// Discharge coefficient C_d = C_d0 - C_d1 p_u/p_d (Table 1), constant term.
        C_d0 = 1.099;
        /// Discharge coefficient, slope in p_u/p_d.
        C_d1 = 0.1075;
        /// Critical pressure ratio (ISO 6358 b), in (0, 1).
        p_r = 0.29;
        /// Maximum effective orifice area of the valve, m^2.
        A_max = 2.0e-6;
        /// True viscous friction coefficient, N s/m.
        b = 10.0;
        /// True Coulomb friction amplitude, N.
        F_f = 2.0;
        /// True constant disturbance force, N.
        d_f = 1.0;
    }
}

/// Relative tolerance of the line-geometry relations `V_l = A_l L_l`, `A_l = pi D_l^2 / 4`
/// (the defaults are given to 4 significant digits).
pub const GEOMETRY_RTOL: f64 = 1e-3;

impl PlantParams {
    /// Defaults with `overrides` applied and validated (see `replaced`).
    pub fn with_overrides<'a>(
        overrides: impl IntoIterator<Item = (&'a str, f64)>,
    ) -> Result<Self, ParameterError> {
        Self::default().replaced(overrides)
    }

    /// A copy with `overrides` applied, validated. Derived geometry follows the overrides
    /// unless given explicitly: a new `D_l` sets `A_l = pi D_l^2 / 4`, and a new `L_l`,
    /// `A_l` or `D_l` sets `V_l = A_l L_l`, so sweeping the line length or diameter keeps
    /// the line volume consistent. An explicit `V_l` must equal `A_l L_l`, and an explicit
    /// `A_l` given with `D_l` must equal `pi D_l^2 / 4` (both within [`GEOMETRY_RTOL`]):
    /// an inconsistent line is refused, naming the fields.
    pub fn replaced<'a>(
        &self,
        overrides: impl IntoIterator<Item = (&'a str, f64)>,
    ) -> Result<Self, ParameterError> {
        let mut p = *self;
        let mut given: Vec<&str> = Vec::new();
        for (name, value) in overrides {
            p.set(name, value)?;
            given.push(name);
        }
        let has = |n: &str| given.contains(&n);
        if has("D_l") && !has("A_l") {
            p.A_l = std::f64::consts::PI * p.D_l * p.D_l / 4.0;
        }
        if (has("L_l") || has("A_l") || has("D_l")) && !has("V_l") {
            p.V_l = p.A_l * p.L_l;
        }
        p.validate()?;
        let off = |a: f64, b: f64| (a - b).abs() > GEOMETRY_RTOL * a.abs().max(b.abs());
        if has("A_l") && has("D_l") {
            let area = std::f64::consts::PI * p.D_l * p.D_l / 4.0;
            if off(p.A_l, area) {
                return Err(ParameterError::new(
                    "A_l",
                    p.A_l,
                    format!(
                        "pi D_l^2 / 4 = {area:e} m^2 with D_l = {:e} m (give one of A_l, D_l)",
                        p.D_l
                    ),
                ));
            }
        }
        if has("V_l") && off(p.V_l, p.A_l * p.L_l) {
            return Err(ParameterError::new(
                "V_l",
                p.V_l,
                format!(
                    "A_l L_l = {:e} m^3 with A_l = {:e} m^2, L_l = {:e} m (leave V_l out: it \
                     follows L_l and A_l)",
                    p.A_l * p.L_l,
                    p.A_l,
                    p.L_l
                ),
            ));
        }
        Ok(p)
    }

    /// Checks every field against its domain; the first violation is returned.
    pub fn validate(&self) -> Result<(), ParameterError> {
        for (name, value) in [
            ("m", self.m),
            ("A_a", self.A_a),
            ("A_b", self.A_b),
            ("A_r", self.A_r),
            ("R", self.R),
            ("T_s", self.T_s),
            ("p_s", self.p_s),
            ("p_0", self.p_0),
            ("p_b", self.p_b),
            ("V_a0", self.V_a0),
            ("L_c", self.L_c),
            ("V_l", self.V_l),
            ("A_l", self.A_l),
            ("D_l", self.D_l),
            ("L_l", self.L_l),
            ("mu", self.mu),
            ("C_1", self.C_1),
            ("C_d0", self.C_d0),
            ("A_max", self.A_max),
        ] {
            positive(name, value)?;
        }
        for (name, value) in [("C_d1", self.C_d1), ("b", self.b), ("F_f", self.F_f)] {
            non_negative(name, value)?;
        }
        finite("d_f", self.d_f)?;
        if !(self.p_r > 0.0 && self.p_r < 1.0) {
            return Err(ParameterError::new("p_r", self.p_r, "a value in (0, 1)"));
        }
        if self.p_s <= self.p_0 {
            return Err(ParameterError::new(
                "p_s",
                self.p_s,
                format!("a supply pressure > p_0 = {:e} Pa", self.p_0),
            ));
        }
        // C_d must stay positive over every pressure ratio the valve sees (<= p_s/p_0).
        let ratio_max = self.C_d0 / self.C_d1.max(f64::MIN_POSITIVE);
        if self.p_s / self.p_0 >= ratio_max {
            return Err(ParameterError::new(
                "p_s",
                self.p_s,
                format!(
                    "p_s/p_0 < C_d0/C_d1 = {ratio_max:.4} so that the discharge coefficient stays > 0"
                ),
            ));
        }
        let p_eq = self.rest_pressure();
        if !(p_eq > self.p_0 && p_eq < self.p_s) {
            return Err(ParameterError::new(
                "p_b",
                self.p_b,
                format!(
                    "a tank pressure whose static force balance (p_b A_b + p_0 A_r + d_f)/A_a = {p_eq:e} Pa lies in (p_0, p_s)"
                ),
            ));
        }
        Ok(())
    }

    /// Chamber A pressure that holds the piston at rest, `(p_b A_b + p_0 A_r + d_f)/A_a`, Pa.
    pub fn rest_pressure(&self) -> f64 {
        (self.p_b * self.A_b + self.p_0 * self.A_r + self.d_f) / self.A_a
    }

    /// Chamber A volume `V_a(x) = V_a0 + A_a (L_c/2 + x)`, m^3 (Eq. 2).
    #[inline]
    pub fn chamber_volume(&self, x: f64) -> f64 {
        self.V_a0 + self.A_a * (0.5 * self.L_c + x)
    }

    /// Line conductance per unit valve pressure, `a(p_v)/p_v = A_l D_l^2 / (32 R T_s L_l mu)`,
    /// kg/(s Pa^2) (Eq. 3 with erratum E2).
    #[inline]
    pub fn line_conductance_coeff(&self) -> f64 {
        self.A_l * self.D_l * self.D_l / (32.0 * self.R * self.T_s * self.L_l * self.mu)
    }
}

/// Smooth Coulomb friction shape `S_f(v) = (2/pi) atan(900 v)` (Eq. 1).
#[inline]
pub fn coulomb_shape(v: f64) -> f64 {
    std::f64::consts::FRAC_2_PI * (900.0 * v).atan()
}

/// Slope of `S_f` at `v`, 1/(m/s).
#[inline]
pub fn coulomb_shape_slope(v: f64) -> f64 {
    let z = 900.0 * v;
    std::f64::consts::FRAC_2_PI * 900.0 / (1.0 + z * z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_rest_pressure_matches_hand_computation() {
        let p = PlantParams::default();
        p.validate().unwrap();
        // (3e5 * 6.597e-5 + 1e5 * 1.257e-5 + 1) / 7.854e-5 = 22.048 N / 7.854e-5 m^2.
        // An earlier spec quoted "about 2.93 bar"; the formula gives 2.807 bar (docs/model.md).
        let hand = 22.048 / 7.854e-5;
        assert!((p.rest_pressure() - hand).abs() < 1e-6);
    }

    #[test]
    fn unknown_field_lists_valid_names() {
        let err = PlantParams::with_overrides([("A_c", 1.0)]).unwrap_err();
        assert_eq!(err.field, "A_c");
        assert!(err.allowed.contains("A_a") && err.allowed.contains("d_f"));
    }

    #[test]
    fn bad_values_name_the_field() {
        for (name, value) in [
            ("m", 0.0),
            ("A_a", -1.0),
            ("p_r", 1.0),
            ("p_s", 0.9e5),
            ("mu", f64::NAN),
            ("b", -0.1),
            ("d_f", f64::INFINITY),
        ] {
            let err = PlantParams::with_overrides([(name, value)]).unwrap_err();
            assert_eq!(err.field, name, "{err}");
        }
    }

    #[test]
    fn line_geometry_follows_overrides() {
        let p = PlantParams::with_overrides([("L_l", 5.0)]).unwrap();
        assert!((p.V_l - p.A_l * 5.0).abs() < 1e-18);
        let p = PlantParams::with_overrides([("D_l", 0.006)]).unwrap();
        assert!((p.A_l - std::f64::consts::PI * 9e-6).abs() < 1e-15);
        assert!((p.V_l - p.A_l * 10.0).abs() < 1e-15);
        // An explicit, consistent V_l is kept; an inconsistent one is refused.
        let v = 1.257e-5 * 5.0;
        let p = PlantParams::with_overrides([("L_l", 5.0), ("V_l", v)]).unwrap();
        assert_eq!(p.V_l, v);
        let e = PlantParams::with_overrides([("L_l", 5.0), ("V_l", 1e-4)]).unwrap_err();
        assert_eq!(e.field, "V_l");
        let e = PlantParams::with_overrides([("V_l", 1.0), ("L_l", 5.0)]).unwrap_err();
        assert_eq!(e.field, "V_l");
        let e = PlantParams::with_overrides([("A_l", 1e-6), ("D_l", 0.004)]).unwrap_err();
        assert_eq!(e.field, "A_l");
        let p = PlantParams::default();
        assert!(p.replaced([("V_l", 2.0 * p.V_l)]).is_err());
    }

    #[test]
    fn coulomb_slope_matches_finite_difference() {
        for v in [-0.1, -1e-3, 0.0, 2e-4, 0.05] {
            let h = 1e-7;
            let fd = (coulomb_shape(v + h) - coulomb_shape(v - h)) / (2.0 * h);
            assert!((fd - coulomb_shape_slope(v)).abs() < 1e-4 * (1.0 + fd.abs()));
        }
    }
}
