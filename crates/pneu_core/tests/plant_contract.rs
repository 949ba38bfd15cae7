//! The plant contract, once, generically over `P: Plant`: what the closed loop, the
//! replays and the step API rely on of any plant. Run on the lumped plant, on the
//! high-fidelity plant with several line models, and on both through `AnyPlant`.

#![allow(clippy::unwrap_used, clippy::panic)]

use pneu_core::*;

/// Checks the contract on `plant` (`what` names it in failures).
fn contract<P: Plant>(plant: &P, what: &str) {
    let dt = 1e-3;
    let half = 0.5 * plant.params().L_c;
    // A start outside the stroke is refused, naming the field.
    for bad in [half + 1e-3, -half - 1e-3, f64::NAN] {
        let e = plant.rest_state(bad).err().unwrap();
        assert_eq!(e.field, "x0", "{what}");
    }
    for x0 in [-0.07, -0.03, 0.0, 0.05] {
        // At rest in force balance with the valve closed, it stays there; time advances by
        // the period, and the readings are finite.
        let mut s = plant.rest_state(x0).unwrap();
        let p0 = plant.truth(&s).p_a;
        assert_eq!(plant.time(&s), 0.0, "{what}");
        for k in 1..=500 {
            plant.step(&mut s, valve::U_NEUTRAL, dt).unwrap();
            assert!((plant.time(&s) - k as f64 * dt).abs() < 1e-12, "{what}");
        }
        let t = plant.truth(&s);
        assert!((t.x - x0).abs() < 1e-12, "{what}: x drifted to {}", t.x);
        assert!(t.v.abs() < 1e-12, "{what}: v = {}", t.v);
        assert!((t.p_a - p0).abs() < 1e-6, "{what}: p_a {} -> {}", p0, t.p_a);
        assert!((t.p_l - p0).abs() < 1e-6, "{what}: p_l {}", t.p_l);
        let m = plant.measure(&mut s);
        assert!(m.x.is_finite() && m.p_v.is_finite(), "{what}");
        assert!(
            (m.x - t.x).abs() < 1e-4 && (m.p_v - t.p_v).abs() < 2e3,
            "{what}: {m:?}"
        );
    }
    // The supply at its nominal value is the plain step, bit for bit.
    let s0 = plant.rest_state(0.0).unwrap();
    let (mut a, mut b) = (s0.clone(), s0.clone());
    for _ in 0..50 {
        plant.step(&mut a, 6.5, dt).unwrap();
        plant
            .step_with_supply(&mut b, 6.5, dt, plant.params().p_s)
            .unwrap();
    }
    let (ta, tb) = (plant.truth(&a), plant.truth(&b));
    assert_eq!(
        (ta.x.to_bits(), ta.p_a.to_bits(), ta.p_l.to_bits()),
        (tb.x.to_bits(), tb.p_a.to_bits(), tb.p_l.to_bits()),
        "{what}"
    );
    // Physical direction: a valve open to the supply fills chamber A, one open to the
    // exhaust empties it (50 ms from rest, the piston held by nothing but the gas).
    for (u, rises) in [(7.0, true), (3.0, false)] {
        let mut s = plant.rest_state(0.0).unwrap();
        let p0 = plant.truth(&s).p_a;
        for _ in 0..50 {
            plant.step(&mut s, u, dt).unwrap();
        }
        let p1 = plant.truth(&s).p_a;
        assert_eq!(p1 > p0, rises, "{what}: u = {u}: p_a {p0} -> {p1}");
        // A lower supply fills it more slowly.
        if rises {
            let mut sag = plant.rest_state(0.0).unwrap();
            for _ in 0..50 {
                plant
                    .step_with_supply(&mut sag, u, dt, 0.8 * plant.params().p_s)
                    .unwrap();
            }
            assert!(plant.truth(&sag).p_a < p1, "{what}");
        }
    }
}

#[test]
fn the_lumped_plant_keeps_the_contract() {
    let p = PlantParams::default();
    for integrator in [
        Integrator::default(),
        Integrator::Rk4Fixed { n: 20 },
        Integrator::Ros2 { n: 8 },
    ] {
        contract(
            &LumpedPlant::new(p, integrator).unwrap(),
            &format!("lumped {integrator:?}"),
        );
    }
}

#[test]
fn the_high_fidelity_plant_keeps_the_contract() {
    let p = PlantParams::default();
    for (name, h) in [
        ("default", HiFiParams::default()),
        (
            "laminar ladder, friction correction",
            HiFiParams {
                friction_correction: 1.0,
                ..HiFiParams::laminar_ladder()
            },
        ),
        ("laminar ladder", HiFiParams::laminar_ladder()),
        (
            "no inertance, 5 segments",
            HiFiParams {
                inertance: 0.0,
                n_segments: 5.0,
                ..HiFiParams::laminar_ladder()
            },
        ),
        ("lumped equivalent", HiFiParams::lumped_equivalent()),
    ] {
        contract(
            &HiFiPlant::new(p, h).unwrap(),
            &format!("high-fidelity {name}"),
        );
    }
}

#[test]
fn the_one_dispatch_keeps_the_contract() {
    let p = PlantParams::default();
    for kind in [PlantKind::Lumped, PlantKind::HighFidelity] {
        let plant = AnyPlant::new(kind, p, None, None).unwrap();
        assert_eq!(plant.kind(), kind);
        contract(&plant, kind.name());
    }
    // Its refusals are the run specification's.
    let e = AnyPlant::new(PlantKind::Lumped, p, Some(HiFiParams::default()), None).unwrap_err();
    assert_eq!(e.field, "hifi");
    let e = AnyPlant::new(
        PlantKind::HighFidelity,
        p,
        None,
        Some(Integrator::Ros2 { n: 4 }),
    )
    .unwrap_err();
    assert_eq!(e.field, "integrator");
    // A state of the other kind is an error, not garbage.
    let lumped = AnyPlant::new(PlantKind::Lumped, p, None, None).unwrap();
    let hifi = AnyPlant::new(PlantKind::HighFidelity, p, None, None).unwrap();
    let mut s = hifi.rest_state(0.0).unwrap();
    assert!(lumped.step(&mut s, 5.0, 1e-3).is_err());
    assert!(lumped.measure(&mut s).x.is_nan());
}
