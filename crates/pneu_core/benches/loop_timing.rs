#![allow(clippy::unwrap_used)]
//! Loop timing: the controller step, the plant over one 1 ms period, a 10 s closed loop,
//! and a batch on all cores, each beside a baseline measured in the same run; the
//! high-fidelity plant's period, its 10 s loop (with the substep rule before issue 25 as the
//! baseline) and a batch of its runs on one and two workers.
//!
//! `cargo bench -p pneu_core` (criterion). Baselines: the plant with fixed 20-substep RK4
//! (the explicit scheme the project compares against), and the batch run serially.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use pneu_core::*;
use std::hint::black_box;

fn closed_loop_spec(integrator: Integrator) -> RunSpec {
    let mut s = RunSpec::new(Reference::sine()).with_controller(ControllerKind::Dsc);
    s.integrator = Some(integrator);
    s.record = false;
    s
}

fn controller_step(c: &mut Criterion) {
    let params = PlantParams::default();
    let mut g = c.benchmark_group("controller_step");
    for kind in [
        ControllerKind::Dsc,
        ControllerKind::NoLineCompensation,
        ControllerKind::LinePreview,
    ] {
        let ctrl = Controller::new(params, Gains::default_for(kind), kind, 1e-3).unwrap();
        let mut st = ctrl.initial_state(2.0e5).unwrap();
        let reference = Reference::sine();
        let mut k = 0usize;
        g.bench_function(kind.name(), |b| {
            b.iter(|| {
                let r = reference.at(k % 10_000, 1e-3);
                k += 1;
                // A live pressure reading: a constant one against an open valve is a
                // stuck sensor (`P_STUCK`), and the step would measure the fault path.
                let p = 2.8e5 + 10.0 * (k % 7) as f64;
                let input = ControllerInput {
                    x: r.x + 1e-4,
                    p_v: p,
                    p_a: p,
                    x_d: r.x,
                    dx_d: r.dx,
                    ddx_d: r.ddx,
                };
                black_box(ctrl.step(&mut st, black_box(&input)))
            })
        });
        // The healthy step was measured, not the fault path.
        assert_eq!(st.frame.fault_count, 0, "{}: fault steps", kind.name());
    }
    g.finish();
}

fn plant_period(c: &mut Criterion) {
    let params = PlantParams::default();
    let mut g = c.benchmark_group("plant_period");
    for (name, integrator) in [
        ("rk4-adaptive (default)", Integrator::default()),
        ("rk4-fixed-20 (baseline)", Integrator::Rk4Fixed { n: 20 }),
    ] {
        let plant = LumpedPlant::new(params, integrator).unwrap();
        // Mid-stroke and near the bottom stop, where the chamber is stiffest.
        for x0 in [0.0, -0.07] {
            let s0 = plant.rest_state(x0).unwrap();
            g.bench_with_input(BenchmarkId::new(name, format!("x0={x0}")), &s0, |b, s0| {
                b.iter(|| {
                    let mut s = *s0;
                    plant.step(&mut s, black_box(5.2), 1e-3).unwrap();
                    black_box(s)
                })
            });
        }
    }
    g.finish();
}

fn closed_loop_10s(c: &mut Criterion) {
    let mut g = c.benchmark_group("closed_loop_sine_10s");
    g.sample_size(20);
    for (name, integrator) in [
        ("dsc, rk4-adaptive", Integrator::default()),
        (
            "dsc, rk4-fixed-20 (baseline)",
            Integrator::Rk4Fixed { n: 20 },
        ),
    ] {
        let spec = closed_loop_spec(integrator);
        g.bench_function(name, |b| {
            b.iter(|| black_box(simulate(black_box(&spec)).unwrap().metrics))
        });
    }
    // The other laws in the same loop (default integrator), beside the DSC's.
    for kind in [
        ControllerKind::NoLineCompensation,
        ControllerKind::LinePreview,
    ] {
        let spec = closed_loop_spec(Integrator::default()).with_controller(kind);
        g.bench_function(format!("{}, rk4-adaptive", kind.name()), |b| {
            b.iter(|| black_box(simulate(black_box(&spec)).unwrap().metrics))
        });
    }
    g.finish();
}

fn batch(c: &mut Criterion) {
    let specs: Vec<RunSpec> = (0..8)
        .map(|i| {
            let mut s = closed_loop_spec(Integrator::default());
            s.params.b = 5.0 + i as f64;
            s
        })
        .collect();
    let mut g = c.benchmark_group("batch_8_runs");
    g.sample_size(10);
    g.throughput(Throughput::Elements(specs.len() as u64));
    g.bench_function("serial (baseline)", |b| {
        b.iter(|| {
            black_box(
                specs
                    .iter()
                    .map(|s| simulate(s).unwrap().metrics)
                    .collect::<Vec<_>>(),
            )
        })
    });
    g.bench_function("simulate_many, all cores", |b| {
        b.iter(|| black_box(simulate_many(&specs, None)))
    });
    g.finish();
}

fn hifi_period(c: &mut Criterion) {
    let plant = HiFiPlant::new(PlantParams::default(), HiFiParams::default()).unwrap();
    let mut g = c.benchmark_group("hifi_period");
    // One 1 ms period at rest mid-stroke, the valve half open (the piston starts moving).
    let s0 = plant.rest_state(0.0).unwrap();
    g.bench_function("rest, u = 7.5 V", |b| {
        b.iter(|| {
            let mut s = s0.clone();
            plant.step(&mut s, black_box(7.5), 1e-3).unwrap();
            black_box(s.p_a())
        })
    });
    g.finish();
    let mut g = c.benchmark_group("closed_loop_sine_10s_hifi");
    g.sample_size(10);
    for (name, lookahead) in [
        ("line-preview, friction lookahead (default)", 1.0),
        ("line-preview, friction at rest (before)", 0.0),
    ] {
        let mut spec = RunSpec::new(Reference::sine());
        spec.plant = PlantKind::HighFidelity;
        spec.record = false;
        if lookahead == 0.0 {
            spec.hifi = Some(HiFiParams {
                friction_lookahead: 0.0,
                ..HiFiParams::default()
            });
        }
        g.bench_function(name, |b| {
            b.iter(|| black_box(simulate(black_box(&spec)).unwrap().metrics))
        });
    }
    g.finish();
}

fn batch_hifi(c: &mut Criterion) {
    let specs: Vec<RunSpec> = (0..8)
        .map(|i| {
            let mut s = RunSpec::new(Reference::sine());
            s.plant = PlantKind::HighFidelity;
            s.record = false;
            s.params.b = 5.0 + i as f64;
            s
        })
        .collect();
    let mut g = c.benchmark_group("batch_8_runs_hifi");
    g.sample_size(10);
    g.throughput(Throughput::Elements(specs.len() as u64));
    for workers in [1, 2] {
        g.bench_function(format!("simulate_many, {workers} worker(s)"), |b| {
            b.iter(|| black_box(simulate_many(&specs, Some(workers))))
        });
    }
    g.finish();
}

criterion_group!(
    benches,
    controller_step,
    plant_period,
    closed_loop_10s,
    batch,
    hifi_period,
    batch_hifi
);
criterion_main!(benches);
