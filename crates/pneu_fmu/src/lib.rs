//! # pneu_fmu
//!
//! The FMI 2.0 co-simulation units of `pneu_core`: the shared object inside the FMUs that
//! `pneumri.export_fmu` (and `pneumri fmu`) writes. One binary serves the three kinds of
//! unit (`plant`, `controller`, `closed-loop`); which one an FMU is comes from its
//! `resources/settings.json`, whose hash is the modelDescription's GUID. docs/fmu.md is
//! the guide.
//!
//! Every FMI function catches unwinds (no panic crosses the boundary: `fmi2Fatal`),
//! refuses NULL pointers, and reports a refusal through the FMI status and the host's
//! logger, the message naming the variable, the value and what is allowed (the C ABI's
//! and the core's messages). Parameters go through `pneu_ffi`'s configuration rules.
//!
//! Besides the FMI functions the binary exports `pneu_fmu_model_description`, which
//! `export_fmu` calls to write the modelDescription.xml of a settings text.

#![warn(missing_docs)]

pub mod instance;
pub mod setup;
pub mod units;
pub mod xml;

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use instance::{RunState, Unit};
use setup::Settings;

/// `fmi2Status`.
pub type Fmi2Status = c_int;
/// `fmi2OK`.
pub const FMI2_OK: Fmi2Status = 0;
/// `fmi2Warning`.
pub const FMI2_WARNING: Fmi2Status = 1;
/// `fmi2Discard`.
pub const FMI2_DISCARD: Fmi2Status = 2;
/// `fmi2Error`.
pub const FMI2_ERROR: Fmi2Status = 3;
/// `fmi2Fatal`.
pub const FMI2_FATAL: Fmi2Status = 4;

/// `fmi2CallbackLogger` (printf-like: the message is a format, given here as `"%s"`).
pub type Logger = unsafe extern "C" fn(
    env: *mut c_void,
    instance_name: *const c_char,
    status: Fmi2Status,
    category: *const c_char,
    message: *const c_char,
    ...
);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    /// The logger.
    pub logger: Option<Logger>,
    /// Not used (`canNotUseMemoryManagementFunctions="true"`).
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    /// Not used.
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    /// Not used (no asynchronous steps).
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, Fmi2Status)>,
    /// Passed back to the logger.
    pub component_environment: *mut c_void,
}

/// The FMI states of an instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Instantiated,
    Initialization,
    Step,
    Terminated,
    Error,
}

/// An FMU instance (`fmi2Component`).
pub struct Fmu {
    unit: Unit,
    name: CString,
    logger: Option<Logger>,
    env: *mut c_void,
    logging_on: bool,
    mode: Mode,
}

impl Fmu {
    fn log(&self, status: Fmi2Status, category: &str, message: &str) {
        let Some(logger) = self.logger else { return };
        if status == FMI2_OK && !self.logging_on {
            return;
        }
        let msg = CString::new(message.replace('\0', " ")).unwrap_or_default();
        let cat = CString::new(category).unwrap_or_default();
        // SAFETY: the host's logger from fmi2Instantiate, called with the FMI 2.0
        // arguments: a "%s" format and one NUL-terminated string for it.
        unsafe {
            logger(
                self.env,
                self.name.as_ptr(),
                status,
                cat.as_ptr(),
                c"%s".as_ptr(),
                msg.as_ptr(),
            )
        };
    }
}

/// Runs the body of an FMI function on the instance `c`: a refusal (the body's `Err`) is
/// logged and returned as `fmi2Error`, a panic as `fmi2Fatal` (the instance is then
/// unusable), NULL `c` as `fmi2Error`.
fn guarded(
    c: *mut c_void,
    body: impl FnOnce(&mut Fmu) -> Result<Fmi2Status, String>,
) -> Fmi2Status {
    let fmu = c.cast::<Fmu>();
    if fmu.is_null() {
        return FMI2_ERROR;
    }
    let r = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: a non-null fmi2Component is an instance from fmi2Instantiate, not yet
        // freed, used by one thread at a time (FMI 2.0 rules).
        let f = unsafe { &mut *fmu };
        if f.mode == Mode::Error {
            return Err(
                "the instance is not allowed to be used after an fmi2Fatal: free it".into(),
            );
        }
        body(f)
    }));
    // SAFETY: as above; the body's borrow has ended.
    let f = unsafe { &mut *fmu };
    match r {
        Ok(Ok(status)) => status,
        Ok(Err(msg)) => {
            f.log(FMI2_ERROR, "logStatusError", &msg);
            FMI2_ERROR
        }
        Err(_) => {
            f.mode = Mode::Error;
            f.log(
                FMI2_FATAL,
                "logStatusError",
                "internal error: a panic was caught at the FMI boundary (please report it); free the instance",
            );
            FMI2_FATAL
        }
    }
}

fn expect_mode(f: &Fmu, call: &str, allowed: &[Mode]) -> Result<(), String> {
    if allowed.contains(&f.mode) {
        Ok(())
    } else {
        Err(format!(
            "{call} is not allowed in state {:?}: only in {allowed:?}",
            f.mode
        ))
    }
}

/// The slices of an FMI array call, refusing NULL arrays of a non-zero length.
///
/// # Safety
/// `p` is NULL or points to `n` readable `T`s.
unsafe fn slice<'a, T>(p: *const T, n: usize, what: &str) -> Result<&'a [T], String> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(format!(
            "{what} is NULL: an array of {n} values is required"
        ));
    }
    // SAFETY: non-null, n readable elements by the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// # Safety
/// `p` is NULL or points to `n` writable `T`s.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize, what: &str) -> Result<&'a mut [T], String> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(format!(
            "{what} is NULL: an array of {n} values is required"
        ));
    }
    // SAFETY: non-null, n writable elements by the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// The text of a C string argument (NULL: `None`).
///
/// # Safety
/// `p` is NULL or a NUL-terminated string.
unsafe fn text<'a>(p: *const c_char) -> Option<&'a str> {
    if p.is_null() {
        return None;
    }
    // SAFETY: non-null and NUL-terminated by the caller's contract.
    unsafe { CStr::from_ptr(p) }.to_str().ok()
}

/// The local path of a `file:` URI (`file:///a/b`, `file:/a/b`, `file://localhost/a/b`),
/// percent-decoded.
fn uri_path(uri: &str) -> Result<String, String> {
    let rest = uri
        .strip_prefix("file://localhost")
        .or_else(|| uri.strip_prefix("file://"))
        .or_else(|| uri.strip_prefix("file:"))
        .ok_or_else(|| format!("fmuResourceLocation = \"{uri}\" is not allowed: a file: URI"))?;
    // file:///C:/dir on Windows: the path is C:/dir.
    let rest = match rest.as_bytes() {
        [b'/', d, b':', ..] if d.is_ascii_alphabetic() => rest.get(1..).unwrap_or(rest),
        _ => rest,
    };
    let b = rest.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while let Some(&c) = b.get(i) {
        if c == b'%' {
            let hex = b
                .get(i + 1..i + 3)
                .and_then(|h| std::str::from_utf8(h).ok());
            if let Some(v) = hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(c);
        i += 1;
    }
    String::from_utf8(out)
        .map_err(|_| format!("fmuResourceLocation = \"{uri}\" is not allowed: a UTF-8 path"))
}

/// The settings file in the FMU's resources.
pub const SETTINGS_FILE: &str = "settings.json";

fn load_unit(guid: Option<&str>, resources: Option<&str>) -> Result<Unit, String> {
    let resources =
        resources.ok_or("fmuResourceLocation is NULL: the FMU's resources URI is required")?;
    let dir = uri_path(resources)?;
    let path = std::path::Path::new(&dir).join(SETTINGS_FILE);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("resources file {} is not readable ({e})", path.display()))?;
    let settings = Settings::parse(&text)?;
    let want = settings.guid();
    if guid != Some(want.as_str()) {
        return Err(format!(
            "fmuGUID = {} is not allowed: this FMU's {want} (the modelDescription does not belong to these resources)",
            guid.unwrap_or("NULL")
        ));
    }
    Unit::new(settings)
}

/// `fmi2GetTypesPlatform`: `"default"`.
#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// `fmi2GetVersion`: `"2.0"`.
#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// `fmi2Instantiate`: a co-simulation instance of the unit in `fmuResourceLocation`
/// (refused, logged and NULL for model exchange, a GUID of another unit or bad settings).
///
/// # Safety
/// The strings are NULL or NUL-terminated; `functions` is NULL or a valid
/// `fmi2CallbackFunctions` that outlives the instance.
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    fmu_guid: *const c_char,
    fmu_resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> *mut c_void {
    let r = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: forwarded from the caller's contract.
        let (name, guid, res) = unsafe {
            (
                text(instance_name),
                text(fmu_guid),
                text(fmu_resource_location),
            )
        };
        // SAFETY: NULL or a valid struct by the caller's contract.
        let cb = unsafe { functions.as_ref() };
        let (logger, env) = cb.map_or((None, std::ptr::null_mut()), |c| {
            (c.logger, c.component_environment)
        });
        let name = CString::new(name.unwrap_or("pneumri")).unwrap_or_default();
        let unit = if fmu_type != 1 {
            Err(format!("fmuType = {fmu_type} is not allowed: 1 (fmi2CoSimulation), the only interface these FMUs implement"))
        } else {
            load_unit(guid, res)
        };
        match unit {
            Ok(unit) => Box::into_raw(Box::new(Fmu {
                unit,
                name,
                logger,
                env,
                logging_on: logging_on != 0,
                mode: Mode::Instantiated,
            }))
            .cast::<c_void>(),
            Err(msg) => {
                if let Some(logger) = logger {
                    let m = CString::new(msg.replace('\0', " ")).unwrap_or_default();
                    // SAFETY: the host's logger, FMI 2.0 arguments ("%s" and one string).
                    unsafe {
                        logger(
                            env,
                            name.as_ptr(),
                            FMI2_ERROR,
                            c"logStatusError".as_ptr(),
                            c"%s".as_ptr(),
                            m.as_ptr(),
                        )
                    };
                }
                std::ptr::null_mut()
            }
        }
    }));
    r.unwrap_or(std::ptr::null_mut())
}

/// `fmi2FreeInstance` (NULL ignored).
///
/// # Safety
/// `c` is NULL or an instance from `fmi2Instantiate`, not used after.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    let _ = catch_unwind(|| {
        if !c.is_null() {
            // SAFETY: a pointer from Box::into_raw in fmi2Instantiate, freed once.
            drop(unsafe { Box::from_raw(c.cast::<Fmu>()) });
        }
    });
}

/// `fmi2SetDebugLogging`: switches the logging of successful calls; categories must be
/// the modelDescription's (`logStatusError`, `logAll`).
///
/// # Safety
/// `categories` is NULL or points to `n` NUL-terminated strings.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    on: c_int,
    n: usize,
    categories: *const *const c_char,
) -> Fmi2Status {
    guarded(c, |f| {
        // SAFETY: forwarded from the caller's contract.
        let cats = unsafe { slice(categories, n, "categories") }?;
        for &p in cats {
            // SAFETY: each a NUL-terminated string by the caller's contract.
            let cat = unsafe { text(p) }.unwrap_or("");
            if !["logStatusError", "logAll"].contains(&cat) {
                return Err(format!(
                    "category \"{cat}\" is not allowed: logStatusError or logAll"
                ));
            }
        }
        f.logging_on = on != 0;
        Ok(FMI2_OK)
    })
}

/// `fmi2SetupExperiment`: the start time (the unit's time origin: the reference and the
/// step count start there) and the stop time (the closed loop checks its reference stays
/// inside the stroke until then). A tolerance has no effect on these fixed-step units: it
/// is answered with `fmi2Warning`.
#[no_mangle]
pub extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    tol_defined: c_int,
    tol: f64,
    start: f64,
    stop_defined: c_int,
    stop: f64,
) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(f, "fmi2SetupExperiment", &[Mode::Instantiated])?;
        if !start.is_finite() {
            return Err(format!(
                "startTime = {start:e} is not allowed: a finite time"
            ));
        }
        if stop_defined != 0 && !(stop.is_finite() && stop >= start) {
            return Err(format!(
                "stopTime = {stop:e} is not allowed: a finite time >= startTime {start:e}"
            ));
        }
        f.unit.start_time = start;
        f.unit.stop_time = (stop_defined != 0).then_some(stop);
        if tol_defined != 0 {
            f.log(
                FMI2_WARNING,
                "logAll",
                &format!(
                    "tolerance = {tol:e} has no effect: the unit steps at its fixed control period"
                ),
            );
            return Ok(FMI2_WARNING);
        }
        Ok(FMI2_OK)
    })
}

/// `fmi2EnterInitializationMode`.
#[no_mangle]
pub extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(f, "fmi2EnterInitializationMode", &[Mode::Instantiated])?;
        f.mode = Mode::Initialization;
        Ok(FMI2_OK)
    })
}

/// `fmi2ExitInitializationMode`: builds the run from the parameters (a combination the
/// core refuses is refused here, naming the field) and computes the outputs at the start.
#[no_mangle]
pub extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(f, "fmi2ExitInitializationMode", &[Mode::Initialization])?;
        f.unit.initialize()?;
        f.mode = Mode::Step;
        Ok(FMI2_OK)
    })
}

/// `fmi2Terminate`.
#[no_mangle]
pub extern "C" fn fmi2Terminate(c: *mut c_void) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(f, "fmi2Terminate", &[Mode::Step, Mode::Initialization])?;
        f.mode = Mode::Terminated;
        Ok(FMI2_OK)
    })
}

/// `fmi2Reset`: back to the state after `fmi2Instantiate` (the parameters at their start
/// values, no run).
#[no_mangle]
pub extern "C" fn fmi2Reset(c: *mut c_void) -> Fmi2Status {
    guarded(c, |f| {
        f.unit = Unit::new(f.unit.settings.clone())?;
        f.mode = Mode::Instantiated;
        Ok(FMI2_OK)
    })
}

const READABLE: &[Mode] = &[
    Mode::Instantiated,
    Mode::Initialization,
    Mode::Step,
    Mode::Terminated,
];
const WRITABLE: &[Mode] = &[Mode::Instantiated, Mode::Initialization, Mode::Step];

/// `fmi2GetReal`.
///
/// # Safety
/// `vr` points to `n` value references, `value` to `n` writable doubles (or NULL with
/// `n = 0`).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *mut f64,
) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(f, "fmi2GetReal", READABLE)?;
        // SAFETY: forwarded from the caller's contract.
        let (vr, out) = unsafe { (slice(vr, n, "vr")?, slice_mut(value, n, "value")?) };
        // In initialization mode the outputs are those the parameters set so far give at
        // the start (the run is built on a copy; fmi2ExitInitializationMode builds it).
        let output = |r: &u32| {
            f.unit
                .var(*r)
                .is_ok_and(|v| matches!(v.target, setup::Target::Output(_)))
        };
        let trial = match f.mode {
            Mode::Initialization if vr.iter().any(output) => {
                let mut t = f.unit.clone();
                t.initialize()?;
                Some(t)
            }
            _ => None,
        };
        let unit = trial.as_ref().unwrap_or(&f.unit);
        for (r, o) in vr.iter().zip(out.iter_mut()) {
            *o = unit.get_real(*r)?;
        }
        Ok(FMI2_OK)
    })
}

/// `fmi2SetReal`: parameters before `fmi2ExitInitializationMode`, inputs at any time.
///
/// # Safety
/// As `fmi2GetReal`, `value` readable.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *const f64,
) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(f, "fmi2SetReal", WRITABLE)?;
        // SAFETY: forwarded from the caller's contract.
        let (vr, vals) = unsafe { (slice(vr, n, "vr")?, slice(value, n, "value")?) };
        for (r, v) in vr.iter().zip(vals) {
            f.unit.set_real(*r, *v)?;
        }
        Ok(FMI2_OK)
    })
}

/// `fmi2GetInteger`: the fault flags.
///
/// # Safety
/// As `fmi2GetReal`, `value` ints.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *mut c_int,
) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(f, "fmi2GetInteger", READABLE)?;
        // SAFETY: forwarded from the caller's contract.
        let (vr, out) = unsafe { (slice(vr, n, "vr")?, slice_mut(value, n, "value")?) };
        for (r, o) in vr.iter().zip(out.iter_mut()) {
            *o = f.unit.get_integer(*r)?;
        }
        Ok(FMI2_OK)
    })
}

/// Refuses any value reference of a type the units have no settable variable of.
fn none_of(f: &Fmu, vr: &[u32], call: &str, what: &str) -> Result<Fmi2Status, String> {
    match vr.first() {
        None => Ok(FMI2_OK),
        Some(&r) => {
            let name = f
                .unit
                .var(r)
                .map(|v| v.name.clone())
                .unwrap_or_else(|_| format!("valueReference {r}"));
            Err(format!(
                "{call}({name}) is not allowed: the unit has no {what} variables"
            ))
        }
    }
}

/// [`none_of`] for the value references `vr[..n]`.
///
/// # Safety
/// `vr` is NULL or points to `n` value references.
unsafe fn no_variables(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    call: &str,
    what: &str,
) -> Fmi2Status {
    guarded(c, |f| {
        // SAFETY: forwarded from the caller's contract.
        let vr = unsafe { slice(vr, n, "vr") }?;
        none_of(f, vr, call, what)
    })
}

/// `fmi2SetInteger`: refused (no Integer inputs or parameters).
///
/// # Safety
/// As `fmi2GetReal`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    _value: *const c_int,
) -> Fmi2Status {
    // SAFETY: forwarded from the caller's contract.
    // SAFETY: forwarded from the caller\'s contract.
    unsafe { no_variables(c, vr, n, "fmi2SetInteger", "settable Integer") }
}

/// `fmi2GetBoolean`: refused (no Boolean variables).
///
/// # Safety
/// As `fmi2GetReal`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    _value: *mut c_int,
) -> Fmi2Status {
    // SAFETY: forwarded from the caller's contract.
    // SAFETY: forwarded from the caller\'s contract.
    unsafe { no_variables(c, vr, n, "fmi2GetBoolean", "Boolean") }
}

/// `fmi2SetBoolean`: refused (no Boolean variables).
///
/// # Safety
/// As `fmi2GetReal`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    _value: *const c_int,
) -> Fmi2Status {
    // SAFETY: forwarded from the caller's contract.
    // SAFETY: forwarded from the caller\'s contract.
    unsafe { no_variables(c, vr, n, "fmi2SetBoolean", "Boolean") }
}

/// `fmi2GetString`: refused (no String variables).
///
/// # Safety
/// As `fmi2GetReal`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    _value: *mut *const c_char,
) -> Fmi2Status {
    // SAFETY: forwarded from the caller's contract.
    // SAFETY: forwarded from the caller\'s contract.
    unsafe { no_variables(c, vr, n, "fmi2GetString", "String") }
}

/// `fmi2SetString`: refused (no String variables).
///
/// # Safety
/// As `fmi2GetReal`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    _value: *const *const c_char,
) -> Fmi2Status {
    // SAFETY: forwarded from the caller's contract.
    // SAFETY: forwarded from the caller\'s contract.
    unsafe { no_variables(c, vr, n, "fmi2SetString", "String") }
}

/// A saved FMU state (`fmi2FMUstate`).
struct Snapshot(RunState);

/// `fmi2GetFMUstate`: a copy of the run's state (into `*state` if it already holds one).
///
/// # Safety
/// `state` is NULL or points to an `fmi2FMUstate` that is NULL or from this function or
/// `fmi2DeSerializeFMUstate` of this instance.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: *mut c_void, state: *mut *mut c_void) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(f, "fmi2GetFMUstate", &[Mode::Step, Mode::Terminated])?;
        if state.is_null() {
            return Err("FMUstate is NULL: a pointer to an fmi2FMUstate is required".into());
        }
        // SAFETY: non-null, a valid slot by the caller's contract.
        let slot = unsafe { &mut *state };
        let snap = Snapshot(f.unit.state.clone());
        match (*slot).is_null() {
            // SAFETY: a non-null slot holds a Snapshot from this crate.
            false => unsafe { *(*slot).cast::<Snapshot>() = snap },
            true => *slot = Box::into_raw(Box::new(snap)).cast::<c_void>(),
        }
        Ok(FMI2_OK)
    })
}

/// `fmi2SetFMUstate`: the run continues bit for bit from the saved state.
///
/// # Safety
/// `state` is NULL or a live state from `fmi2GetFMUstate` / `fmi2DeSerializeFMUstate`
/// of this instance.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: *mut c_void, state: *mut c_void) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(f, "fmi2SetFMUstate", &[Mode::Step, Mode::Terminated])?;
        // SAFETY: NULL or a Snapshot from this crate by the caller's contract.
        let snap = unsafe { state.cast::<Snapshot>().as_ref() }
            .ok_or("FMUstate is NULL: a state from fmi2GetFMUstate is required")?;
        f.unit.state = snap.0.clone();
        f.mode = Mode::Step;
        Ok(FMI2_OK)
    })
}

/// `fmi2FreeFMUstate` (`*state` set to NULL; NULL ignored).
///
/// # Safety
/// `state` is NULL or points to NULL or a live state of this crate.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: *mut c_void, state: *mut *mut c_void) -> Fmi2Status {
    guarded(c, |_| {
        if !state.is_null() {
            // SAFETY: a valid slot by the caller's contract.
            let slot = unsafe { &mut *state };
            if !slot.is_null() {
                // SAFETY: a Snapshot from Box::into_raw, freed once.
                drop(unsafe { Box::from_raw(slot.cast::<Snapshot>()) });
                *slot = std::ptr::null_mut();
            }
        }
        Ok(FMI2_OK)
    })
}

/// # Safety
/// `state` is NULL or a live state of this crate.
unsafe fn snapshot<'a>(state: *mut c_void) -> Result<&'a Snapshot, String> {
    // SAFETY: NULL or a Snapshot by the caller's contract.
    unsafe { state.cast::<Snapshot>().as_ref() }
        .ok_or_else(|| "FMUstate is NULL: a state from fmi2GetFMUstate is required".into())
}

/// `fmi2SerializedFMUstateSize`.
///
/// # Safety
/// `state` is NULL or a live state of this crate; `size` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: *mut c_void,
    state: *mut c_void,
    size: *mut usize,
) -> Fmi2Status {
    guarded(c, |f| {
        // SAFETY: forwarded from the caller's contract.
        let snap = unsafe { snapshot(state) }?;
        let n = f.unit.serialize(&snap.0)?.len();
        // SAFETY: NULL or writable by the caller's contract.
        let out =
            unsafe { size.as_mut() }.ok_or("size is NULL: a pointer to a size_t is required")?;
        *out = n;
        Ok(FMI2_OK)
    })
}

/// `fmi2SerializeFMUstate`: the state's bytes (`fmi2SerializedFMUstateSize` of them).
///
/// # Safety
/// `state` as above; `bytes` points to `size` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: *mut c_void,
    state: *mut c_void,
    bytes: *mut u8,
    size: usize,
) -> Fmi2Status {
    guarded(c, |f| {
        // SAFETY: forwarded from the caller's contract.
        let snap = unsafe { snapshot(state) }?;
        let data = f.unit.serialize(&snap.0)?;
        if size != data.len() {
            return Err(format!(
                "size = {size} is not allowed: the serialized state takes {} bytes",
                data.len()
            ));
        }
        // SAFETY: forwarded from the caller's contract.
        let out = unsafe { slice_mut(bytes, size, "serializedState") }?;
        out.copy_from_slice(&data);
        Ok(FMI2_OK)
    })
}

/// `fmi2DeSerializeFMUstate`: a state from bytes of `fmi2SerializeFMUstate` of a unit
/// like this one (checked: tag, unit, CRC-32C, the core's checkpoint readers).
///
/// # Safety
/// `bytes` points to `size` readable bytes; `state` as in `fmi2GetFMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: *mut c_void,
    bytes: *const u8,
    size: usize,
    state: *mut *mut c_void,
) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(
            f,
            "fmi2DeSerializeFMUstate",
            &[Mode::Step, Mode::Terminated],
        )?;
        // SAFETY: forwarded from the caller's contract.
        let data = unsafe { slice(bytes, size, "serializedState") }?;
        let run = f.unit.deserialize(data)?;
        if state.is_null() {
            return Err("FMUstate is NULL: a pointer to an fmi2FMUstate is required".into());
        }
        // SAFETY: non-null slot by the caller's contract.
        let slot = unsafe { &mut *state };
        if !slot.is_null() {
            // SAFETY: a Snapshot of this crate, replaced.
            drop(unsafe { Box::from_raw(slot.cast::<Snapshot>()) });
        }
        *slot = Box::into_raw(Box::new(Snapshot(run))).cast::<c_void>();
        Ok(FMI2_OK)
    })
}

/// `fmi2GetDirectionalDerivative`: refused (`providesDirectionalDerivative="false"`).
#[no_mangle]
pub extern "C" fn fmi2GetDirectionalDerivative(
    c: *mut c_void,
    _u: *const u32,
    _nu: usize,
    _z: *const u32,
    _nz: usize,
    _dz: *const f64,
    _du: *mut f64,
) -> Fmi2Status {
    guarded(c, |_| {
        Err("fmi2GetDirectionalDerivative is not allowed: the units provide no directional derivatives (providesDirectionalDerivative=false)".into())
    })
}

/// `fmi2SetRealInputDerivatives`: refused (`canInterpolateInputs="false"`).
#[no_mangle]
pub extern "C" fn fmi2SetRealInputDerivatives(
    c: *mut c_void,
    _vr: *const u32,
    _n: usize,
    _order: *const c_int,
    _v: *const f64,
) -> Fmi2Status {
    guarded(c, |_| {
        Err("fmi2SetRealInputDerivatives is not allowed: inputs are held over a step (canInterpolateInputs=false)".into())
    })
}

/// `fmi2GetRealOutputDerivatives`: refused (`maxOutputDerivativeOrder="0"`).
#[no_mangle]
pub extern "C" fn fmi2GetRealOutputDerivatives(
    c: *mut c_void,
    _vr: *const u32,
    _n: usize,
    _order: *const c_int,
    _v: *mut f64,
) -> Fmi2Status {
    guarded(c, |_| {
        Err("fmi2GetRealOutputDerivatives is not allowed: the units give no output derivatives (maxOutputDerivativeOrder=0)".into())
    })
}

/// `fmi2DoStep`: one control period; any other step size, or a time other than the
/// unit's, is refused with `fmi2Error` (the state unchanged). Steps complete before the
/// call returns, so `noSetFMUStatePriorToCurrentPoint` changes nothing: every state got
/// before stays valid.
#[no_mangle]
pub extern "C" fn fmi2DoStep(c: *mut c_void, t: f64, h: f64, _no_set_prior: c_int) -> Fmi2Status {
    guarded(c, |f| {
        expect_mode(f, "fmi2DoStep", &[Mode::Step])?;
        f.unit.do_step(t, h)?;
        Ok(FMI2_OK)
    })
}

/// `fmi2CancelStep`: refused (no step runs asynchronously).
#[no_mangle]
pub extern "C" fn fmi2CancelStep(c: *mut c_void) -> Fmi2Status {
    guarded(c, |_| {
        Err("fmi2CancelStep is not allowed: fmi2DoStep never returns fmi2Pending".into())
    })
}

/// `fmi2GetStatus`: `fmi2OK` for `fmi2DoStepStatus` (steps are synchronous); other kinds
/// `fmi2Discard`.
///
/// # Safety
/// `value` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(
    c: *mut c_void,
    kind: c_int,
    value: *mut Fmi2Status,
) -> Fmi2Status {
    guarded(c, |_| {
        // SAFETY: NULL or writable by the caller's contract.
        let out = unsafe { value.as_mut() }.ok_or("value is NULL")?;
        *out = FMI2_OK;
        Ok(if kind == 0 { FMI2_OK } else { FMI2_DISCARD })
    })
}

/// `fmi2GetRealStatus`: the time reached for `fmi2LastSuccessfulTime`, else `fmi2Discard`.
///
/// # Safety
/// `value` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: *mut c_void,
    kind: c_int,
    value: *mut f64,
) -> Fmi2Status {
    guarded(c, |f| {
        // SAFETY: NULL or writable by the caller's contract.
        let out = unsafe { value.as_mut() }.ok_or("value is NULL")?;
        if kind != 2 {
            return Ok(FMI2_DISCARD);
        }
        *out = f.unit.time();
        Ok(FMI2_OK)
    })
}

/// `fmi2GetIntegerStatus`: `fmi2Discard` (no integer status).
#[no_mangle]
pub extern "C" fn fmi2GetIntegerStatus(
    c: *mut c_void,
    _kind: c_int,
    _value: *mut c_int,
) -> Fmi2Status {
    guarded(c, |_| Ok(FMI2_DISCARD))
}

/// `fmi2GetBooleanStatus`: `fmi2False` for `fmi2Terminated` (a unit never ends a run
/// itself), else `fmi2Discard`.
///
/// # Safety
/// `value` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: *mut c_void,
    kind: c_int,
    value: *mut c_int,
) -> Fmi2Status {
    guarded(c, |_| {
        // SAFETY: NULL or writable by the caller's contract.
        let out = unsafe { value.as_mut() }.ok_or("value is NULL")?;
        if kind != 3 {
            return Ok(FMI2_DISCARD);
        }
        *out = 0;
        Ok(FMI2_OK)
    })
}

/// `fmi2GetStringStatus`: `""` for `fmi2PendingStatus`, else `fmi2Discard`.
///
/// # Safety
/// `value` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: *mut c_void,
    kind: c_int,
    value: *mut *const c_char,
) -> Fmi2Status {
    guarded(c, |_| {
        // SAFETY: NULL or writable by the caller's contract.
        let out = unsafe { value.as_mut() }.ok_or("value is NULL")?;
        if kind != 1 {
            return Ok(FMI2_DISCARD);
        }
        *out = c"".as_ptr();
        Ok(FMI2_OK)
    })
}

/// The modelDescription.xml of a settings text (what `export_fmu` writes next to it as
/// `resources/settings.json`), after checking that the unit initializes with those values
/// (so an FMU that would refuse to start is never written). Returns a string to free with
/// `pneu_fmu_free_string`, and sets `*ok` to 1 (it is the XML) or 0 (it is the refusal's
/// message). NULL only if `settings` or `ok` is NULL.
///
/// # Safety
/// `settings` is NULL or a NUL-terminated string; `ok` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn pneu_fmu_model_description(
    settings: *const c_char,
    ok: *mut c_int,
) -> *mut c_char {
    let r = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: forwarded from the caller's contract.
        let (text, ok) = unsafe { (text(settings), ok.as_mut()) };
        let (Some(text), Some(ok)) = (text, ok) else {
            return std::ptr::null_mut();
        };
        let r = Settings::parse(text).and_then(Unit::new).and_then(|unit| {
            let mut trial = unit.clone();
            trial.initialize()?;
            xml::model_description(&unit)
        });
        *ok = r.is_ok() as c_int;
        let s = r.unwrap_or_else(|e| e);
        CString::new(s.replace('\0', " "))
            .unwrap_or_default()
            .into_raw()
    }));
    r.unwrap_or(std::ptr::null_mut())
}

/// Frees a string of `pneu_fmu_model_description` (NULL ignored).
///
/// # Safety
/// `s` is NULL or such a string, freed once.
#[no_mangle]
pub unsafe extern "C" fn pneu_fmu_free_string(s: *mut c_char) {
    let _ = catch_unwind(|| {
        if !s.is_null() {
            // SAFETY: from CString::into_raw in pneu_fmu_model_description.
            drop(unsafe { CString::from_raw(s) });
        }
    });
}

#[cfg(test)]
mod tests;
