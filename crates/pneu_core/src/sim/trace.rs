//! Recorded signals of a run: one contiguous buffer, one row per signal.

use crate::error::ParameterError;

use crate::controller::ControllerKind;

/// Names of the signals a run of the DSC or the comparison law records, in the row order
/// of `Trace::data`: time, true position, velocity, reference, true pressures, the
/// controller's pressure estimates (the observer's; the comparison law's is its measured
/// `p_a`), command, commanded area, the adaptive estimates, and the sensor readings the
/// controller was given (`x_meas`: the position sensor with any sensor-step offset or
/// dropout hold; `p_v`: the valve-side pressure sensor; both with the high-fidelity
/// plant's sensor noise), the columns a rig's log holds.
pub const SIGNALS: &[&str] = &[
    "t", "x", "v", "x_d", "p_a", "p_l", "p_a_hat", "p_l_hat", "u", "A_u", "b_hat", "F_f_hat",
    "d_f_hat", "x_meas", "p_v",
];

/// Names of the signals a run of the line-preview law records: as [`SIGNALS`], but for
/// the pressure estimates its reconstruction `p_a_rec`, the chamber pressure `est_delay`
/// ago (it has no observer of the present pressures).
pub const LINE_PREVIEW_SIGNALS: &[&str] = &[
    "t", "x", "v", "x_d", "p_a", "p_l", "p_a_rec", "u", "A_u", "b_hat", "F_f_hat", "d_f_hat",
    "x_meas", "p_v",
];

/// The signals a run of `kind` records.
pub fn signals(kind: ControllerKind) -> &'static [&'static str] {
    match kind {
        ControllerKind::Dsc | ControllerKind::NoLineCompensation => SIGNALS,
        ControllerKind::LinePreview => LINE_PREVIEW_SIGNALS,
    }
}

/// Recorded signals of a run: `signals.len()` rows of `len` samples, row-major, one
/// contiguous buffer (handed to numpy without a copy).
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// Names of the rows (`SIGNALS` or `LINE_PREVIEW_SIGNALS`, by controller kind).
    pub signals: &'static [&'static str],
    /// Samples per signal.
    pub len: usize,
    /// `signals.len() * len` values.
    pub data: Vec<f64>,
}

impl Trace {
    /// A zeroed trace of `len` samples; the allocation is fallible: a trace too large for
    /// the memory is an error naming `duration` (the run length), not an abort.
    pub(crate) fn try_with_len(
        signals: &'static [&'static str],
        len: usize,
        duration: f64,
    ) -> Result<Self, ParameterError> {
        let too_big = || {
            ParameterError::other(
                "duration",
                format!("{duration} s ({len} steps recorded)"),
                format!(
                    "a recorded run whose trace fits in memory ({} signals x {len} samples \
                     x 8 bytes could not be allocated); use record=False or a shorter run",
                    signals.len()
                ),
            )
        };
        let total = signals.len().checked_mul(len).ok_or_else(too_big)?;
        let mut data = Vec::new();
        data.try_reserve_exact(total).map_err(|_| too_big())?;
        data.resize(total, 0.0);
        Ok(Self { signals, len, data })
    }

    #[inline]
    pub(crate) fn put(&mut self, k: usize, row: &[f64]) {
        for (i, &value) in row.iter().enumerate() {
            if let Some(slot) = self.data.get_mut(i * self.len + k) {
                *slot = value;
            }
        }
    }

    /// The samples of signal `name`, or `None` for an unknown name.
    pub fn signal(&self, name: &str) -> Option<&[f64]> {
        let i = self.signals.iter().position(|s| *s == name)?;
        self.data.get(i * self.len..(i + 1) * self.len)
    }
}
