//! Fuzzes the controller step with arbitrary f64 inputs (NaN, infinities, subnormals,
//! huge values): it must never panic, always return a voltage in [0, 10] V, and keep its
//! estimates inside their projection bounds.
//!
//! `cargo +nightly fuzz run controller_step -- -max_total_time=60` (from the repo root).
#![no_main]

use libfuzzer_sys::fuzz_target;
use pneu_core::*;

fuzz_target!(|data: &[u8]| {
    let params = PlantParams::default();
    let Ok(ctrl) = Controller::new(params, DscGains::default(), ControllerKind::Dsc, 1e-3) else {
        return;
    };
    let Ok(mut st) = ctrl.initial_state(2e5) else {
        return;
    };
    let g = *ctrl.gains();
    for chunk in data.chunks_exact(48) {
        let f = |i: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&chunk[8 * i..8 * i + 8]);
            f64::from_le_bytes(b)
        };
        let input = ControllerInput {
            x: f(0),
            p_v: f(1),
            p_a: f(2),
            x_d: f(3),
            dx_d: f(4),
            ddx_d: f(5),
        };
        let u = ctrl.step(&mut st, &input);
        assert!((0.0..=10.0).contains(&u));
        assert!(g.b_min <= st.b_hat && st.b_hat <= g.b_max);
        assert!(g.F_f_min <= st.F_f_hat && st.F_f_hat <= g.F_f_max);
        assert!(g.d_f_min <= st.d_f_hat && st.d_f_hat <= g.d_f_max);
    }
});
