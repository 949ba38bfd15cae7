//! The C ABI's step functions never touch the heap: a counting global allocator sees zero
//! allocations over a closed loop of `pneu_controller_step` and `pneu_plant_step` (both
//! kinds), faulty samples, the other calls a real-time loop may make (fault, measures,
//! state size, reset, last error), the refusals of the step functions (NULL pointers, a bad
//! voltage: their messages are formatted into a fixed thread-local buffer) and a
//! checkpoint save and restore. Nor do they lock: the entry points hold no mutex, and the
//! only shared state is the thread-local message, which needs none.
#![allow(clippy::unwrap_used)]

use pneu_core::Reference;
use pneu_ffi::*;
use std::ptr::null_mut;

// The core's counting allocator (one implementation for every no-allocation test).
#[path = "../../pneu_core/tests/common/mod.rs"]
mod common;
use common::allocations as count;

#[global_allocator]
static GLOBAL: common::Counting = common::Counting;

#[test]
fn steps_and_checkpoints_do_not_allocate() {
    for kind in [
        PNEU_CONTROLLER_DSC,
        PNEU_CONTROLLER_NO_LINE_COMPENSATION,
        PNEU_CONTROLLER_LINE_PREVIEW,
    ] {
        let c = pneu_config_new();
        let name = c"controller";
        let state0 = [-0.0625, 0.0, 2.807e5, 2.807e5];
        let mut buf = [0u8; PNEU_CONTROLLER_STATE_BYTES];
        let reference = Reference::sine();
        // SAFETY: live handles and writable outputs throughout; NULLs where refused.
        unsafe {
            assert_eq!(pneu_config_set(c, name.as_ptr(), kind as f64), PNEU_OK);
            let k = pneu_controller_new(c, 1e-3);
            let p = pneu_plant_new(c, state0.as_ptr(), 1e-3);
            pneu_config_free(c);
            let (mut x, mut p_v, mut u) = (state0[0], state0[3], 5.0);
            let mut s = state0;
            let mut faults = 0;
            let before = count();
            for i in 0..5000 {
                let r = reference.at(i, 1e-3);
                // Every 1000th sample is garbage: the fault path must not allocate either.
                let x_meas = if i % 1000 == 999 { f64::NAN } else { x };
                let p_meas = if kind != PNEU_CONTROLLER_NO_LINE_COMPENSATION {
                    p_v
                } else {
                    s[2]
                };
                let rc = pneu_controller_step(k, x_meas, p_meas, r.x, r.dx, r.ddx, &mut u);
                assert_eq!(rc, PNEU_OK);
                faults += (pneu_controller_fault(k) != 0) as usize;
                assert_eq!(pneu_plant_step(p, u, &mut x, &mut p_v), PNEU_OK);
                assert_eq!(pneu_plant_state(p, s.as_mut_ptr()), PNEU_OK);
                if i == 2500 {
                    assert!(!pneu_controller_measures(k).is_null());
                    // Each law's own length, within the longest.
                    let n = pneu_controller_state_size(k);
                    assert!(n > 0 && n <= buf.len());
                    assert_eq!(
                        pneu_controller_save(k, buf.as_mut_ptr(), buf.len()),
                        PNEU_OK
                    );
                    assert_eq!(pneu_controller_restore(k, buf.as_ptr(), n), PNEU_OK);
                }
            }
            // The refusals of the step functions, twice (the second overwrites a message).
            for _ in 0..2 {
                assert_eq!(
                    pneu_controller_step(null_mut(), 0.0, 3e5, 0.0, 0.0, 0.0, &mut u),
                    PNEU_ERR_NULL
                );
                assert_eq!(
                    pneu_controller_step(k, 0.0, 3e5, 0.0, 0.0, 0.0, null_mut()),
                    PNEU_ERR_NULL
                );
                assert_eq!(
                    pneu_plant_step(p, f64::NAN, &mut x, &mut p_v),
                    PNEU_ERR_RANGE
                );
                assert_eq!(
                    pneu_plant_step(p, 11.0, null_mut(), &mut p_v),
                    PNEU_ERR_NULL
                );
                assert_eq!(
                    pneu_controller_restore(k, buf.as_ptr(), 3),
                    PNEU_ERR_ARGUMENT
                );
            }
            assert_eq!(pneu_controller_reset(k), PNEU_OK);
            assert!(!pneu_last_error().is_null());
            let after = count();
            assert_eq!(faults, 5);
            assert_eq!(
                after - before,
                0,
                "controller {kind}: {} allocations",
                after - before
            );
            // The counter works: a Vec allocates.
            let v: Vec<f64> = Vec::with_capacity(8);
            assert!(count() > after);
            drop(v);
            pneu_controller_free(k);
            pneu_plant_free(p);
        }
    }
}
