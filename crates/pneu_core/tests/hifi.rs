//! Integration tests of the high-fidelity plant (docs/model.md section 10). References are
//! closed-form or independent: the mass balance, the lumped plant, the wave speed
//! `sqrt(R T_s)` and the line length, and the analytic frequency response of a uniform
//! lossy transmission line (telegrapher's equations) closed by the chamber's compliance.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

use pneu_core::*;
use std::f64::consts::{PI, TAU};

// ---------------------------------------------------------------- helpers

/// Isothermal wave speed `sqrt(R T_s)`, m/s.
fn wave_speed(p: &PlantParams) -> f64 {
    (p.R * p.T_s).sqrt()
}

/// Options with every sensor imperfection off.
fn quiet() -> HiFiParams {
    HiFiParams {
        x_quantum: 0.0,
        x_noise: 0.0,
        p_noise: 0.0,
        ..HiFiParams::default()
    }
}

/// The plain ladder (steady laminar friction, isothermal segments, no turbulence) with every
/// sensor imperfection off: the line whose wave physics the older tests check in closed
/// form.
fn ladder() -> HiFiParams {
    HiFiParams {
        wall_modes: 0.0,
        heat_transfer: 0.0,
        turbulence: 0.0,
        ..quiet()
    }
}

/// Isothermal chamber (all polytropic coefficients 1).
fn isothermal(h: HiFiParams) -> HiFiParams {
    HiFiParams {
        alpha_in: 1.0,
        alpha_out: 1.0,
        alpha_work: 1.0,
        ..h
    }
}

/// Mean period of `y` (sampled every `dt`) from its upward zero crossings after removing a
/// least-squares line; `None` with fewer than two crossings.
fn zero_crossing_period(y: &[f64], dt: f64) -> Option<f64> {
    let n = y.len() as f64;
    let t_mean = (n - 1.0) / 2.0;
    let y_mean = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (k, &v) in y.iter().enumerate() {
        let d = k as f64 - t_mean;
        sxy += d * (v - y_mean);
        sxx += d * d;
    }
    let slope = sxy / sxx;
    let r: Vec<f64> = y
        .iter()
        .enumerate()
        .map(|(k, &v)| v - y_mean - slope * (k as f64 - t_mean))
        .collect();
    let ups: Vec<f64> = r
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w[0] < 0.0 && w[1] >= 0.0)
        .map(|(k, w)| (k as f64 + w[0] / (w[0] - w[1])) * dt)
        .collect();
    (ups.len() >= 2).then(|| (ups[ups.len() - 1] - ups[0]) / (ups.len() - 1) as f64)
}

/// Minimal complex arithmetic for the analytic line response.
#[derive(Debug, Clone, Copy)]
struct Cx(f64, f64);

impl Cx {
    fn add(self, o: Cx) -> Cx {
        Cx(self.0 + o.0, self.1 + o.1)
    }
    fn sub(self, o: Cx) -> Cx {
        Cx(self.0 - o.0, self.1 - o.1)
    }
    fn mul(self, o: Cx) -> Cx {
        Cx(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn div(self, o: Cx) -> Cx {
        let d = o.0 * o.0 + o.1 * o.1;
        Cx(
            (self.0 * o.0 + self.1 * o.1) / d,
            (self.1 * o.0 - self.0 * o.1) / d,
        )
    }
    fn scale(self, k: f64) -> Cx {
        Cx(self.0 * k, self.1 * k)
    }
    fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
    fn arg(self) -> f64 {
        self.1.atan2(self.0)
    }
    fn sqrt(self) -> Cx {
        let (r, a) = (self.abs().sqrt(), 0.5 * self.arg());
        Cx(r * a.cos(), r * a.sin())
    }
    fn exp(self) -> Cx {
        let e = self.0.exp();
        Cx(e * self.1.cos(), e * self.1.sin())
    }
}

/// `p_a/p_v` of a uniform line (per unit length: resistance `R' = 32 mu/(A_l D_l^2 rho)`,
/// inertance `1/A_l`, compliance `A_l/(R T_s)`) closed by the isothermal compliance of
/// chamber A at mid-stroke, at `f` Hz: `1/(cosh(G L) + Z_0 Y_a sinh(G L))` with
/// `G = sqrt(Z Y)`, `Z_0 = sqrt(Z/Y)`, `Z = R' + i w/A_l`, `Y = i w A_l/(R T_s)`,
/// `Y_a = i w V_a/(R T_s)` (the piston is held by its friction at small amplitude).
fn line_response(p: &PlantParams, f: f64) -> Cx {
    let rt = p.R * p.T_s;
    let w = TAU * f;
    let rho = p.rest_pressure() / rt;
    let z = Cx(32.0 * p.mu / (p.A_l * p.D_l * p.D_l * rho), w / p.A_l);
    let y = Cx(0.0, w * p.V_l / (p.L_l * rt));
    let gl = z.mul(y).sqrt().scale(p.L_l);
    let z0 = z.div(y).sqrt();
    let y_a = Cx(0.0, w * p.chamber_volume(0.0) / rt);
    let (ep, em) = (gl.exp(), gl.scale(-1.0).exp());
    let cosh = ep.add(em).scale(0.5);
    let sinh = ep.sub(em).scale(0.5);
    Cx(1.0, 0.0).div(cosh.add(z0.mul(y_a).mul(sinh)))
}

// ---------------------------------------------------------------- conservation

/// With the valve closed and no leakage the line and chamber exchange gas but keep it:
/// for an isothermal chamber `sum p_i V_i + p_a V_a` is constant. Start unbalanced (a
/// pressure gradient along the line, the piston moving) so that everything moves.
#[test]
fn closed_valve_conserves_mass() {
    let p = PlantParams::default();
    let dissipative = HiFiParams {
        n_segments: 10.0,
        ..quiet()
    };
    for (name, h) in [
        (
            "ladder",
            HiFiParams {
                n_segments: 10.0,
                ..ladder()
            },
        ),
        (
            "rc ladder",
            HiFiParams {
                n_segments: 10.0,
                inertance: 0.0,
                ..ladder()
            },
        ),
        ("dissipative", dissipative),
        (
            "dissipative, laminar",
            HiFiParams {
                turbulence: 0.0,
                ..dissipative
            },
        ),
    ] {
        let pl = HiFiPlant::new(p, isothermal(h)).unwrap();
        let nodes: Vec<f64> = (0..10).map(|i| 4e5 - 1.5e5 * i as f64 / 9.0).collect();
        let mut s = pl.initial_state(-0.02, 0.05, 2.5e5, &nodes).unwrap();
        let gas_mass = |_: &PlantParams, s: &HiFiState| pl.gas_mass(s);
        let m0 = gas_mass(&p, &s);
        let (mut drift, mut moved, mut spread) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..1000 {
            pl.step(&mut s, 5.0, 1e-3).unwrap();
            drift = drift.max((gas_mass(&p, &s) / m0 - 1.0).abs());
            moved = moved.max((s.x() + 0.02).abs());
            spread = spread.max(s.p_v() - s.p_a());
        }
        assert!(moved > 0.01, "the piston must move ({moved} m)");
        assert!(spread > 1e4, "the line must move gas ({spread} Pa)");
        // RK4 keeps the line's linear mass sums exactly; only p_a V_a(x) (a product of two
        // states) carries integration error.
        assert!(drift < 1e-9, "{name}: drift {drift:e}");
    }
}

/// With polytropic coefficients != 1 the chamber's `p V/(R T_s)` is not its mass (the
/// gas temperature moves), so the same sum is NOT conserved: compression by the piston
/// at `alpha_work = 1.2` raises `p V`.
#[test]
fn polytropic_chamber_does_not_conserve_pv() {
    let p = PlantParams::default();
    let pl = HiFiPlant::new(p, quiet()).unwrap();
    let mut s = pl
        .initial_state(0.05, -0.5, p.rest_pressure(), &[p.rest_pressure(); 20])
        .unwrap();
    let m0 = pl.gas_mass(&s);
    for _ in 0..50 {
        pl.step(&mut s, 5.0, 1e-3).unwrap();
    }
    assert!(pl.gas_mass(&s) / m0 - 1.0 > 1e-4);
}

// ---------------------------------------------------------------- the lumped limit

/// One segment, no inertance, isothermal, no spool lag, no noise, no leakage and no dead
/// band is the paper's lumped plant (Eq. 1-6): the trajectories agree to integrator
/// accuracy over a voltage sequence that charges, discharges, oscillates and hits both
/// stops.
#[test]
fn one_resistive_segment_is_the_lumped_plant() {
    let p = PlantParams::default();
    let lp = LumpedPlant::new(p, Integrator::default()).unwrap();
    let hp = HiFiPlant::new(p, HiFiParams::lumped_equivalent()).unwrap();
    let mut ls = lp.rest_state(0.0).unwrap();
    let mut hs = hp.rest_state(0.0).unwrap();
    let (mut ex, mut ep) = (0.0f64, 0.0f64);
    let (mut hit_low, mut hit_high) = (false, false);
    for k in 0..4000 {
        let t = k as f64 * 1e-3;
        let u = match t {
            t if t < 0.3 => 6.0,
            t if t < 0.8 => 4.2,
            t if t < 1.5 => 5.0 + 0.8 * (TAU * 2.0 * t).sin(),
            t if t < 2.0 => 0.0,
            t if t < 2.5 => 10.0,
            _ => 5.3,
        };
        lp.step(&mut ls, u, 1e-3).unwrap();
        hp.step(&mut hs, u, 1e-3).unwrap();
        ex = ex.max((ls.x - hs.x()).abs());
        ep = ep
            .max((ls.p_a - hs.p_a()).abs())
            .max((ls.p_l - hs.p_v()).abs());
        hit_low |= hs.x() == -0.5 * p.L_c;
        hit_high |= hs.x() == 0.5 * p.L_c;
    }
    assert!(hit_low && hit_high, "the sequence must reach both stops");
    assert!(ex < 1e-6, "x differs by {ex:e} m");
    assert!(ep < 50.0, "pressures differ by {ep} Pa");
}

/// Slow valve commands: the line's waves and the chamber's thermodynamics do not matter,
/// and the 20-segment plant (polytropic 1, no spool lag, no noise) tracks the lumped plant.
/// Command: a 0.2 Hz sine of 0.05 V whose exhaust half is scaled by the valve's
/// charge/discharge flow ratio (zero mean flow), one full period (5 s).
///
/// Tolerances from the physics, not from a run: the two models place the line's
/// compliance differently along its resistance, so their pressures can differ by at most
/// the line's pressure drop at the largest valve flow, `mdot_max / a(p)`; the piston
/// follows the gas mass, which both models account for identically, so `x` agrees within
/// 2 % of its excursion.
#[test]
fn slow_commands_track_the_lumped_plant() {
    let p = PlantParams::default();
    let lp = LumpedPlant::new(p, Integrator::default()).unwrap();
    // The plain ladder: with the wall's heat exchange the line is not yet isothermal at
    // 0.2 Hz (its slowest thermal mode relaxes at about 1 Hz), a physical difference from
    // the lumped model's isothermal line.
    let hp = HiFiPlant::new(
        p,
        isothermal(HiFiParams {
            spool_tau: 0.0,
            ..ladder()
        }),
    )
    .unwrap();
    let valve = hp.valve();
    let p_eq = p.rest_pressure();
    let gain = valve.k_q(p.p_s, p_eq) / valve.k_q(p_eq, p.p_0);
    let amp = 0.05;
    let mdot_max = p.A_max * amp / 5.0 * valve.k_q(p.p_s, p_eq);
    let drop = mdot_max / (p.line_conductance_coeff() * p_eq);
    let mut ls = lp.rest_state(0.0).unwrap();
    let mut hs = hp.rest_state(0.0).unwrap();
    let (mut ex, mut ep, mut x_max) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..5000 {
        let s = (TAU * 0.2 * k as f64 * 1e-3).sin();
        let u = 5.0 + amp * if s > 0.0 { s } else { gain * s };
        lp.step(&mut ls, u, 1e-3).unwrap();
        hp.step(&mut hs, u, 1e-3).unwrap();
        ex = ex.max((ls.x - hs.x()).abs());
        ep = ep
            .max((ls.p_a - hs.p_a()).abs())
            .max((ls.p_l - hs.p_l()).abs());
        x_max = x_max.max(ls.x.abs());
    }
    assert!(x_max > 2e-3, "the piston must move ({x_max} m)");
    assert!(
        ep < drop,
        "pressures differ by {ep} Pa (line drop {drop} Pa)"
    );
    assert!(ex < 0.02 * x_max, "x differs by {ex:e} m of {x_max} m");
}

// ---------------------------------------------------------------- waves

/// A valve step launches a front that reaches the far end after `L_l/c`.
#[test]
fn pressure_front_arrives_after_the_line_delay() {
    let p = PlantParams::default();
    let delay = p.L_l / wave_speed(&p);
    for n in [20.0, 80.0] {
        let pl = HiFiPlant::new(
            p,
            HiFiParams {
                n_segments: n,
                ..ladder()
            },
        )
        .unwrap();
        let mut s = pl.rest_state(0.0).unwrap();
        let p0 = s.p_a();
        // The final change of the far end: it ends at the supply.
        let threshold = p0 + 0.01 * (p.p_s - p0);
        let dt = 1e-4;
        let (mut t_far_node, mut t_chamber) = (None, None);
        for k in 1..=1000 {
            pl.step(&mut s, 10.0, dt).unwrap();
            let t = k as f64 * dt;
            if t_far_node.is_none() && *s.pressures().last().unwrap() > threshold {
                t_far_node = Some(t);
            }
            if t_chamber.is_none() && s.p_a() > threshold {
                t_chamber = Some(t);
            }
        }
        for (what, t) in [("p_N", t_far_node), ("p_a", t_chamber)] {
            let ratio = t.unwrap() / delay;
            assert!(
                (0.8..=1.2).contains(&ratio),
                "N = {n}: {what} arrives after {ratio} L_l/c"
            );
        }
        // Nothing arrives early: the chamber is undisturbed at 0.7 L_l/c (checked above
        // through the first crossing) and the valve node responds at once.
    }
}

/// Echoes: the front reflects at the (nearly closed) chamber end and, the valve being
/// nearly a flow source, again at the valve, so the valve node sees a pressure jump every
/// round trip `2 L_l/c`. With a closed valve the line rings between two closed ends with
/// the half-wave period `2 L_l/c`; with a valve large enough to hold `p_v` near the
/// supply (a pressure-driven end) it rings with the quarter-wave period `4 L_l/c`.
#[test]
fn echoes_and_ringing_periods() {
    let p = PlantParams::default();
    let c = wave_speed(&p);
    let trip = 2.0 * p.L_l / c;

    // Echo arrivals at node 1 after a valve step (the plain ladder: isothermal speed).
    let pl = HiFiPlant::new(p, ladder()).unwrap();
    let mut s = pl.rest_state(0.0).unwrap();
    let dt = 1e-4;
    let mut p1 = vec![s.p_v()];
    for _ in 0..1600 {
        pl.step(&mut s, 10.0, dt).unwrap();
        p1.push(s.p_v());
    }
    let at = |t: f64| p1[(t / dt).round() as usize];
    for echo in [1.0, 2.0] {
        // Jump between the plateaus half a round trip before and after the echo.
        let (before, after) = (at((echo - 0.25) * trip), at((echo + 0.25) * trip));
        assert!(after - before > 2e4, "echo {echo}: jump {}", after - before);
        let k0 = ((echo - 0.25) * trip / dt) as usize;
        let k = k0
            + p1[k0..]
                .iter()
                .position(|&q| q > 0.5 * (before + after))
                .unwrap();
        let ratio = k as f64 * dt / (echo * trip);
        assert!((0.9..=1.15).contains(&ratio), "echo {echo} at {ratio} x");
    }

    // Closed valve, piston on its top stop, a pressure step along the line: half-wave.
    let nodes: Vec<f64> = (0..20).map(|i| if i < 10 { 4e5 } else { 3e5 }).collect();
    let mut s = pl.initial_state(0.5 * p.L_c, 0.0, 3e5, &nodes).unwrap();
    let mut pa = Vec::new();
    for _ in 0..500 {
        pl.step(&mut s, 5.0, 1e-3).unwrap();
        pa.push(s.p_a());
    }
    assert_eq!(s.x(), 0.5 * p.L_c);
    let period = zero_crossing_period(&pa, 1e-3).unwrap();
    assert!(
        (period / trip - 1.0).abs() < 0.2,
        "closed-closed period {period} s vs 2 L_l/c = {trip} s"
    );

    // A ten times larger valve, fully open: the valve end holds the supply pressure.
    let big = PlantParams {
        A_max: 10.0 * p.A_max,
        ..p
    };
    let pl = HiFiPlant::new(big, ladder()).unwrap();
    let mut s = pl.rest_state(0.5 * p.L_c).unwrap();
    let mut pa = Vec::new();
    for k in 0..600 {
        pl.step(&mut s, 10.0, 1e-3).unwrap();
        if k >= 30 {
            pa.push(s.p_a());
        }
    }
    let period = zero_crossing_period(&pa, 1e-3).unwrap();
    assert!(
        (period / (2.0 * trip) - 1.0).abs() < 0.2,
        "open-closed period {period} s vs 4 L_l/c = {} s",
        2.0 * trip
    );
}

/// Zielke/Trikha unsteady friction damps the line's ringing faster than steady laminar
/// friction: compare the peak-to-peak amplitude of `p_a` one round trip in and four round
/// trips later.
#[test]
fn frequency_dependent_friction_damps_the_resonance_more() {
    let p = PlantParams::default();
    let trip = 2.0 * p.L_l / wave_speed(&p);
    let decay = |correction: f64| {
        let pl = HiFiPlant::new(
            p,
            HiFiParams {
                friction_correction: correction,
                ..ladder()
            },
        )
        .unwrap();
        let nodes: Vec<f64> = (0..20).map(|i| if i < 10 { 4e5 } else { 3e5 }).collect();
        let mut s = pl.initial_state(0.5 * p.L_c, 0.0, 3e5, &nodes).unwrap();
        let mut pa = Vec::new();
        for _ in 0..600 {
            pl.step(&mut s, 5.0, 1e-3).unwrap();
            pa.push(s.p_a());
        }
        let window = |from: f64| {
            let (a, b) = (
                (from * trip / 1e-3) as usize,
                ((from + 1.0) * trip / 1e-3) as usize,
            );
            let w = &pa[a..b];
            w.iter().cloned().fold(f64::MIN, f64::max) - w.iter().cloned().fold(f64::MAX, f64::min)
        };
        window(5.0) / window(1.0)
    };
    let (steady, unsteady) = (decay(0.0), decay(1.0));
    assert!(steady < 1.0 && unsteady < 1.0);
    assert!(
        unsteady < 0.7 * steady,
        "amplitude ratio over 4 round trips: steady {steady}, unsteady {unsteady}"
    );
}

/// The valve-step response of `p_a` converges as the line is refined: the RMS difference
/// to the N = 320 solution falls monotonically over N = 10, 20, 80, at least first order.
#[test]
fn converges_in_the_number_of_segments() {
    let p = PlantParams::default();
    let response = |n: f64| {
        let pl = HiFiPlant::new(
            p,
            HiFiParams {
                n_segments: n,
                ..quiet()
            },
        )
        .unwrap();
        let mut s = pl.rest_state(0.0).unwrap();
        (0..300)
            .map(|k| {
                let u = if k < 150 { 10.0 } else { 3.0 };
                pl.step(&mut s, u, 1e-3).unwrap();
                s.p_a()
            })
            .collect::<Vec<f64>>()
    };
    let reference = response(320.0);
    let rms = |a: &[f64]| {
        (a.iter()
            .zip(&reference)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            / a.len() as f64)
            .sqrt()
    };
    let e: Vec<f64> = [10.0, 20.0, 80.0]
        .iter()
        .map(|&n| rms(&response(n)))
        .collect();
    assert!(e[0] > e[1] && e[1] > e[2], "errors {e:?}");
    // First order against the N = 320 reference: e(20)/e(80) = (1/20 - 1/320)/(1/80 -
    // 1/320) = 5; accept a little less.
    // (N = 10 is still pre-asymptotic: its ladder cutoff 2c/dz is only 93 Hz.)
    assert!(e[1] / e[2] > 3.0, "errors {e:?}");
}

// ---------------------------------------------------------------- frequency response

/// The hi-fi line resonates near the quarter-wave frequency `c/(4 L_l)`; the lumped model
/// has no such peak (its `p_a/p_v` is a first-order lag with a corner far above 10 Hz).
#[test]
fn frequency_response_shows_the_quarter_wave_peak() {
    let p = PlantParams::default();
    let f_qw = wave_speed(&p) / (4.0 * p.L_l);
    let freqs: Vec<f64> = (2..=14).map(f64::from).collect();
    let hifi = frequency_response(p, HiFiParams::laminar_ladder(), &freqs, 0.2).unwrap();
    let peak = hifi
        .iter()
        .max_by(|a, b| a.gain.total_cmp(&b.gain))
        .unwrap();
    assert!(
        (peak.frequency / f_qw - 1.0).abs() < 0.3,
        "peak at {} Hz, c/(4 L_l) = {f_qw} Hz",
        peak.frequency
    );
    assert!(peak.gain > 2.0, "a lightly damped peak: {}", peak.gain);
    let lumped = lumped_frequency_response(p, Integrator::default(), &freqs, 0.2).unwrap();
    for q in &lumped {
        assert!((q.gain - 1.0).abs() < 0.02, "lumped {q:?}");
        assert!(q.phase < 0.0 && q.phase > -0.2, "lumped {q:?}");
    }
}

/// Against the analytic response of the continuous line: the 80-segment ladder agrees
/// closely and better than the 20-segment one (isothermal chamber).
#[test]
fn frequency_response_matches_the_transmission_line() {
    let p = PlantParams::default();
    let freqs: Vec<f64> = (1..=14).map(f64::from).collect();
    let mut rms = Vec::new();
    for (n, gain_tol, phase_tol) in [(20.0, 0.15, 0.25), (80.0, 0.06, 0.1)] {
        let h = isothermal(HiFiParams {
            n_segments: n,
            ..HiFiParams::laminar_ladder()
        });
        let r = frequency_response(p, h, &freqs, 0.2).unwrap();
        let mut sq = 0.0;
        for q in &r {
            let a = line_response(&p, q.frequency);
            let dg = q.gain / a.abs() - 1.0;
            let mut dph = q.phase - a.arg();
            if dph > PI {
                dph -= TAU;
            } else if dph < -PI {
                dph += TAU;
            }
            assert!(dg.abs() < gain_tol, "N = {n}, {q:?}: gain off by {dg}");
            assert!(dph.abs() < phase_tol, "N = {n}, {q:?}: phase off by {dph}");
            sq += dg * dg;
        }
        rms.push((sq / r.len() as f64).sqrt());
    }
    assert!(rms[1] < 0.5 * rms[0], "{rms:?}");
}

#[test]
fn frequency_response_rejects_bad_inputs() {
    let p = PlantParams::default();
    let e = frequency_response(p, HiFiParams::default(), &[5.0, -1.0], 0.2).unwrap_err();
    assert!(matches!(e, PneuError::Parameter(e) if e.field == "freqs[1]"));
    let e = lumped_frequency_response(p, Integrator::default(), &[5.0], 0.0).unwrap_err();
    assert!(matches!(e, PneuError::Parameter(e) if e.field == "amplitude_u"));
}

// ---------------------------------------------------------------- valve, needle

/// The spool lags the command with its time constant: after one `tau` it has covered
/// `1 - 1/e` of the way.
#[test]
fn spool_follows_a_first_order_lag() {
    let p = PlantParams::default();
    let pl = HiFiPlant::new(p, quiet()).unwrap();
    let tau = pl.hifi().spool_tau;
    let mut s = pl.rest_state(0.0).unwrap();
    pl.step(&mut s, 10.0, tau).unwrap();
    assert!((s.spool_position() - (1.0 - (-1.0f64).exp())).abs() < 1e-12);
    assert!((s.spool_area() - p.A_max * s.spool_position()).abs() < 1e-20);
}

/// Dead band: commands inside it leave the valve shut (no flow, the plant stays at rest);
/// leakage: a closed valve with leakage settles the line at the pressure where the supply
/// leak and the exhaust leak balance, `K_q(p_s, p) = K_q(p, p_0)`.
#[test]
fn dead_band_and_leakage() {
    let p = PlantParams::default();
    let pl = HiFiPlant::new(
        p,
        HiFiParams {
            dead_band: 0.1,
            ..quiet()
        },
    )
    .unwrap();
    let mut s = pl.rest_state(0.0).unwrap();
    for _ in 0..200 {
        pl.step(&mut s, 5.45, 1e-3).unwrap();
    }
    assert_eq!(s.spool_area(), 0.0);
    assert!((s.p_v() - p.rest_pressure()).abs() < 1e-6);

    let pl = HiFiPlant::new(
        p,
        HiFiParams {
            leakage_area: 0.2 * p.A_max,
            ..quiet()
        },
    )
    .unwrap();
    let mut s = pl.rest_state(0.5 * p.L_c).unwrap();
    for _ in 0..1500 {
        pl.step(&mut s, 5.0, 1e-2).unwrap();
    }
    // Bisection on the balance of the two leaks, with the valve's own K_q.
    let v = pl.valve();
    let (mut lo, mut hi) = (p.p_0, p.p_s);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if v.k_q(p.p_s, mid) > v.k_q(mid, p.p_0) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    assert!(
        (s.p_v() - lo).abs() < 100.0 && (s.p_a() - lo).abs() < 100.0,
        "line {} Pa, chamber {} Pa, balance {lo} Pa",
        s.p_v(),
        s.p_a()
    );
}

/// Needle: a piston pushed into tissue settles where the chamber force balances the load
/// plus the tissue spring (no Coulomb friction here, so the balance is exact); the tissue
/// never pulls.
#[test]
fn needle_tissue_force() {
    let p = PlantParams {
        F_f: 0.0,
        ..PlantParams::default()
    };
    let entry = 0.01;
    let h = HiFiParams {
        needle_entry: entry,
        needle_k: 300.0,
        needle_c: 20.0,
        ..quiet()
    };
    let pl = HiFiPlant::new(p, h).unwrap();
    assert_eq!(pl.needle_force(entry + 0.01, -1.0), 0.0);
    assert!((pl.needle_force(entry + 0.01, 0.1) - (3.0 + 2.0)).abs() < 1e-12);
    assert_eq!(pl.needle_force(entry - 1e-3, 0.5), 0.0);
    let mut s = pl.rest_state(0.0).unwrap();
    for k in 0..3000 {
        pl.step(&mut s, if k < 150 { 5.3 } else { 5.0 }, 1e-3)
            .unwrap();
    }
    assert!(
        s.x() > entry + 1e-3,
        "the needle must be in tissue: x = {}",
        s.x()
    );
    assert!(s.v().abs() < 1e-6);
    let load = p.p_b * p.A_b + p.p_0 * p.A_r + p.d_f;
    let tissue = 300.0 * (s.x() - entry);
    assert!((s.p_a() * p.A_a - load - tissue).abs() < 1e-3);
    // A rest state inside the tissue includes the spring in its balance.
    let s = pl.rest_state(entry + 0.01).unwrap();
    assert!((s.p_a() * p.A_a - load - 3.0).abs() < 1e-9);
}

// ---------------------------------------------------------------- sensors

#[test]
fn sensor_noise_is_seeded_and_quantized() {
    let p = PlantParams::default();
    let readings = |seed: f64| {
        let pl = HiFiPlant::new(
            p,
            HiFiParams {
                seed,
                ..HiFiParams::default()
            },
        )
        .unwrap();
        let mut s = pl.rest_state(0.01).unwrap();
        (0..2000).map(|_| pl.measure(&mut s)).collect::<Vec<_>>()
    };
    let a = readings(1.0);
    assert_eq!(a, readings(1.0));
    assert_ne!(a, readings(2.0));
    let h = HiFiParams::default();
    let p_eq = p.rest_pressure();
    for m in &a {
        let k = m.x / h.x_quantum;
        assert!(
            (k - k.round()).abs() < 1e-6,
            "{} is not a multiple of the quantum",
            m.x
        );
    }
    // Sample standard deviations near the configured ones (2000 samples: +-4 % at 1 sigma
    // of a standard deviation estimate is sqrt(1/(2n)) = 1.6 %).
    let std = |v: Vec<f64>| {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
    };
    let sx = std(a.iter().map(|m| m.x).collect());
    let sp = std(a.iter().map(|m| m.p_v - p_eq).collect());
    // Quantization adds q^2/12 to the variance.
    let want_x = (h.x_noise.powi(2) + h.x_quantum.powi(2) / 12.0).sqrt();
    assert!((sx / want_x - 1.0).abs() < 0.08, "{sx} vs {want_x}");
    assert!((sp / h.p_noise - 1.0).abs() < 0.08, "{sp}");
    // Noise off: exact readings.
    let pl = HiFiPlant::new(p, quiet()).unwrap();
    let mut s = pl.rest_state(0.0123456789).unwrap();
    let m = pl.measure(&mut s);
    assert_eq!((m.x, m.p_v), (s.x(), s.p_v()));
}

/// A cloned state is a checkpoint: both copies continue bit-identically, sensor noise
/// included.
#[test]
fn cloned_state_resumes_identically() {
    let p = PlantParams::default();
    let pl = HiFiPlant::new(
        p,
        HiFiParams {
            friction_correction: 1.0,
            ..HiFiParams::laminar_ladder()
        },
    )
    .unwrap();
    let mut s = pl.rest_state(0.0).unwrap();
    let u = |k: usize| 5.0 + 0.5 * (k as f64 * 0.01).sin();
    for k in 0..300 {
        pl.step(&mut s, u(k), 1e-3).unwrap();
        pl.measure(&mut s);
    }
    let mut copy = s.clone();
    for k in 300..600 {
        pl.step(&mut s, u(k), 1e-3).unwrap();
        pl.step(&mut copy, u(k), 1e-3).unwrap();
        assert_eq!(pl.measure(&mut s), pl.measure(&mut copy));
    }
    assert_eq!(s, copy);
}

// ---------------------------------------------------------------- closed loop

/// The plant runs in the shared closed loop (`SimPlant`): the run completes on the default
/// options and its metrics are finite. (How well the lumped-model controller copes with
/// waves is a question for the controller, not asserted here.)
#[test]
fn runs_in_the_closed_loop() {
    let spec = RunSpec {
        duration: 2.0,
        record: false,
        ..RunSpec::new(Reference::sine())
    };
    let pl = HiFiPlant::new(spec.params, HiFiParams::default()).unwrap();
    let r = pneu_core::sim::run_loop(&spec, &pl).unwrap();
    assert_eq!(r.metrics.steps, 2000);
    assert!(r.metrics.max_abs_error.is_finite() && r.metrics.rms_error.is_finite());
    // The lumped-equivalent options reproduce the lumped plant's closed loop.
    let lumped = simulate(&spec).unwrap().metrics;
    let pl = HiFiPlant::new(spec.params, HiFiParams::lumped_equivalent()).unwrap();
    let same = pneu_core::sim::run_loop(&spec, &pl).unwrap().metrics;
    assert!((same.max_abs_error - lumped.max_abs_error).abs() < 1e-6);
    assert!((same.rms_error - lumped.rms_error).abs() < 1e-6);
}

// ---------------------------------------------------------------- validation

#[test]
fn bad_options_name_the_field() {
    for (name, value) in [
        ("n_segments", 0.0),
        ("n_segments", 2.5),
        ("n_segments", f64::NAN),
        ("inertance", 0.5),
        ("friction_correction", 2.0),
        ("alpha_in", 0.9),
        ("alpha_out", 2.0),
        ("alpha_work", f64::INFINITY),
        ("spool_tau", -1e-3),
        ("dead_band", 1.0),
        ("leakage_area", -1e-9),
        ("x_quantum", f64::NAN),
        ("x_noise", -1.0),
        ("p_noise", f64::INFINITY),
        ("seed", -1.0),
        ("seed", 1.5),
        ("needle_entry", f64::NAN),
        ("needle_entry", f64::NEG_INFINITY),
        ("needle_k", -1.0),
        ("needle_c", f64::NAN),
    ] {
        let err = HiFiParams::with_overrides([(name, value)]).unwrap_err();
        assert_eq!(err.field, name, "{name} = {value}: {err}");
    }
    // The friction correction acts on the flows' inertia.
    let err = HiFiParams::with_overrides([
        ("inertance", 0.0),
        ("wall_modes", 0.0),
        ("heat_transfer", 0.0),
        ("turbulence", 0.0),
        ("friction_correction", 1.0),
    ])
    .unwrap_err();
    assert_eq!(err.field, "friction_correction");
    // The wall modes are the flows' own dynamics, and they already are unsteady friction.
    let err = HiFiParams::with_overrides([("inertance", 0.0)]).unwrap_err();
    assert_eq!(err.field, "wall_modes");
    let err = HiFiParams::with_overrides([("friction_correction", 1.0)]).unwrap_err();
    assert_eq!(err.field, "friction_correction");
    for (name, value) in [
        ("wall_modes", 2.5),
        ("wall_modes", 21.0),
        ("heat_transfer", 0.5),
        ("turbulence", 2.0),
        ("gamma", 1.0),
        ("gamma", 1.7),
        ("prandtl", 0.0),
    ] {
        let err = HiFiParams::with_overrides([(name, value)]).unwrap_err();
        assert_eq!(err.field, name, "{name} = {value}: {err}");
    }
    for (name, other) in [
        ("heat_transfer", "turbulence"),
        ("turbulence", "heat_transfer"),
    ] {
        let err = HiFiParams::with_overrides([("wall_modes", 0.0), (other, 0.0), (name, 1.0)])
            .unwrap_err();
        assert_eq!(err.field, name);
    }
    let err = HiFiParams::with_overrides([("n_segment", 3.0)]).unwrap_err();
    assert!(err.allowed.contains("n_segments"));
    // The plant validates both sets; states are checked.
    let bad = PlantParams {
        m: 0.0,
        ..PlantParams::default()
    };
    assert_eq!(
        HiFiPlant::new(bad, HiFiParams::default())
            .unwrap_err()
            .field,
        "m"
    );
    let pl = HiFiPlant::new(PlantParams::default(), HiFiParams::default()).unwrap();
    assert_eq!(pl.rest_state(0.2).unwrap_err().field, "x0");
    assert_eq!(
        pl.initial_state(0.0, 0.0, 3e5, &[3e5; 3])
            .unwrap_err()
            .field,
        "p_nodes"
    );
    assert_eq!(
        pl.initial_state(0.0, 0.0, -1.0, &[3e5; 20])
            .unwrap_err()
            .field,
        "p_a"
    );
    // Needle entry finite or +inf; +inf (the default) is valid.
    assert!(HiFiParams::with_overrides([("needle_entry", f64::INFINITY)]).is_ok());
    assert!(HiFiParams::with_overrides([("needle_entry", -0.01)]).is_ok());
}

#[test]
fn step_errors_instead_of_panicking() {
    let p = PlantParams::default();
    let pl = HiFiPlant::new(p, HiFiParams::default()).unwrap();
    let other = HiFiPlant::new(
        p,
        HiFiParams {
            n_segments: 5.0,
            ..HiFiParams::default()
        },
    )
    .unwrap();
    let mut s = other.rest_state(0.0).unwrap();
    let e = pl.step(&mut s, 5.0, 1e-3).unwrap_err();
    assert_eq!(e.signal(), "state_size");
    let mut s = pl.rest_state(0.0).unwrap();
    assert_eq!(pl.step(&mut s, f64::NAN, 1e-3).unwrap_err().signal(), "u");
}

// ---------------------------------------------------------------- no allocation

mod common;
use common::allocations;

#[global_allocator]
static GLOBAL: common::Counting = common::Counting;

#[test]
fn step_and_measure_do_not_allocate() {
    let p = PlantParams::default();
    for h in [
        HiFiParams {
            leakage_area: 1e-8,
            dead_band: 0.05,
            needle_entry: 0.0,
            ..HiFiParams::default()
        },
        HiFiParams {
            friction_correction: 1.0,
            leakage_area: 1e-8,
            dead_band: 0.05,
            needle_entry: 0.0,
            ..HiFiParams::laminar_ladder()
        },
        HiFiParams {
            inertance: 0.0,
            n_segments: 4.0,
            ..HiFiParams::laminar_ladder()
        },
    ] {
        let pl = HiFiPlant::new(p, h).unwrap();
        let mut s = pl.rest_state(-0.02).unwrap();
        let before = allocations();
        for k in 0..3000 {
            let u = 5.0 + 1.5 * (k as f64 * 0.004).sin();
            let m = pl.measure(&mut s);
            assert!(m.x.is_finite());
            pl.step(&mut s, u, 1e-3).unwrap();
        }
        let after = allocations();
        assert_eq!(after - before, 0, "{} allocations", after - before);
        // The counter works.
        let v: Vec<f64> = Vec::with_capacity(4);
        assert!(allocations() > after);
        drop(v);
    }
}
