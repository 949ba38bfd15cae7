#![allow(clippy::unwrap_used, clippy::indexing_slicing)]
//! Closed-loop behaviour on the lumped plant: tracking, observer convergence, the paper's
//! printed gains, determinism of batches.

use pneu_core::*;

/// A run of the paper's DSC (this file's subject; the default controller is the
/// line-preview one, tests/line_preview.rs).
fn run(reference: Reference, f: impl FnOnce(&mut RunSpec)) -> RunResult {
    let mut spec = RunSpec::new(reference).with_controller(ControllerKind::Dsc);
    f(&mut spec);
    simulate(&spec).unwrap()
}

/// The DSC with the default gains tracks the paper's sine on the lumped plant, observer
/// started at 2.0 bar (docs/scenarios.md): errors of a few millimetres on a 125 mm stroke, with
/// the valve mostly unsaturated.
#[test]
fn dsc_tracks_the_sine() {
    let m = run(Reference::sine(), |_| {}).metrics;
    println!("sine: {m:?}");
    assert!(m.max_abs_error < 3e-3, "{m:?}");
    assert!(m.steady_error.unwrap() < 3e-3, "{m:?}");
    assert!(m.rms_error < 1e-3, "{m:?}");
    assert!(m.valve_saturation < 0.25, "{m:?}");
}

/// Both laws track every named reference without leaving the stroke's middle.
#[test]
fn both_controllers_track_all_references() {
    for r in [
        Reference::sine(),
        Reference::smooth_square(),
        Reference::Periodic4s,
    ] {
        for kind in [ControllerKind::Dsc, ControllerKind::NoLineCompensation] {
            let m = run(r.clone(), |s| s.controller = kind).metrics;
            assert!(m.max_abs_error < 5e-3, "{r:?} {kind:?}: {m:?}");
        }
    }
}

/// The paper's observer (no output injection) converges from a 0.81 bar error on the
/// lumped plant: the error shrinks window by window and ends below 1 % of its start.
#[test]
fn observer_converges_from_a_wrong_start() {
    let res = run(Reference::sine(), |s| s.duration = 40.0);
    let tr = res.trace.unwrap();
    let (pa, pah) = (tr.signal("p_a").unwrap(), tr.signal("p_a_hat").unwrap());
    let (pl, plh) = (tr.signal("p_l").unwrap(), tr.signal("p_l_hat").unwrap());
    let window = |s: usize, a: &[f64], b: &[f64]| {
        (s * 4000..(s + 1) * 4000)
            .map(|k| (a[k] - b[k]).abs())
            .fold(0.0, f64::max)
    };
    let start = (pa[0] - pah[0]).abs();
    assert!(start > 0.8e5);
    let mut last = f64::INFINITY;
    for s in 0..10 {
        let e = window(s, pa, pah).max(window(s, pl, plh));
        assert!(e < last, "window {s}: {e} >= {last}");
        last = e;
    }
    assert!(last < 0.01 * start, "final observer error {last} Pa");
}

/// Started at the true pressures, the observer stays within 1 kPa of the plant all along.
#[test]
fn observer_started_right_stays_right() {
    let p_eq = PlantParams::default().rest_pressure();
    let m = run(Reference::sine(), |s| s.observer_init = p_eq).metrics;
    assert!(
        m.observer_error.unwrap() < 1e3 && m.observer_error_p_l.unwrap() < 1e3,
        "{m:?}"
    );
}

/// Erratum E7: Table 1's filter constants read as seconds make the loop fail.
#[test]
fn paper_table1_gains_fail_to_track() {
    let m = run(Reference::sine(), |s| {
        s.gains = DscGains::preset("paper-table1").unwrap().into()
    })
    .metrics;
    assert!(m.max_abs_error > 0.05, "{m:?}");
}

/// Batches equal serial runs bit for bit, with any number of workers.
#[test]
fn batches_are_deterministic() {
    let mut specs = Vec::new();
    for (i, r) in [
        Reference::sine(),
        Reference::smooth_square(),
        Reference::Periodic4s,
    ]
    .iter()
    .enumerate()
    {
        let kind = match i {
            0 => ControllerKind::Dsc,
            1 => ControllerKind::NoLineCompensation,
            _ => ControllerKind::LinePreview,
        };
        let mut s = RunSpec::new(r.clone()).with_controller(kind);
        s.duration = 3.0;
        s.params.b = 5.0 + i as f64;
        specs.push(s);
    }
    let serial: Vec<RunResult> = specs.iter().map(|s| simulate(s).unwrap()).collect();
    for workers in [Some(1), Some(2), None] {
        let batch: Vec<RunResult> = simulate_many(&specs, workers)
            .into_iter()
            .map(|r| r.unwrap())
            .collect();
        assert_eq!(batch.len(), serial.len());
        for (a, b) in batch.iter().zip(&serial) {
            let (ta, tb) = (a.trace.as_ref().unwrap(), b.trace.as_ref().unwrap());
            assert!(ta
                .data
                .iter()
                .zip(&tb.data)
                .all(|(x, y)| x.to_bits() == y.to_bits()));
            assert_eq!(a.metrics, b.metrics);
        }
    }
}

/// Metrics-only runs give the same metrics as recorded runs.
#[test]
fn metrics_only_matches_recorded() {
    let a = run(Reference::Periodic4s, |_| {});
    let b = run(Reference::Periodic4s, |s| s.record = false);
    assert!(b.trace.is_none());
    assert_eq!(a.metrics, b.metrics);
}

/// The sensor step of Fig. 9: the loop follows the shifted reading (the true position
/// jumps by the offset), then recovers after the step ends.
#[test]
fn sensor_step_disturbance() {
    let res = run(Reference::sine(), |s| {
        s.duration = 40.0;
        s.faults.sensor_step = Some(SensorStep {
            start: 22.0,
            end: 32.0,
            offset: 0.010,
        });
    });
    let m = res.metrics;
    let excl = m.steady_error_excl_edges.unwrap();
    assert!(m.steady_error.unwrap() >= excl);
    let tr = res.trace.unwrap();
    let (x, xd) = (tr.signal("x").unwrap(), tr.signal("x_d").unwrap());
    // During the step the true position sits ~10 mm below the reference.
    let mean: f64 = (26_000..30_000).map(|k| x[k] - xd[k]).sum::<f64>() / 4000.0;
    assert!((mean + 0.010).abs() < 2e-3, "mean offset {mean}");
    // After the step the error is back to its pre-step size.
    let before = (16_000..22_000)
        .map(|k| (x[k] - xd[k]).abs())
        .fold(0.0, f64::max);
    let after = (34_000..40_000)
        .map(|k| (x[k] - xd[k]).abs())
        .fold(0.0, f64::max);
    assert!(after < 1.5 * before + 5e-4, "before {before} after {after}");
}

/// The desired-compensation extension (Coulomb regressor on the virtual velocity with a
/// preview, not the paper's) carries the default gains: with the paper's regressor
/// `S_f(v^)` instead, and every other gain the same, the sine's reversal error is larger.
#[test]
fn desired_friction_compensation_reduces_the_reversal_error() {
    let ext = run(Reference::sine(), |_| {}).metrics;
    let paper = run(Reference::sine(), |s| {
        s.gains = DscGains {
            friction_ref: 0.0,
            friction_lead: 0.0,
            ..DscGains::default()
        }
        .into()
    })
    .metrics;
    assert!(DscGains::default().friction_ref > 0.0);
    assert!(
        ext.steady_error.unwrap() < 0.85 * paper.steady_error.unwrap(),
        "paper {paper:?} extension {ext:?}"
    );
}
