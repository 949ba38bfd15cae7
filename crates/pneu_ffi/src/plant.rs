//! `PneuPlant`: the paper's lumped plant (`pneu_core::LumpedPlant`, default integrator)
//! with its state, stepped one control period at a time: a simulated rig for
//! hardware-in-the-loop tests of a host.

use std::ffi::c_int;

use pneu_core::{Integrator, LumpedPlant, Plant, PlantState};

use crate::config::{config_ref, PneuConfig};
use crate::error::{
    fail, null, parameter, status, value, Failure, PNEU_ERR_NON_FINITE, PNEU_ERR_RANGE,
};

/// A simulated plant: model (copied from the config), period and state. Opaque to C.
#[derive(Debug, Clone)]
pub struct PneuPlant {
    plant: LumpedPlant,
    state: PlantState,
    dt: f64,
}

/// # Safety
/// `p` is NULL or a live plant from `pneu_plant_new`.
unsafe fn plant_ref<'a>(p: *const PneuPlant) -> Result<&'a PneuPlant, Failure> {
    // SAFETY: the caller guarantees a live plant or NULL; NULL maps to None.
    unsafe { p.as_ref() }.ok_or_else(|| null("plant"))
}

/// # Safety
/// As `plant_ref`, and no other reference to it is in use during the call.
unsafe fn plant_mut<'a>(p: *mut PneuPlant) -> Result<&'a mut PneuPlant, Failure> {
    // SAFETY: the caller guarantees a live, unaliased plant or NULL.
    unsafe { p.as_mut() }.ok_or_else(|| null("plant"))
}

/// A plant with the config's plant fields as its true parameters, stepped by `dt` (s, in
/// (0, 0.01]) per `pneu_plant_step`. `state0` is NULL (at rest at mid-stroke, `x = 0`, in
/// force balance) or 4 doubles `x` (m, inside the stroke), `v` (m/s), `p_a`, `p_l` (Pa,
/// > 0). NULL on failure with the code (`PNEU_ERR_NULL`, `PNEU_ERR_RANGE`) and message set.
///
/// # Safety
/// `c` is NULL or a live config; `state0` is NULL or points to 4 readable doubles.
#[no_mangle]
pub unsafe extern "C" fn pneu_plant_new(
    c: *const PneuConfig,
    state0: *const f64,
    dt: f64,
) -> *mut PneuPlant {
    value(std::ptr::null_mut(), || {
        // SAFETY: forwarded from the caller's contract.
        let c = unsafe { config_ref(c) }?;
        pneu_core::scenario::check_dt("dt", dt).map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
        let plant = LumpedPlant::new(c.params, Integrator::default())
            .map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
        let state = if state0.is_null() {
            plant
                .rest_state(0.0)
                .map_err(|e| parameter(PNEU_ERR_RANGE, &e))?
        } else {
            // SAFETY: non-null, 4 readable doubles by the caller's contract.
            let [x, v, p_a, p_l] = unsafe { state0.cast::<[f64; 4]>().read_unaligned() };
            let s = PlantState {
                t: 0.0,
                x,
                v,
                p_a,
                p_l,
            };
            plant
                .validate_state(&s)
                .map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
            s
        };
        Ok(Box::into_raw(Box::new(PneuPlant { plant, state, dt })))
    })
}

/// Advances one period with the valve voltage `u` (V, in [0, 10]) held and writes the
/// sensor readings at its end: position `*x` (m) and valve-port pressure `*p_v` (Pa).
/// A voltage outside [0, 10] or not finite: `PNEU_ERR_RANGE`; a state that goes
/// non-finite: `PNEU_ERR_NON_FINITE`; either way the state is left as it was and nothing
/// is written. NULL `p`, `x` or `p_v`: `PNEU_ERR_NULL`. Never allocates or locks.
///
/// # Safety
/// `p` is NULL or a live plant not used by another thread during the call; `x` and `p_v`
/// are NULL or point to writable doubles.
#[no_mangle]
pub unsafe extern "C" fn pneu_plant_step(
    p: *mut PneuPlant,
    u: f64,
    x: *mut f64,
    p_v: *mut f64,
) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let p = unsafe { plant_mut(p) }?;
        if x.is_null() {
            return Err(null("x"));
        }
        if p_v.is_null() {
            return Err(null("p_v"));
        }
        if !(u.is_finite() && (0.0..=10.0).contains(&u)) {
            return Err(fail(
                PNEU_ERR_RANGE,
                format_args!("u = {u:e} is not allowed: a valve voltage in [0, 10] V"),
            ));
        }
        let mut s = p.state;
        p.plant
            .step(&mut s, u, p.dt)
            .map_err(|e| fail(PNEU_ERR_NON_FINITE, format_args!("{e}")))?;
        p.state = s;
        let m = p.plant.measure(&mut s);
        // SAFETY: both non-null and writable by the caller's contract.
        unsafe {
            x.write(m.x);
            p_v.write(m.p_v);
        }
        Ok(())
    })
}

/// Writes the plant's true state to `state[0..4]`: `x` (m), `v` (m/s), `p_a`, `p_l` (Pa).
/// (`p_a` is what the `no-line-compensation` controller measures.)
///
/// # Safety
/// `p` is NULL or a live plant; `state` is NULL or points to 4 writable doubles.
#[no_mangle]
pub unsafe extern "C" fn pneu_plant_state(p: *const PneuPlant, state: *mut f64) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let p = unsafe { plant_ref(p) }?;
        if state.is_null() {
            return Err(null("state"));
        }
        let s = &p.state;
        // SAFETY: non-null, 4 writable doubles by the caller's contract.
        unsafe {
            state
                .cast::<[f64; 4]>()
                .write_unaligned([s.x, s.v, s.p_a, s.p_l])
        };
        Ok(())
    })
}

/// Frees a plant; NULL is ignored.
///
/// # Safety
/// `p` is NULL or a live plant, not used again after this call.
#[no_mangle]
pub unsafe extern "C" fn pneu_plant_free(p: *mut PneuPlant) {
    value((), || {
        if !p.is_null() {
            // SAFETY: a pointer from Box::into_raw in pneu_plant_new, freed once.
            drop(unsafe { Box::from_raw(p) });
        }
        Ok(())
    })
}
