//! The one plant-kind dispatch: a plant of either kind built from its name's kind, its
//! parameters and options ([`AnyPlant`]), with its state ([`AnyState`]). Every front end
//! (the bindings, the C ABI, the runs) builds plants here, so that the refusals (options
//! the lumped plant has no use for, integrators the high-fidelity plant cannot run) and
//! the start states are the same everywhere. A closed loop or a replay over many steps
//! runs on the concrete plant ([`AnyPlant::visit`]), so the dispatch costs one match per
//! run, not per step.

use super::hifi::{check_integrator, HiFiParams, HiFiPlant, HiFiState};
use super::{LumpedPlant, Measurement, Plant, PlantState, StepInfo, Truth};
use crate::error::{ParameterError, SimulationError};
use crate::integrator::Integrator;
use crate::params::PlantParams;
use crate::sim::PlantKind;
use crate::valve::Valve;

/// A plant of either kind (built once per run or step-API plant; the sizes of the
/// variants do not matter there).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnyPlant {
    /// The paper's lumped plant.
    Lumped(LumpedPlant),
    /// The high-fidelity plant (boxed: it holds the line's model).
    HighFidelity(Box<HiFiPlant>),
}

/// The state of an [`AnyPlant`] (the lumped one plain data, the high-fidelity one on the
/// heap already).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum AnyState {
    /// A lumped plant's state.
    Lumped(PlantState),
    /// A high-fidelity plant's state.
    HighFidelity(HiFiState),
}

/// Something to do with a concrete plant (`AnyPlant::visit`): generic over the plant, so
/// that it is compiled for each kind.
pub trait PlantVisitor {
    /// What it returns.
    type Output;
    /// Runs on `plant`.
    fn visit<P: Plant + Sync>(self, plant: &P) -> Self::Output
    where
        P::State: Send + Sync;
}

impl AnyState {
    /// Moves the piston to `x` (clamped to the stroke of `p`) at `v`, the pneumatic states
    /// untouched: the kinematic replay of a log (`sim::line_state_windows`).
    pub fn set_motion(&mut self, p: &PlantParams, x: f64, v: f64) {
        let half = 0.5 * p.L_c;
        let x = x.clamp(-half, half);
        match self {
            Self::Lumped(s) => {
                s.x = x;
                s.v = v;
            }
            Self::HighFidelity(s) => s.set_motion(x, v),
        }
    }

    /// Adds `dp` (Pa) to the chamber pressure `p_a`.
    pub fn add_chamber_pressure(&mut self, dp: f64) {
        match self {
            Self::Lumped(s) => s.p_a += dp,
            Self::HighFidelity(s) => s.add_chamber_pressure(dp),
        }
    }

    /// Adds `dp` (Pa) to every pressure of the chamber and the line.
    pub fn shift_pressures(&mut self, dp: f64) {
        match self {
            Self::Lumped(s) => {
                s.p_a += dp;
                s.p_l += dp;
            }
            Self::HighFidelity(s) => s.shift_pressures(dp),
        }
    }
}

impl AnyPlant {
    /// The plant of `kind` with the parameters `params`, the high-fidelity options `hifi`
    /// (refused with the lumped plant, which has none; `None`: the defaults) and the
    /// integrator `integrator` (`None`: the kind's default; one the plant cannot run is
    /// refused).
    pub fn new(
        kind: PlantKind,
        params: PlantParams,
        hifi: Option<HiFiParams>,
        integrator: Option<Integrator>,
    ) -> Result<Self, ParameterError> {
        let integrator = integrator.unwrap_or_else(|| kind.default_integrator());
        integrator.validate()?;
        kind.check_options(hifi.as_ref())?;
        match kind {
            PlantKind::Lumped => Ok(Self::Lumped(LumpedPlant::new(params, integrator)?)),
            PlantKind::HighFidelity => {
                check_integrator(&integrator)?;
                Ok(Self::HighFidelity(Box::new(HiFiPlant::with_integrator(
                    params,
                    hifi.unwrap_or_default(),
                    integrator,
                )?)))
            }
        }
    }

    /// The plant's kind.
    pub fn kind(&self) -> PlantKind {
        match self {
            Self::Lumped(_) => PlantKind::Lumped,
            Self::HighFidelity(_) => PlantKind::HighFidelity,
        }
    }

    /// The high-fidelity options (`None` for the lumped plant).
    pub fn hifi(&self) -> Option<&HiFiParams> {
        match self {
            Self::Lumped(_) => None,
            Self::HighFidelity(p) => Some(p.hifi()),
        }
    }

    /// A start state: `(x, v, p_a, p_l)` checked (on the high-fidelity plant a uniform
    /// line at `p_l`), or at rest at `x0` when `state0` is `None`.
    pub fn start_state(
        &self,
        state0: Option<(f64, f64, f64, f64)>,
        x0: f64,
    ) -> Result<AnyState, ParameterError> {
        match (self, state0) {
            (Self::Lumped(pl), Some((x, v, p_a, p_l))) => {
                let s = PlantState {
                    t: 0.0,
                    x,
                    v,
                    p_a,
                    p_l,
                };
                pl.validate_state(&s)?;
                Ok(AnyState::Lumped(s))
            }
            (Self::HighFidelity(pl), Some((x, v, p_a, p_l))) => {
                let nodes = vec![p_l; pl.n_segments()];
                Ok(AnyState::HighFidelity(pl.initial_state(x, v, p_a, &nodes)?))
            }
            (_, None) => self.rest_state(x0),
        }
    }

    /// The state as checkpoint bytes (`PlantState::to_bytes` or `HiFiState::to_bytes`).
    pub fn state_bytes(&self, s: &AnyState) -> Vec<u8> {
        match s {
            AnyState::Lumped(s) => s.to_bytes().to_vec(),
            AnyState::HighFidelity(s) => s.to_bytes(),
        }
    }

    /// A state from checkpoint bytes of a plant of this kind and options, checked.
    pub fn state_from_bytes(&self, bytes: &[u8]) -> Result<AnyState, ParameterError> {
        match self {
            Self::Lumped(pl) => {
                let s = PlantState::from_bytes(bytes)?;
                pl.validate_state(&s)?;
                Ok(AnyState::Lumped(s))
            }
            Self::HighFidelity(pl) => Ok(AnyState::HighFidelity(pl.state_from_bytes(bytes)?)),
        }
    }

    /// Runs `v` on the concrete plant.
    pub fn visit<V: PlantVisitor>(&self, v: V) -> V::Output {
        match self {
            Self::Lumped(p) => v.visit(p),
            Self::HighFidelity(p) => v.visit(p.as_ref()),
        }
    }
}

/// A state of the other kind than the plant's: an error naming it.
fn wrong_state() -> SimulationError {
    SimulationError::NonFinite {
        time: f64::NAN,
        signal: "state_kind",
        value: f64::NAN,
    }
}

impl Plant for AnyPlant {
    type State = AnyState;
    fn params(&self) -> &PlantParams {
        match self {
            Self::Lumped(p) => p.params(),
            Self::HighFidelity(p) => p.params(),
        }
    }
    fn valve(&self) -> &Valve {
        match self {
            Self::Lumped(p) => Plant::valve(p),
            Self::HighFidelity(p) => Plant::valve(p.as_ref()),
        }
    }
    fn rest_state(&self, x0: f64) -> Result<AnyState, ParameterError> {
        match self {
            Self::Lumped(p) => p.rest_state(x0).map(AnyState::Lumped),
            Self::HighFidelity(p) => p.rest_state(x0).map(AnyState::HighFidelity),
        }
    }
    /// The readings; NaN for a state of the other kind.
    fn measure(&self, s: &mut AnyState) -> Measurement {
        match (self, s) {
            (Self::Lumped(p), AnyState::Lumped(s)) => p.measure(s),
            (Self::HighFidelity(p), AnyState::HighFidelity(s)) => p.measure(s),
            _ => Measurement {
                x: f64::NAN,
                p_v: f64::NAN,
            },
        }
    }
    /// The true signals; NaN for a state of the other kind.
    fn truth(&self, s: &AnyState) -> Truth {
        match (self, s) {
            (Self::Lumped(p), AnyState::Lumped(s)) => p.truth(s),
            (Self::HighFidelity(p), AnyState::HighFidelity(s)) => p.truth(s),
            _ => Truth {
                x: f64::NAN,
                v: f64::NAN,
                p_a: f64::NAN,
                p_l: f64::NAN,
                p_v: f64::NAN,
            },
        }
    }
    fn time(&self, s: &AnyState) -> f64 {
        match s {
            AnyState::Lumped(s) => s.t,
            AnyState::HighFidelity(s) => s.t,
        }
    }
    /// One period; a state of the other kind is an error (`state_kind`).
    fn step(&self, s: &mut AnyState, u: f64, dt: f64) -> Result<StepInfo, SimulationError> {
        match (self, s) {
            (Self::Lumped(p), AnyState::Lumped(s)) => p.step(s, u, dt),
            (Self::HighFidelity(p), AnyState::HighFidelity(s)) => p.step(s, u, dt),
            _ => Err(wrong_state()),
        }
    }
    fn step_cancellable(
        &self,
        s: &mut AnyState,
        u: f64,
        dt: f64,
        p_s: Option<f64>,
        cancel: &std::sync::atomic::AtomicBool,
    ) -> Result<Option<StepInfo>, SimulationError> {
        match (self, s) {
            (Self::Lumped(p), AnyState::Lumped(s)) => p.step_cancellable(s, u, dt, p_s, cancel),
            (Self::HighFidelity(p), AnyState::HighFidelity(s)) => {
                p.step_cancellable(s, u, dt, p_s, cancel)
            }
            _ => Err(wrong_state()),
        }
    }
    fn step_with_supply(
        &self,
        s: &mut AnyState,
        u: f64,
        dt: f64,
        p_s: f64,
    ) -> Result<StepInfo, SimulationError> {
        match (self, s) {
            (Self::Lumped(p), AnyState::Lumped(s)) => p.step_with_supply(s, u, dt, p_s),
            (Self::HighFidelity(p), AnyState::HighFidelity(s)) => p.step_with_supply(s, u, dt, p_s),
            _ => Err(wrong_state()),
        }
    }
}
