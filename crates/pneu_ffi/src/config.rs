//! `PneuConfig`: the plant model, the gains, the controller kind and the observer's
//! initial pressure, addressed by name. Controllers and plants copy it at construction.

use std::ffi::{c_char, c_int, CStr};

use pneu_core::scenario::OBSERVER_INIT;
use pneu_core::{ControllerKind, DscGains, Gains, LinePreviewGains, PlantParams};

use crate::error::{
    fail, null, parameter, status, value, Failure, PNEU_ERR_ARGUMENT, PNEU_ERR_FIELD,
    PNEU_ERR_RANGE,
};

/// Controller code of the paper's observer-based DSC through the line (measures `p_v`).
pub const PNEU_CONTROLLER_DSC: c_int = 0;
/// Controller code of the comparison law that counts the line as dead volume of chamber A
/// (measures the chamber pressure `p_a`).
pub const PNEU_CONTROLLER_NO_LINE_COMPENSATION: c_int = 1;
/// Controller code of the line-preview controller (previewed feedforward through the line,
/// valve matched to the line's impedance, friction estimator; measures `p_v`).
pub const PNEU_CONTROLLER_LINE_PREVIEW: c_int = 2;

/// Config name of the controller kind (its value a `PNEU_CONTROLLER_*` code).
const CONTROLLER: &str = "controller";
/// Config name of the observer's initial pressure, Pa.
const OBSERVER_INIT_NAME: &str = "observer_init";

/// A configuration: the plant model (every `PlantParams` field by its symbol), the gains
/// of each law (every `DscGains` and `LinePreviewGains` field; a name both have, such as
/// `notch_freq`, sets both), the controller kind and the observer's initial pressure.
/// Opaque to C.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PneuConfig {
    pub(crate) params: PlantParams,
    pub(crate) dsc: DscGains,
    pub(crate) line_preview: LinePreviewGains,
    pub(crate) kind: ControllerKind,
    pub(crate) observer_init: f64,
}

impl Default for PneuConfig {
    fn default() -> Self {
        Self {
            params: PlantParams::default(),
            dsc: DscGains::default(),
            line_preview: LinePreviewGains::default(),
            kind: ControllerKind::DEFAULT,
            observer_init: OBSERVER_INIT,
        }
    }
}

impl PneuConfig {
    /// The plant model.
    pub fn params(&self) -> PlantParams {
        self.params
    }
    /// Replaces the plant model (already validated: a `PlantParams` a model was built from).
    pub fn set_params(&mut self, params: PlantParams) {
        self.params = params;
    }
    /// The controller kind.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }
    /// Selects the controller kind.
    pub fn set_kind(&mut self, kind: ControllerKind) {
        self.kind = kind;
    }
    /// The observer's initial pressure, Pa.
    pub fn observer_init(&self) -> f64 {
        self.observer_init
    }
}

/// The code of a controller kind.
pub(crate) fn kind_code(kind: ControllerKind) -> c_int {
    match kind {
        ControllerKind::Dsc => PNEU_CONTROLLER_DSC,
        ControllerKind::NoLineCompensation => PNEU_CONTROLLER_NO_LINE_COMPENSATION,
        ControllerKind::LinePreview => PNEU_CONTROLLER_LINE_PREVIEW,
    }
}

/// The kind of a controller code given as a config value.
fn kind_from_code(code: f64) -> Result<ControllerKind, Failure> {
    if code == PNEU_CONTROLLER_DSC as f64 {
        Ok(ControllerKind::Dsc)
    } else if code == PNEU_CONTROLLER_NO_LINE_COMPENSATION as f64 {
        Ok(ControllerKind::NoLineCompensation)
    } else if code == PNEU_CONTROLLER_LINE_PREVIEW as f64 {
        Ok(ControllerKind::LinePreview)
    } else {
        // Not a code at all (2.5, 7, NaN): a malformed argument, as documented for a
        // controller code (docs/embedding.md), not a value out of a physical range.
        Err(fail(
            PNEU_ERR_ARGUMENT,
            format_args!(
                "controller = {code} is not allowed: a code {PNEU_CONTROLLER_DSC} (dsc), {PNEU_CONTROLLER_NO_LINE_COMPENSATION} (no-line-compensation) or {PNEU_CONTROLLER_LINE_PREVIEW} (line-preview)"
            ),
        ))
    }
}

impl PneuConfig {
    /// Sets one field by name, keeping the whole configuration valid (the old value stays
    /// on failure).
    pub fn set(&mut self, name: &str, v: f64) -> Result<(), Failure> {
        if name == CONTROLLER {
            self.kind = kind_from_code(v)?;
        } else if name == OBSERVER_INIT_NAME {
            if !(v.is_finite() && v > 0.0) {
                return Err(fail(
                    PNEU_ERR_RANGE,
                    format_args!("{name} = {v:e} is not allowed: a finite pressure > 0 Pa"),
                ));
            }
            self.observer_init = v;
        } else if PlantParams::FIELDS.contains(&name) {
            // `replaced` keeps the line geometry consistent (D_l -> A_l, L_l -> V_l) and
            // validates the whole set, as the Python API's PlantParams(**overrides) does.
            self.params = self
                .params
                .replaced([(name, v)])
                .map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
        } else if DscGains::FIELDS.contains(&name) || LinePreviewGains::FIELDS.contains(&name) {
            // Both sets are checked before either changes: a name both laws have sets both.
            let dsc = match DscGains::FIELDS.contains(&name) {
                true => DscGains::with_overrides(self.dsc, [(name, v)]),
                false => Ok(self.dsc),
            };
            let lp = match LinePreviewGains::FIELDS.contains(&name) {
                true => LinePreviewGains::with_overrides(self.line_preview, [(name, v)]),
                false => Ok(self.line_preview),
            };
            let (dsc, lp) = (dsc, lp);
            self.dsc = dsc.map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
            self.line_preview = lp.map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
        } else {
            return Err(unknown(name));
        }
        Ok(())
    }

    /// The gains of the configured kind's law. A gain of the other law (one the active law
    /// does not have) set away from its default is refused, naming it, so that no setting
    /// is accepted and silently ignored.
    pub fn gains(&self) -> Result<Gains, Failure> {
        let (active, other): (Gains, Gains) = match self.kind {
            ControllerKind::LinePreview => (self.line_preview.into(), self.dsc.into()),
            _ => (self.dsc.into(), self.line_preview.into()),
        };
        let defaults = match other {
            Gains::Dsc(_) => Gains::Dsc(DscGains::default()),
            Gains::LinePreview(_) => Gains::LinePreview(LinePreviewGains::default()),
        };
        for name in other.fields() {
            let set = other.get(name).map(f64::to_bits) != defaults.get(name).map(f64::to_bits);
            if set && active.get(name).is_none() {
                return Err(fail(
                    PNEU_ERR_RANGE,
                    format_args!(
                        "{name} = {:e} is not allowed: its default {:e} with controller = {}, which does not use it",
                        other.get(name).unwrap_or(f64::NAN),
                        defaults.get(name).unwrap_or(f64::NAN),
                        self.kind.name()
                    ),
                ));
            }
        }
        Ok(active)
    }

    /// The value of a field by name.
    pub fn get(&self, name: &str) -> Result<f64, Failure> {
        if name == CONTROLLER {
            Ok(kind_code(self.kind) as f64)
        } else if name == OBSERVER_INIT_NAME {
            Ok(self.observer_init)
        } else if let Some(v) = self.params.get(name).or_else(|| match self.kind {
            ControllerKind::LinePreview => self.line_preview.get(name).or(self.dsc.get(name)),
            _ => self.dsc.get(name).or(self.line_preview.get(name)),
        }) {
            Ok(v)
        } else {
            Err(unknown(name))
        }
    }
}

fn unknown(name: &str) -> Failure {
    fail(
        PNEU_ERR_FIELD,
        format_args!(
            "unknown config field \"{name}\": a plant field ({}), a DSC gain ({}), a line-preview gain ({}), {CONTROLLER} or {OBSERVER_INIT_NAME}",
            PlantParams::FIELDS.join(" "),
            DscGains::FIELDS.join(" "),
            LinePreviewGains::FIELDS.join(" ")
        ),
    )
}

/// The UTF-8 text of a C string argument called `what`.
///
/// # Safety
/// `p` is NULL or points to a NUL-terminated string valid for the call.
pub(crate) unsafe fn text<'a>(p: *const c_char, what: &str) -> Result<&'a str, Failure> {
    if p.is_null() {
        return Err(null(what));
    }
    // SAFETY: non-null, and the caller guarantees a NUL-terminated string.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str()
        .map_err(|_| fail(PNEU_ERR_ARGUMENT, format_args!("{what} is not valid UTF-8")))
}

/// The configuration behind `c`.
///
/// # Safety
/// `c` is NULL or a pointer returned by `pneu_config_new` and not yet freed.
pub(crate) unsafe fn config_ref<'a>(c: *const PneuConfig) -> Result<&'a PneuConfig, Failure> {
    // SAFETY: the caller guarantees a live config or NULL; NULL maps to None.
    unsafe { c.as_ref() }.ok_or_else(|| null("config"))
}

/// # Safety
/// As `config_ref`, and no other reference to the config is in use during the call.
unsafe fn config_mut<'a>(c: *mut PneuConfig) -> Result<&'a mut PneuConfig, Failure> {
    // SAFETY: the caller guarantees a live, unaliased config or NULL.
    unsafe { c.as_mut() }.ok_or_else(|| null("config"))
}

/// A new configuration with the defaults: `PlantParams`, `DscGains` and
/// `LinePreviewGains` defaults, the default controller (`line-preview`,
/// `PNEU_CONTROLLER_LINE_PREVIEW`), the observer's start at 2e5 Pa (the DSC's only). Free it with `pneu_config_free`. Returns
/// NULL only on an internal error.
#[no_mangle]
pub extern "C" fn pneu_config_new() -> *mut PneuConfig {
    value(std::ptr::null_mut(), || {
        Ok(Box::into_raw(Box::new(PneuConfig::default())))
    })
}

/// A copy of `c` (for a controller whose model differs from the plant's truth: copy,
/// change the copy). NULL (with the error set) if `c` is NULL.
///
/// # Safety
/// `c` is NULL or a live config from `pneu_config_new` / `pneu_config_copy`.
#[no_mangle]
pub unsafe extern "C" fn pneu_config_copy(c: *const PneuConfig) -> *mut PneuConfig {
    value(std::ptr::null_mut(), || {
        // SAFETY: forwarded from the caller's contract.
        let c = unsafe { config_ref(c) }?;
        Ok(Box::into_raw(Box::new(*c)))
    })
}

/// Sets the field `name` to `value`: a plant field by its symbol (`m`, `A_a`, ..., `L_l`,
/// `b`, `F_f`, `d_f`), a DSC gain (`k1`, ..., `stale_time`) or a line-preview gain
/// (`preview`, ..., `kp`, ...; a name both laws have, such as `notch_freq`, sets both; a
/// gain of the law the controller does not run, set away from its default, is refused by
/// `pneu_controller_new`), `controller` (a
/// `PNEU_CONTROLLER_*` code) or `observer_init` (Pa). The configuration stays valid: a value
/// that would make it invalid is refused (`PNEU_ERR_RANGE`) and the old one kept. A new
/// `D_l` also sets `A_l = pi D_l^2/4`, a new `L_l`, `A_l` or `D_l` sets `V_l = A_l L_l`;
/// set `A_l` or `V_l` after them to override. Unknown name: `PNEU_ERR_FIELD`.
///
/// # Safety
/// `c` is NULL or a live config not used by another thread during the call; `name` is NULL
/// or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn pneu_config_set(
    c: *mut PneuConfig,
    name: *const c_char,
    value: f64,
) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let (c, name) = unsafe { (config_mut(c)?, text(name, "name")?) };
        c.set(name, value)
    })
}

/// Reads the field `name` (any name `pneu_config_set` takes) into `*value`.
///
/// # Safety
/// `c` is NULL or a live config; `name` is NULL or a NUL-terminated string; `value` is NULL
/// or points to a writable double.
#[no_mangle]
pub unsafe extern "C" fn pneu_config_get(
    c: *const PneuConfig,
    name: *const c_char,
    value: *mut f64,
) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let (c, name) = unsafe { (config_ref(c)?, text(name, "name")?) };
        if value.is_null() {
            return Err(null("value"));
        }
        let v = c.get(name)?;
        // SAFETY: non-null and writable by the caller's contract.
        unsafe { value.write(v) };
        Ok(())
    })
}

/// Replaces all the DSC's gains by the preset `preset`: `default`, `two-plant`,
/// `paper-table1` or `tuned-paper-law` (unknown name: `PNEU_ERR_FIELD`). DSC gains set
/// before are lost; set single gains after the preset.
///
/// # Safety
/// As `pneu_config_set`.
#[no_mangle]
pub unsafe extern "C" fn pneu_config_preset(c: *mut PneuConfig, preset: *const c_char) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let (c, preset) = unsafe { (config_mut(c)?, text(preset, "preset")?) };
        c.dsc = DscGains::preset(preset).map_err(|e| parameter(PNEU_ERR_FIELD, &e))?;
        Ok(())
    })
}

/// Selects the controller kind by name: `dsc`, `no-line-compensation` or `line-preview` (unknown name:
/// `PNEU_ERR_FIELD`). The same as `pneu_config_set(c, "controller", code)`.
///
/// # Safety
/// As `pneu_config_set`.
#[no_mangle]
pub unsafe extern "C" fn pneu_config_controller(c: *mut PneuConfig, name: *const c_char) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let (c, name) = unsafe { (config_mut(c)?, text(name, "controller name")?) };
        c.kind = ControllerKind::from_name(name).map_err(|e| parameter(PNEU_ERR_FIELD, &e))?;
        Ok(())
    })
}

/// Frees a configuration; NULL is ignored. Controllers and plants built from it keep their
/// own copy, so it may be freed right after construction.
///
/// # Safety
/// `c` is NULL or a live config, not used again after this call.
#[no_mangle]
pub unsafe extern "C" fn pneu_config_free(c: *mut PneuConfig) {
    value((), || {
        if !c.is_null() {
            // SAFETY: a pointer from Box::into_raw in pneu_config_new/copy, freed once.
            drop(unsafe { Box::from_raw(c) });
        }
        Ok(())
    })
}

// ------------------------------------------------------------------------ files

use crate::json::{parse, Json};

/// The numbers of a JSON object of fields, named `what.NAME` in refusals; every member
/// must be a number (a name is checked by the caller).
fn number_pairs<'a>(obj: &'a Json, what: &str) -> Result<Vec<(&'a str, f64)>, Failure> {
    let Json::Object(members) = obj else {
        return Err(fail(
            PNEU_ERR_ARGUMENT,
            format_args!(
                "{what} = {} is not allowed: a JSON object of fields",
                obj.kind()
            ),
        ));
    };
    let mut out = Vec::with_capacity(members.len());
    for (name, v) in members {
        match v {
            Json::Number(x) => out.push((name.as_str(), *x)),
            other => {
                return Err(fail(
                    PNEU_ERR_ARGUMENT,
                    format_args!("{what}.{name} = {} is not allowed: a number", other.kind()),
                ))
            }
        }
    }
    Ok(out)
}

fn parsed(text: &str, source: &str) -> Result<Json, Failure> {
    parse(text).map_err(|e| {
        fail(
            PNEU_ERR_ARGUMENT,
            format_args!("{source} is not allowed: a JSON text ({e})"),
        )
    })
}

impl PneuConfig {
    /// The plant of a parameter file's text (`pneumri identify --out`'s, whose `"params"`
    /// object is read, or a plain object of `PlantParams` fields): the defaults with the
    /// file's fields applied at once, as Python's `pneumri.load_params` does (an unknown
    /// field or an inconsistent line geometry is refused, naming it; explicit `A_l`, `V_l`
    /// must agree with `D_l`, `L_l`: `PlantParams::replaced`). Nothing changes on failure.
    pub fn load_params_text(&mut self, text: &str, source: &str) -> Result<(), Failure> {
        let doc = parsed(text, source)?;
        let obj = match doc.member("params") {
            Some(p @ Json::Object(_)) => p,
            _ => &doc,
        };
        let pairs = number_pairs(obj, "params")?;
        for (name, v) in &pairs {
            if !PlantParams::FIELDS.contains(name) {
                return Err(fail(
                    PNEU_ERR_FIELD,
                    format_args!(
                        "params.{name} = {v:e} is not allowed: a PlantParams field ({})",
                        PlantParams::FIELDS.join(" ")
                    ),
                ));
            }
        }
        self.params = PlantParams::default()
            .replaced(pairs)
            .map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
        Ok(())
    }

    /// The law and gains of a gains file's text (`pneumri tune --out`: `{"controller":
    /// NAME, "gains": {...}}`; other members are ignored), as Python's
    /// `pneumri.load_gains` reads it: the controller becomes the file's law and its gains
    /// that law's defaults with the file's fields (a field the law does not have is
    /// refused, naming it); the other law's gains go back to their defaults. A plain object
    /// of fields is read as gains of the configured controller. Nothing changes on failure.
    pub fn load_gains_text(&mut self, text: &str, source: &str) -> Result<(), Failure> {
        let doc = parsed(text, source)?;
        let named = doc.member("controller").is_some() || doc.member("gains").is_some();
        let (kind, fields) = if named {
            let kind = match doc.member("controller") {
                Some(Json::Text(name)) => {
                    ControllerKind::from_name(name).map_err(|e| parameter(PNEU_ERR_FIELD, &e))?
                }
                other => {
                    return Err(fail(
                        PNEU_ERR_ARGUMENT,
                        format_args!(
                            "gains.controller = {} is not allowed: a controller name ({})",
                            other.map_or("missing", Json::kind),
                            pneu_core::ControllerKind::NAMES.join(", ")
                        ),
                    ))
                }
            };
            let fields = doc.member("gains").ok_or_else(|| {
                fail(
                    PNEU_ERR_ARGUMENT,
                    format_args!(
                        "gains.gains = missing is not allowed: a JSON object of {} gain fields",
                        kind.name()
                    ),
                )
            })?;
            (kind, fields)
        } else {
            (self.kind, &doc)
        };
        let pairs = number_pairs(fields, "gains")?;
        let gains = Gains::default_for(kind)
            .with_overrides(kind, pairs)
            .map_err(|e| parameter(PNEU_ERR_FIELD, &e))?;
        gains
            .check_for(kind)
            .map_err(|e| parameter(PNEU_ERR_RANGE, &e))?;
        let (dsc, line_preview) = match gains {
            Gains::Dsc(g) => (g, LinePreviewGains::default()),
            Gains::LinePreview(g) => (DscGains::default(), g),
        };
        self.kind = kind;
        self.dsc = dsc;
        self.line_preview = line_preview;
        Ok(())
    }
}

/// The text of the file `path` (UTF-8), refused naming the path.
fn read_file(path: &str, what: &str) -> Result<String, Failure> {
    std::fs::read_to_string(path).map_err(|e| {
        fail(
            PNEU_ERR_ARGUMENT,
            format_args!("{what} = \"{path}\" is not allowed: a readable UTF-8 JSON file ({e})"),
        )
    })
}

/// Loads the plant model from the JSON parameter file `path`: `pneumri identify --out`'s
/// file (its `"params"` object) or a plain object of `PlantParams` fields by name. The
/// plant becomes the defaults with the file's fields applied together, exactly as
/// Python's `pneumri.load_params` reads the file (so C and Python run the same model): an
/// unknown field is `PNEU_ERR_FIELD`; a value out of range, or an explicit `A_l` / `V_l`
/// inconsistent with `D_l` / `L_l`, is `PNEU_ERR_RANGE` naming it (never silently
/// recomputed); an unreadable file or bad JSON is `PNEU_ERR_ARGUMENT`. The configuration
/// is unchanged on failure. Gains, controller and `observer_init` are not touched.
///
/// # Safety
/// `c` is NULL or a live config not used by another thread during the call; `path` is
/// NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn pneu_config_load_params(c: *mut PneuConfig, path: *const c_char) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let (c, path) = unsafe { (config_mut(c)?, text(path, "path")?) };
        let body = read_file(path, "path")?;
        c.load_params_text(&body, path)
    })
}

/// As `pneu_config_load_params`, from the JSON text `json` instead of a file.
///
/// # Safety
/// As `pneu_config_load_params`, `json` in place of `path`.
#[no_mangle]
pub unsafe extern "C" fn pneu_config_load_params_json(
    c: *mut PneuConfig,
    json: *const c_char,
) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let (c, json) = unsafe { (config_mut(c)?, text(json, "json")?) };
        c.load_params_text(json, "json")
    })
}

/// Loads the controller and its gains from the JSON gains file `path`, the file
/// `pneumri tune --out` writes (`{"controller": "line-preview", "gains": {...}}`, other
/// members ignored), exactly as Python's `pneumri.load_gains` reads it: the controller
/// becomes the file's law, its gains that law's defaults with the file's fields, the other
/// law's gains their defaults. A plain object of fields is read as gains of the configured
/// controller. A field the law does not have is `PNEU_ERR_FIELD` (named, as the other
/// law's gain when it is one), a value out of range `PNEU_ERR_RANGE`, an unreadable file
/// or bad JSON `PNEU_ERR_ARGUMENT`. The configuration is unchanged on failure.
///
/// # Safety
/// As `pneu_config_load_params`.
#[no_mangle]
pub unsafe extern "C" fn pneu_config_load_gains(c: *mut PneuConfig, path: *const c_char) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let (c, path) = unsafe { (config_mut(c)?, text(path, "path")?) };
        let body = read_file(path, "path")?;
        c.load_gains_text(&body, path)
    })
}

/// As `pneu_config_load_gains`, from the JSON text `json` instead of a file.
///
/// # Safety
/// As `pneu_config_load_params`, `json` in place of `path`.
#[no_mangle]
pub unsafe extern "C" fn pneu_config_load_gains_json(
    c: *mut PneuConfig,
    json: *const c_char,
) -> c_int {
    status(|| {
        // SAFETY: forwarded from the caller's contract.
        let (c, json) = unsafe { (config_mut(c)?, text(json, "json")?) };
        c.load_gains_text(json, "json")
    })
}
