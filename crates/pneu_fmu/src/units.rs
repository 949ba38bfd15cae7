//! The unit of every field the units expose, and the SI base-unit exponents of each unit
//! (the modelDescription's `UnitDefinitions`). The field lists themselves are the core's
//! (`PlantParams::FIELDS`, the gains' and `HiFiParams::FIELDS`); a field with no unit here
//! fails the crate's tests rather than going out unitless.

/// The unit of the field or signal `name` (`""`: dimensionless), `None` for a name this
/// table does not know.
pub fn unit(name: &str) -> Option<&'static str> {
    Some(match name {
        // signals
        "u" => "V",
        "x" | "x_d" | "x_meas" | "x0" => "m",
        "v" | "dx_d" => "m/s",
        "ddx_d" => "m/s2",
        "p_v" | "p_a" | "p_l" | "observer_init" => "Pa",
        // PlantParams
        "m" => "kg",
        "A_a" | "A_b" | "A_r" | "A_l" | "A_max" => "m2",
        "R" => "J/(kg.K)",
        "T_s" => "K",
        "p_s" | "p_0" | "p_b" => "Pa",
        "V_a0" | "V_l" => "m3",
        "L_c" | "D_l" | "L_l" => "m",
        "mu" => "Pa.s",
        "C_1" => "K0.5.s/m",
        "C_d0" | "C_d1" | "p_r" => "",
        "b" => "N.s/m",
        "F_f" | "d_f" => "N",
        // DscGains
        "k1" | "k2" | "k3" | "k4" | "obs_injection" => "1/s",
        "tau1" | "tau2" | "tau3" | "friction_lead" | "ref_lead" | "stale_time" => "s",
        "h1" | "eta1" | "gamma1" | "gamma2" | "gamma3" | "friction_ref" | "notch_q" => "",
        "b_hat0" | "b_min" | "b_max" => "N.s/m",
        "F_f_hat0" | "F_f_min" | "F_f_max" | "d_f_hat0" | "d_f_min" | "d_f_max" => "N",
        "omega_v" => "rad/s",
        "notch_freq" => "Hz",
        // LinePreviewGains
        "preview" | "preview_lag" | "friction_preview" | "model_lag" | "est_delay"
        | "est_memory" => "s",
        "friction_width" | "est_v_min" => "m/s",
        "impedance" | "flow_ff" | "model_scaling" | "est_prior" | "est_line_drop"
        | "feedback_estimate" => "",
        "pv_filter" => "Hz",
        "kp" => "N/m",
        "kd" | "b_spread" => "N.s/m",
        "ki" => "N/(m.s)",
        "est_bandwidth" => "rad/s",
        "est_rate_gate" => "s/N",
        "F_f_spread" | "d_f_spread" | "est_dead_zone" => "N",
        // HiFiParams
        "n_segments"
        | "inertance"
        | "wall_modes"
        | "heat_transfer"
        | "turbulence"
        | "gamma"
        | "prandtl"
        | "friction_correction"
        | "alpha_in"
        | "alpha_out"
        | "alpha_work"
        | "dead_band"
        | "laminar_band"
        | "friction_lookahead"
        | "seed" => "",
        "spool_tau" => "s",
        "leakage_area" => "m2",
        "x_quantum" | "x_noise" | "needle_entry" => "m",
        "p_noise" => "Pa",
        "needle_k" => "N/m",
        "needle_c" => "N.s/m",
        _ => return None,
    })
}

/// The SI base-unit exponents (`kg`, `m`, `s`, `A`, `K`, `rad`) of a unit `unit` returns.
pub fn base_unit(unit: &str) -> Option<&'static [(&'static str, i32)]> {
    Some(match unit {
        "V" => &[("kg", 1), ("m", 2), ("s", -3), ("A", -1)],
        "m" => &[("m", 1)],
        "m2" => &[("m", 2)],
        "m3" => &[("m", 3)],
        "m/s" => &[("m", 1), ("s", -1)],
        "m/s2" => &[("m", 1), ("s", -2)],
        "Pa" => &[("kg", 1), ("m", -1), ("s", -2)],
        "Pa.s" => &[("kg", 1), ("m", -1), ("s", -1)],
        "kg" => &[("kg", 1)],
        "J/(kg.K)" => &[("m", 2), ("s", -2), ("K", -1)],
        "K" => &[("K", 1)],
        "N" => &[("kg", 1), ("m", 1), ("s", -2)],
        "N/m" => &[("kg", 1), ("s", -2)],
        "N.s/m" => &[("kg", 1), ("s", -1)],
        "N/(m.s)" => &[("kg", 1), ("s", -3)],
        "s/N" => &[("kg", -1), ("m", -1), ("s", 3)],
        "s" => &[("s", 1)],
        "1/s" | "Hz" => &[("s", -1)],
        "rad/s" => &[("rad", 1), ("s", -1)],
        // sqrt(K) s/m: FMI's exponents are integers, so no BaseUnit is declared for it.
        "K0.5.s/m" => &[],
        _ => return None,
    })
}
