//! Unit tests of the controller: the frame (faults, rollback, stale check, notch), the
//! laws through it, and the gains rule.

use super::*;
use crate::valve::U_NEUTRAL;

fn dsc(st: &ControllerState) -> &DscState {
    st.dsc().unwrap()
}

fn controller(kind: ControllerKind) -> Controller {
    Controller::new(PlantParams::default(), Gains::default_for(kind), kind, 1e-3).unwrap()
}

/// A notch the sampling cannot represent is refused, naming the field.
#[test]
fn a_notch_above_the_sampling_limit_is_refused() {
    let gains = DscGains {
        notch_freq: 100.0,
        ..DscGains::default()
    };
    let err =
        Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 0.005).unwrap_err();
    assert_eq!(err.field, "notch_freq");
    assert!(Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 1e-3).is_ok());
}

/// With the notch on, a position oscillating at the notch frequency about the
/// reference leaves (after the transient) almost no tracking error; without it the
/// error is the oscillation. The observer still sees the raw position (its volume).
#[test]
fn notch_removes_its_frequency_from_the_feedback_only() {
    let f0 = 8.0;
    let run = |notch_freq: f64| {
        let gains = DscGains {
            notch_freq,
            notch_q: 1.0,
            ..DscGains::default()
        };
        let c = Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 1e-3).unwrap();
        let mut st = c.initial_state(2.8e5).unwrap();
        let mut worst = 0.0f64;
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            let x = 0.01 + 0.002 * (2.0 * std::f64::consts::PI * f0 * t).sin();
            // A live sensor's reading changes (an unchanged one against an open valve
            // is stuck: `P_STUCK`).
            let inp = ControllerInput {
                x,
                p_v: 2.8e5 + (k % 3) as f64,
                p_a: f64::NAN,
                x_d: 0.01,
                dx_d: 0.0,
                ddx_d: 0.0,
            };
            c.step(&mut st, &inp);
            assert_eq!(st.frame.x_prev, x, "the observer's position is the raw one");
            if k > 2000 {
                worst = worst.max(dsc(&st).e1.abs());
            }
        }
        worst
    };
    let (off, on) = (run(0.0), run(f0));
    assert!(off > 0.0019, "without the notch: {off}");
    assert!(on < 0.02 * off, "with the notch: {on} vs {off}");
}

/// A step whose result is not finite is undone: the state is the one before the step
/// but for the fault bookkeeping and the neutral command, and the next usable step
/// continues from it exactly as if the faulty one had been an input fault.
#[test]
fn a_non_finite_step_is_undone() {
    let c = controller(ControllerKind::Dsc);
    let inp = |k: usize| ControllerInput {
        x: 0.01 + 1e-5 * k as f64,
        p_v: 3.0e5 + k as f64,
        p_a: f64::NAN,
        x_d: 0.012,
        dx_d: 0.01,
        ddx_d: 0.0,
    };
    let mut st = c.initial_state(2.8e5).unwrap();
    for k in 0..20 {
        c.step(&mut st, &inp(k));
    }
    assert_eq!(st.fault(), 0);
    // An estimate at the edge of the f64 range overflows in the observer's update.
    st.dsc_mut().unwrap().observer.p_a = f64::MAX;
    let before = st;
    let u = c.step(&mut st, &inp(20));
    assert_eq!(u, U_NEUTRAL);
    assert_eq!(st.fault(), fault::NUMERIC);
    let f = before.frame;
    let expected = ControllerState {
        frame: FrameState {
            steps: f.steps + 1,
            gap: f.gap + 1,
            fault: fault::NUMERIC,
            fault_count: f.fault_count + 1,
            clean: 0,
            // The plausibility checks' evidence is counted before the step.
            p_stale: st.frame.p_stale,
            contra: st.frame.contra,
            contra_side: st.frame.contra_side,
            contra_x: st.frame.contra_x,
            command: crate::valve::ValveCommand {
                a_u: 0.0,
                u: U_NEUTRAL,
                saturated: false,
                ..f.command
            },
            ..f
        },
        law: before.law,
    };
    assert_eq!(st, expected);
    // The same state after an input fault instead: the continuations are identical.
    let mut other = before;
    let bad = ControllerInput {
        x: f64::NAN,
        ..inp(20)
    };
    c.step(&mut other, &bad);
    other.frame.fault = fault::NUMERIC;
    // (An unusable position is not counted as evidence against the command.)
    (
        other.frame.contra,
        other.frame.contra_side,
        other.frame.contra_x,
    ) = (st.frame.contra, st.frame.contra_side, st.frame.contra_x);
    assert_eq!(other, st);
}

/// The rollback of a non-finite step and the fault path hold for the line-preview law
/// too: a step whose result overflows leaves its state as it was, an unusable input
/// touches neither the law's state nor the filters, and the next usable step goes on.
#[test]
fn line_preview_steps_roll_back_and_hold_on_faults() {
    let c = controller(ControllerKind::LinePreview);
    let inp = |k: usize| ControllerInput {
        x: 0.01 + 1e-5 * k as f64,
        p_v: 3.0e5 + k as f64,
        p_a: f64::NAN,
        x_d: 0.012,
        dx_d: 0.01,
        ddx_d: 0.1,
    };
    let mut st = c.initial_state(OBSERVER_INIT).unwrap();
    for k in 0..20 {
        c.step(&mut st, &inp(k));
    }
    assert_eq!(st.fault(), 0);
    // An integral at the edge of the f64 range overflows the wanted pressure.
    st.line_preview_mut().unwrap().force_i = f64::MAX;
    let before = st;
    assert_eq!(c.step(&mut st, &inp(20)), U_NEUTRAL);
    assert_eq!(st.fault(), fault::NUMERIC);
    assert_eq!(st.law, before.law);
    assert_eq!(st.frame.velocity, before.frame.velocity);
    assert_eq!(st.frame.steps, before.frame.steps + 1);
    // Unusable inputs: neutral, flagged, nothing else touched.
    st.line_preview_mut().unwrap().force_i = 0.0;
    c.step(&mut st, &inp(21));
    assert_eq!(st.fault(), 0);
    let held = st;
    for bad in [
        ControllerInput {
            x: f64::NAN,
            ..inp(22)
        },
        ControllerInput {
            p_v: 1e9,
            ..inp(22)
        },
        ControllerInput {
            ddx_d: f64::INFINITY,
            ..inp(22)
        },
    ] {
        assert_eq!(c.step(&mut st, &bad), U_NEUTRAL);
        assert_ne!(st.fault(), 0);
        assert_eq!(st.law, held.law);
        assert_eq!(st.frame.velocity, held.frame.velocity);
    }
    // Back from the gap it steps again, from the held state.
    let u = c.step(&mut st, &inp(25));
    assert_eq!(st.fault(), 0);
    assert!(u.is_finite() && st.frame.gap == 0);
}

/// A state of another law is refused by the step (`STATE_KIND`), untouched.
#[test]
fn a_state_of_another_law_is_refused() {
    let (dsc, lp) = (
        controller(ControllerKind::Dsc),
        controller(ControllerKind::LinePreview),
    );
    let mut st = dsc.initial_state(OBSERVER_INIT).unwrap();
    let before = st;
    let inp = ControllerInput {
        x: 0.0,
        p_v: 3e5,
        p_a: f64::NAN,
        x_d: 0.0,
        dx_d: 0.0,
        ddx_d: 0.0,
    };
    assert_eq!(lp.step(&mut st, &inp), U_NEUTRAL);
    assert_eq!(st.fault(), fault::STATE_KIND);
    assert_eq!(st.law, before.law);
}

/// The one gains rule: each law takes its own gains type or a flat list of its own
/// fields; another law's gain is refused as such, an old lp_ name with its new name.
#[test]
fn gains_are_the_laws_own() {
    use ControllerKind as K;
    for kind in [K::Dsc, K::NoLineCompensation, K::LinePreview] {
        let g = Gains::default_for(kind);
        assert!(g.is_for(kind));
        assert!(Controller::new(PlantParams::default(), g, kind, 1e-3).is_ok());
    }
    let e = Controller::new(
        PlantParams::default(),
        DscGains::default(),
        K::LinePreview,
        1e-3,
    )
    .unwrap_err();
    assert_eq!(e.field, "gains");
    let lp = Gains::default_for(K::LinePreview);
    let g = lp.with_overrides(K::LinePreview, [("kp", 100.0)]).unwrap();
    assert_eq!(g.get("kp"), Some(100.0));
    let e = lp
        .with_overrides(K::LinePreview, [("k1", 20.0)])
        .unwrap_err();
    assert!(e.field == "k1" && e.allowed.contains("DSC"), "{e}");
    let e = lp
        .with_overrides(K::LinePreview, [("lp_kp", 20.0)])
        .unwrap_err();
    assert!(e.allowed.contains("here kp"), "{e}");
    let dsc = Gains::default_for(K::Dsc);
    let e = dsc.with_overrides(K::Dsc, [("kp", 20.0)]).unwrap_err();
    assert!(e.field == "kp" && e.allowed.contains("line-preview"), "{e}");
    let e = dsc.with_overrides(K::Dsc, [("bogus", 1.0)]).unwrap_err();
    assert!(e.allowed.contains("k1"), "{e}");
    // A name both laws have is each law's own.
    assert!(dsc.with_overrides(K::Dsc, [("notch_q", 2.0)]).is_ok());
    assert!(lp
        .with_overrides(K::LinePreview, [("notch_q", 2.0)])
        .is_ok());
}

/// `ref_lead` is exactly the velocity feedforward previewed by `ref_lead ddx_d`: a
/// controller with the lead equals one without it fed `dx_d + ref_lead ddx_d`, bit for
/// bit (the acceleration is otherwise unused with `friction_ref = 0`).
#[test]
fn ref_lead_previews_the_velocity_feedforward() {
    let lead = 0.03;
    let base = DscGains {
        friction_ref: 0.0,
        friction_lead: 0.0,
        ..DscGains::default()
    };
    let make = |g: DscGains| {
        Controller::new(PlantParams::default(), g, ControllerKind::Dsc, 1e-3).unwrap()
    };
    let (with, without) = (
        make(DscGains {
            ref_lead: lead,
            ..base
        }),
        make(base),
    );
    let (mut a, mut b) = (
        with.initial_state(2e5).unwrap(),
        without.initial_state(2e5).unwrap(),
    );
    for k in 0..500 {
        let t = k as f64 * 1e-3;
        let (x_d, dx_d, ddx_d) = (0.03 * t.sin(), 0.03 * t.cos(), -0.03 * t.sin());
        let inp = ControllerInput {
            x: 0.9 * x_d,
            p_v: 2.5e5,
            p_a: f64::NAN,
            x_d,
            dx_d,
            ddx_d,
        };
        let ua = with.step(&mut a, &inp);
        let ub = without.step(
            &mut b,
            &ControllerInput {
                dx_d: dx_d + lead * ddx_d,
                ..inp
            },
        );
        assert_eq!(ua.to_bits(), ub.to_bits(), "step {k}");
    }
    assert_eq!(a, b);
}

#[test]
fn projection_keeps_estimates_in_bounds() {
    // Large adaptation rates and wild errors: estimates must stay within bounds.
    let gains = DscGains {
        gamma1: 1e6,
        gamma2: 1e6,
        gamma3: 1e6,
        ..DscGains::default()
    };
    let c = Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 1e-3).unwrap();
    let mut st = c.initial_state(2e5).unwrap();
    let mut seed = 12345u64;
    let mut next = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut lo_b, mut hi_b) = (false, false);
    for _ in 0..5000 {
        let inp = ControllerInput {
            x: 0.07 * (2.0 * next() - 1.0),
            p_v: 1e5 + 5e5 * next(),
            p_a: f64::NAN,
            x_d: 0.07 * (2.0 * next() - 1.0),
            dx_d: 0.5 * (2.0 * next() - 1.0),
            ddx_d: 0.0,
        };
        let u = c.step(&mut st, &inp);
        assert!((0.0..=10.0).contains(&u));
        let (b, f_f, d_f) = st.estimates();
        let g = gains;
        assert!(g.b_min <= b && b <= g.b_max);
        assert!(g.F_f_min <= f_f && f_f <= g.F_f_max);
        assert!(g.d_f_min <= d_f && d_f <= g.d_f_max);
        lo_b |= b == g.b_min;
        hi_b |= b == g.b_max;
    }
    assert!(
        lo_b && hi_b,
        "the test must drive the estimates onto both bounds"
    );
}

#[test]
fn bad_measurements_give_neutral_and_hold_state() {
    let c = controller(ControllerKind::Dsc);
    let mut st = c.initial_state(2e5).unwrap();
    let good = ControllerInput {
        x: 0.01,
        p_v: 3e5,
        p_a: f64::NAN,
        x_d: 0.0,
        dx_d: 0.0,
        ddx_d: 0.0,
    };
    c.step(&mut st, &good);
    let before = st;
    for (bad, flag) in [
        (
            ControllerInput {
                x: f64::NAN,
                ..good
            },
            fault::X_NON_FINITE,
        ),
        (ControllerInput { x: 0.5, ..good }, fault::X_OUT_OF_RANGE),
        (ControllerInput { p_v: -1.0, ..good }, fault::P_INVALID),
        (
            ControllerInput {
                x_d: f64::INFINITY,
                ..good
            },
            fault::REF_NON_FINITE,
        ),
    ] {
        let u = c.step(&mut st, &bad);
        assert_eq!(u, U_NEUTRAL);
        assert_eq!(st.fault(), flag);
        assert_eq!(st.law, before.law);
        assert_eq!(st.frame.velocity, before.frame.velocity);
    }
    c.step(&mut st, &good);
    assert_eq!(st.fault(), 0);
    assert_eq!(st.frame.fault_count, 4);
}

/// Each kind reads exactly one pressure: the other may be NaN, and the range check
/// applies to the one read.
#[test]
fn each_kind_reads_its_own_pressure() {
    for (kind, name) in [
        (ControllerKind::Dsc, "p_v"),
        (ControllerKind::NoLineCompensation, "p_a"),
        (ControllerKind::LinePreview, "p_v"),
    ] {
        let c = controller(kind);
        assert_eq!(c.measured_pressure().name(), name);
        let read = ControllerInput {
            x: 0.01,
            p_v: 3e5,
            p_a: 3e5,
            x_d: 0.0,
            dx_d: 0.0,
            ddx_d: 0.0,
        };
        let (ignored, checked) = match kind {
            ControllerKind::Dsc | ControllerKind::LinePreview => (
                ControllerInput {
                    p_a: f64::NAN,
                    ..read
                },
                ControllerInput { p_v: 1e9, ..read },
            ),
            ControllerKind::NoLineCompensation => (
                ControllerInput {
                    p_v: f64::NAN,
                    ..read
                },
                ControllerInput { p_a: 1e9, ..read },
            ),
        };
        let (mut a, mut b) = (c.initial_state(2e5).unwrap(), c.initial_state(2e5).unwrap());
        for _ in 0..20 {
            let ua = c.step(&mut a, &read);
            let ub = c.step(&mut b, &ignored);
            assert_eq!(ua.to_bits(), ub.to_bits());
        }
        assert_eq!(a, b);
        assert_eq!(a.fault(), 0);
        c.step(&mut a, &checked);
        assert_eq!(a.fault(), fault::P_INVALID, "{name}");
    }
}

#[test]
fn kind_names_round_trip() {
    for name in ControllerKind::NAMES {
        assert_eq!(ControllerKind::from_name(name).unwrap().name(), *name);
    }
    assert!(ControllerKind::from_name("pid")
        .unwrap_err()
        .allowed
        .contains("dsc"));
    let _ = controller(ControllerKind::NoLineCompensation);
}

/// A live input at `k`: the pressure reading changes every sample (a constant one against
/// an open valve is stuck).
fn live(x: f64, x_d: f64, k: usize) -> ControllerInput {
    ControllerInput {
        x,
        p_v: 3.0e5 + (k % 5) as f64,
        p_a: f64::NAN,
        x_d,
        dx_d: 0.0,
        ddx_d: 0.0,
    }
}

/// The envelope of `REF_OUT_OF_RANGE`: the stops, 1 m/s, 100 m/s^2, each side of each
/// bound.
#[test]
fn the_reference_envelope_is_the_stated_one() {
    let c = controller(ControllerKind::Dsc);
    let half = 0.5 * PlantParams::default().L_c;
    for (x_d, dx_d, ddx_d, flagged) in [
        (half, 0.0, 0.0, false),
        (half + 1e-6, 0.0, 0.0, true),
        (-half - 1e-6, 0.0, 0.0, true),
        (0.0, fault::REF_SPEED_MAX, 0.0, false),
        (0.0, -1.001 * fault::REF_SPEED_MAX, 0.0, true),
        (0.0, 9.99, 0.0, true),
        (0.0, 0.0, fault::REF_ACCEL_MAX, false),
        (0.0, 0.0, 1.001 * fault::REF_ACCEL_MAX, true),
        (0.0, 0.0, -9999.0, true),
    ] {
        let mut st = c.initial_state(2.8e5).unwrap();
        let inp = ControllerInput {
            x_d,
            dx_d,
            ddx_d,
            ..live(0.0, 0.0, 0)
        };
        let u = c.step(&mut st, &inp);
        assert_eq!(st.fault() == fault::REF_OUT_OF_RANGE, flagged, "{inp:?}");
        if flagged {
            assert_eq!(u, U_NEUTRAL);
        }
    }
}

/// `P_STUCK`: a pressure reading unchanged while the valve is open against it is flagged
/// after `stale_time` (20 ms) and stays flagged, valve neutral, until it changes; the
/// same unchanged reading at the supply with the valve open to the supply (a piston on
/// its stop) is no fault.
#[test]
fn a_pressure_stuck_against_the_command_is_flagged() {
    let c = controller(ControllerKind::Dsc);
    let mut st = c.initial_state(2.8e5).unwrap();
    // 40 mm short of the reference: the DSC opens the valve to the supply.
    let stuck = |x_d: f64| ControllerInput {
        p_v: 3.0e5,
        ..live(0.0, x_d, 0)
    };
    let mut first = None;
    for k in 0..100 {
        c.step(&mut st, &stuck(0.04));
        if st.fault() != 0 {
            assert_eq!(st.fault(), fault::P_STUCK);
            first.get_or_insert(k);
        }
    }
    let first = first.expect("flagged");
    assert!((19..=40).contains(&first), "{first}");
    assert_eq!(st.frame.command.u, U_NEUTRAL);
    // Raised on every step since (latched while the reading stays the same).
    assert_eq!(st.frame.fault_count, 100 - first as u64);
    // A reading that changes clears it.
    c.step(&mut st, &live(0.0, 0.04, 1));
    assert_eq!(st.fault(), 0);

    // At the supply, with the valve open to the supply over the last period: an
    // unchanged reading is no evidence (tests/test_plausibility.py drives the plant onto
    // its stops).
    let p_s = PlantParams::default().p_s;
    let mut st = c.initial_state(2.8e5).unwrap();
    for k in 0..50 {
        c.step(&mut st, &live(0.0, 0.0, k));
    }
    st.frame.p_prev = p_s;
    st.frame.command.u = 8.0;
    let at_supply = ControllerInput {
        p_v: p_s,
        ..live(0.0, 0.0, 0)
    };
    c.step(&mut st, &at_supply);
    assert_eq!((st.fault(), st.frame.p_stale), (0, 0));
    // The same reading with the valve open to the exhaust counts.
    st.frame.p_prev = p_s;
    st.frame.command.u = 2.0;
    c.step(&mut st, &at_supply);
    assert_eq!(st.frame.p_stale, 1);
}

/// The trusted estimates: a restore returns the trusted values, a commit makes the last
/// snapshot trusted and the present values the new snapshot, a reset trusts the present.
#[test]
fn trusted_estimates_follow_restore_commit_reset() {
    use super::frame::{Guard, Trusted};
    let mut t = Trusted::new([1.0, 2.0]);
    assert_eq!(t.apply(Guard::Commit, [3.0, 4.0]), [3.0, 4.0]);
    assert_eq!((t.trusted, t.candidate), ([1.0, 2.0], [3.0, 4.0]));
    assert_eq!(t.apply(Guard::Commit, [5.0, 6.0]), [5.0, 6.0]);
    assert_eq!((t.trusted, t.candidate), ([3.0, 4.0], [5.0, 6.0]));
    // A fault: back to the values trusted a full window ago, not the newer snapshot.
    assert_eq!(t.apply(Guard::Restore, [9.0, 9.0]), [3.0, 4.0]);
    assert_eq!(t.candidate, [3.0, 4.0]);
    assert_eq!(t.apply(Guard::Reset, [7.0, 8.0]), [7.0, 8.0]);
    assert_eq!((t.trusted, t.candidate), ([7.0, 8.0], [7.0, 8.0]));
}

/// After a fault: the estimates return to the trusted ones, the DSC's adaptation stays
/// frozen for `SETTLE_TIME` and the reference rejoins the piston: the law sees no error
/// at the first step back, then the shift blends away monotonically to the true error.
#[test]
fn after_a_fault_estimates_are_restored_frozen_and_the_reference_rejoins() {
    let c = controller(ControllerKind::Dsc);
    let mut st = c.initial_state(2.8e5).unwrap();
    // Two trust windows of clean steps tracking a moving position: the estimates adapt.
    for k in 0..1200 {
        let x = 0.01 * (k as f64 * 1e-3 * 3.0).sin();
        c.step(&mut st, &live(x, x + 0.002, k));
    }
    let trusted = dsc(&st).trust.trusted;
    assert_eq!(st.fault(), 0);
    // A 50 ms outage, the piston 50 mm from the reference after it.
    for _ in 0..50 {
        let bad = ControllerInput {
            p_v: f64::NAN,
            ..live(0.0, 0.0, 0)
        };
        c.step(&mut st, &bad);
    }
    let (x, x_d) = (0.0, 0.05);
    c.step(&mut st, &live(x, x_d, 1));
    let d = dsc(&st);
    assert_eq!(st.fault(), 0);
    assert!(
        d.e1.abs() < 1e-12,
        "the rejoined reference starts at the piston: {}",
        d.e1
    );
    assert_eq!([d.b_hat, d.F_f_hat, d.d_f_hat], trusted);
    let settle = (fault::SETTLE_TIME / 1e-3).round() as usize;
    // T = max(1.875 d / v, sqrt(5.7735 d / a)) of the rejoin's quintic for d = 50 mm.
    let rejoin =
        (1.875 * 0.05 / fault::REJOIN_SPEED).max((5.7735 * 0.05 / fault::REJOIN_ACCEL).sqrt());
    let n = (rejoin / 1e-3).round() as usize;
    let mut e_prev = d.e1;
    for k in 0..n + settle {
        c.step(&mut st, &live(x, x_d, k));
        let d = dsc(&st);
        if k < n {
            // The error the law sees grows from 0 to the true one, never past it.
            assert!(
                d.e1 <= e_prev + 1e-15 && d.e1 >= x - x_d - 1e-15,
                "{k}: {}",
                d.e1
            );
            e_prev = d.e1;
            // Frozen while rejoining and settling.
            assert_eq!([d.b_hat, d.F_f_hat, d.d_f_hat], trusted, "{k}");
        }
    }
    assert_eq!(dsc(&st).e1, x - x_d);
    // Learning again once settled (with an error of 50 mm the adaptation moves).
    let before = dsc(&st).d_f_hat;
    for k in 0..20 {
        c.step(&mut st, &live(x, x_d, k));
    }
    assert_ne!(dsc(&st).d_f_hat, before);
}
