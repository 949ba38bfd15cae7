//! The high-fidelity plant's default line, the dissipative line (wall shear and heat
//! exchange in modal form, turbulent friction at large flows), against closed-form
//! physics. Its small-signal response against the exact dissipative model is checked in
//! the Python suite (tests/test_line_physics.py: the exact model needs Bessel functions of
//! complex argument, which scipy has).

#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

use pneu_core::*;

fn quiet() -> HiFiParams {
    HiFiParams {
        x_quantum: 0.0,
        x_noise: 0.0,
        p_noise: 0.0,
        ..HiFiParams::default()
    }
}

/// Time at which the far node first rises by 1 % of the final change after a valve step,
/// s (the front), sampled every 0.1 ms.
fn front_time(h: HiFiParams) -> f64 {
    let p = PlantParams::default();
    let pl = HiFiPlant::new(p, h).unwrap();
    let mut s = pl.rest_state(0.0).unwrap();
    let p0 = *s.pressures().last().unwrap();
    let threshold = p0 + 0.01 * (p.p_s - p0);
    let dt = 1e-4;
    for k in 1..2000 {
        pl.step(&mut s, 10.0, dt).unwrap();
        if *s.pressures().last().unwrap() > threshold {
            return k as f64 * dt;
        }
    }
    f64::NAN
}

/// With the wall's heat exchange the front travels at the adiabatic speed of sound
/// `sqrt(gamma R T_s)` (the fast compression has no time to exchange heat); the plain
/// ladder's isothermal segments carry it at `sqrt(R T_s)`, about 18 % slower.
#[test]
fn the_front_travels_at_the_adiabatic_speed() {
    let p = PlantParams::default();
    // The far node sits at (N - 1) dz from the valve.
    let dist = p.L_l * 19.0 / 20.0;
    let adiabatic = dist / (1.4 * p.R * p.T_s).sqrt();
    let isothermal = dist / (p.R * p.T_s).sqrt();
    let t_heat = front_time(quiet());
    let t_ladder = front_time(HiFiParams::laminar_ladder());
    // The discrete ladder disperses the front: its 1 % point comes within 2 ms of the
    // continuous front's arrival; the two speeds differ by 4.6 ms over this distance.
    assert!(
        (t_heat - adiabatic).abs() < 2e-3,
        "front after {t_heat} s, adiabatic {adiabatic} s"
    );
    assert!(
        (t_ladder - isothermal).abs() < 2e-3,
        "ladder front after {t_ladder} s, isothermal {isothermal} s"
    );
}

/// A valve with 100 times the orifice holds the port at the supply pressure (the valve's
/// pressure sensitivity is always in the substep rule: with it taken only within 5 % of
/// equal pressures the port stuck 5.6 % below the supply).
#[test]
fn a_large_valve_holds_the_port_at_the_supply() {
    let p = PlantParams {
        A_max: 100.0 * PlantParams::default().A_max,
        ..PlantParams::default()
    };
    for h in [quiet(), HiFiParams::laminar_ladder()] {
        let pl = HiFiPlant::new(p, h).unwrap();
        let mut s = pl.rest_state(0.0).unwrap();
        let mut substeps = 0;
        for _ in 0..100 {
            substeps = substeps.max(pl.step(&mut s, 10.0, 1e-3).unwrap().substeps);
        }
        let gap = 1.0 - s.p_v() / p.p_s;
        assert!(gap.abs() < 2e-3, "p_v {} Pa, p_s {} Pa", s.p_v(), p.p_s);
        eprintln!("most substeps per period: {substeps}");
    }
}

/// Turbulent friction slows a fully open valve's charge of the line: the flows of a
/// 1 bar-plus step reach Reynolds numbers in the turbulent range, where the friction
/// grows several-fold; small signals are untouched.
#[test]
fn turbulence_damps_large_flows_only() {
    let p = PlantParams::default();
    let run = |turbulence: f64, u: f64| {
        let pl = HiFiPlant::new(
            p,
            HiFiParams {
                turbulence,
                ..quiet()
            },
        )
        .unwrap();
        let mut s = pl.rest_state(0.0).unwrap();
        let mut flows = vec![0.0; 20];
        let (mut re_max, mut pa) = (0.0f64, Vec::new());
        for _ in 0..300 {
            pl.step(&mut s, u, 1e-3).unwrap();
            pl.link_flows(&s, &mut flows);
            let q = flows.iter().fold(0.0f64, |m, q| m.max(q.abs()));
            re_max = re_max.max(q * p.D_l / (p.A_l * p.mu));
            pa.push(s.p_a());
        }
        (re_max, pa)
    };
    let (re, turbulent) = run(1.0, 10.0);
    let (_, laminar) = run(0.0, 10.0);
    assert!(
        re > 4000.0,
        "a fully open valve drives turbulent flow (Re {re})"
    );
    // The chamber's first rise is slower with the extra friction.
    let t50 = |pa: &[f64]| {
        let (a, b) = (pa[0], *pa.last().unwrap());
        pa.iter().position(|&x| x > a + 0.5 * (b - a)).unwrap()
    };
    assert!(
        t50(&turbulent) > t50(&laminar),
        "{} vs {}",
        t50(&turbulent),
        t50(&laminar)
    );
    // A small command stays laminar and gives the same response bit for bit.
    let (re_small, a) = run(1.0, 5.1);
    let (_, b) = run(0.0, 5.1);
    assert!(re_small < 2300.0, "Re {re_small}");
    assert_eq!(a, b);
}

/// A checkpoint of the high-fidelity state restores into a plant of the same options and
/// continues bit for bit; a plant of another layout refuses it.
#[test]
fn checkpoint_round_trip() {
    let p = PlantParams::default();
    let pl = HiFiPlant::new(p, HiFiParams::default()).unwrap();
    let mut s = pl.rest_state(-0.02).unwrap();
    for k in 0..300 {
        pl.step(&mut s, 5.0 + 3.0 * (k as f64 * 0.02).sin(), 1e-3)
            .unwrap();
        pl.measure(&mut s);
    }
    let bytes = s.to_bytes();
    let mut r = pl.state_from_bytes(&bytes).unwrap();
    assert_eq!(r, s);
    for _ in 0..200 {
        pl.step(&mut s, 7.0, 1e-3).unwrap();
        pl.step(&mut r, 7.0, 1e-3).unwrap();
        assert_eq!(pl.measure(&mut s), pl.measure(&mut r));
    }
    assert_eq!(r, s);
    let other = HiFiPlant::new(p, HiFiParams::laminar_ladder()).unwrap();
    assert_eq!(other.state_from_bytes(&bytes).unwrap_err().field, "state");
    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert!(pl.state_from_bytes(&bad).is_err());
    assert!(pl.state_from_bytes(&bytes[..bytes.len() - 8]).is_err());
    // Every single-bit flip is refused (the CRC-32C at the end).
    for bit in 0..bytes.len() * 8 {
        let mut f = bytes.clone();
        f[bit / 8] ^= 1 << (bit % 8);
        assert!(
            pl.state_from_bytes(&f).is_err(),
            "bit {bit} of {}",
            bytes.len() * 8
        );
    }
    let mut f = bytes.clone();
    f[40] ^= 1;
    assert!(pl
        .state_from_bytes(&f)
        .unwrap_err()
        .value
        .contains("a checksum mismatch: the bytes are corrupted"));
}

/// Replaying a closed-loop run's valve voltages open loop from the run's start state
/// reproduces its plant trajectory bit for bit, sensor noise included.
#[test]
fn open_loop_replay_of_a_closed_loop_run() {
    let mut spec = RunSpec::new(Reference::sine());
    spec.plant = PlantKind::HighFidelity;
    spec.duration = 1.0;
    let run = simulate(&spec).unwrap();
    let tr = run.trace.unwrap();
    let u = tr.signal("u").unwrap();
    let pl = HiFiPlant::new(spec.params, HiFiParams::default()).unwrap();
    let s0 = pl.rest_state(Reference::sine().at(0, spec.dt).x).unwrap();
    let ol = sim::open_loop_plant(&pl, s0, u, spec.dt).unwrap();
    assert_eq!(&ol.x[..u.len()], tr.signal("x").unwrap());
    assert_eq!(&ol.p_a[..u.len()], tr.signal("p_a").unwrap());
    assert_eq!(&ol.p_l[..u.len()], tr.signal("p_l").unwrap());
    assert_eq!(ol.warnings.total_substeps, run.warnings.total_substeps);
}

/// The probes of issue 28 (no result within 60 s, Ctrl-C ignored) are refused at
/// construction, before any step, naming the option and the estimated cost; the defaults
/// and a fine 500-segment line are within the budget.
#[test]
fn options_past_the_cost_budget_are_refused() {
    let d = PlantParams::default();
    let h = HiFiParams::default();
    let short = PlantParams {
        L_l: 0.01,
        V_l: 0.01 * d.A_l,
        ..d
    };
    for (field, p, hifi) in [
        (
            "n_segments",
            d,
            HiFiParams {
                n_segments: 1000.0,
                ..h
            },
        ),
        (
            "n_segments",
            d,
            HiFiParams {
                n_segments: 10000.0,
                ..h
            },
        ),
        ("n_segments", short, h),
        (
            "leakage_area",
            d,
            HiFiParams {
                leakage_area: 1.0,
                ..h
            },
        ),
        (
            "needle_k",
            d,
            HiFiParams {
                needle_k: 1e15,
                ..h
            },
        ),
        (
            "needle_c",
            d,
            HiFiParams {
                needle_c: 1e15,
                ..h
            },
        ),
    ] {
        let e = HiFiPlant::new(p, hifi).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert!(
            e.allowed.contains("estimated") && e.allowed.contains("1e9"),
            "{e}"
        );
    }
    let e = HiFiPlant::new(short, h).unwrap_err();
    assert!(e.allowed.contains("L_l / n_segments = 5.00e-4 m"), "{e}");
    for hifi in [
        h,
        HiFiParams {
            n_segments: 500.0,
            ..h
        },
    ] {
        let pl = HiFiPlant::new(d, hifi).unwrap();
        let (cost, n) = pl.cost_estimate().unwrap();
        assert!(cost <= pneu_core::plant::hifi::COST_BUDGET && n >= 1);
    }
    // A fixed substep count is the caller's choice: not refused.
    assert!(HiFiPlant::with_integrator(
        d,
        HiFiParams {
            n_segments: 1000.0,
            ..h
        },
        Integrator::Rk4Fixed { n: 4 }
    )
    .is_ok());
}
