//! Error types. Every failure is a structured value naming what went wrong; nothing in the
//! library panics on bad input.

use thiserror::Error;

/// A parameter, gain or input value outside its domain.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field} = {value} is not allowed: {allowed}")]
pub struct ParameterError {
    /// Field name as the user spells it (the paper's symbol, e.g. `A_b`, `tau1`).
    pub field: String,
    /// The offending value, rendered for the message (a number, a name, a shape).
    pub value: String,
    /// What is allowed, in words (e.g. `a finite value > 0`).
    pub allowed: String,
}

impl ParameterError {
    /// Builds an error for a numeric field.
    pub fn new(field: impl Into<String>, value: f64, allowed: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            value: format!("{value:e}"),
            allowed: allowed.into(),
        }
    }

    /// Builds an error for a non-numeric value (a name, a length, a shape).
    pub fn other(
        field: impl Into<String>,
        value: impl Into<String>,
        allowed: impl Into<String>,
    ) -> Self {
        Self {
            field: field.into(),
            value: value.into(),
            allowed: allowed.into(),
        }
    }

    /// The same error with its field named inside `prefix` (`model.L_l` for a field of the
    /// controller's model).
    pub fn prefixed(mut self, prefix: &str) -> Self {
        self.field = format!("{prefix}.{}", self.field);
        self
    }
}

/// A run that cannot continue.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimulationError {
    /// A state or signal became NaN or infinite; the run is stopped at that step.
    #[error("simulation went non-finite at t = {time} s: {signal} = {value}")]
    NonFinite {
        /// Simulated time of the step that produced the value, in s.
        time: f64,
        /// Name of the signal (`x`, `v`, `p_a`, `p_l`, `u`, ...).
        signal: &'static str,
        /// The value that was produced.
        value: f64,
    },
    /// A pressure fell to zero or below: the state left the physical domain.
    #[error("simulation left the physical domain at t = {time} s: {signal} = {value} Pa")]
    NonPhysical {
        /// Simulated time of the step, in s.
        time: f64,
        /// Name of the pressure.
        signal: &'static str,
        /// The value that was produced.
        value: f64,
    },
}

impl SimulationError {
    /// Simulated time at which the run failed, s.
    pub fn time(&self) -> f64 {
        match self {
            Self::NonFinite { time, .. } | Self::NonPhysical { time, .. } => *time,
        }
    }

    /// The signal that failed.
    pub fn signal(&self) -> &'static str {
        match self {
            Self::NonFinite { signal, .. } | Self::NonPhysical { signal, .. } => signal,
        }
    }
}

/// Any error of the library.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PneuError {
    /// Bad parameter or input.
    #[error(transparent)]
    Parameter(#[from] ParameterError),
    /// A run failed numerically.
    #[error(transparent)]
    Simulation(#[from] SimulationError),
    /// The caller's cancel flag was set (e.g. Ctrl-C in a host); the run stopped at `time`.
    #[error("run interrupted at t = {time} s")]
    Interrupted {
        /// Simulated time at which the run stopped, s.
        time: f64,
    },
}

/// Checks that `value` is finite and `> 0`.
pub(crate) fn positive(field: &str, value: f64) -> Result<(), ParameterError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParameterError::new(field, value, "a finite value > 0"))
    }
}

/// Checks that `value` is finite and `>= 0`.
pub(crate) fn non_negative(field: &str, value: f64) -> Result<(), ParameterError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParameterError::new(field, value, "a finite value >= 0"))
    }
}

/// Checks that `value` is finite.
pub(crate) fn finite(field: &str, value: f64) -> Result<(), ParameterError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ParameterError::new(field, value, "a finite value"))
    }
}
