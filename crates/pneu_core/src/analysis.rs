//! Frequency response of the line, `p_a/p_v`, measured on any plant by driving its valve
//! with a small sinusoid and fitting the fundamentals (an analysis over the [`Plant`]
//! trait, not a part of either plant).

use crate::error::{ParameterError, PneuError, SimulationError};
use crate::integrator::Integrator;
use crate::params::PlantParams;
use crate::plant::hifi::{HiFiParams, HiFiPlant};
use crate::plant::{LumpedPlant, Plant};
use crate::valve::{Valve, U_MAX, U_MIN, U_NEUTRAL};
use nalgebra::{Matrix4, Vector4};

/// One point of a measured frequency response `p_a/p_v`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrequencyPoint {
    /// Excitation frequency, Hz.
    pub frequency: f64,
    /// `|p_a/p_v|` of the fundamental, dimensionless.
    pub gain: f64,
    /// Phase of `p_a` relative to `p_v`, rad, in (-pi, pi] (negative: `p_a` lags).
    pub phase: f64,
}

/// Least-squares fit of `c + d tau + a sin(wt) + b cos(wt)` accumulated sample by sample
/// (`tau` the time from the window's middle over its length), for two signals at once.
struct SineFit {
    w: f64,
    t_mid: f64,
    inv_len: f64,
    normal: Matrix4<f64>,
    rhs_a: Vector4<f64>,
    rhs_v: Vector4<f64>,
}

impl SineFit {
    fn new(w: f64, t0: f64, t1: f64) -> Self {
        Self {
            w,
            t_mid: 0.5 * (t0 + t1),
            inv_len: 1.0 / (t1 - t0),
            normal: Matrix4::zeros(),
            rhs_a: Vector4::zeros(),
            rhs_v: Vector4::zeros(),
        }
    }

    fn add(&mut self, t: f64, y_a: f64, y_v: f64) {
        let phi = Vector4::new(
            1.0,
            (t - self.t_mid) * self.inv_len,
            (self.w * t).sin(),
            (self.w * t).cos(),
        );
        self.normal += phi * phi.transpose();
        self.rhs_a += phi * y_a;
        self.rhs_v += phi * y_v;
    }

    /// `(gain, phase)` of the first signal's fundamental relative to the second's.
    fn ratio(&self) -> Option<(f64, f64)> {
        let lu = self.normal.lu();
        let ca = lu.solve(&self.rhs_a)?;
        let cv = lu.solve(&self.rhs_v)?;
        // a sin + b cos = Im{(a + i b) e^{i w t}}: the phasor is (a, b).
        let phasor = |c: &Vector4<f64>| {
            let (a, b) = (c.z, c.w);
            (a.hypot(b), b.atan2(a))
        };
        let ((mag_a, arg_a), (mag_v, arg_v)) = (phasor(&ca), phasor(&cv));
        if mag_v.is_nan() || mag_v <= 0.0 {
            return None;
        }
        let mut phase = arg_a - arg_v;
        while phase <= -std::f64::consts::PI {
            phase += std::f64::consts::TAU;
        }
        while phase > std::f64::consts::PI {
            phase -= std::f64::consts::TAU;
        }
        Some((mag_a / mag_v, phase))
    }
}

/// Checks the inputs of the frequency response functions.
/// Lowest frequency measured, Hz: each point simulates at least 6 periods, so a lower one
/// would run for minutes of plant time per point.
pub const MIN_FREQUENCY: f64 = 0.05;
/// Highest frequency measured, Hz.
pub const MAX_FREQUENCY: f64 = 1000.0;
/// Most frequencies in one call.
pub const MAX_FREQUENCIES: usize = 10_000;

fn check_sweep(freqs: &[f64], amplitude_u: f64) -> Result<(), ParameterError> {
    if freqs.len() > MAX_FREQUENCIES {
        return Err(ParameterError::other(
            "freqs",
            format!("{} frequencies", freqs.len()),
            format!("at most {MAX_FREQUENCIES} frequencies per call"),
        ));
    }
    if let Some((i, f)) = freqs
        .iter()
        .enumerate()
        .find(|(_, f)| !(f.is_finite() && **f >= MIN_FREQUENCY && **f <= MAX_FREQUENCY))
    {
        return Err(ParameterError::new(
            format!("freqs[{i}]"),
            *f,
            "a frequency in [0.05, 1000] Hz",
        ));
    }
    if !(amplitude_u.is_finite() && amplitude_u > 0.0 && amplitude_u <= 5.0) {
        return Err(ParameterError::new(
            "amplitude_u",
            amplitude_u,
            "a voltage amplitude in (0, 5] V",
        ));
    }
    Ok(())
}

/// Drives `step` with the sinusoidal valve command of [`frequency_response`] at `freq` and
/// fits the fundamentals of the `(p_a, p_v)` it returns.
fn sine_response(
    freq: f64,
    amplitude_u: f64,
    exhaust_gain: f64,
    mut step: impl FnMut(f64, f64) -> Result<(f64, f64), SimulationError>,
) -> Result<FrequencyPoint, PneuError> {
    let period = 1.0 / freq;
    let per_period = (period / 1e-3).ceil().max(40.0);
    let dt = period / per_period;
    let settle = (1.0 * freq).ceil().max(3.0);
    let fit = (0.5 * freq).ceil().max(3.0);
    let w = std::f64::consts::TAU * freq;
    let n_settle = (settle * per_period) as usize;
    let n_total = ((settle + fit) * per_period) as usize;
    let mut sine_fit = SineFit::new(w, n_settle as f64 * dt, n_total as f64 * dt);
    for k in 0..n_total {
        let t = k as f64 * dt;
        let s = (w * t).sin();
        let shaped = if s >= 0.0 { s } else { exhaust_gain * s };
        let u = (U_NEUTRAL + amplitude_u * shaped).clamp(U_MIN, U_MAX);
        let (p_a, p_v) = step(u, dt)?;
        if k + 1 > n_settle {
            sine_fit.add(t + dt, p_a, p_v);
        }
    }
    let (gain, phase) = sine_fit.ratio().ok_or_else(|| {
        ParameterError::new(
            "amplitude_u",
            amplitude_u,
            "an amplitude that moves p_v (the fit found no fundamental)",
        )
    })?;
    Ok(FrequencyPoint {
        frequency: freq,
        gain,
        phase,
    })
}

/// Exhaust-side gain of the command shaping: `K_q(p_s, p)/K_q(p, p_0)` at the operating
/// pressure `p`, so that the valve's mean flow over a period is zero.
fn exhaust_gain(params: &PlantParams, p: f64) -> f64 {
    let valve = Valve::new(params);
    let charge = valve.k_q(valve.p_s, p);
    let discharge = valve.k_q(p, valve.p_0);
    if discharge > 0.0 {
        charge / discharge
    } else {
        1.0
    }
}

/// Measures the line's frequency response `p_a/p_v` (true pressures) on any plant: for
/// each frequency `f` (Hz) the plant starts at rest at mid-stroke, the valve is driven with
/// `u = 5 + amplitude_u w(sin(2 pi f t))` V, where the exhaust half of the swing is scaled
/// by `K_q(p_s, p)/K_q(p, p_0)` at the rest pressure so that the mean valve flow is zero
/// (the piston holds its place and the mass flow is nearly sinusoidal), and after
/// `max(3, ceil(1 s f))` settling periods the fundamentals of the true `p_a` and `p_v`
/// are fitted by least squares (with offset and linear trend) over `max(3, ceil(0.5 s f))`
/// periods. Sampling: at least 40 samples per period and at least one per ms.
pub fn plant_frequency_response<P: Plant>(
    plant: &P,
    freqs: &[f64],
    amplitude_u: f64,
) -> Result<Vec<FrequencyPoint>, PneuError> {
    check_sweep(freqs, amplitude_u)?;
    let params = plant.params();
    let gain = exhaust_gain(params, params.rest_pressure());
    freqs
        .iter()
        .map(|&f| {
            let mut s = plant.rest_state(0.0)?;
            sine_response(f, amplitude_u, gain, |u, dt| {
                plant.step(&mut s, u, dt)?;
                let truth = plant.truth(&s);
                Ok((truth.p_a, truth.p_v))
            })
        })
        .collect()
}

/// [`plant_frequency_response`] of the high-fidelity plant of `params` and `hifi`.
pub fn frequency_response(
    params: PlantParams,
    hifi: HiFiParams,
    freqs: &[f64],
    amplitude_u: f64,
) -> Result<Vec<FrequencyPoint>, PneuError> {
    plant_frequency_response(&HiFiPlant::new(params, hifi)?, freqs, amplitude_u)
}

/// [`plant_frequency_response`] of the lumped plant (`p_v = p_l`).
pub fn lumped_frequency_response(
    params: PlantParams,
    integrator: Integrator,
    freqs: &[f64],
    amplitude_u: f64,
) -> Result<Vec<FrequencyPoint>, PneuError> {
    plant_frequency_response(&LumpedPlant::new(params, integrator)?, freqs, amplitude_u)
}
