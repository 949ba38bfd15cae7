//! The plants: what the closed loop needs of one ([`Plant`]), the piston mechanics both
//! plants share (end stops and the projection onto the stroke), and the two plants:
//!
//! - [`lumped`]: the paper's model (Eq. 1-6 with the errata), the line as an intermediate
//!   chamber; the controller is designed from it;
//! - [`hifi`]: the high-fidelity plant, the line as a distributed ladder with waves, a
//!   polytropic chamber, a valve spool with lag, and noisy sensors; what a rig resembles.
//!
//! A plant is an immutable model; its state is plain data that one call advances by a
//! control period (`Plant::step`), returning what the integrator did ([`StepInfo`]).

pub mod any;
pub mod hifi;
pub mod lumped;

pub use any::{AnyPlant, AnyState, PlantVisitor};
pub use lumped::{LumpedPlant, Measurement, PlantState};

use crate::error::{ParameterError, SimulationError};
use crate::params::PlantParams;
use crate::valve::Valve;
use std::sync::atomic::AtomicBool;

/// What one plant period cost the integrator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepInfo {
    /// Substeps taken.
    pub substeps: u32,
    /// Whether the substep count hit the integrator's cap (fewer substeps than the
    /// stability rule asked for: the period may be inaccurate or unstable).
    pub capped: bool,
}

/// The true signals of a plant state that a run records.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Piston position, m.
    pub x: f64,
    /// Piston velocity, m/s.
    pub v: f64,
    /// Chamber A pressure, Pa.
    pub p_a: f64,
    /// Mean line pressure, Pa.
    pub p_l: f64,
    /// Valve work-port pressure, Pa (true value; the sensor adds its noise).
    pub p_v: f64,
}

/// What the closed loop needs of a plant: its parameters and valve, a rest state, sensor
/// readings, the true signals, and one control period's step (with an optional sagging
/// supply).
pub trait Plant {
    /// Mutable state of the plant.
    type State: Clone;
    /// The physical parameters (the truth of a run).
    fn params(&self) -> &PlantParams;
    /// The plant's valve (to record the commanded area).
    fn valve(&self) -> &Valve;
    /// At rest at `x0` in force balance.
    fn rest_state(&self, x0: f64) -> Result<Self::State, ParameterError>;
    /// Sensor readings `(x, p_v)` (may advance a noise generator held in the state).
    fn measure(&self, s: &mut Self::State) -> Measurement;
    /// The true signals of a state.
    fn truth(&self, s: &Self::State) -> Truth;
    /// Simulated time of a state, s.
    fn time(&self, s: &Self::State) -> f64;
    /// Advances the state by one control period `dt` with valve voltage `u` held. Never
    /// panics and never allocates; a non-finite or non-physical result is an error (the
    /// state is then left as computed, for inspection).
    fn step(&self, s: &mut Self::State, u: f64, dt: f64) -> Result<StepInfo, SimulationError>;
    /// `step` with the supply at `p_s` instead of the nominal `params.p_s` (a sagging
    /// supply: the rig's compressor, not the model, changes).
    fn step_with_supply(
        &self,
        s: &mut Self::State,
        u: f64,
        dt: f64,
        p_s: f64,
    ) -> Result<StepInfo, SimulationError>;
    /// `step` (`step_with_supply` with `Some(p_s)`) that may stop inside the period once
    /// `cancel` is set: `Ok(None)` then, the state left mid-period (a cancelled run's
    /// state, not to be continued). The high-fidelity plant looks at the flag during a
    /// period of many substeps ([`HiFiPlant`](crate::HiFiPlant)); the default looks only
    /// between periods (the caller's business).
    fn step_cancellable(
        &self,
        s: &mut Self::State,
        u: f64,
        dt: f64,
        p_s: Option<f64>,
        cancel: &AtomicBool,
    ) -> Result<Option<StepInfo>, SimulationError> {
        let _ = cancel;
        match p_s {
            Some(p_s) => self.step_with_supply(s, u, dt, p_s),
            None => self.step(s, u, dt),
        }
        .map(Some)
    }
}

/// The end stops on the piston's acceleration: a piston resting on a stop and pushed into
/// it stays there (`half = L_c/2`).
#[inline(always)]
pub(crate) fn end_stop(x: f64, v: f64, acc: f64, half: f64) -> f64 {
    if (x <= -half && v <= 0.0 && acc < 0.0) || (x >= half && v >= 0.0 && acc > 0.0) {
        0.0
    } else {
        acc
    }
}

/// Clamps the position to the stroke after a substep and removes the velocity into the
/// stop. The chamber pressure is rescaled with the volume so that the clamp keeps the
/// chamber's mass `p_a V_a` (the overshoot it removes is integration error, not a leak).
#[inline(always)]
pub(crate) fn project_stroke(p: &PlantParams, x: &mut f64, v: &mut f64, p_a: &mut f64) {
    let half = 0.5 * p.L_c;
    let stop = if *x < -half {
        *v = v.max(0.0);
        -half
    } else if *x > half {
        *v = v.min(0.0);
        half
    } else {
        return;
    };
    *p_a *= p.chamber_volume(*x) / p.chamber_volume(stop);
    *x = stop;
}

/// Checks a position is inside the stroke; `name` is the field the error names.
pub(crate) fn check_position(p: &PlantParams, name: &str, x: f64) -> Result<(), ParameterError> {
    let half = 0.5 * p.L_c;
    if x.is_finite() && x.abs() <= half {
        Ok(())
    } else {
        Err(ParameterError::new(
            name,
            x,
            format!("a position inside the stroke [-{half}, {half}] m"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn end_stop_holds_only_into_the_stop() {
        let h = 0.075;
        assert_eq!(end_stop(-h, 0.0, -1.0, h), 0.0);
        assert_eq!(end_stop(-h, 0.0, 1.0, h), 1.0);
        assert_eq!(end_stop(h, 0.0, 1.0, h), 0.0);
        assert_eq!(end_stop(h, -0.1, 1.0, h), 1.0);
        assert_eq!(end_stop(0.0, 0.0, -1.0, h), -1.0);
    }

    #[test]
    fn projection_keeps_the_chamber_mass() {
        let p = PlantParams::default();
        let (mut x, mut v, mut p_a) = (-0.08, -0.3, 3e5);
        let mass = p_a * p.chamber_volume(x);
        project_stroke(&p, &mut x, &mut v, &mut p_a);
        assert_eq!((x, v), (-0.075, 0.0));
        assert!((p_a * p.chamber_volume(x) / mass - 1.0).abs() < 1e-15);
        // Inside the stroke nothing changes.
        let (mut x, mut v, mut p_a) = (0.01, -0.3, 3e5);
        project_stroke(&p, &mut x, &mut v, &mut p_a);
        assert_eq!((x, v, p_a), (0.01, -0.3, 3e5));
    }
}
