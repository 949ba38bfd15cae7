//! Recorded signals of a run: one contiguous buffer, one row per signal.

use crate::error::ParameterError;

/// Names of the recorded signals, in the row order of `Trace::data`.
pub const SIGNALS: &[&str] = &[
    "t", "x", "v", "x_d", "p_a", "p_l", "p_a_hat", "p_l_hat", "u", "A_u", "b_hat", "F_hat", "d_hat",
];

/// Recorded signals of a run: `SIGNALS.len()` rows of `len` samples, row-major, one
/// contiguous buffer (handed to numpy without a copy).
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// Samples per signal.
    pub len: usize,
    /// `SIGNALS.len() * len` values.
    pub data: Vec<f64>,
}

impl Trace {
    /// A zeroed trace of `len` samples; the allocation is fallible: a trace too large for
    /// the memory is an error naming `duration` (the run length), not an abort.
    pub(crate) fn try_with_len(len: usize, duration: f64) -> Result<Self, ParameterError> {
        let too_big = || {
            ParameterError::other(
                "duration",
                format!("{duration} s ({len} steps recorded)"),
                format!(
                    "a recorded run whose trace fits in memory ({} signals x {len} samples \
                     x 8 bytes could not be allocated); use record=False or a shorter run",
                    SIGNALS.len()
                ),
            )
        };
        let total = SIGNALS.len().checked_mul(len).ok_or_else(too_big)?;
        let mut data = Vec::new();
        data.try_reserve_exact(total).map_err(|_| too_big())?;
        data.resize(total, 0.0);
        Ok(Self { len, data })
    }

    #[inline]
    pub(crate) fn put(&mut self, k: usize, row: [f64; 13]) {
        for (i, value) in row.into_iter().enumerate() {
            if let Some(slot) = self.data.get_mut(i * self.len + k) {
                *slot = value;
            }
        }
    }

    /// The samples of signal `name`, or `None` for an unknown name.
    pub fn signal(&self, name: &str) -> Option<&[f64]> {
        let i = SIGNALS.iter().position(|s| *s == name)?;
        self.data.get(i * self.len..(i + 1) * self.len)
    }
}
