//! What defines one closed-loop run: the reference, the true plant and the controller's
//! model of it, the controller, its gains, faults and run options.

use crate::controller::{ControllerKind, Gains};
use crate::error::ParameterError;
use crate::integrator::Integrator;
use crate::params::PlantParams;
use crate::plant::hifi::HiFiParams;
use crate::reference::Reference;
use crate::scenario::{check_dt, DT, OBSERVER_INIT};
use crate::sim::Faults;

/// Most control steps a run may take: `10^9`, a `1e6` s run at the 1 ms period.
pub const MAX_STEPS: usize = 1_000_000_000;

/// Which plant a run simulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlantKind {
    /// The paper's lumped model (`crate::plant::lumped`).
    Lumped,
    /// The high-fidelity plant (`crate::plant::hifi`).
    HighFidelity,
}

impl PlantKind {
    /// Names as the Python API spells them.
    pub const NAMES: &'static [&'static str] = &["lumped", "high-fidelity"];

    /// The integrator a run uses on this plant unless told otherwise: RK4 with the substep
    /// rule `h lambda <= 2`, at most 200 substeps per period on the lumped plant and
    /// 100000 on the high-fidelity one (its line's waves need up to a few hundred).
    pub fn default_integrator(&self) -> Integrator {
        match self {
            Self::Lumped => Integrator::default(),
            Self::HighFidelity => crate::plant::hifi::DEFAULT_INTEGRATOR,
        }
    }

    /// The name of this kind.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Lumped => "lumped",
            Self::HighFidelity => "high-fidelity",
        }
    }

    /// Refuses high-fidelity options given with the lumped plant, which has none.
    pub fn check_options(&self, hifi: Option<&HiFiParams>) -> Result<(), ParameterError> {
        match (self, hifi) {
            (Self::Lumped, Some(_)) => Err(ParameterError::other(
                "hifi",
                "options",
                "None with plant = lumped (high-fidelity options need plant = high-fidelity)",
            )),
            _ => Ok(()),
        }
    }

    /// Parses a name of `NAMES`.
    pub fn from_name(name: &str) -> Result<Self, ParameterError> {
        match name {
            "lumped" => Ok(Self::Lumped),
            "high-fidelity" => Ok(Self::HighFidelity),
            _ => Err(ParameterError::other(
                "plant",
                name,
                format!("one of {}", Self::NAMES.join(", ")),
            )),
        }
    }
}

/// Everything that defines one closed-loop run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Reference trajectory.
    pub reference: Reference,
    /// Faults injected into the run (sensor step, dropout, supply sag, stuck valve).
    pub faults: Faults,
    /// Control law.
    pub controller: ControllerKind,
    /// Plant model.
    pub plant: PlantKind,
    /// Options of the high-fidelity plant (`None`: its defaults). Refused with the lumped
    /// plant, which has none.
    pub hifi: Option<HiFiParams>,
    /// True plant parameters: the plant that is simulated.
    pub params: PlantParams,
    /// The controller's model of the plant (`None`: the controller knows the truth,
    /// `params`). Its `b`, `F_f`, `d_f` are not used: the controller adapts its own
    /// estimates of them, starting from the gains' a-priori values.
    pub model: Option<PlantParams>,
    /// Gains of the controller's law (`DscGains` for the DSC and the comparison law,
    /// `LinePreviewGains` for line-preview; `RunSpec::with_controller` sets the kind with
    /// its default gains).
    pub gains: Gains,
    /// Plant integrator (`None`: the plant's default, [`PlantKind::default_integrator`]).
    pub integrator: Option<Integrator>,
    /// Run length, s; `round(duration/dt)` control steps are taken.
    pub duration: f64,
    /// Initial observer estimate of both pressures, Pa.
    pub observer_init: f64,
    /// Control period, s.
    pub dt: f64,
    /// Whether to record traces (false: metrics only, O(1) memory).
    pub record: bool,
}

impl RunSpec {
    /// A run of `reference` with default everything.
    pub fn new(reference: Reference) -> Self {
        Self {
            reference,
            faults: Faults::default(),
            controller: ControllerKind::DEFAULT,
            plant: PlantKind::Lumped,
            hifi: None,
            params: PlantParams::default(),
            model: None,
            gains: Gains::default_for(ControllerKind::DEFAULT),
            integrator: None,
            duration: 10.0,
            observer_init: OBSERVER_INIT,
            dt: DT,
            record: true,
        }
    }

    /// This spec with the controller `kind` and its law's default gains.
    pub fn with_controller(mut self, kind: ControllerKind) -> Self {
        self.controller = kind;
        self.gains = Gains::default_for(kind);
        self
    }

    /// Number of control steps (saturating; `validate` bounds it by [`MAX_STEPS`]).
    pub fn steps(&self) -> usize {
        (self.duration / self.dt).round() as usize
    }

    /// The controller's model: `model`, or the truth when it is `None`.
    pub fn controller_model(&self) -> PlantParams {
        self.model.unwrap_or(self.params)
    }

    /// The plant's integrator: `integrator`, or the plant's default.
    pub fn plant_integrator(&self) -> Integrator {
        self.integrator
            .unwrap_or_else(|| self.plant.default_integrator())
    }

    /// The high-fidelity options: `hifi`, or their defaults.
    pub fn hifi_params(&self) -> HiFiParams {
        self.hifi.unwrap_or_default()
    }

    /// Checks the whole specification.
    pub fn validate(&self) -> Result<(), ParameterError> {
        self.params.validate()?;
        if let Some(model) = &self.model {
            model.validate().map_err(|e| e.prefixed("model"))?;
        }
        self.gains.check_for(self.controller)?;
        self.gains.validate()?;
        let integrator = self.plant_integrator();
        integrator.validate()?;
        self.plant.check_options(self.hifi.as_ref())?;
        if self.plant == PlantKind::HighFidelity {
            self.hifi_params().validate()?;
            crate::plant::hifi::check_integrator(&integrator)?;
        }
        check_dt("dt", self.dt)?;
        if !(self.duration.is_finite() && self.duration >= self.dt && self.duration <= 1e6) {
            return Err(ParameterError::new(
                "duration",
                self.duration,
                format!("a run length in [dt, 1e6] s (dt = {})", self.dt),
            ));
        }
        let ratio = (self.duration / self.dt).round();
        if ratio.is_nan() || ratio > MAX_STEPS as f64 {
            return Err(ParameterError::other(
                "duration",
                format!(
                    "{:e} s at dt = {:e} s ({ratio:e} steps)",
                    self.duration, self.dt
                ),
                format!("at most {MAX_STEPS:e} control steps (duration / dt)"),
            ));
        }
        self.controller.check_observer_init(self.observer_init)?;
        let n = self.steps();
        if let Some(len) = self.reference.len() {
            if len < n {
                return Err(ParameterError::other(
                    "duration",
                    format!("{} s ({n} steps)", self.duration),
                    format!("at most the reference's length, {len} samples"),
                ));
            }
        }
        self.reference
            .check_inside(n, self.dt, 0.5 * self.params.L_c)?;
        if let Some(p_s) = self.faults.supply_sag.map(|f| f.1) {
            if p_s <= self.params.p_0 {
                return Err(ParameterError::new(
                    "supply_sag.p_s",
                    p_s,
                    "a supply pressure > p_0",
                ));
            }
        }
        self.faults.validate()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::Reference;

    #[test]
    fn spec_validation_names_fields() {
        let mut s = RunSpec::new(Reference::sine());
        s.duration = -1.0;
        assert!(matches!(s.validate(), Err(e) if e.field == "duration"));
        let mut s = RunSpec::new(Reference::Sine {
            amplitude: 0.1,
            freq: 0.5,
        });
        s.duration = 1.0;
        assert!(matches!(s.validate(), Err(e) if e.field == "reference"));
        let r = Reference::sampled(vec![0.0; 100], vec![0.0; 100], vec![0.0; 100]).unwrap();
        let mut s = RunSpec::new(r);
        s.duration = 0.2;
        assert!(matches!(s.validate(), Err(e) if e.field == "duration"));
        assert!(PlantKind::from_name("rig").is_err());
        // The step count is bounded: a tiny dt is refused, not run 2^64 times.
        let mut s = RunSpec::new(Reference::sine());
        s.dt = 5e-324;
        s.duration = 1.0;
        assert!(matches!(s.validate(), Err(e) if e.field == "duration"));
        let mut s = RunSpec::new(Reference::sine());
        s.dt = 1e-9;
        s.duration = 1e3;
        assert!(matches!(s.validate(), Err(e) if e.field == "duration"));
        // The comparison controller has no observer: a start value for it is refused.
        let mut s =
            RunSpec::new(Reference::sine()).with_controller(ControllerKind::NoLineCompensation);
        s.observer_init = 3e5;
        assert!(matches!(s.validate(), Err(e) if e.field == "observer_init"));
    }
}
