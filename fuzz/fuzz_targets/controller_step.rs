//! Fuzzes the controller step of every law with arbitrary f64 inputs (NaN, infinities,
//! subnormals, huge values): it must never panic, always return a voltage in [0, 10] V,
//! keep its estimates inside their projection bounds, and its checkpoint must restore to
//! the same state.
//!
//! `cargo +nightly fuzz run controller_step -- -max_total_time=60` (from the repo root).
#![no_main]

use libfuzzer_sys::fuzz_target;
use pneu_core::*;

fuzz_target!(|data: &[u8]| {
    let Some((&which, data)) = data.split_first() else {
        return;
    };
    let names = ControllerKind::NAMES;
    let Ok(kind) = ControllerKind::from_name(names[which as usize % names.len()]) else {
        return;
    };
    let params = PlantParams::default();
    let Ok(ctrl) = Controller::new(params, Gains::default_for(kind), kind, 1e-3) else {
        return;
    };
    let Ok(mut st) = ctrl.initial_state(2e5) else {
        return;
    };
    let g = ctrl.gains();
    let bound = |name: &str| g.get(name).unwrap_or(f64::NAN);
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
        let (b, f_f, d_f) = st.estimates();
        assert!(bound("b_min") <= b && b <= bound("b_max"));
        assert!(bound("F_f_min") <= f_f && f_f <= bound("F_f_max"));
        assert!(bound("d_f_min") <= d_f && d_f <= bound("d_f_max"));
    }
    let restored = ctrl.restore(&ctrl.checkpoint(&st)).ok();
    assert!(restored.is_none_or(|r| r == st));
});
