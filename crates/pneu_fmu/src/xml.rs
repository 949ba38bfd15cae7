//! The modelDescription.xml of a unit, generated from its variable table (the core's field
//! lists) and its start values.

use std::fmt::Write;

use crate::instance::Unit;
use crate::setup::{Kind, Target};

/// `s` with the XML special characters escaped (attribute values).
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A Real in a form `xs:double` reads back to the same bits (Rust's shortest round trip;
/// infinities as `INF`).
fn real(v: f64) -> String {
    if v == f64::INFINITY {
        "INF".into()
    } else if v == f64::NEG_INFINITY {
        "-INF".into()
    } else if v.is_nan() {
        "NaN".into()
    } else {
        format!("{v:e}")
    }
}

/// The modelDescription.xml of `unit` with its current values as the start values.
pub fn model_description(unit: &Unit) -> Result<String, String> {
    let s = &unit.settings;
    let id = s.kind.model_identifier();
    let mut x = String::new();
    let what = match s.kind {
        Kind::Plant => format!(
            "pneumri {} plant: valve voltage in, sensor readings and true state out",
            s.plant.name()
        ),
        Kind::Controller => format!(
            "pneumri {} controller: measurements and reference in, valve voltage out",
            s.controller.name()
        ),
        Kind::ClosedLoop => format!(
            "pneumri closed loop: {} controller on the {} plant tracking the {} reference",
            s.controller.name(),
            s.plant.name(),
            s.reference.map_or("", |r| r.name)
        ),
    };
    let w = |x: &mut String, line: String| {
        x.push_str(&line);
        x.push('\n');
    };
    w(&mut x, r#"<?xml version="1.0" encoding="UTF-8"?>"#.into());
    w(
        &mut x,
        format!(
            r#"<fmiModelDescription fmiVersion="2.0" modelName="{id}" guid="{}" description="{}" generationTool="pneumri {}" variableNamingConvention="flat" numberOfEventIndicators="0">"#,
            s.guid(),
            esc(&what),
            env!("CARGO_PKG_VERSION")
        ),
    );
    w(
        &mut x,
        format!(
            r#"  <CoSimulation modelIdentifier="{id}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>"#
        ),
    );
    let mut units: Vec<&str> = unit
        .vars
        .iter()
        .map(|v| v.unit)
        .filter(|u| !u.is_empty())
        .collect();
    units.sort_unstable();
    units.dedup();
    w(&mut x, "  <UnitDefinitions>".into());
    for u in &units {
        let base =
            crate::units::base_unit(u).ok_or_else(|| format!("unit {u} has no definition"))?;
        if base.is_empty() {
            w(&mut x, format!(r#"    <Unit name="{}"/>"#, esc(u)));
        } else {
            let mut attrs = String::new();
            for (b, e) in base {
                let _ = write!(attrs, r#" {b}="{e}""#);
            }
            w(
                &mut x,
                format!(r#"    <Unit name="{}"><BaseUnit{attrs}/></Unit>"#, esc(u)),
            );
        }
    }
    w(&mut x, "  </UnitDefinitions>".into());
    w(&mut x, "  <LogCategories>".into());
    w(&mut x, r#"    <Category name="logStatusError" description="refusals and failures: the field, the value and what is allowed"/>"#.into());
    w(
        &mut x,
        r#"    <Category name="logAll" description="every call (with fmi2SetDebugLogging)"/>"#
            .into(),
    );
    w(&mut x, "  </LogCategories>".into());
    let stop = s
        .reference
        .map(|r| format!(r#" stopTime="{}""#, real(r.duration)))
        .unwrap_or_default();
    w(
        &mut x,
        format!(
            r#"  <DefaultExperiment startTime="0"{stop} stepSize="{}"/>"#,
            real(s.dt)
        ),
    );
    w(&mut x, "  <ModelVariables>".into());
    let mut outputs = Vec::new();
    for (i, v) in unit.vars.iter().enumerate() {
        let (causality, variability, start) = match v.target {
            Target::Input(_) => ("input", "continuous", Some(unit.get_real(v.vr)?)),
            Target::Output(_) => {
                outputs.push(i + 1);
                let variability = match s.kind {
                    Kind::Plant => "continuous",
                    _ => "discrete",
                };
                (
                    "output",
                    if v.is_integer() {
                        "discrete"
                    } else {
                        variability
                    },
                    None,
                )
            }
            _ => ("parameter", "fixed", Some(unit.get_real(v.vr)?)),
        };
        let initial = match causality {
            "output" => r#" initial="calculated""#,
            "parameter" => r#" initial="exact""#,
            _ => "",
        };
        w(
            &mut x,
            format!(
                r#"    <ScalarVariable name="{}" valueReference="{}" description="{}" causality="{causality}" variability="{variability}"{initial}>"#,
                esc(&v.name),
                v.vr,
                esc(&v.description)
            ),
        );
        let unit_attr = if v.unit.is_empty() {
            String::new()
        } else {
            format!(r#" unit="{}""#, esc(v.unit))
        };
        let start_attr = start
            .map(|s| format!(r#" start="{}""#, real(s)))
            .unwrap_or_default();
        if v.is_integer() {
            w(&mut x, format!("      <Integer{start_attr}/>"));
        } else {
            w(&mut x, format!("      <Real{unit_attr}{start_attr}/>"));
        }
        w(&mut x, "    </ScalarVariable>".into());
    }
    w(&mut x, "  </ModelVariables>".into());
    w(&mut x, "  <ModelStructure>".into());
    w(&mut x, "    <Outputs>".into());
    // No output depends on an input at the same communication point: the plant's readings
    // are of the state at that point, the controller's command was computed from the
    // inputs of the point before.
    for i in &outputs {
        w(
            &mut x,
            format!(r#"      <Unknown index="{i}" dependencies=""/>"#),
        );
    }
    w(&mut x, "    </Outputs>".into());
    w(&mut x, "    <InitialUnknowns>".into());
    for i in &outputs {
        w(&mut x, format!(r#"      <Unknown index="{i}"/>"#));
    }
    w(&mut x, "    </InitialUnknowns>".into());
    w(&mut x, "  </ModelStructure>".into());
    w(&mut x, "</fmiModelDescription>".into());
    Ok(x)
}
