use super::*;
use crate::instance::Unit;
use crate::setup::{Kind, Settings, Target};
use pneu_core::hifi::HiFiParams;
use pneu_core::{
    ControllerKind, DscGains, LinePreviewGains, PlantKind, PlantParams, Reference, RunSpec,
};

fn settings(json: &str) -> Settings {
    Settings::parse(json).unwrap()
}

fn all_settings() -> Vec<Settings> {
    let mut out = Vec::new();
    for kind in Kind::NAMES {
        for ctrl in ControllerKind::NAMES {
            for plant in PlantKind::NAMES {
                let mut s = format!(r#"{{"kind": "{kind}""#);
                if *kind != "plant" {
                    s += &format!(r#", "controller": "{ctrl}""#);
                }
                if *kind != "controller" {
                    s += &format!(r#", "plant": "{plant}""#);
                }
                if *kind == "closed-loop" {
                    s += r#", "model": true"#;
                }
                out.push(settings(&(s + "}")));
            }
        }
    }
    out
}

#[test]
fn every_field_has_a_unit_with_a_definition() {
    let groups = [
        PlantParams::FIELDS,
        DscGains::FIELDS,
        LinePreviewGains::FIELDS,
        HiFiParams::FIELDS,
    ];
    for f in groups.iter().flat_map(|g| g.iter()) {
        let u = units::unit(f).unwrap_or_else(|| panic!("{f} has no unit"));
        if !u.is_empty() {
            assert!(units::base_unit(u).is_some(), "{u}");
        }
    }
}

#[test]
fn names_and_value_references_are_unique_and_follow_the_scheme() {
    for s in all_settings() {
        let vars = s.variables();
        let mut names: Vec<&str> = vars.iter().map(|v| v.name.as_str()).collect();
        let mut vrs: Vec<u32> = vars.iter().map(|v| v.vr).collect();
        let n = vars.len();
        names.sort_unstable();
        names.dedup();
        vrs.sort_unstable();
        vrs.dedup();
        assert_eq!((names.len(), vrs.len()), (n, n), "{:?}", s.kind);
        for v in &vars {
            let want = match v.target {
                Target::Truth(f) => {
                    setup::VR_TRUTH
                        + PlantParams::FIELDS.iter().position(|x| *x == f).unwrap() as u32
                }
                Target::Model(f) => {
                    setup::VR_MODEL
                        + PlantParams::FIELDS.iter().position(|x| *x == f).unwrap() as u32
                }
                Target::Hifi(f) => {
                    setup::VR_HIFI + HiFiParams::FIELDS.iter().position(|x| *x == f).unwrap() as u32
                }
                _ => v.vr,
            };
            assert_eq!(v.vr, want, "{}", v.name);
        }
        // Only the law's own gains are parameters.
        let gains: Vec<&str> = vars
            .iter()
            .filter_map(|v| match v.target {
                Target::Gain(f) => Some(f),
                _ => None,
            })
            .collect();
        if s.kind != Kind::Plant {
            let want = match s.controller {
                ControllerKind::LinePreview => LinePreviewGains::FIELDS,
                _ => DscGains::FIELDS,
            };
            assert_eq!(gains, want);
        }
    }
}

#[test]
fn settings_a_kind_has_no_use_for_are_refused() {
    for (json, field) in [
        (r#"{"kind": "plant", "controller": "dsc"}"#, "controller"),
        (r#"{"kind": "controller", "plant": "lumped"}"#, "plant"),
        (r#"{"kind": "plant", "reference": "sine"}"#, "reference"),
        (r#"{"kind": "controller", "model": true}"#, "model"),
        (
            r#"{"kind": "closed-loop", "reference": "ramp"}"#,
            "reference",
        ),
        (r#"{"kind": "closed-loop", "dt": 0.1}"#, "dt"),
        (r#"{"kind": "loop"}"#, "kind"),
        (r#"{"kind": "plant", "speed": 1}"#, "settings.speed"),
        (r#"{"kind": "plant", "values": {"k1": 3}}"#, "k1"),
        (r#"{"kind": "plant", "values": {"m": -3}}"#, "m"),
        (r#"{"kind": "plant", "values": {"u": 3}}"#, "u"),
    ] {
        let e = Settings::parse(json).and_then(Unit::new).unwrap_err();
        assert!(
            e.contains(field) && e.contains("not allowed"),
            "{json}: {e}"
        );
    }
}

fn closed_loop(kind: ControllerKind, plant: PlantKind) -> Unit {
    let json = format!(
        r#"{{"kind": "closed-loop", "controller": "{}", "plant": "{}"}}"#,
        kind.name(),
        plant.name()
    );
    let mut u = Unit::new(settings(&json)).unwrap();
    u.initialize().unwrap();
    u
}

/// The closed-loop unit steps the core's run loop: its x equals `pneu_core::simulate`'s
/// trace bit for bit, for every controller, on both plants.
#[test]
fn the_closed_loop_unit_is_the_cores_run() {
    for kind in [
        ControllerKind::Dsc,
        ControllerKind::NoLineCompensation,
        ControllerKind::LinePreview,
    ] {
        for plant in [PlantKind::Lumped, PlantKind::HighFidelity] {
            let n = if plant == PlantKind::Lumped {
                1000
            } else {
                100
            };
            let mut spec = RunSpec::new(Reference::sine()).with_controller(kind);
            spec.plant = plant;
            spec.duration = n as f64 * spec.dt;
            let run = pneu_core::simulate(&spec).unwrap();
            let trace = run.trace.unwrap();
            let x = trace.signal("x").unwrap();
            let u_ref = trace.signal("u").unwrap();
            let mut unit = closed_loop(kind, plant);
            let vr = |name: &str| unit_vr(&unit, name);
            let (vx, vu) = (vr("x"), vr("u"));
            for k in 0..n {
                assert_eq!(
                    unit.get_real(vx).unwrap().to_bits(),
                    x[k].to_bits(),
                    "{kind:?} {plant:?} x at {k}"
                );
                assert_eq!(
                    unit.get_real(vu).unwrap().to_bits(),
                    u_ref[k].to_bits(),
                    "u at {k}"
                );
                unit.do_step(k as f64 * 1e-3, 1e-3).unwrap();
            }
        }
    }
}

fn unit_vr(unit: &Unit, name: &str) -> u32 {
    unit.vars.iter().find(|v| v.name == name).unwrap().vr
}

#[test]
fn serialized_states_restore_and_foreign_or_corrupt_ones_are_refused() {
    let mut unit = closed_loop(ControllerKind::LinePreview, PlantKind::Lumped);
    for k in 0..50 {
        unit.do_step(k as f64 * 1e-3, 1e-3).unwrap();
    }
    let bytes = unit.serialize(&unit.state).unwrap();
    let back = unit.deserialize(&bytes).unwrap();
    assert_eq!(back, unit.state);
    let mut bad = bytes.clone();
    bad[30] ^= 4;
    assert!(unit.deserialize(&bad).unwrap_err().contains("CRC-32C"));
    assert!(unit.deserialize(&bytes[..10]).is_err());
    let other = closed_loop(ControllerKind::Dsc, PlantKind::Lumped);
    let foreign = other.serialize(&other.state).unwrap();
    assert!(unit
        .deserialize(&foreign)
        .unwrap_err()
        .contains("another unit"));
}

#[test]
fn steps_other_than_the_period_and_fixed_parameters_are_refused() {
    let mut unit = closed_loop(ControllerKind::LinePreview, PlantKind::Lumped);
    let before = unit.state.clone();
    assert!(unit
        .do_step(0.0, 2e-3)
        .unwrap_err()
        .contains("communicationStepSize"));
    assert!(unit
        .do_step(0.5, 1e-3)
        .unwrap_err()
        .contains("currentCommunicationPoint"));
    assert_eq!(unit.state, before);
    let m = unit_vr(&unit, "m");
    assert!(unit
        .set_real(m, 0.4)
        .unwrap_err()
        .contains("fixed parameter"));
    let mut fresh = Unit::new(unit.settings.clone()).unwrap();
    fresh.set_real(m, 0.4).unwrap();
    assert_eq!(fresh.get_real(m).unwrap(), 0.4);
}

#[test]
fn the_model_description_carries_the_start_values_bit_for_bit() {
    let s = settings(r#"{"kind": "closed-loop", "values": {"L_l": 5.5, "kp": 123.25}}"#);
    let unit = Unit::new(s).unwrap();
    let xml = xml::model_description(&unit).unwrap();
    let start = |name: &str| -> f64 {
        let at = xml.find(&format!(r#"name="{name}""#)).unwrap();
        let rest = &xml[at..];
        let s = rest.find("start=\"").unwrap() + 7;
        let e = rest[s..].find('"').unwrap();
        rest[s..s + e].parse().unwrap()
    };
    assert_eq!(start("L_l"), 5.5);
    assert_eq!(start("kp"), 123.25);
    // D_l untouched, L_l changed: V_l follows (the C ABI's rule).
    let p = PlantParams::default();
    assert_eq!(start("V_l").to_bits(), (p.A_l * 5.5).to_bits());
    assert_eq!(start("A_a").to_bits(), p.A_a.to_bits());
    assert!(xml.contains(r#"canHandleVariableCommunicationStepSize="false""#));
    assert!(xml.contains(r#"stepSize="1e-3""#));
    assert!(xml.contains(&unit.settings.guid()));
}

#[test]
fn the_fmi_functions_refuse_null_and_foreign_resources() {
    let dir = std::env::temp_dir().join(format!("pneu_fmu_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = r#"{"kind": "controller"}"#;
    std::fs::write(dir.join(SETTINGS_FILE), text).unwrap();
    let guid = CString::new(settings(text).guid()).unwrap();
    let uri = CString::new(format!("file://{}", dir.display())).unwrap();
    let name = c"t";
    // SAFETY: valid strings, NULL callbacks (no logger).
    unsafe {
        let c = fmi2Instantiate(
            name.as_ptr(),
            1,
            guid.as_ptr(),
            uri.as_ptr(),
            std::ptr::null(),
            0,
            0,
        );
        assert!(!c.is_null());
        let wrong = fmi2Instantiate(
            name.as_ptr(),
            1,
            c"{0}".as_ptr(),
            uri.as_ptr(),
            std::ptr::null(),
            0,
            0,
        );
        assert!(wrong.is_null());
        let me = fmi2Instantiate(
            name.as_ptr(),
            0,
            guid.as_ptr(),
            uri.as_ptr(),
            std::ptr::null(),
            0,
            0,
        );
        assert!(me.is_null(), "model exchange is refused");
        let mut v = [0.0];
        assert_eq!(
            fmi2GetReal(std::ptr::null_mut(), [1u32].as_ptr(), 1, v.as_mut_ptr()),
            FMI2_ERROR
        );
        assert_eq!(
            fmi2GetReal(c, std::ptr::null(), 1, v.as_mut_ptr()),
            FMI2_ERROR
        );
        assert_eq!(fmi2GetReal(c, [1u32].as_ptr(), 1, v.as_mut_ptr()), FMI2_OK);
        assert_eq!(v[0], 5.0, "the neutral valve before the first step");
        assert_eq!(
            fmi2DoStep(c, 0.0, 1e-3, 0),
            FMI2_ERROR,
            "before initialization"
        );
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        assert_eq!(fmi2GetReal(c, [1u32].as_ptr(), 1, v.as_mut_ptr()), FMI2_OK);
        assert_eq!(v[0], 5.0, "the initial output in initialization mode");
        assert_eq!(fmi2ExitInitializationMode(c), FMI2_OK);
        assert_eq!(fmi2DoStep(c, 0.0, 1e-3, 0), FMI2_OK);
        assert_eq!(fmi2DoStep(c, 1e-3, 5e-4, 0), FMI2_ERROR);
        assert_eq!(
            fmi2GetDirectionalDerivative(
                c,
                std::ptr::null(),
                0,
                std::ptr::null(),
                0,
                std::ptr::null(),
                std::ptr::null_mut()
            ),
            FMI2_ERROR
        );
        assert_eq!(fmi2CancelStep(c), FMI2_ERROR);
        let mut t = 0.0;
        assert_eq!(fmi2GetRealStatus(c, 2, &mut t), FMI2_OK);
        assert_eq!(t, 1e-3);
        // Reset: as instantiated, the parameters at their start values again.
        let kp = 400
            + LinePreviewGains::FIELDS
                .iter()
                .position(|f| *f == "kp")
                .unwrap() as u32;
        assert_eq!(
            fmi2SetReal(c, [kp].as_ptr(), 1, [1.0].as_ptr()),
            FMI2_ERROR,
            "fixed after init"
        );
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2SetReal(c, [kp].as_ptr(), 1, [1.0].as_ptr()), FMI2_OK);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2GetReal(c, [kp].as_ptr(), 1, v.as_mut_ptr()), FMI2_OK);
        assert_eq!(v[0], LinePreviewGains::default().kp);
        fmi2FreeInstance(c);
        fmi2FreeInstance(std::ptr::null_mut());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn resource_uris_are_decoded() {
    assert_eq!(uri_path("file:///a/b%20c").unwrap(), "/a/b c");
    assert_eq!(uri_path("file:/a/b").unwrap(), "/a/b");
    assert_eq!(uri_path("file://localhost/a").unwrap(), "/a");
    assert_eq!(
        uri_path("file:///C:/fmu/resources").unwrap(),
        "C:/fmu/resources"
    );
    assert!(uri_path("http://x/a").is_err());
}
