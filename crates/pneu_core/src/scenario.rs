//! The paper's experiments as data (the project's scenario definitions): the named
//! references with their run lengths, the sensor-step disturbance of the paper's Fig. 9,
//! the figures the paper measured on its rig, the metric windows, the control period and
//! the observer's default start. Every other place (the run specification, the metrics,
//! the Python API, the reproduction report, the tuner, the benchmarks) reads these.

use crate::error::ParameterError;
use crate::reference::Reference;
use crate::sim::SensorStep;

/// The control period of every scenario, s (the paper's 1 kHz loop).
pub const DT: f64 = 1e-3;
/// The observer's default initial estimate of both pressures, Pa: 2.0 bar, 0.93 bar below
/// the rest pressure at mid-stroke, as the paper's Fig. 8 starts it.
pub const OBSERVER_INIT: f64 = 2.0e5;
/// Start of the `steady_error` window, s (the paper's `max_{t>=5}|e_1|`).
pub const STEADY_START: f64 = 5.0;
/// Start of the `observer_error` window, s.
pub const OBSERVER_START: f64 = 1.0;
/// Time excluded after each sensor-step edge in `steady_error_excl_edges`, s.
pub const EDGE_EXCLUSION: f64 = 0.5;
/// Largest `valve_saturation` the accuracy targets allow (fraction of control steps).
pub const SATURATION_LIMIT: f64 = 0.25;
/// The largest `command_variation` a target allows, V/s: a command that follows a 0.5 Hz
/// sine smoothly needs some tens of V/s; a chattering one wears the valve and rings the line.
pub const COMMAND_VARIATION_LIMIT: f64 = 100.0;
/// The allowance on the paper's figures on the high-fidelity plant (its line has waves the
/// paper's model lacks; the aim is 1x: the paper's rig did it).
pub const HIFI_TARGET_FACTOR: f64 = 1.5;
/// The allowance on the paper's figures with a controller model that is not the truth.
pub const MISMATCH_TARGET_FACTOR: f64 = 2.0;

/// The figures the paper measured on its rig (section 4, gel phantom), m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperFigures {
    /// `max |e|` over the run, m.
    pub max_abs_error: f64,
    /// `max |e|` over t >= `STEADY_START`, m.
    pub steady_error: f64,
}

/// One named scenario: a reference, its run length and its disturbance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scenario {
    /// The name as the API spells it.
    pub name: &'static str,
    /// A short title for figures and tables.
    pub title: &'static str,
    /// Run length, s.
    pub duration: f64,
    /// The offset on the position sensor (the `disturbance` scenario), if any.
    pub sensor_step: Option<SensorStep>,
    /// The paper's figures for this reference, where the paper gives them.
    pub paper: Option<PaperFigures>,
}

/// The paper's Fig. 9 disturbance: +10 mm on the position sensor's output over [22, 32) s.
pub const DISTURBANCE_STEP: SensorStep = SensorStep {
    start: 22.0,
    end: 32.0,
    offset: 0.010,
};

/// Every named scenario, in report order: the paper's three tracking references (Fig. 5-8)
/// and the sensor-step disturbance (Fig. 9).
pub const SCENARIOS: &[Scenario] = &[
    Scenario {
        name: "sine",
        title: "0.5 Hz sine",
        duration: 10.0,
        sensor_step: None,
        paper: Some(PaperFigures {
            max_abs_error: 2.51e-3,
            steady_error: 0.96e-3,
        }),
    },
    Scenario {
        name: "smooth-square",
        title: "smooth square",
        duration: 10.0,
        sensor_step: None,
        paper: Some(PaperFigures {
            max_abs_error: 2.68e-3,
            steady_error: 1.05e-3,
        }),
    },
    Scenario {
        name: "periodic-4s",
        title: "4 s periodic",
        duration: 10.0,
        sensor_step: None,
        paper: Some(PaperFigures {
            max_abs_error: 1.81e-3,
            steady_error: 1.39e-3,
        }),
    },
    Scenario {
        name: "disturbance",
        title: "0.5 Hz sine + sensor step",
        duration: 40.0,
        sensor_step: Some(DISTURBANCE_STEP),
        paper: None,
    },
];

/// The scenario named `name`.
pub fn scenario(name: &str) -> Result<&'static Scenario, ParameterError> {
    SCENARIOS.iter().find(|s| s.name == name).ok_or_else(|| {
        let names: Vec<&str> = SCENARIOS.iter().map(|s| s.name).collect();
        ParameterError::other("reference", name, format!("one of {}", names.join(", ")))
    })
}

impl Scenario {
    /// The scenario's reference trajectory (analytic, with its derivatives).
    pub fn reference(&self) -> Reference {
        match self.name {
            "smooth-square" => Reference::smooth_square(),
            "periodic-4s" => Reference::Periodic4s,
            _ => Reference::sine(),
        }
    }
}

/// Checks a control period: finite, in (0, 0.01] s. The one check every entry point that
/// takes a period uses (runs, controllers, open-loop replays, the step API).
pub fn check_dt(name: &str, dt: f64) -> Result<(), ParameterError> {
    if dt.is_finite() && dt > 0.0 && dt <= 0.01 {
        Ok(())
    } else {
        Err(ParameterError::new(
            name,
            dt,
            "a control period in (0, 0.01] s",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_match_the_reference_names() {
        let names: Vec<&str> = SCENARIOS.iter().map(|s| s.name).collect();
        assert_eq!(names, crate::reference::REFERENCE_NAMES);
        assert!(scenario("rig").is_err());
        assert_eq!(
            scenario("disturbance").unwrap().sensor_step,
            Some(DISTURBANCE_STEP)
        );
    }

    #[test]
    fn references_stay_inside_the_stroke_for_their_run() {
        let half = 0.5 * crate::PlantParams::default().L_c;
        for s in SCENARIOS {
            let n = (s.duration / DT).round() as usize;
            assert!(
                s.reference().check_inside(n, DT, half).is_ok(),
                "{}",
                s.name
            );
        }
    }

    #[test]
    fn dt_check() {
        assert!(check_dt("dt", 1e-3).is_ok());
        for bad in [0.0, -1e-3, 0.02, f64::NAN, f64::INFINITY] {
            assert!(matches!(check_dt("dt", bad), Err(e) if e.field == "dt"));
        }
    }
}
