//! Runs: what defines one ([`RunSpec`]), the faults injected into it, the closed loop on
//! any plant and batches of runs in parallel ([`simulate`], [`simulate_many`]), open-loop
//! replays of a voltage log ([`open_loop`]), the recorded signals ([`Trace`]) and the
//! metrics with the warning counters ([`Metrics`], [`Warnings`]).

mod faults;
mod metrics;
mod run;
mod spec;
mod trace;

pub use crate::scenario::{EDGE_EXCLUSION, OBSERVER_START, STEADY_START};
pub use faults::{Faults, SensorStep, Window};
pub use metrics::{metrics_of, Metrics, Warnings};
pub use run::{
    open_loop, open_loop_plant, run_loop, simulate, simulate_many, OpenLoopTrace, RunResult,
};
pub use spec::{PlantKind, RunSpec};
pub use trace::{Trace, SIGNALS};
