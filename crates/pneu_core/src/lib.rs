//! # pneu_core
//!
//! Simulation and control of a pneumatic servo actuator driven through a long transmission
//! line, after "Pressure Observer Based Adaptive Dynamic Surface Control of Pneumatic
//! Actuator with Long Transmission Lines" with the corrections of the project's
//! docs/model.md (E1-E7).
//!
//! Modules: [`plant`] (the lumped and the high-fidelity plant behind one trait),
//! [`controller`] (the frame every law shares, and one folder per law: [`controller::dsc`],
//! the paper's pressure observer and adaptive DSC with the comparison law, and
//! [`controller::line_preview`], the default controller, an extension), [`sim`] (runs,
//! faults, metrics), [`scenario`] (the paper's experiments as data), [`analysis`]
//! (frequency responses), [`reference`](mod@reference), [`valve`], [`integrator`],
//! [`noise`], [`checkpoint`].
//!
//! The shape follows model/data/step: immutable, validated models ([`LumpedPlant`],
//! [`Controller`] with its law, [`Observer`], [`VelocityEstimator`], [`Notch`]) built once
//! from parameter structs ([`PlantParams`], the law's gains [`DscGains`] or
//! [`LinePreviewGains`]), plain mutable state structs ([`PlantState`], [`ControllerState`]
//! with the frame's [`FrameState`] and the active law's [`LawState`]) that one call updates
//! in place. The controller step and the plant step are separate, so a real-time host or a
//! real rig can sit in between. The controller reads one pressure,
//! [`Controller::measured_pressure`]: `p_v` for the DSC and line-preview, `p_a` for the
//! comparison law; the other field of [`ControllerInput`] is ignored and may be NaN:
//!
//! ```
//! use pneu_core::*;
//! let params = PlantParams::default();
//! let plant = LumpedPlant::new(params, Integrator::default())?;
//! let ctrl = Controller::new(params, DscGains::default(), ControllerKind::Dsc, 1e-3)?;
//! let mut cs = ctrl.initial_state(2.0e5)?;
//! let reference = Reference::sine();
//! let mut ps = plant.rest_state(reference.at(0, 1e-3).x)?;
//! for k in 0..2000 {
//!     let r = reference.at(k, 1e-3);
//!     let m = plant.measure(&mut ps);
//!     let u = ctrl.step(&mut cs, &ControllerInput { x: m.x, p_v: m.p_v, p_a: f64::NAN, x_d: r.x, dx_d: r.dx, ddx_d: r.ddx });
//!     plant.step(&mut ps, u, 1e-3)?;
//! }
//! assert!((ps.x - reference.at(2000, 1e-3).x).abs() < 5e-3);
//! # Ok::<(), PneuError>(())
//! ```
//!
//! The default controller is built the same way with
//! `Gains::default_for(ControllerKind::DEFAULT)` and `ControllerKind::DEFAULT`.
//!
//! Steps never allocate and never panic: bad input to a model constructor is a
//! [`ParameterError`], a plant that goes non-finite is a [`SimulationError`], and a
//! controller fed an unusable measurement commands the neutral valve and raises a fault
//! flag in its state.

#![warn(missing_docs)]

pub mod analysis;
pub mod checkpoint;
pub mod controller;
pub mod error;
pub mod integrator;
pub mod noise;
pub mod params;
pub mod plant;
pub mod reference;
pub mod scenario;
pub mod sim;
pub mod valve;

/// The high-fidelity plant under its earlier path (`pneu_core::hifi`); it lives in
/// [`plant::hifi`].
pub use plant::hifi;

pub use analysis::{
    frequency_response, linearize, lumped_frequency_response, plant_frequency_response,
    FrequencyPoint, JacobianMethod, Linearization, DEFAULT_REL_STEP, LINEAR_OUTPUTS,
};
pub use controller::dsc::observer::{Observer, ObserverInput, ObserverState};
pub use controller::dsc::{DscGains, DscState};
pub use controller::estimator::{Notch, NotchState, VelocityEstimator, VelocityState};
pub use controller::line_preview::{LinePreviewGains, LinePreviewState};
pub use controller::{
    fault, Controller, ControllerInput, ControllerKind, ControllerState, FrameState, Gains,
    LawState, MeasuredPressure, ReferenceAhead,
};
pub use error::{ParameterError, PneuError, SimulationError};
pub use integrator::Integrator;
pub use params::PlantParams;
pub use plant::hifi::{HiFiParams, HiFiPlant, HiFiState};
pub use plant::{
    AnyPlant, AnyState, LumpedPlant, Measurement, Plant, PlantState, PlantVisitor, StepInfo, Truth,
};
pub use reference::{RefSample, Reference};
pub use scenario::{Scenario, SCENARIOS};
pub use sim::{
    open_loop, open_loop_cancellable, simulate, simulate_cancellable, simulate_many,
    simulate_many_cancellable, Faults, Metrics, OpenLoopTrace, PlantKind, RunResult, RunSpec,
    SensorStep, Trace, Warnings, Window, MAX_STEPS, SIGNALS,
};
