//! `PneuController`: a `pneu_core::Controller` (immutable model) with its
//! `ControllerState` (the data one step updates), stepped once per control period.

use std::ffi::{c_char, c_int};

use pneu_core::checkpoint::controller_format;
use pneu_core::{
    Controller, ControllerInput, ControllerState, MeasuredPressure, RefSample, ReferenceAhead,
};

use crate::config::{config_ref, PneuConfig};
use crate::error::{
    fail, null, parameter, status, value, Failure, PNEU_ERR_ARGUMENT, PNEU_ERR_RANGE,
};

/// Length of the longest controller checkpoint, bytes: a buffer this long holds any
/// kind's (`pneu_controller_state_size` gives a controller's own: 388 bytes for the DSC and
/// the comparison law, 1188 for line-preview; each ends in a CRC-32C of the bytes before it).
pub const PNEU_CONTROLLER_STATE_BYTES: usize = 1188;

/// Fault flag: the position measurement was not finite.
pub const PNEU_FAULT_X_NON_FINITE: u32 = 1;
/// Fault flag: the position measurement was more than 5 mm outside the stroke.
pub const PNEU_FAULT_X_OUT_OF_RANGE: u32 = 2;
/// Fault flag: the measured pressure was not finite or outside [0.1 p_0, 2 p_s].
pub const PNEU_FAULT_P_INVALID: u32 = 4;
/// Fault flag: the reference was not finite.
pub const PNEU_FAULT_REF_NON_FINITE: u32 = 8;
/// Fault flag: the reference was outside the envelope a rig can follow: beyond the end
/// stops (|x_d| > L_c/2), faster than 1 m/s or accelerating harder than 100 m/s^2.
pub const PNEU_FAULT_REF_OUT_OF_RANGE: u32 = 16;
/// Fault flag: the step produced a non-finite value and was undone.
pub const PNEU_FAULT_NUMERIC: u32 = 32;
/// Fault flag: the position reading has not changed for `stale_time` while the reference
/// moves (frozen sensor).
pub const PNEU_FAULT_X_STALE: u32 = 64;
/// Fault flag: the state was not made by a controller of this kind (not reachable through
/// this API, whose controllers own their state; listed for the core's flag set).
pub const PNEU_FAULT_STATE_KIND: u32 = 128;
/// Fault flag: the pressure reading has not changed for `stale_time` while the valve's
/// command contradicts it (open to the supply with the reading below 0.99 p_s, or to the
/// exhaust with it above 1.01 p_0): a stuck sensor; raised until the reading changes.
pub const PNEU_FAULT_P_STUCK: u32 = 256;
/// Fault flag: for 0.3 s the valve drove the piston one way (open to that side, the
/// pressure 1 bar beyond the load's balance that way) while the position moved more than
/// 10 mm the other way (off the end stops); raised for 0.5 s, then the law retries.
pub const PNEU_FAULT_X_CONTRADICTS: u32 = 512;
/// What `pneu_controller_fault` returns for a NULL controller (every bit set).
pub const PNEU_FAULT_INVALID_HANDLE: u32 = 0xFFFF_FFFF;

/// A controller: model, gains, kind and period (copied from the config) and its state.
/// Opaque to C.
#[derive(Debug, Clone)]
pub struct PneuController {
    pub(crate) ctrl: Controller,
    pub(crate) state: ControllerState,
    observer_init: f64,
}

/// # Safety
/// `k` is NULL or a live controller from `pneu_controller_new`.
unsafe fn controller_ref<'a>(k: *const PneuController) -> Result<&'a PneuController, Failure> {
    // SAFETY: the caller guarantees a live controller or NULL; NULL maps to None.
    unsafe { k.as_ref() }.ok_or_else(|| null("controller"))
}

/// # Safety
/// As `controller_ref`, and no other reference to it is in use during the call.
unsafe fn controller_mut<'a>(k: *mut PneuController) -> Result<&'a mut PneuController, Failure> {
    // SAFETY: the caller guarantees a live, unaliased controller or NULL.
    unsafe { k.as_mut() }.ok_or_else(|| null("controller"))
}

/// A controller built from `c` (the plant fields are the model the controller believes
/// in; it adapts its own `b`, `F_f`, `d_f` estimates) with control period `dt` (s, in
/// (0, 0.01]). Starts from the initial state: a-priori estimates, observer at
/// `observer_init`, valve neutral. NULL on failure, with `pneu_last_error_code` (NULL
/// config: `PNEU_ERR_NULL`, bad `dt` or gains for that `dt`: `PNEU_ERR_RANGE`) and the
/// message set. The config may be freed right after.
///
/// # Safety
/// `c` is NULL or a live config.
#[no_mangle]
pub unsafe extern "C" fn pneu_controller_new(c: *const PneuConfig, dt: f64) -> *mut PneuController {
    value(std::ptr::null_mut(), || {
        // SAFETY: forwarded from the caller's contract.
        let c = unsafe { config_ref(c) }?;
        let ctrl = Controller::new(c.params, c.gains()?, c.kind, dt)
            .map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
        let state = ctrl
            .initial_state(c.observer_init)
            .map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
        Ok(Box::into_raw(Box::new(PneuController {
            ctrl,
            state,
            observer_init: c.observer_init,
        })))
    })
}

/// The step's input: the pressure argument is the one the kind measures.
#[inline(always)]
fn step_input(
    ctrl: &Controller,
    x: f64,
    p: f64,
    x_d: f64,
    dx_d: f64,
    ddx_d: f64,
) -> ControllerInput {
    let (p_v, p_a) = match ctrl.measured_pressure() {
        MeasuredPressure::ValvePort => (p, f64::NAN),
        MeasuredPressure::Chamber => (f64::NAN, p),
    };
    ControllerInput {
        x,
        p_v,
        p_a,
        x_d,
        dx_d,
        ddx_d,
    }
}

/// One control step at a sampling instant: measured position `x` (m) and pressure `p_v`
/// (Pa), reference `x_d` (m), `dx_d` (m/s), `ddx_d` (m/s^2). Writes the valve voltage
/// (V, in [0, 10]) to `*u` and returns `PNEU_OK`.
///
/// The pressure argument is the one the kind measures (`pneu_controller_measures`): the
/// valve-port pressure `p_v` for `dsc`; for `no-line-compensation` it carries the chamber
/// pressure `p_a` (a sensor at the cylinder).
///
/// An unusable measurement or reference is not an error: the step commands the neutral
/// valve (5 V), holds every estimate, returns `PNEU_OK` and raises bits in
/// `pneu_controller_fault`; check it every step. NULL `k` or `u`: `PNEU_ERR_NULL`, nothing
/// written. Never allocates, locks or blocks.
///
/// # Safety
/// `k` is NULL or a live controller not used by another thread during the call; `u` is
/// NULL or points to a writable double.
#[no_mangle]
pub unsafe extern "C" fn pneu_controller_step(
    k: *mut PneuController,
    x: f64,
    p_v: f64,
    x_d: f64,
    dx_d: f64,
    ddx_d: f64,
    u: *mut f64,
) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let k = unsafe { controller_mut(k) }?;
        if u.is_null() {
            return Err(null("u"));
        }
        let input = step_input(&k.ctrl, x, p_v, x_d, dx_d, ddx_d);
        let volts = k.ctrl.step(&mut k.state, &input);
        // SAFETY: non-null and writable by the caller's contract.
        unsafe { u.write(volts) };
        Ok(())
    })
}

/// `pneu_controller_step` with the reference ahead: `ahead` points to six doubles, the
/// reference `(x, dx, ddx)` `n_preview` control periods after this sample, then `n_friction`
/// periods after it (`pneu_controller_preview_steps`); the line-preview law's feedforward
/// reads them instead of extrapolating the present sample. A reference ahead that is not
/// finite or outside the envelope is a fault like the present reference's. The laws that do
/// not preview the reference refuse it: `PNEU_ERR_ARGUMENT`, nothing written. NULL `k`, `u`
/// or `ahead`: `PNEU_ERR_NULL`. Never allocates, locks or blocks.
///
/// # Safety
/// As `pneu_controller_step`; `ahead` is NULL or points to six readable doubles.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn pneu_controller_step_ahead(
    k: *mut PneuController,
    x: f64,
    p_v: f64,
    x_d: f64,
    dx_d: f64,
    ddx_d: f64,
    ahead: *const f64,
    u: *mut f64,
) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let k = unsafe { controller_mut(k) }?;
        if u.is_null() {
            return Err(null("u"));
        }
        if ahead.is_null() {
            return Err(null("ahead"));
        }
        if k.ctrl.preview_steps().is_none() {
            return Err(fail(
                PNEU_ERR_ARGUMENT,
                format_args!(
                    "ahead: controller {} does not preview the reference (use pneu_controller_step)",
                    k.ctrl.kind().name()
                ),
            ));
        }
        // SAFETY: six readable doubles by the caller's contract.
        let a = unsafe { std::slice::from_raw_parts(ahead, 6) };
        let sample = |i: usize| RefSample {
            x: a.get(i).copied().unwrap_or(f64::NAN),
            dx: a.get(i + 1).copied().unwrap_or(f64::NAN),
            ddx: a.get(i + 2).copied().unwrap_or(f64::NAN),
        };
        let ahead = ReferenceAhead {
            preview: sample(0),
            friction: sample(3),
        };
        let input = step_input(&k.ctrl, x, p_v, x_d, dx_d, ddx_d);
        let volts = k.ctrl.step_ahead(&mut k.state, &input, &ahead);
        // SAFETY: non-null and writable by the caller's contract.
        unsafe { u.write(volts) };
        Ok(())
    })
}

/// How far ahead the controller reads the reference (`pneu_controller_step_ahead`),
/// control periods: writes them to `*n_preview` and `*n_friction` and returns `PNEU_OK`;
/// for a law that does not preview the reference writes 0 to both and returns
/// `PNEU_ERR_ARGUMENT`. NULL arguments: `PNEU_ERR_NULL`.
///
/// # Safety
/// `k` is NULL or a live controller; `n_preview`, `n_friction` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn pneu_controller_preview_steps(
    k: *const PneuController,
    n_preview: *mut usize,
    n_friction: *mut usize,
) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let k = unsafe { controller_ref(k) }?;
        if n_preview.is_null() {
            return Err(null("n_preview"));
        }
        if n_friction.is_null() {
            return Err(null("n_friction"));
        }
        let (np, nf, ok) = match k.ctrl.preview_steps() {
            Some((np, nf)) => (np, nf, true),
            None => (0, 0, false),
        };
        // SAFETY: non-null and writable by the caller's contract.
        unsafe {
            n_preview.write(np);
            n_friction.write(nf);
        }
        if ok {
            Ok(())
        } else {
            Err(fail(
                PNEU_ERR_ARGUMENT,
                format_args!(
                    "controller {} does not preview the reference",
                    k.ctrl.kind().name()
                ),
            ))
        }
    })
}

/// The fault flags of the last step (`PNEU_FAULT_*` bits, 0 when healthy), or
/// `PNEU_FAULT_INVALID_HANDLE` (with the error set) for a NULL controller.
///
/// # Safety
/// `k` is NULL or a live controller.
#[no_mangle]
pub unsafe extern "C" fn pneu_controller_fault(k: *const PneuController) -> u32 {
    value(PNEU_FAULT_INVALID_HANDLE, || {
        // SAFETY: forwarded from the caller's contract.
        Ok(unsafe { controller_ref(k) }?.state.fault())
    })
}

/// The name of the pressure the step's `p_v` argument carries: `"p_v"` (valve port, the
/// `dsc` law) or `"p_a"` (chamber, `no-line-compensation`). A static string; NULL for a
/// NULL controller.
///
/// # Safety
/// `k` is NULL or a live controller.
#[no_mangle]
pub unsafe extern "C" fn pneu_controller_measures(k: *const PneuController) -> *const c_char {
    value(std::ptr::null(), || {
        // SAFETY: forwarded from the caller's contract.
        let k = unsafe { controller_ref(k) }?;
        Ok(match k.ctrl.measured_pressure() {
            MeasuredPressure::ValvePort => c"p_v".as_ptr(),
            MeasuredPressure::Chamber => c"p_a".as_ptr(),
        })
    })
}

/// The length of a checkpoint of the controller's state, bytes
/// (`PNEU_CONTROLLER_STATE_BYTES`); 0 for a NULL controller.
///
/// # Safety
/// `k` is NULL or a live controller.
#[no_mangle]
pub unsafe extern "C" fn pneu_controller_state_size(k: *const PneuController) -> usize {
    value(0, || {
        // SAFETY: forwarded from the caller's contract.
        Ok(unsafe { controller_ref(k) }?.ctrl.checkpoint_len())
    })
}

/// Writes the controller's state (a fixed little-endian layout with a tag and a version)
/// into the first `pneu_controller_state_size` bytes of `buf`; `len` is the buffer's
/// length and must be at least that (else `PNEU_ERR_ARGUMENT`, nothing written). Only the
/// state is saved: restore into a controller built from the same config and period.
/// Never allocates.
///
/// # Safety
/// `k` is NULL or a live controller; `buf` is NULL or points to `len` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn pneu_controller_save(
    k: *const PneuController,
    buf: *mut u8,
    len: usize,
) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let k = unsafe { controller_ref(k) }?;
        if buf.is_null() {
            return Err(null("buf"));
        }
        let need = k.ctrl.checkpoint_len();
        if len < need {
            return Err(fail(
                PNEU_ERR_ARGUMENT,
                format_args!(
                    "buffer of {len} bytes is too short: a checkpoint of controller {} takes {need} bytes",
                    k.ctrl.kind().name()
                ),
            ));
        }
        let bytes = k.ctrl.checkpoint(&k.state);
        // SAFETY: buf is non-null with at least len >= need writable bytes, and cannot
        // overlap the local buffer; `bytes` holds exactly `need` bytes.
        unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), buf, need) };
        Ok(())
    })
}

/// Restores a state written by `pneu_controller_save`: `len` must be exactly
/// `pneu_controller_state_size` and the tag a controller checkpoint's (else
/// `PNEU_ERR_ARGUMENT`, the state unchanged). The controller then continues bit for bit as
/// the saved one would have, given the same config and period. Never allocates.
///
/// # Safety
/// `k` is NULL or a live controller not used by another thread during the call; `buf` is
/// NULL or points to `len` readable bytes.
#[no_mangle]
pub unsafe extern "C" fn pneu_controller_restore(
    k: *mut PneuController,
    buf: *const u8,
    len: usize,
) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let k = unsafe { controller_mut(k) }?;
        if buf.is_null() {
            return Err(null("buf"));
        }
        // SAFETY: non-null with len readable bytes by the caller's contract.
        let bytes = unsafe { std::slice::from_raw_parts(buf, len) };
        // Length and tag are checked here so that a refusal formats into the fixed message
        // buffer (the core's error would allocate its strings).
        let (magic, need) = controller_format(k.ctrl.kind());
        if len != need {
            return Err(fail(
                PNEU_ERR_ARGUMENT,
                format_args!(
                    "checkpoint of {len} bytes is not allowed: a checkpoint of controller {} of {need} bytes",
                    k.ctrl.kind().name()
                ),
            ));
        }
        if bytes.get(..magic.len()) != Some(&magic[..]) {
            return Err(fail(
                PNEU_ERR_ARGUMENT,
                format_args!(
                    "checkpoint tag is not allowed: a checkpoint of controller {} tagged {:?}",
                    k.ctrl.kind().name(),
                    std::str::from_utf8(&magic).unwrap_or("")
                ),
            ));
        }
        k.state = k
            .ctrl
            .restore(bytes)
            .map_err(|e| crate::error::parameter(PNEU_ERR_ARGUMENT, &e))?;
        Ok(())
    })
}

/// Back to the initial state (a-priori estimates, observer at `observer_init`).
///
/// # Safety
/// As `pneu_controller_restore` for `k`.
#[no_mangle]
pub unsafe extern "C" fn pneu_controller_reset(k: *mut PneuController) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let k = unsafe { controller_mut(k) }?;
        k.state = k
            .ctrl
            .initial_state(k.observer_init)
            .map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
        Ok(())
    })
}

/// Frees a controller; NULL is ignored.
///
/// # Safety
/// `k` is NULL or a live controller, not used again after this call.
#[no_mangle]
pub unsafe extern "C" fn pneu_controller_free(k: *mut PneuController) {
    value((), || {
        if !k.is_null() {
            // SAFETY: a pointer from Box::into_raw in pneu_controller_new, freed once.
            drop(unsafe { Box::from_raw(k) });
        }
        Ok(())
    })
}
