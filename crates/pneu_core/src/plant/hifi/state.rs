//! The high-fidelity plant's state: the state vector with its layout, the valve spool,
//! the sensor noise generator, and its checkpoint bytes.

use crate::error::SimulationError;
use crate::noise::SensorRng;

/// State of the high-fidelity plant. Plain data, but with a layout fixed by the plant that
/// built it (number of segments, inertance, friction correction): build it with
/// [`HiFiPlant::rest_state`](crate::Plant::rest_state) or
/// [`HiFiPlant::initial_state`](crate::HiFiPlant::initial_state) and read it through the
/// accessors. Cloning it is a complete checkpoint (including the sensor noise sequence).
#[derive(Debug, Clone)]
pub struct HiFiState {
    /// Simulated time, s.
    pub t: f64,
    /// `[x, v, p_a, p_1..p_N, mdot_1..mdot_N (inertance), z_11..z_N3 (correction)]`.
    pub(super) y: Vec<f64>,
    /// Normalized spool position `s` in [-1, 1].
    pub(super) spool: f64,
    /// Orifice area of the spool at `spool`, m^2 (signed like `A_u`).
    pub(super) spool_area: f64,
    pub(super) rng: SensorRng,
    pub(super) n: usize,
    /// RK4 scratch, `4 len(y)`; not part of the state's value.
    pub(super) work: Vec<f64>,
}

impl PartialEq for HiFiState {
    fn eq(&self, other: &Self) -> bool {
        self.t == other.t
            && self.y == other.y
            && self.spool == other.spool
            && self.spool_area == other.spool_area
            && self.rng == other.rng
            && self.n == other.n
    }
}

impl HiFiState {
    /// Moves the piston to `x` (m) at `v` (m/s), the line and chamber untouched (the
    /// kinematic replay of a log, `sim::line_state_windows`).
    pub(crate) fn set_motion(&mut self, x: f64, v: f64) {
        if let [y0, y1, ..] = self.y.as_mut_slice() {
            *y0 = x;
            *y1 = v;
        }
    }

    /// Adds `dp` (Pa) to the chamber pressure.
    pub(crate) fn add_chamber_pressure(&mut self, dp: f64) {
        if let Some(p_a) = self.y.get_mut(2) {
            *p_a += dp;
        }
    }

    /// Adds `dp` (Pa) to the chamber and every node pressure (the line's mean level moved,
    /// its waves kept).
    pub(crate) fn shift_pressures(&mut self, dp: f64) {
        if let Some(p) = self.y.get_mut(2..3 + self.n) {
            for v in p {
                *v += dp;
            }
        }
    }

    /// Piston position `x`, m.
    #[inline]
    pub fn x(&self) -> f64 {
        self.y.first().copied().unwrap_or(f64::NAN)
    }

    /// Piston velocity `v`, m/s.
    #[inline]
    pub fn v(&self) -> f64 {
        self.y.get(1).copied().unwrap_or(f64::NAN)
    }

    /// Chamber A pressure `p_a`, Pa.
    #[inline]
    pub fn p_a(&self) -> f64 {
        self.y.get(2).copied().unwrap_or(f64::NAN)
    }

    /// Node pressures `p_1..p_N` from the valve to the cylinder, Pa.
    #[inline]
    pub fn pressures(&self) -> &[f64] {
        self.y.get(3..3 + self.n).unwrap_or(&[])
    }

    /// The line's states after the node pressures: the link flows of the plain ladder with
    /// inertance (then Zielke's weighting states), or the modal flows (then the thermal
    /// modes) of the dissipative line; the link flows themselves are
    /// [`HiFiPlant::link_flows`](crate::HiFiPlant::link_flows).
    #[inline]
    pub fn line_states(&self) -> &[f64] {
        self.y.get(3 + self.n..).unwrap_or(&[])
    }

    /// Valve port pressure `p_v = p_1`, Pa (true value; the sensor is
    /// [`HiFiPlant::measure`](crate::Plant::measure)).
    #[inline]
    pub fn p_v(&self) -> f64 {
        self.pressures().first().copied().unwrap_or(f64::NAN)
    }

    /// Mean line pressure `p_l`, the mean of the node pressures (equal volumes), Pa.
    #[inline]
    pub fn p_l(&self) -> f64 {
        let p = self.pressures();
        p.iter().sum::<f64>() / p.len() as f64
    }

    /// The state vector `[x, v, p_a, p_1..p_N, line states]` (the layout of `y`).
    #[inline]
    pub fn y_values(&self) -> &[f64] {
        &self.y
    }

    /// Length of the state vector.
    #[inline]
    pub fn y_len(&self) -> usize {
        self.y.len()
    }

    /// Normalized valve spool position in [-1, 1] (-1: fully to exhaust, +1: to supply).
    #[inline]
    pub fn spool_position(&self) -> f64 {
        self.spool
    }

    /// Effective (signed) orifice area `A_u` of the spool, m^2.
    #[inline]
    pub fn spool_area(&self) -> f64 {
        self.spool_area
    }

    /// Number of line segments `N`.
    #[inline]
    pub fn n_segments(&self) -> usize {
        self.n
    }

    /// The sensor noise generator.
    #[inline]
    pub fn rng(&self) -> &SensorRng {
        &self.rng
    }

    /// Checks the state is finite and the pressures positive; names the first bad signal.
    pub fn check(&self) -> Result<(), SimulationError> {
        let np = 3 + self.n;
        // Fast path (every period): all finite and every pressure positive, folded without
        // early exits so that it vectorizes; the loop below names the bad signal.
        let finite = self.y.iter().fold(true, |ok, v| ok & v.is_finite());
        let positive = self
            .y
            .get(2..np)
            .unwrap_or(&[])
            .iter()
            .fold(true, |ok, &v| ok & (v > 0.0));
        if finite && positive && self.y.len() >= np {
            return Ok(());
        }
        let mut bad: Option<(&'static str, f64)> = None;
        for (i, &value) in self.y.iter().enumerate() {
            let signal = match i {
                0 => "x",
                1 => "v",
                2 => "p_a",
                i if i < np => "p_line",
                i if i < np + self.n => "mdot_line",
                _ => "friction_state",
            };
            if !value.is_finite() {
                return Err(SimulationError::NonFinite {
                    time: self.t,
                    signal,
                    value,
                });
            }
            if (i == 2 || (3..np).contains(&i)) && value <= 0.0 && bad.is_none() {
                bad = Some((signal, value));
            }
        }
        if let Some((signal, value)) = bad {
            return Err(SimulationError::NonPhysical {
                time: self.t,
                signal,
                value,
            });
        }
        Ok(())
    }
}

/// Tag and version of a high-fidelity plant checkpoint ([`HiFiState::to_bytes`]; 02:
/// with a CRC-32C of the bytes before it at the end).
pub const HIFI_MAGIC: [u8; 8] = *b"PNEUHF02";

impl HiFiState {
    /// The state as bytes (little-endian): the tag, the number of segments and of states,
    /// time, spool position and area, the sensor generator's 256 bits, then the state
    /// vector, then the CRC-32C of all that (4 bytes). Restoring needs a plant of the same
    /// layout ([`HiFiPlant::state_from_bytes`](crate::HiFiPlant::state_from_bytes)).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(8 * (10 + self.y.len()) + 4);
        out.extend_from_slice(&HIFI_MAGIC);
        out.extend_from_slice(&(self.n as u64).to_le_bytes());
        out.extend_from_slice(&(self.y.len() as u64).to_le_bytes());
        for v in [self.t, self.spool, self.spool_area] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for w in self.rng.state() {
            out.extend_from_slice(&w.to_le_bytes());
        }
        for v in &self.y {
            out.extend_from_slice(&v.to_le_bytes());
        }
        let crc = crate::checkpoint::crc32c(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }
}
