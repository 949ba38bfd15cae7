//! What a unit is (its settings, fixed when the FMU is written) and the variables it
//! exposes, with their value references, built from the core's field lists.

use pneu_core::{
    hifi::HiFiParams, ControllerKind, DscGains, LinePreviewGains, PlantKind, PlantParams, Scenario,
};
use pneu_ffi::rust::{parse, Json};

/// The three kinds of unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Input `u`; outputs the sensor readings `x`, `p_v` and the true `p_a`, `p_l`, `v`.
    Plant,
    /// Inputs `x`, the measured pressure, `x_d`, `dx_d`, `ddx_d`; outputs `u`, `fault`.
    Controller,
    /// Plant and controller with a built-in reference: no inputs.
    ClosedLoop,
}

impl Kind {
    /// The names `pneumri.export_fmu(kind=...)` takes.
    pub const NAMES: &'static [&'static str] = &["plant", "controller", "closed-loop"];

    fn from_name(name: &str) -> Result<Self, String> {
        match name {
            "plant" => Ok(Self::Plant),
            "controller" => Ok(Self::Controller),
            "closed-loop" => Ok(Self::ClosedLoop),
            _ => Err(format!(
                "kind = \"{name}\" is not allowed: one of {}",
                Self::NAMES.join(", ")
            )),
        }
    }

    /// The name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Plant => "plant",
            Self::Controller => "controller",
            Self::ClosedLoop => "closed-loop",
        }
    }

    /// The FMU's modelIdentifier (the binary's file name without its extension).
    pub fn model_identifier(&self) -> &'static str {
        match self {
            Self::Plant => "pneumri_plant",
            Self::Controller => "pneumri_controller",
            Self::ClosedLoop => "pneumri_closed_loop",
        }
    }
}

/// A signal: an input or an output of a unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// Valve voltage, V.
    U,
    /// Position (the sensor's on the plant unit, the controller's input; the true one on
    /// the closed loop), m.
    X,
    /// Valve-port pressure (sensor), Pa.
    Pv,
    /// Chamber A pressure (true), Pa.
    Pa,
    /// Mean line pressure (true), Pa.
    Pl,
    /// Piston velocity (true), m/s.
    V,
    /// Reference position, m.
    Xd,
    /// Reference velocity, m/s.
    Dxd,
    /// Reference acceleration, m/s^2.
    Ddxd,
    /// The position reading the controller gets (sensor plus the scenario's offset), m.
    Xmeas,
    /// The controller's fault flags (an Integer).
    Fault,
}

impl Signal {
    /// Every signal in value-reference order (`vr = 1 + index`).
    pub const ALL: [Signal; 11] = [
        Self::U,
        Self::X,
        Self::Pv,
        Self::Pa,
        Self::Pl,
        Self::V,
        Self::Xd,
        Self::Dxd,
        Self::Ddxd,
        Self::Xmeas,
        Self::Fault,
    ];

    /// The variable name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::U => "u",
            Self::X => "x",
            Self::Pv => "p_v",
            Self::Pa => "p_a",
            Self::Pl => "p_l",
            Self::V => "v",
            Self::Xd => "x_d",
            Self::Dxd => "dx_d",
            Self::Ddxd => "ddx_d",
            Self::Xmeas => "x_meas",
            Self::Fault => "fault",
        }
    }

    /// The slot of the signal in the unit's signal array.
    pub fn index(&self) -> usize {
        Self::ALL.iter().position(|s| s == self).unwrap_or(0)
    }

    fn description(&self) -> &'static str {
        match self {
            Self::U => "valve voltage",
            Self::X => "piston position",
            Self::Pv => "valve-port pressure (sensor reading)",
            Self::Pa => "chamber A pressure (true)",
            Self::Pl => "mean line pressure (true)",
            Self::V => "piston velocity (true)",
            Self::Xd => "reference position",
            Self::Dxd => "reference velocity",
            Self::Ddxd => "reference acceleration",
            Self::Xmeas => "position reading the controller gets (sensor + scenario offset)",
            Self::Fault => "controller fault flags (pneumri.FAULT_FLAGS bits), 0 when healthy",
        }
    }
}

/// What a variable stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// A field of the simulated plant (`PlantParams`).
    Truth(&'static str),
    /// A field of the controller's model of the plant (`PlantParams`).
    Model(&'static str),
    /// A gain of the controller's law.
    Gain(&'static str),
    /// The DSC observer's initial pressure.
    ObserverInit,
    /// An option of the high-fidelity plant (`HiFiParams`).
    Hifi(&'static str),
    /// The plant unit's start position (at rest, force balance).
    X0,
    /// An input signal.
    Input(Signal),
    /// An output signal.
    Output(Signal),
}

/// First value reference of the simulated plant's fields (`PlantParams::FIELDS` order).
pub const VR_TRUTH: u32 = 100;
/// Value reference of the plant unit's start position `x0`.
pub const VR_X0: u32 = 99;
/// First value reference of the controller's model fields.
pub const VR_MODEL: u32 = 200;
/// Value reference of `observer_init`.
pub const VR_OBSERVER_INIT: u32 = 299;
/// First value reference of the DSC's gains (`DscGains::FIELDS` order).
pub const VR_DSC: u32 = 300;
/// First value reference of the line-preview gains (`LinePreviewGains::FIELDS` order).
pub const VR_LINE_PREVIEW: u32 = 400;
/// First value reference of the high-fidelity options (`HiFiParams::FIELDS` order).
pub const VR_HIFI: u32 = 500;

/// One variable of a unit.
#[derive(Debug, Clone, PartialEq)]
pub struct Var {
    /// Its name in the modelDescription.
    pub name: String,
    /// Its value reference.
    pub vr: u32,
    /// What it stands for.
    pub target: Target,
    /// Its unit (`""`: dimensionless).
    pub unit: &'static str,
    /// A description.
    pub description: String,
}

impl Var {
    /// Whether it is an Integer (the fault flags); every other variable is a Real.
    pub fn is_integer(&self) -> bool {
        self.target == Target::Output(Signal::Fault)
    }

    /// Whether it is a parameter (fixed: applied when the initialization mode ends).
    pub fn is_parameter(&self) -> bool {
        !matches!(self.target, Target::Input(_) | Target::Output(_))
    }
}

/// The settings a unit is written with (`resources/settings.json`).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The kind of unit.
    pub kind: Kind,
    /// The plant (plant and closed-loop units).
    pub plant: PlantKind,
    /// The controller (controller and closed-loop units).
    pub controller: ControllerKind,
    /// The built-in reference (closed-loop unit).
    pub reference: Option<&'static Scenario>,
    /// Whether the closed loop's controller has its own model (`model.*` parameters);
    /// without one it knows the simulated plant.
    pub has_model: bool,
    /// The control period = the communication step, s.
    pub dt: f64,
    /// The start values given, by variable name, in the file's order.
    pub values: Vec<(String, f64)>,
    /// The settings text (its hash is the FMU's GUID).
    pub text: String,
}

fn text_member<'a>(doc: &'a Json, name: &str) -> Result<Option<&'a str>, String> {
    match doc.member(name) {
        None => Ok(None),
        Some(Json::Text(s)) => Ok(Some(s.as_str())),
        Some(other) => Err(format!("{name} = {} is not allowed: a name", other.kind())),
    }
}

/// Refuses a setting the kind has no use for.
fn unused(kind: Kind, name: &str, present: bool) -> Result<(), String> {
    if present {
        return Err(format!(
            "{name} is not allowed with kind = {}: it has no {name}",
            kind.name()
        ));
    }
    Ok(())
}

impl Settings {
    /// The settings of a JSON text: `{"kind": ..., "plant": ..., "controller": ...,
    /// "reference": ..., "model": true|false, "dt": ..., "values": {NAME: number}}`
    /// (the members a kind has no use for are refused, naming them).
    pub fn parse(text: &str) -> Result<Self, String> {
        let doc = parse(text).map_err(|e| format!("settings are not a JSON text ({e})"))?;
        let Json::Object(members) = &doc else {
            return Err("settings are not allowed: a JSON object".into());
        };
        const KNOWN: [&str; 7] = [
            "kind",
            "plant",
            "controller",
            "reference",
            "model",
            "dt",
            "values",
        ];
        if let Some((name, _)) = members.iter().find(|(k, _)| !KNOWN.contains(&k.as_str())) {
            return Err(format!(
                "settings.{name} is not allowed: one of {}",
                KNOWN.join(", ")
            ));
        }
        let kind = Kind::from_name(text_member(&doc, "kind")?.unwrap_or(""))?;
        let plant_name = text_member(&doc, "plant")?;
        let ctrl_name = text_member(&doc, "controller")?;
        let ref_name = text_member(&doc, "reference")?;
        let has_model = match doc.member("model") {
            None => false,
            Some(Json::Bool(b)) => *b,
            Some(other) => {
                return Err(format!(
                    "model = {} is not allowed: true or false",
                    other.kind()
                ))
            }
        };
        let with_plant = kind != Kind::Controller;
        let with_ctrl = kind != Kind::Plant;
        if !with_plant {
            unused(kind, "plant", plant_name.is_some())?;
        }
        if !with_ctrl {
            unused(kind, "controller", ctrl_name.is_some())?;
        }
        if kind != Kind::ClosedLoop {
            unused(kind, "reference", ref_name.is_some())?;
            unused(kind, "model", has_model)?;
        }
        let plant =
            PlantKind::from_name(plant_name.unwrap_or("lumped")).map_err(|e| e.to_string())?;
        let controller = match ctrl_name {
            Some(n) => ControllerKind::from_name(n).map_err(|e| e.to_string())?,
            None => ControllerKind::DEFAULT,
        };
        let reference = match kind {
            Kind::ClosedLoop => Some(
                pneu_core::scenario::scenario(ref_name.unwrap_or("sine"))
                    .map_err(|e| e.to_string())?,
            ),
            _ => None,
        };
        let dt = match doc.member("dt") {
            None => pneu_core::scenario::DT,
            Some(Json::Number(v)) => *v,
            Some(other) => return Err(format!("dt = {} is not allowed: a number", other.kind())),
        };
        pneu_core::scenario::check_dt("dt", dt).map_err(|e| e.to_string())?;
        let mut values = Vec::new();
        match doc.member("values") {
            None => {}
            Some(Json::Object(m)) => {
                for (name, v) in m {
                    match v {
                        Json::Number(x) => values.push((name.clone(), *x)),
                        other => {
                            return Err(format!(
                                "values.{name} = {} is not allowed: a number",
                                other.kind()
                            ))
                        }
                    }
                }
            }
            Some(other) => {
                return Err(format!(
                    "values = {} is not allowed: an object of start values by name",
                    other.kind()
                ))
            }
        }
        Ok(Self {
            kind,
            plant,
            controller,
            reference,
            has_model,
            dt,
            values,
            text: text.to_owned(),
        })
    }

    /// The unit's variables, in modelDescription order: the inputs, the outputs, then
    /// the parameters.
    pub fn variables(&self) -> Vec<Var> {
        let mut vars = Vec::new();
        let signal = |s: Signal, output: bool| {
            let (name, description) = match (s, self.controller.measured_pressure()) {
                // The comparison law's pressure input is the chamber's.
                (Signal::Pv, pneu_core::MeasuredPressure::Chamber)
                    if self.kind == Kind::Controller =>
                {
                    ("p_a", "chamber A pressure (measured)")
                }
                (Signal::X, _) => (
                    "x",
                    match self.kind {
                        Kind::Plant => "piston position (sensor reading)",
                        Kind::Controller => "piston position (measured)",
                        Kind::ClosedLoop => "piston position (true)",
                    },
                ),
                (Signal::Pv, _) if self.kind == Kind::Controller => {
                    ("p_v", "valve-port pressure (measured)")
                }
                _ => (s.name(), s.description()),
            };
            Var {
                name: name.to_owned(),
                vr: 1 + s.index() as u32,
                target: if output {
                    Target::Output(s)
                } else {
                    Target::Input(s)
                },
                unit: crate::units::unit(name).unwrap_or(""),
                description: description.to_owned(),
            }
        };
        use Signal::*;
        let (inputs, outputs): (&[Signal], &[Signal]) = match self.kind {
            Kind::Plant => (&[U], &[X, Pv, Pa, Pl, V]),
            Kind::Controller => (&[X, Pv, Xd, Dxd, Ddxd], &[U, Fault]),
            Kind::ClosedLoop => (&[], &[X, V, Pa, Pl, Pv, Xmeas, Xd, U, Fault]),
        };
        vars.extend(inputs.iter().map(|&s| signal(s, false)));
        vars.extend(outputs.iter().map(|&s| signal(s, true)));
        // A group of fields: value references from `base` in the core's order.
        let group = |vars: &mut Vec<Var>,
                     fields: &'static [&'static str],
                     base: u32,
                     target: fn(&'static str) -> Target,
                     prefix: &str,
                     what: &str| {
            vars.extend(fields.iter().zip(base..).map(|(&f, vr)| Var {
                name: format!("{prefix}{f}"),
                vr,
                target: target(f),
                unit: crate::units::unit(f).unwrap_or(""),
                description: format!("{what} {f}"),
            }));
        };
        let plant = PlantParams::FIELDS;
        if self.kind != Kind::Controller {
            group(
                &mut vars,
                plant,
                VR_TRUTH,
                Target::Truth,
                "",
                "simulated plant's",
            );
        }
        if self.kind == Kind::Plant {
            vars.push(Var {
                name: "x0".into(),
                vr: VR_X0,
                target: Target::X0,
                unit: "m",
                description: "start position (at rest, in force balance)".into(),
            });
        }
        let model_prefix = match self.kind {
            Kind::Controller => Some(""),
            Kind::ClosedLoop if self.has_model => Some("model."),
            _ => None,
        };
        if let Some(prefix) = model_prefix {
            group(
                &mut vars,
                plant,
                VR_MODEL,
                Target::Model,
                prefix,
                "controller's model",
            );
        }
        if self.kind != Kind::Plant {
            let (fields, base) = match self.controller {
                ControllerKind::LinePreview => (LinePreviewGains::FIELDS, VR_LINE_PREVIEW),
                _ => (DscGains::FIELDS, VR_DSC),
            };
            group(&mut vars, fields, base, Target::Gain, "", "gain");
            if self.controller.has_observer() {
                vars.push(Var {
                    name: "observer_init".into(),
                    vr: VR_OBSERVER_INIT,
                    target: Target::ObserverInit,
                    unit: "Pa",
                    description: "the observer's initial estimate of both pressures".into(),
                });
            }
        }
        if self.kind != Kind::Controller && self.plant == PlantKind::HighFidelity {
            let hifi = HiFiParams::FIELDS;
            group(
                &mut vars,
                hifi,
                VR_HIFI,
                Target::Hifi,
                "hifi.",
                "high-fidelity option",
            );
        }
        vars
    }

    /// The GUID: a hash of the settings text (an FMU's binary refuses another unit's
    /// modelDescription).
    pub fn guid(&self) -> String {
        let b = self.text.as_bytes();
        let words: Vec<u32> = (0u8..4)
            .map(|seed| {
                let mut v = Vec::with_capacity(b.len() + 1);
                v.push(seed);
                v.extend_from_slice(b);
                pneu_core::checkpoint::crc32c(&v)
            })
            .collect();
        let w = |i: usize| words.get(i).copied().unwrap_or(0);
        format!(
            "{{{:08x}-{:04x}-{:04x}-{:04x}-{:04x}{:08x}}}",
            w(0),
            w(1) >> 16,
            w(1) & 0xffff,
            w(2) >> 16,
            w(2) & 0xffff,
            w(3)
        )
    }
}
