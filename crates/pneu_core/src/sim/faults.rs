//! Faults a rig sees, injected into a run: an offset on the position sensor (paper Fig. 9),
//! a frozen sensor, a sagging supply and a stuck valve.

use crate::error::ParameterError;

/// An offset added to the position sensor's output over `[start, end)` (paper Fig. 9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorStep {
    /// Start, s.
    pub start: f64,
    /// End (exclusive), s.
    pub end: f64,
    /// Offset, m.
    pub offset: f64,
}

/// A time window `[start, end)`, s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Start, s.
    pub start: f64,
    /// End (exclusive), s.
    pub end: f64,
}

impl Window {
    #[inline]
    pub(crate) fn contains(&self, t: f64, eps: f64) -> bool {
        t >= self.start - eps && t < self.end - eps
    }
}

/// Faults a rig sees, as scenario options (all off by default).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Faults {
    /// Offset on the position sensor's output (paper Fig. 9).
    pub sensor_step: Option<SensorStep>,
    /// The position sensor freezes at its last reading over the window.
    pub dropout: Option<Window>,
    /// The supply pressure falls to `p_s` over the window (the controller is not told).
    pub supply_sag: Option<(Window, f64)>,
    /// The valve spool sticks at the voltage it had when the window opened.
    pub valve_stuck: Option<Window>,
}

impl Faults {
    pub(crate) fn validate(&self) -> Result<(), ParameterError> {
        let check = |name: &str, w: &Window| {
            if w.start.is_finite() && w.end.is_finite() && w.start <= w.end {
                Ok(())
            } else {
                Err(ParameterError::other(
                    name,
                    format!("start {} s, end {} s", w.start, w.end),
                    "a window with finite start <= end, s (the start first)",
                ))
            }
        };
        if let Some(s) = self.sensor_step {
            check(
                "sensor_step",
                &Window {
                    start: s.start,
                    end: s.end,
                },
            )?;
            crate::error::finite("sensor_step.offset", s.offset)?;
        }
        if let Some(w) = self.dropout {
            check("dropout", &w)?;
        }
        if let Some((w, p_s)) = self.supply_sag {
            check("supply_sag", &w)?;
            crate::error::positive("supply_sag.p_s", p_s)?;
        }
        if let Some(w) = self.valve_stuck {
            check("valve_stuck", &w)?;
        }
        Ok(())
    }
}
