//! A unit's values and its run, independent of the FMI calling convention: parameters set
//! by name through the C ABI's configuration rules, the run built when initialization
//! ends, one communication step per control period, and the state snapshots.

use pneu_core::checkpoint::crc32c;
use pneu_core::hifi::HiFiParams;
use pneu_core::{
    AnyPlant, AnyState, Controller, ControllerInput, ControllerKind, ControllerState,
    MeasuredPressure, Plant, PlantKind,
};
use pneu_ffi::rust::{last_message, PneuConfig};

use crate::setup::{Kind, Settings, Signal, Target, Var};

/// The mutable part of a run: what a communication step changes (an FMU state).
#[derive(Debug, Clone, PartialEq)]
pub struct RunState {
    /// Communication steps taken since the start.
    pub k: u64,
    /// The plant's state (plant and closed-loop units).
    pub plant: Option<AnyState>,
    /// The controller's state (controller and closed-loop units).
    pub ctrl: Option<ControllerState>,
    /// The signals (inputs as set, outputs as computed), `Signal::ALL` order.
    pub signals: [f64; 11],
}

/// The models of a run, built from the parameters when initialization ends.
#[derive(Debug, Clone)]
struct Models {
    plant: Option<AnyPlant>,
    ctrl: Option<Controller>,
}

/// A unit: settings, variables, parameter values and, once initialized, its run.
#[derive(Debug, Clone)]
pub struct Unit {
    /// The settings it was written with.
    pub settings: Settings,
    /// Its variables.
    pub vars: Vec<Var>,
    truth: PneuConfig,
    ctrl: PneuConfig,
    hifi: HiFiParams,
    x0: f64,
    /// Start time of the experiment, s.
    pub start_time: f64,
    /// Stop time of the experiment, if defined, s.
    pub stop_time: Option<f64>,
    models: Option<Models>,
    /// The run's state (after `initialize`).
    pub state: RunState,
}

/// Eps of the time windows, as the core's runs use it.
fn eps(dt: f64) -> f64 {
    1e-9 * dt
}

impl Unit {
    /// A unit with the defaults and the settings' start values applied (a value refused
    /// names the variable).
    pub fn new(settings: Settings) -> Result<Self, String> {
        let vars = settings.variables();
        let mut ctrl = PneuConfig::default();
        ctrl.set_kind(settings.controller);
        let mut signals = [0.0; 11];
        if let Some(u) = signals.get_mut(Signal::U.index()) {
            *u = pneu_core::valve::U_NEUTRAL;
        }
        let mut unit = Self {
            vars,
            truth: PneuConfig::default(),
            ctrl,
            hifi: HiFiParams::default(),
            x0: 0.0,
            start_time: 0.0,
            stop_time: None,
            models: None,
            state: RunState {
                k: 0,
                plant: None,
                ctrl: None,
                signals,
            },
            settings,
        };
        unit.apply_start_values()?;
        Ok(unit)
    }

    /// The settings' start values: each group of plant fields at once (as
    /// `pneumri.load_params` reads a file: the line's geometry checked as a whole), every
    /// other value one by one.
    fn apply_start_values(&mut self) -> Result<(), String> {
        let values = self.settings.values.clone();
        let mut truth = Vec::new();
        let mut model = Vec::new();
        for (name, v) in &values {
            let var = self
                .vars
                .iter()
                .find(|var| &var.name == name)
                .ok_or_else(|| self.unknown(name))?;
            match var.target {
                Target::Truth(f) => truth.push((f, *v)),
                Target::Model(f) => model.push((f, *v)),
                Target::Input(_) | Target::Output(_) => {
                    return Err(format!(
                        "values.{name} is not allowed: only parameters have start values in the settings"
                    ))
                }
                _ => self.set_real(var.vr, *v)?,
            }
        }
        let group = |pairs: Vec<(&str, f64)>, prefix: &str| {
            pneu_core::PlantParams::default()
                .replaced(pairs)
                .map_err(|e| format!("{prefix}{e}"))
        };
        if !truth.is_empty() {
            self.truth.set_params(group(truth, "")?);
        }
        if !model.is_empty() {
            let prefix = match self.settings.kind {
                Kind::ClosedLoop => "model.",
                _ => "",
            };
            self.ctrl.set_params(group(model, prefix)?);
        }
        Ok(())
    }

    fn unknown(&self, name: &str) -> String {
        let names: Vec<&str> = self.vars.iter().map(|v| v.name.as_str()).collect();
        format!(
            "variable \"{name}\" is not allowed: a variable of this {} unit ({})",
            self.settings.kind.name(),
            names.join(" ")
        )
    }

    /// The variable of a value reference.
    pub fn var(&self, vr: u32) -> Result<&Var, String> {
        self.vars.iter().find(|v| v.vr == vr).ok_or_else(|| {
            format!(
                "valueReference {vr} is not allowed: a valueReference of this {} unit's modelDescription",
                self.settings.kind.name()
            )
        })
    }

    /// Whether the run has been built (initialization ended).
    pub fn initialized(&self) -> bool {
        self.models.is_some()
    }

    /// Reads a Real.
    pub fn get_real(&self, vr: u32) -> Result<f64, String> {
        let var = self.var(vr)?;
        let name = var.name.clone();
        let cfg_get =
            |c: &PneuConfig, f: &str| c.get(f).map_err(|_| format!("{name}: {}", last_message()));
        Ok(match var.target {
            Target::Truth(f) => cfg_get(&self.truth, f)?,
            Target::Model(f) | Target::Gain(f) => cfg_get(&self.ctrl, f)?,
            Target::ObserverInit => self.ctrl.observer_init(),
            Target::Hifi(f) => self.hifi.get(f).unwrap_or(f64::NAN),
            Target::X0 => self.x0,
            Target::Input(s) | Target::Output(s) => {
                if s == Signal::Fault {
                    return Err(format!("{name} is not allowed as a Real: it is an Integer"));
                }
                self.state
                    .signals
                    .get(s.index())
                    .copied()
                    .unwrap_or(f64::NAN)
            }
        })
    }

    /// Sets a Real: a parameter before initialization ends (refused after: they are
    /// fixed), an input at any time. A refused value leaves everything unchanged and
    /// names the variable, the value and what is allowed.
    pub fn set_real(&mut self, vr: u32, v: f64) -> Result<(), String> {
        let var = self.var(vr)?.clone();
        let name = &var.name;
        if var.is_parameter() && self.initialized() {
            return Err(format!(
                "{name} = {v:e} is not allowed now: a fixed parameter, set before fmi2ExitInitializationMode (or after fmi2Reset)"
            ));
        }
        let refused = |_| format!("{name}: {}", last_message());
        match var.target {
            Target::Truth(f) => self.truth.set(f, v).map_err(refused)?,
            Target::Model(f) | Target::Gain(f) => self.ctrl.set(f, v).map_err(refused)?,
            Target::ObserverInit => self.ctrl.set("observer_init", v).map_err(refused)?,
            Target::Hifi(f) => {
                let mut h = self.hifi;
                h.set(f, v).map_err(|e| format!("{name}: {e}"))?;
                h.validate().map_err(|e| format!("{name}: {e}"))?;
                self.hifi = h;
            }
            Target::X0 => {
                if !v.is_finite() {
                    return Err(format!(
                        "x0 = {v:e} is not allowed: a finite position inside the stroke, m"
                    ));
                }
                self.x0 = v;
            }
            Target::Input(s) => {
                if let Some(slot) = self.state.signals.get_mut(s.index()) {
                    *slot = v;
                }
            }
            Target::Output(_) => {
                return Err(format!(
                    "{name} is not allowed to be set: an output of the unit"
                ))
            }
        }
        Ok(())
    }

    /// Reads an Integer (the fault flags).
    pub fn get_integer(&self, vr: u32) -> Result<i32, String> {
        let var = self.var(vr)?;
        match var.target {
            Target::Output(Signal::Fault) => Ok(self
                .state
                .signals
                .get(Signal::Fault.index())
                .map_or(0, |&f| f as i32)),
            _ => Err(format!(
                "{} is not allowed as an Integer: it is a Real",
                var.name
            )),
        }
    }

    /// Builds the run from the parameters (end of initialization): the models, the start
    /// state and the outputs at the start time.
    pub fn initialize(&mut self) -> Result<(), String> {
        let s = &self.settings;
        let dt = s.dt;
        let plant = match s.kind {
            Kind::Controller => None,
            _ => {
                let hifi = (s.plant == PlantKind::HighFidelity).then_some(self.hifi);
                Some(
                    AnyPlant::new(s.plant, self.truth.params(), hifi, None)
                        .map_err(|e| e.to_string())?,
                )
            }
        };
        let ctrl = match s.kind {
            Kind::Plant => None,
            _ => {
                let mut cfg = self.ctrl;
                if s.kind == Kind::ClosedLoop && !s.has_model {
                    cfg.set_params(self.truth.params());
                }
                let gains = cfg.gains().map_err(|_| last_message())?;
                s.controller
                    .check_observer_init(cfg.observer_init())
                    .map_err(|e| e.to_string())?;
                let c = Controller::new(cfg.params(), gains, cfg.kind(), dt)
                    .map_err(|e| e.to_string())?;
                let cs = c
                    .initial_state(cfg.observer_init())
                    .map_err(|e| e.to_string())?;
                self.state.ctrl = Some(cs);
                Some(c)
            }
        };
        if let (Some(sc), Some(p), Some(stop)) = (s.reference, plant.as_ref(), self.stop_time) {
            let n = ((stop - self.start_time) / dt).round().max(0.0) as usize;
            sc.reference()
                .check_inside(n, dt, 0.5 * p.params().L_c)
                .map_err(|e| e.to_string())?;
        }
        self.state.k = 0;
        match (s.kind, plant.as_ref()) {
            (Kind::Plant, Some(p)) => {
                let ps = p.rest_state(self.x0).map_err(|e| format!("x0: {e}"))?;
                self.state.plant = Some(ps);
            }
            (Kind::ClosedLoop, Some(p)) => {
                let r0 = s.reference.map_or(0.0, |sc| sc.reference().at(0, dt).x);
                self.state.plant = Some(p.rest_state(r0).map_err(|e| e.to_string())?);
            }
            _ => {}
        }
        self.models = Some(Models { plant, ctrl });
        match self.settings.kind {
            Kind::Plant => self.read_plant(),
            Kind::Controller => {}
            Kind::ClosedLoop => self.closed_loop_sample()?,
        }
        Ok(())
    }

    fn put(&mut self, s: Signal, v: f64) {
        if let Some(slot) = self.state.signals.get_mut(s.index()) {
            *slot = v;
        }
    }

    fn signal(&self, s: Signal) -> f64 {
        self.state
            .signals
            .get(s.index())
            .copied()
            .unwrap_or(f64::NAN)
    }

    /// The plant unit's outputs: the sensors read once (as a closed loop reads them at a
    /// sampling instant) and the true state.
    fn read_plant(&mut self) {
        let Some(Models { plant: Some(p), .. }) = &self.models else {
            return;
        };
        let Some(ps) = self.state.plant.as_mut() else {
            return;
        };
        let m = p.measure(ps);
        let t = p.truth(ps);
        for (s, v) in [
            (Signal::X, m.x),
            (Signal::Pv, m.p_v),
            (Signal::Pa, t.p_a),
            (Signal::Pl, t.p_l),
            (Signal::V, t.v),
        ] {
            self.put(s, v);
        }
    }

    /// The closed loop's sampling instant `k`: the plant is measured, the controller
    /// computes the voltage for the next period (the order of `pneumri.simulate`).
    fn closed_loop_sample(&mut self) -> Result<(), String> {
        let dt = self.settings.dt;
        let k = self.state.k;
        let Some(sc) = self.settings.reference else {
            return Ok(());
        };
        let Some(Models {
            plant: Some(p),
            ctrl: Some(c),
        }) = &self.models
        else {
            return Ok(());
        };
        let (Some(ps), Some(cs)) = (self.state.plant.as_mut(), self.state.ctrl.as_mut()) else {
            return Ok(());
        };
        let t = k as f64 * dt;
        let reference = sc.reference();
        let r = reference.at(k as usize, dt);
        let sensed = p.measure(ps);
        let truth = p.truth(ps);
        let e = eps(dt);
        let offset = match sc.sensor_step {
            Some(st) if t >= st.start - e && t < st.end - e => st.offset,
            _ => 0.0,
        };
        let x_meas = sensed.x + offset;
        let input = ControllerInput {
            x: x_meas,
            p_v: sensed.p_v,
            p_a: truth.p_a,
            x_d: r.x,
            dx_d: r.dx,
            ddx_d: r.ddx,
        };
        // The unit knows its reference: a law that previews it reads it ahead (as
        // `pneumri.simulate` does).
        let u = match c.preview_steps() {
            Some((n_p, n_f)) => {
                let ahead = pneu_core::ReferenceAhead {
                    preview: reference.at(k as usize + n_p, dt),
                    friction: reference.at(k as usize + n_f, dt),
                };
                c.step_ahead(cs, &input, &ahead)
            }
            None => c.step(cs, &input),
        };
        let fault = cs.fault();
        if !cs.frame.command.q_d.is_finite() || fault & pneu_core::fault::NUMERIC != 0 {
            return Err(format!(
                "the controller went non-finite at t = {:e} s (q_d = {:e})",
                self.start_time + t,
                cs.frame.command.q_d
            ));
        }
        for (s, v) in [
            (Signal::X, truth.x),
            (Signal::V, truth.v),
            (Signal::Pa, truth.p_a),
            (Signal::Pl, truth.p_l),
            (Signal::Pv, sensed.p_v),
            (Signal::Xmeas, x_meas),
            (Signal::Xd, r.x),
            (Signal::U, u),
            (Signal::Fault, f64::from(fault)),
        ] {
            self.put(s, v);
        }
        Ok(())
    }

    /// One communication step from `t` of length `h`, which must be the control period
    /// (and `t` the unit's time). On a refusal or a failure the state is unchanged.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        let dt = self.settings.dt;
        if (h - dt).abs() > 1e-9 * dt {
            return Err(format!(
                "communicationStepSize = {h:e} s is not allowed: the control period {dt:e} s (the unit's fixed step, canHandleVariableCommunicationStepSize=false)"
            ));
        }
        let now = self.start_time + self.state.k as f64 * dt;
        if (t - now).abs() > 0.5 * dt {
            return Err(format!(
                "currentCommunicationPoint = {t:e} s is not allowed: the unit's time {now:e} s"
            ));
        }
        let saved = self.state.clone();
        let r = self.step_once();
        if r.is_err() {
            self.state = saved;
        }
        r
    }

    fn step_once(&mut self) -> Result<(), String> {
        let dt = self.settings.dt;
        let Some(models) = &self.models else {
            return Err("fmi2DoStep is not allowed before fmi2ExitInitializationMode".into());
        };
        match self.settings.kind {
            Kind::Plant | Kind::ClosedLoop => {
                let u = self.signal(Signal::U);
                if self.settings.kind == Kind::Plant
                    && !(u.is_finite() && (0.0..=10.0).contains(&u))
                {
                    return Err(format!(
                        "u = {u:e} is not allowed: a valve voltage in [0, 10] V"
                    ));
                }
                if let (Some(p), Some(ps)) = (&models.plant, self.state.plant.as_mut()) {
                    p.step(ps, u, dt).map_err(|e| e.to_string())?;
                }
                self.state.k += 1;
                match self.settings.kind {
                    Kind::Plant => self.read_plant(),
                    _ => self.closed_loop_sample()?,
                }
            }
            Kind::Controller => {
                let p = self.signal(Signal::Pv);
                let (p_v, p_a) = match self.settings.controller.measured_pressure() {
                    MeasuredPressure::ValvePort => (p, f64::NAN),
                    MeasuredPressure::Chamber => (f64::NAN, p),
                };
                let input = ControllerInput {
                    x: self.signal(Signal::X),
                    p_v,
                    p_a,
                    x_d: self.signal(Signal::Xd),
                    dx_d: self.signal(Signal::Dxd),
                    ddx_d: self.signal(Signal::Ddxd),
                };
                if let (Some(c), Some(cs)) = (&models.ctrl, self.state.ctrl.as_mut()) {
                    let u = c.step(cs, &input);
                    let fault = cs.fault();
                    self.put(Signal::U, u);
                    self.put(Signal::Fault, f64::from(fault));
                }
                self.state.k += 1;
            }
        }
        Ok(())
    }

    /// The unit's time, s.
    pub fn time(&self) -> f64 {
        self.start_time + self.state.k as f64 * self.settings.dt
    }
}

/// Tag of a serialized unit state.
pub const STATE_MAGIC: [u8; 8] = *b"PNEUFMU1";

fn kind_byte(k: Kind) -> u8 {
    match k {
        Kind::Plant => 0,
        Kind::Controller => 1,
        Kind::ClosedLoop => 2,
    }
}

fn controller_byte(k: ControllerKind) -> u8 {
    match k {
        ControllerKind::Dsc => 0,
        ControllerKind::NoLineCompensation => 1,
        ControllerKind::LinePreview => 2,
    }
}

struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let out = self
            .bytes
            .get(self.pos..self.pos.saturating_add(n))
            .ok_or_else(|| {
                format!(
                    "serialized state of {} bytes is not allowed: it ends early",
                    self.bytes.len()
                )
            })?;
        self.pos += n;
        Ok(out)
    }
    /// A length-prefixed part.
    fn part(&mut self) -> Result<&'a [u8], String> {
        let n = self.u64()? as usize;
        self.take(n)
    }
    fn u64(&mut self) -> Result<u64, String> {
        let mut b = [0u8; 8];
        b.copy_from_slice(self.take(8)?);
        Ok(u64::from_le_bytes(b))
    }
}

impl Unit {
    /// The run's state as bytes: a tag, the unit's kind, the step count, the signals,
    /// the plant's checkpoint (`AnyPlant::state_bytes`) and the controller's
    /// (`Controller::checkpoint`), then a CRC-32C of everything before it.
    pub fn serialize(&self, state: &RunState) -> Result<Vec<u8>, String> {
        let models = self
            .models
            .as_ref()
            .ok_or("the unit state is not allowed to be serialized before initialization")?;
        let mut out = Vec::new();
        out.extend_from_slice(&STATE_MAGIC);
        out.extend_from_slice(&[
            kind_byte(self.settings.kind),
            controller_byte(self.settings.controller),
            (self.settings.plant == PlantKind::HighFidelity) as u8,
            0,
        ]);
        out.extend_from_slice(&state.k.to_le_bytes());
        for v in state.signals {
            out.extend_from_slice(&v.to_bits().to_le_bytes());
        }
        let plant = match (&models.plant, &state.plant) {
            (Some(p), Some(s)) => p.state_bytes(s),
            _ => Vec::new(),
        };
        let ctrl = match (&models.ctrl, &state.ctrl) {
            (Some(c), Some(s)) => c.checkpoint(s).as_bytes().to_vec(),
            _ => Vec::new(),
        };
        for part in [plant, ctrl] {
            out.extend_from_slice(&(part.len() as u64).to_le_bytes());
            out.extend_from_slice(&part);
        }
        let crc = crc32c(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        Ok(out)
    }

    /// A run state from `serialize`'s bytes, for this unit (same kind, controller and
    /// plant; checked through the core's checkpoint readers).
    pub fn deserialize(&self, bytes: &[u8]) -> Result<RunState, String> {
        let models = self
            .models
            .as_ref()
            .ok_or("a unit state is not allowed to be deserialized before initialization")?;
        let (body, crc) = bytes
            .split_last_chunk::<4>()
            .ok_or("a serialized state of less than 4 bytes is not allowed")?;
        if crc32c(body) != u32::from_le_bytes(*crc) {
            return Err("serialized state is not allowed: its CRC-32C does not match (corrupted or truncated)".into());
        }
        let mut c = Cursor {
            bytes: body,
            pos: 0,
        };
        if c.take(8)? != STATE_MAGIC {
            return Err("serialized state is not allowed: not tagged PNEUFMU1".into());
        }
        let head = c.take(4)?;
        let want = [
            kind_byte(self.settings.kind),
            controller_byte(self.settings.controller),
            (self.settings.plant == PlantKind::HighFidelity) as u8,
            0,
        ];
        if head != want {
            return Err(format!(
                "serialized state is not allowed: it is another unit's (kind, controller, plant {head:?}, this unit {want:?})"
            ));
        }
        let k = c.u64()?;
        let mut signals = [0.0; 11];
        for s in signals.iter_mut() {
            *s = f64::from_bits(c.u64()?);
        }
        let plant_bytes = c.part()?;
        let ctrl_bytes = c.part()?;
        let plant = match &models.plant {
            Some(p) => Some(p.state_from_bytes(plant_bytes).map_err(|e| e.to_string())?),
            None => None,
        };
        let ctrl = match &models.ctrl {
            Some(m) => Some(m.restore(ctrl_bytes).map_err(|e| e.to_string())?),
            None => None,
        };
        Ok(RunState {
            k,
            plant,
            ctrl,
            signals,
        })
    }
}
