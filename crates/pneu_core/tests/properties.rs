#![allow(non_snake_case)]
//! Property tests: random valid parameters and commands keep the plant finite and
//! physical; arbitrary controller inputs (NaN, infinities, huge values) never panic and
//! always give a voltage in [0, 10] V with estimates inside their bounds.
#![allow(clippy::unwrap_used)]

use pneu_core::*;
use proptest::prelude::*;

fn plant_params() -> impl Strategy<Value = PlantParams> {
    (
        0.1f64..1.0,     // m
        0.0f64..15.0,    // b
        0.0f64..6.0,     // F_f
        -5.0f64..5.0,    // d_f
        2.5e5f64..3.5e5, // p_b
        5e5f64..7e5,     // p_s
        2.0f64..20.0,    // L_l
        0.5e-6f64..3e-6, // A_max
    )
        .prop_map(|(m, b, F_f, d_f, p_b, p_s, L_l, A_max)| {
            PlantParams::with_overrides([
                ("m", m),
                ("b", b),
                ("F_f", F_f),
                ("d_f", d_f),
                ("p_b", p_b),
                ("p_s", p_s),
                ("L_l", L_l),
                ("A_max", A_max),
            ])
            .unwrap()
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn plant_stays_finite_and_physical(
        params in plant_params(),
        x0 in -0.075f64..0.075,
        commands in prop::collection::vec((0.0f64..=10.0, 1usize..200), 1..12),
    ) {
        let plant = LumpedPlant::new(params, Integrator::default()).unwrap();
        let mut s = plant.rest_state(x0).unwrap();
        let half = 0.5 * params.L_c;
        for (u, hold) in commands {
            for _ in 0..hold {
                plant.step(&mut s, u, 1e-3).unwrap();
                prop_assert!(s.x.abs() <= half);
                // Pressures stay between the exhaust and the supply (to integration error).
                prop_assert!(s.p_a > 0.9 * params.p_0 && s.p_a < 1.02 * params.p_s, "p_a {}", s.p_a);
                prop_assert!(s.p_l > 0.9 * params.p_0 && s.p_l < 1.02 * params.p_s, "p_l {}", s.p_l);
                prop_assert!(s.v.is_finite());
            }
        }
    }

    #[test]
    fn controller_never_panics_on_arbitrary_inputs(
        inputs in prop::collection::vec(
            (any::<f64>(), any::<f64>(), any::<f64>(), any::<f64>(), any::<f64>(), any::<f64>()),
            1..300),
        kind in prop::sample::select(vec![
            ControllerKind::Dsc,
            ControllerKind::NoLineCompensation,
            ControllerKind::LinePreview,
        ]),
    ) {
        let ctrl = Controller::new(PlantParams::default(), Gains::default_for(kind), kind, 1e-3)
            .unwrap();
        let g = ctrl.gains();
        let bound = |name: &str| g.get(name).unwrap();
        let mut st = ctrl.initial_state(2e5).unwrap();
        for (x, p_v, p_a, x_d, dx_d, ddx_d) in inputs {
            let u = ctrl.step(&mut st, &ControllerInput { x, p_v, p_a, x_d, dx_d, ddx_d });
            prop_assert!((0.0..=10.0).contains(&u), "u = {u}");
            let (b, f_f, d_f) = st.estimates();
            prop_assert!(bound("b_min") <= b && b <= bound("b_max"));
            prop_assert!(bound("F_f_min") <= f_f && f_f <= bound("F_f_max"));
            prop_assert!(bound("d_f_min") <= d_f && d_f <= bound("d_f_max"));
        }
    }

    #[test]
    fn closed_loop_with_random_plants_stays_finite(
        params in plant_params(),
        kind in prop::sample::select(vec![ControllerKind::Dsc, ControllerKind::LinePreview]),
    ) {
        let mut spec = RunSpec::new(Reference::sine()).with_controller(kind);
        spec.params = params;
        spec.duration = 2.0;
        spec.record = false;
        // Either a finite result or a structured error: never a panic, never NaN.
        if let Ok(r) = simulate(&spec) {
            prop_assert!(r.metrics.max_abs_error.is_finite());
        }
    }
}
