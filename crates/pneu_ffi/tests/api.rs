//! The C ABI's contract, called from Rust: return codes, NULL refusals, messages, config
//! fields by name, presets and controller kinds, copy-at-construction, checkpoints.
#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

use pneu_core::{ControllerKind, DscGains, LinePreviewGains, PlantParams};
use pneu_ffi::*;
use std::ffi::{c_char, CStr, CString};
use std::ptr::{null, null_mut};

fn last_error() -> String {
    // SAFETY: pneu_last_error returns a NUL-terminated, thread-owned buffer.
    unsafe { CStr::from_ptr(pneu_last_error()) }
        .to_str()
        .unwrap()
        .to_owned()
}

fn name(s: &str) -> CString {
    CString::new(s).unwrap()
}

fn set(c: *mut PneuConfig, field: &str, v: f64) -> i32 {
    // SAFETY: c is a live config or NULL; the name a CString.
    unsafe { pneu_config_set(c, name(field).as_ptr(), v) }
}

fn get(c: *const PneuConfig, field: &str) -> f64 {
    let mut v = f64::NAN;
    // SAFETY: as set, and v is writable.
    let rc = unsafe { pneu_config_get(c, name(field).as_ptr(), &mut v) };
    assert_eq!(rc, PNEU_OK);
    v
}

#[test]
fn every_plant_and_gain_field_is_reachable_by_name() {
    let c = pneu_config_new();
    let (p, g) = (PlantParams::default(), DscGains::default());
    for f in PlantParams::FIELDS {
        assert_eq!(get(c, f), p.get(f).unwrap(), "{f}");
    }
    // The default controller is line-preview: a name both laws have reads its value.
    let lp = LinePreviewGains::default();
    for f in LinePreviewGains::FIELDS {
        assert_eq!(get(c, f), lp.get(f).unwrap(), "{f}");
    }
    for f in DscGains::FIELDS.iter().filter(|f| lp.get(f).is_none()) {
        assert_eq!(get(c, f), g.get(f).unwrap(), "{f}");
    }
    // The default controller is the line-preview one.
    assert_eq!(get(c, "controller"), PNEU_CONTROLLER_LINE_PREVIEW as f64);
    assert_eq!(get(c, "observer_init"), 2.0e5);
    // A change within the domain is kept; derived line geometry follows.
    assert_eq!(set(c, "b", 6.0), PNEU_OK);
    assert_eq!(get(c, "b"), 6.0);
    assert_eq!(set(c, "L_l", 5.0), PNEU_OK);
    assert_eq!(get(c, "V_l"), get(c, "A_l") * 5.0);
    assert_eq!(set(c, "k1", 20.0), PNEU_OK);
    assert_eq!(get(c, "k1"), 20.0);
    // A DSC gain set away from its default is refused by a line-preview controller,
    // naming it, and taken by the DSC.
    // SAFETY: c is live; the controllers are freed once.
    unsafe {
        assert!(pneu_controller_new(c, 1e-3).is_null());
        assert!(last_error().contains("k1"), "{}", last_error());
        assert_eq!(set(c, "controller", PNEU_CONTROLLER_DSC as f64), PNEU_OK);
        let k = pneu_controller_new(c, 1e-3);
        assert!(!k.is_null());
        pneu_controller_free(k);
        // A name both laws have sets both.
        assert_eq!(set(c, "notch_q", 2.0), PNEU_OK);
        assert_eq!(get(c, "notch_q"), 2.0);
        assert_eq!(
            set(c, "controller", PNEU_CONTROLLER_LINE_PREVIEW as f64),
            PNEU_OK
        );
        assert_eq!(get(c, "notch_q"), 2.0);
        pneu_config_free(c);
    }
}

#[test]
fn bad_names_and_values_are_refused_with_their_codes() {
    let c = pneu_config_new();
    assert_eq!(set(c, "A_c", 1.0), PNEU_ERR_FIELD);
    let msg = last_error();
    assert!(
        msg.contains("A_c") && msg.contains("A_a") && msg.contains("k1"),
        "{msg}"
    );
    assert_eq!(pneu_last_error_code(), PNEU_ERR_FIELD);
    for (field, v) in [
        ("m", 0.0),
        ("m", f64::NAN),
        ("p_r", 1.0),
        ("k1", -1.0),
        ("friction_ref", 2.0),
        ("observer_init", 0.0),
    ] {
        let before = get(c, field);
        assert_eq!(set(c, field, v), PNEU_ERR_RANGE, "{field} = {v}");
        assert!(last_error().contains(field), "{field}: {}", last_error());
        assert_eq!(get(c, field).to_bits(), before.to_bits(), "{field} kept");
    }
    // A controller value that is none of the codes is a malformed argument (documented
    // PNEU_ERR_ARGUMENT), and the message lists the codes.
    for v in [3.0, 0.5, 2.5, -1.0, f64::NAN, f64::INFINITY] {
        let before = get(c, "controller");
        assert_eq!(
            set(c, "controller", v),
            PNEU_ERR_ARGUMENT,
            "controller = {v}"
        );
        let msg = last_error();
        assert!(
            msg.contains("controller")
                && msg.contains("0 (dsc)")
                && msg.contains("2 (line-preview)"),
            "{msg}"
        );
        assert_eq!(get(c, "controller").to_bits(), before.to_bits());
    }
    // SAFETY: live config; CStrings; a name that is not UTF-8.
    unsafe {
        assert_eq!(pneu_config_preset(c, name("nope").as_ptr()), PNEU_ERR_FIELD);
        assert!(last_error().contains("paper-table1"));
        assert_eq!(
            pneu_config_controller(c, name("pid").as_ptr()),
            PNEU_ERR_FIELD
        );
        assert!(last_error().contains("no-line-compensation"));
        let latin1 = [0xE9u8, 0];
        assert_eq!(
            pneu_config_set(c, latin1.as_ptr().cast::<c_char>(), 1.0),
            PNEU_ERR_ARGUMENT
        );
        pneu_config_free(c);
    }
}

#[test]
fn presets_and_controller_kinds_are_selectable() {
    let c = pneu_config_new();
    // SAFETY: live config, CStrings.
    unsafe {
        for preset in pneu_core::controller::dsc::PRESETS {
            assert_eq!(pneu_config_preset(c, name(preset).as_ptr()), PNEU_OK);
            let g = DscGains::preset(preset).unwrap();
            assert_eq!(get(c, "k2"), g.k2, "{preset}");
        }
        // A DSC preset away from the default is refused by the line-preview controller;
        // back to the default gains every kind builds.
        assert!(pneu_controller_new(c, 1e-3).is_null());
        assert_eq!(pneu_config_preset(c, name("default").as_ptr()), PNEU_OK);
        for (code, kind) in ControllerKind::NAMES.iter().enumerate() {
            assert_eq!(pneu_config_controller(c, name(kind).as_ptr()), PNEU_OK);
            assert_eq!(get(c, "controller"), code as f64);
            let k = pneu_controller_new(c, 1e-3);
            assert!(!k.is_null(), "{kind}");
            let measures = CStr::from_ptr(pneu_controller_measures(k))
                .to_str()
                .unwrap();
            let want = ControllerKind::from_name(kind)
                .unwrap()
                .measured_pressure()
                .name();
            assert_eq!(measures, want);
            pneu_controller_free(k);
        }
        assert_eq!(set(c, "controller", PNEU_CONTROLLER_DSC as f64), PNEU_OK);
        assert_eq!(get(c, "controller"), 0.0);
        pneu_config_free(c);
    }
}

#[test]
fn null_pointers_are_refused_everywhere() {
    let c = pneu_config_new();
    let n = name("k1");
    let mut v = 0.0;
    let mut buf = [0u8; PNEU_CONTROLLER_STATE_BYTES];
    // SAFETY: every pointer is NULL or valid; NULLs are the point of the test.
    unsafe {
        let k = pneu_controller_new(c, 1e-3);
        let p = pneu_plant_new(c, null(), 1e-3);
        assert!(!k.is_null() && !p.is_null());
        let codes = [
            pneu_config_set(null_mut(), n.as_ptr(), 1.0),
            pneu_config_set(c, null(), 1.0),
            pneu_config_get(null(), n.as_ptr(), &mut v),
            pneu_config_get(c, n.as_ptr(), null_mut()),
            pneu_config_preset(null_mut(), n.as_ptr()),
            pneu_config_preset(c, null()),
            pneu_config_controller(null_mut(), n.as_ptr()),
            pneu_config_controller(c, null()),
            pneu_controller_step(null_mut(), 0.0, 3e5, 0.0, 0.0, 0.0, &mut v),
            pneu_controller_step(k, 0.0, 3e5, 0.0, 0.0, 0.0, null_mut()),
            pneu_controller_save(null(), buf.as_mut_ptr(), buf.len()),
            pneu_controller_save(k, null_mut(), buf.len()),
            pneu_controller_restore(null_mut(), buf.as_ptr(), buf.len()),
            pneu_controller_restore(k, null(), buf.len()),
            pneu_controller_reset(null_mut()),
            pneu_plant_step(null_mut(), 5.0, &mut v, &mut v),
            pneu_plant_step(p, 5.0, null_mut(), &mut v),
            pneu_plant_step(p, 5.0, &mut v, null_mut()),
            pneu_plant_state(null(), buf.as_mut_ptr().cast()),
            pneu_plant_state(p, null_mut()),
        ];
        for (i, rc) in codes.iter().enumerate() {
            assert_eq!(*rc, PNEU_ERR_NULL, "call {i}");
        }
        assert!(last_error().contains("NULL"));
        assert!(pneu_config_copy(null()).is_null());
        assert!(pneu_controller_new(null(), 1e-3).is_null());
        assert!(pneu_plant_new(null(), null(), 1e-3).is_null());
        assert_eq!(pneu_last_error_code(), PNEU_ERR_NULL);
        assert_eq!(pneu_controller_fault(null()), PNEU_FAULT_INVALID_HANDLE);
        assert_eq!(pneu_controller_state_size(null()), 0);
        assert!(pneu_controller_measures(null()).is_null());
        // Freeing NULL is a no-op, as free(3).
        pneu_config_free(null_mut());
        pneu_controller_free(null_mut());
        pneu_plant_free(null_mut());
        pneu_controller_free(k);
        pneu_plant_free(p);
        pneu_config_free(c);
    }
}

#[test]
fn constructors_refuse_bad_periods_and_states() {
    let c = pneu_config_new();
    // SAFETY: live config; state arrays of 4 doubles.
    unsafe {
        for dt in [0.0, -1e-3, 0.02, f64::NAN] {
            assert!(pneu_controller_new(c, dt).is_null());
            assert_eq!(pneu_last_error_code(), PNEU_ERR_RANGE);
            assert!(last_error().contains("dt"), "{}", last_error());
            assert!(pneu_plant_new(c, null(), dt).is_null());
            assert_eq!(pneu_last_error_code(), PNEU_ERR_RANGE);
        }
        // A notch the sampling cannot represent is a property of gains and period.
        assert_eq!(set(c, "notch_freq", 100.0), PNEU_OK);
        assert!(pneu_controller_new(c, 0.005).is_null());
        assert!(last_error().contains("notch_freq"));
        for (state, field) in [
            ([0.2, 0.0, 3e5, 3e5], "x"),
            ([0.0, f64::NAN, 3e5, 3e5], "v"),
            ([0.0, 0.0, -1.0, 3e5], "p_a"),
            ([0.0, 0.0, 3e5, 0.0], "p_l"),
        ] {
            assert!(pneu_plant_new(c, state.as_ptr(), 1e-3).is_null());
            assert_eq!(pneu_last_error_code(), PNEU_ERR_RANGE);
            assert!(last_error().starts_with(field), "{}", last_error());
        }
        // NULL state0: at rest at mid-stroke in force balance.
        let p = pneu_plant_new(c, null(), 1e-3);
        let mut s = [f64::NAN; 4];
        assert_eq!(pneu_plant_state(p, s.as_mut_ptr()), PNEU_OK);
        let rest = PlantParams::default().rest_pressure();
        assert_eq!(s, [0.0, 0.0, rest, rest]);
        pneu_plant_free(p);
        pneu_config_free(c);
    }
}

#[test]
fn plant_step_refuses_bad_voltages_and_leaves_the_state() {
    let c = pneu_config_new();
    // SAFETY: live handles, writable doubles.
    unsafe {
        let p = pneu_plant_new(c, null(), 1e-3);
        pneu_config_free(c);
        let (mut x, mut p_v) = (f64::NAN, f64::NAN);
        assert_eq!(pneu_plant_step(p, 7.0, &mut x, &mut p_v), PNEU_OK);
        let mut before = [0.0; 4];
        pneu_plant_state(p, before.as_mut_ptr());
        for u in [-0.1, 10.5, f64::NAN, f64::INFINITY] {
            let (mut x2, mut p2) = (1.0, 2.0);
            assert_eq!(pneu_plant_step(p, u, &mut x2, &mut p2), PNEU_ERR_RANGE);
            assert!(last_error().starts_with("u = "), "{}", last_error());
            assert_eq!((x2, p2), (1.0, 2.0), "nothing written");
            let mut after = [0.0; 4];
            pneu_plant_state(p, after.as_mut_ptr());
            assert_eq!(before, after);
        }
        assert_eq!((x, p_v), (before[0], before[3]));
        pneu_plant_free(p);
    }
}

#[test]
fn the_config_is_copied_at_construction() {
    let c = pneu_config_new();
    // SAFETY: live handles.
    unsafe {
        let a = pneu_controller_new(c, 1e-3);
        let copy = pneu_config_copy(c);
        assert_eq!(set(c, "k1", 40.0), PNEU_OK);
        let b = pneu_controller_new(copy, 1e-3);
        pneu_config_free(c);
        pneu_config_free(copy);
        // a and b (same settings, one config changed after a was built) step identically.
        let (mut ua, mut ub) = (0.0, 0.0);
        for k in 0..200 {
            let x_d = 0.01 * (k as f64 * 1e-3).sin();
            pneu_controller_step(a, 0.0, 3e5, x_d, 0.01, 0.0, &mut ua);
            pneu_controller_step(b, 0.0, 3e5, x_d, 0.01, 0.0, &mut ub);
            assert_eq!(ua.to_bits(), ub.to_bits(), "step {k}");
        }
        pneu_controller_free(a);
        pneu_controller_free(b);
    }
}

#[test]
fn faults_are_flags_not_errors() {
    let c = pneu_config_new();
    // SAFETY: live handles.
    unsafe {
        let k = pneu_controller_new(c, 1e-3);
        pneu_config_free(c);
        let mut u = 0.0;
        assert_eq!(
            pneu_controller_step(k, 0.0, 3e5, 0.0, 0.0, 0.0, &mut u),
            PNEU_OK
        );
        assert_eq!(pneu_controller_fault(k), 0);
        assert_eq!(
            pneu_controller_step(k, f64::NAN, 3e5, 0.0, 0.0, 0.0, &mut u),
            PNEU_OK
        );
        assert_eq!(u, 5.0);
        assert_eq!(pneu_controller_fault(k), PNEU_FAULT_X_NON_FINITE);
        assert_eq!(
            pneu_controller_step(k, 0.0, -1.0, 0.0, 0.0, 0.0, &mut u),
            PNEU_OK
        );
        assert_eq!(pneu_controller_fault(k), PNEU_FAULT_P_INVALID);
        assert_eq!(
            pneu_controller_step(k, 0.0, 3e5, 1.0, 0.0, 0.0, &mut u),
            PNEU_OK
        );
        assert_eq!(pneu_controller_fault(k), PNEU_FAULT_REF_OUT_OF_RANGE);
        // A reference beyond the stated envelope: 9.99 m/s, 9,999 m/s^2.
        for (dx_d, ddx_d) in [(9.99, 0.0), (0.0, 9999.0)] {
            pneu_controller_step(k, 0.0, 3e5, 0.0, dx_d, ddx_d, &mut u);
            assert_eq!(pneu_controller_fault(k), PNEU_FAULT_REF_OUT_OF_RANGE);
            assert_eq!(u, 5.0);
        }
        // A pressure reading stuck at 3 bar while the controller, 40 mm short of its
        // reference, opens the valve to the supply: flagged within stale_time (20 ms),
        // the valve neutral, until the reading changes.
        assert_eq!(pneu_controller_reset(k), PNEU_OK);
        let mut flagged = None;
        for i in 0..200 {
            pneu_controller_step(k, 0.0, 3e5, 0.04, 0.0, 0.0, &mut u);
            if pneu_controller_fault(k) == PNEU_FAULT_P_STUCK {
                flagged = Some(i);
                assert_eq!(u, 5.0);
                break;
            }
        }
        assert!(matches!(flagged, Some(i) if i <= 40), "{flagged:?}");
        pneu_controller_step(k, 0.0, 3.001e5, 0.04, 0.0, 0.0, &mut u);
        assert_eq!(pneu_controller_fault(k), 0);
        assert_eq!(pneu_controller_reset(k), PNEU_OK);
        pneu_controller_free(k);
    }
}

#[test]
fn checkpoints_round_trip_and_bad_ones_are_refused() {
    let c = pneu_config_new();
    // SAFETY: live handles, buffers of the lengths passed.
    unsafe {
        let k = pneu_controller_new(c, 1e-3);
        let size = pneu_controller_state_size(k);
        // The default controller (line-preview) writes the longest checkpoint.
        assert_eq!(size, PNEU_CONTROLLER_STATE_BYTES);
        let mut u = 0.0;
        for i in 0..300 {
            let x_d = 0.02 * (i as f64 * 1e-2).sin();
            pneu_controller_step(k, 0.9 * x_d, 3e5, x_d, 0.0, 0.0, &mut u);
        }
        let mut buf = vec![0u8; size + 8];
        assert_eq!(
            pneu_controller_save(k, buf.as_mut_ptr(), size - 1),
            PNEU_ERR_ARGUMENT
        );
        assert!(last_error().contains(&size.to_string()));
        // A larger buffer is fine for saving; restoring takes exactly the checkpoint.
        assert_eq!(
            pneu_controller_save(k, buf.as_mut_ptr(), buf.len()),
            PNEU_OK
        );
        assert_eq!(
            pneu_controller_restore(k, buf.as_ptr(), buf.len()),
            PNEU_ERR_ARGUMENT
        );
        let r = pneu_controller_new(c, 1e-3);
        assert_eq!(pneu_controller_restore(r, buf.as_ptr(), size), PNEU_OK);
        let (mut a, mut b) = (0.0, 0.0);
        for _ in 0..100 {
            pneu_controller_step(k, 0.001, 3.1e5, 0.002, 0.0, 0.0, &mut a);
            pneu_controller_step(r, 0.001, 3.1e5, 0.002, 0.0, 0.0, &mut b);
            assert_eq!(a.to_bits(), b.to_bits());
        }
        let mut bad = buf.clone();
        bad[0] = b'X';
        let mut before = vec![0u8; size];
        pneu_controller_save(r, before.as_mut_ptr(), size);
        assert_eq!(
            pneu_controller_restore(r, bad.as_ptr(), size),
            PNEU_ERR_ARGUMENT
        );
        assert!(last_error().contains("checkpoint"), "{}", last_error());
        let mut after = vec![0u8; size];
        pneu_controller_save(r, after.as_mut_ptr(), size);
        assert_eq!(before, after, "a refused restore leaves the state");
        // Every single-bit flip is refused (the CRC-32C at the end), the state kept.
        for bit in 0..size * 8 {
            let mut f = before.clone();
            f[bit / 8] ^= 1 << (bit % 8);
            assert_eq!(
                pneu_controller_restore(r, f.as_ptr(), size),
                PNEU_ERR_ARGUMENT,
                "bit {bit}"
            );
        }
        let mut f = before.clone();
        f[200] ^= 0x10;
        pneu_controller_restore(r, f.as_ptr(), size);
        assert!(
            last_error().contains("a checksum mismatch: the bytes are corrupted"),
            "{}",
            last_error()
        );
        let mut after = vec![0u8; size];
        pneu_controller_save(r, after.as_mut_ptr(), size);
        assert_eq!(before, after, "refused restores leave the state");
        pneu_controller_free(k);
        pneu_controller_free(r);
        pneu_config_free(c);
    }
}

#[test]
fn the_last_error_is_per_thread() {
    let c = pneu_config_new();
    assert_eq!(set(c, "nope", 1.0), PNEU_ERR_FIELD);
    let other = std::thread::spawn(|| (last_error(), pneu_last_error_code()))
        .join()
        .unwrap();
    assert_eq!(other, (String::new(), PNEU_OK));
    assert!(last_error().contains("nope"));
    // SAFETY: live config.
    unsafe { pneu_config_free(c) };
}

/// A gain the configured controller does not use, set away from its default, makes the
/// controller's construction fail with a message naming it (never silently ignored).
#[test]
fn a_gain_the_controller_does_not_use_is_refused_at_construction() {
    let c = pneu_config_new();
    // SAFETY: live handles, freed once.
    unsafe {
        assert_eq!(set(c, "k1", 40.0), PNEU_OK);
        assert!(pneu_controller_new(c, 1e-3).is_null());
        let msg = last_error();
        assert!(msg.contains("k1") && msg.contains("line-preview"), "{msg}");
        assert_eq!(set(c, "controller", PNEU_CONTROLLER_DSC as f64), PNEU_OK);
        let k = pneu_controller_new(c, 1e-3);
        assert!(!k.is_null());
        pneu_controller_free(k);
        pneu_config_free(c);
    }
}

/// The core's rules hold through C: an observer start for a controller without an observer
/// is refused (not ignored), and the DSC takes it.
#[test]
fn observer_init_is_refused_for_a_controller_without_an_observer() {
    let c = pneu_config_new();
    assert_eq!(set(c, "observer_init", 3.0e5), PNEU_OK);
    // SAFETY: live config; the controller is freed once.
    unsafe {
        for kind in [
            PNEU_CONTROLLER_LINE_PREVIEW,
            PNEU_CONTROLLER_NO_LINE_COMPENSATION,
        ] {
            assert_eq!(set(c, "controller", kind as f64), PNEU_OK);
            assert!(pneu_controller_new(c, 1e-3).is_null());
            assert_eq!(pneu_last_error_code(), PNEU_ERR_RANGE);
            assert!(last_error().contains("observer_init"), "{}", last_error());
        }
        assert_eq!(set(c, "controller", PNEU_CONTROLLER_DSC as f64), PNEU_OK);
        let k = pneu_controller_new(c, 1e-3);
        assert!(!k.is_null());
        pneu_controller_free(k);
        pneu_config_free(c);
    }
}

/// The reference ahead through C: the steps the core reports, a step that equals the core's
/// `step_ahead` bit for bit, and the refusals (a law without a preview, NULL arguments).
#[test]
fn the_reference_ahead_is_given_through_c() {
    let c = pneu_config_new();
    // SAFETY: live config and controllers, valid pointers.
    unsafe {
        let k = pneu_controller_new(c, 1e-3);
        assert!(!k.is_null());
        let (mut np, mut nf) = (0usize, 0usize);
        assert_eq!(pneu_controller_preview_steps(k, &mut np, &mut nf), PNEU_OK);
        let core = pneu_core::Controller::new(
            PlantParams::default(),
            LinePreviewGains::default(),
            ControllerKind::LinePreview,
            1e-3,
        )
        .unwrap();
        assert_eq!(core.preview_steps(), Some((np, nf)));
        let mut st = core.initial_state(2e5).unwrap();
        let p = PlantParams::default().rest_pressure();
        for i in 0..50 {
            let t = i as f64 * 1e-3;
            let r = |s: f64| {
                let w = std::f64::consts::PI;
                (
                    -0.05 * (w * s).cos(),
                    0.05 * w * (w * s).sin(),
                    0.05 * w * w * (w * s).cos(),
                )
            };
            let (x_d, dx_d, ddx_d) = r(t);
            let (a, b) = (r(t + np as f64 * 1e-3), r(t + nf as f64 * 1e-3));
            let ahead = [a.0, a.1, a.2, b.0, b.1, b.2];
            let mut u = f64::NAN;
            let x = x_d + 1e-4;
            assert_eq!(
                pneu_controller_step_ahead(k, x, p, x_d, dx_d, ddx_d, ahead.as_ptr(), &mut u),
                PNEU_OK
            );
            let sample = |v: (f64, f64, f64)| pneu_core::RefSample {
                x: v.0,
                dx: v.1,
                ddx: v.2,
            };
            let want = core.step_ahead(
                &mut st,
                &pneu_core::ControllerInput {
                    x,
                    p_v: p,
                    p_a: f64::NAN,
                    x_d,
                    dx_d,
                    ddx_d,
                },
                &pneu_core::ReferenceAhead {
                    preview: sample(a),
                    friction: sample(b),
                },
            );
            assert_eq!(u.to_bits(), want.to_bits(), "step {i}");
        }
        let ahead = [0.0; 6];
        let mut u = 7.0;
        assert_eq!(
            pneu_controller_step_ahead(k, 0.0, p, 0.0, 0.0, 0.0, null(), &mut u),
            PNEU_ERR_NULL
        );
        assert_eq!(u, 7.0);
        pneu_controller_free(k);
        // The DSC does not preview the reference: refused, nothing written.
        assert_eq!(set(c, "controller", PNEU_CONTROLLER_DSC as f64), PNEU_OK);
        let d = pneu_controller_new(c, 1e-3);
        assert_eq!(
            pneu_controller_step_ahead(d, 0.0, p, 0.0, 0.0, 0.0, ahead.as_ptr(), &mut u),
            PNEU_ERR_ARGUMENT
        );
        assert!(
            last_error().contains("does not preview"),
            "{}",
            last_error()
        );
        assert_eq!(u, 7.0);
        assert_eq!(
            pneu_controller_preview_steps(d, &mut np, &mut nf),
            PNEU_ERR_ARGUMENT
        );
        assert_eq!((np, nf), (0, 0));
        pneu_controller_free(d);
        pneu_config_free(c);
    }
}
