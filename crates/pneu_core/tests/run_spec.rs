//! The run specification: the controller's model apart from the truth, the plant's
//! integrator, options refused where they cannot take effect, and the warning counters.

#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

use pneu_core::*;

fn sine(duration: f64) -> RunSpec {
    let mut s = RunSpec::new(Reference::sine());
    s.duration = duration;
    s
}

/// A controller model equal to the truth is the old run, bit for bit.
#[test]
fn model_equal_to_the_truth_changes_nothing() {
    let base = simulate(&sine(4.0)).unwrap();
    let mut s = sine(4.0);
    s.model = Some(s.params);
    let same = simulate(&s).unwrap();
    assert_eq!(base, same);
}

/// A controller that believes in a 10 % longer line runs another loop (its observer
/// integrates a larger line volume), while the plant is the same.
#[test]
fn a_longer_line_in_the_model_changes_the_run() {
    let dsc = || sine(4.0).with_controller(ControllerKind::Dsc);
    let base = simulate(&dsc()).unwrap();
    let mut s = dsc();
    let truth = s.params;
    s.model = Some(truth.replaced([("L_l", 1.1 * truth.L_l)]).unwrap());
    let other = simulate(&s).unwrap();
    assert_ne!(base.metrics, other.metrics);
    // The plant is still the truth: both runs start from the same rest state.
    let (a, b) = (base.trace.unwrap(), other.trace.unwrap());
    assert_eq!(a.signal("p_a").unwrap()[0], b.signal("p_a").unwrap()[0]);
    // The controller's estimates differ from the first control step on.
    let (ha, hb) = (a.signal("p_l_hat").unwrap(), b.signal("p_l_hat").unwrap());
    assert!(ha.iter().zip(hb).skip(1).any(|(x, y)| x != y));
}

/// A bad controller model names its field under `model.`.
#[test]
fn a_bad_model_names_its_field() {
    let mut s = sine(1.0);
    s.model = Some(PlantParams {
        m: -1.0,
        ..PlantParams::default()
    });
    let err = s.validate().unwrap_err();
    assert_eq!(err.field, "model.m");
}

/// Options the lumped plant has no use for are refused, and so are the integrators the
/// high-fidelity plant cannot run; the high-fidelity plant takes an RK4 it is given.
#[test]
fn every_option_takes_effect_or_is_refused() {
    let mut s = sine(1.0);
    s.hifi = Some(HiFiParams::default());
    assert_eq!(s.validate().unwrap_err().field, "hifi");

    let mut s = sine(1.0);
    s.plant = PlantKind::HighFidelity;
    for bad in [
        Integrator::Ros2 { n: 4 },
        Integrator::Etd4Adaptive {
            h_lambda: 2.0,
            n_min: 1,
            n_max: 200,
        },
    ] {
        s.integrator = Some(bad);
        assert_eq!(s.validate().unwrap_err().field, "integrator");
    }
    s.integrator = None;
    let default = simulate(&s).unwrap();
    s.integrator = Some(Integrator::Rk4Fixed { n: 8 });
    let fixed = simulate(&s).unwrap();
    assert_ne!(default.metrics, fixed.metrics);
    assert_eq!(fixed.warnings.max_substeps, 8);
    assert_eq!(fixed.warnings.total_substeps, 8 * 1000);
    assert_eq!(fixed.warnings.substep_cap, 0);
}

/// A substep cap below what the stability rule asks for is counted, period by period, and
/// the counts add up.
#[test]
fn substep_cap_hits_are_counted() {
    let mut s = sine(2.0);
    let run = simulate(&s).unwrap();
    assert_eq!(run.warnings.substep_cap, 0);
    assert!(run.warnings.max_substeps >= 2);
    // Cap the lumped plant at one substep: every period that wanted more is counted.
    s.integrator = Some(Integrator::Rk4Adaptive {
        h_lambda: 2.0,
        n_min: 1,
        n_max: 1,
    });
    match simulate(&s) {
        Ok(capped) => {
            assert!(capped.warnings.substep_cap > 0);
            assert_eq!(capped.warnings.max_substeps, 1);
            assert_eq!(capped.warnings.total_substeps, 2000);
        }
        // Too few substeps may also blow the run up: that is an error, never garbage.
        Err(PneuError::Simulation(_)) => {}
        Err(e) => panic!("{e}"),
    }
    // Counting is what the plant reports: the sum of `StepInfo` over the run.
    let plant = LumpedPlant::new(PlantParams::default(), Integrator::default()).unwrap();
    let mut st = plant.rest_state(-0.0625).unwrap();
    let total: u64 = (0..200)
        .map(|_| plant.step(&mut st, 7.0, 1e-3).unwrap().substeps as u64)
        .sum();
    assert!(total >= 200);
}

/// The scenario table drives the runs: the disturbance scenario's sensor step is the one
/// the metrics exclude edges around.
#[test]
fn scenarios_define_the_runs() {
    let d = scenario::scenario("disturbance").unwrap();
    let mut s = RunSpec::new(d.reference());
    s.duration = d.duration;
    s.faults.sensor_step = d.sensor_step;
    s.record = false;
    let m = simulate(&s).unwrap().metrics;
    assert!(m.steady_error_excl_edges.is_some());
    assert_eq!(m.steps, 40_000);
}
