//! Runs: what defines one ([`RunSpec`]), the faults injected into it, the closed loop on
//! any plant and batches of runs in parallel ([`simulate`], [`simulate_many`]), open-loop
//! replays of a voltage log ([`open_loop`]), the recorded signals ([`Trace`]) and the
//! metrics with the warning counters ([`Metrics`], [`Warnings`]).

mod faults;
mod line_state;
mod metrics;
mod run;
mod spec;
mod trace;

pub use crate::scenario::{EDGE_EXCLUSION, OBSERVER_START, STEADY_START};
pub use faults::{Faults, SensorStep, Window};
pub use line_state::{line_state_windows, Replay};
pub use metrics::{metrics_of, Metrics, Warnings};
pub use run::{
    open_loop, open_loop_cancellable, open_loop_plant, open_loop_plant_cancellable,
    open_loop_windows, run_loop, run_loop_cancellable, simulate, simulate_cancellable,
    simulate_many, simulate_many_cancellable, OpenLoopTrace, RunResult, WindowColumns,
};
pub use spec::{PlantKind, RunSpec, MAX_STEPS};
pub use trace::{signals, Trace, LINE_PREVIEW_SIGNALS, SIGNALS};
