//! Frequency response of the line, `p_a/p_v`, measured on any plant by driving its valve
//! with a small sinusoid and fitting the fundamentals (an analysis over the [`Plant`]
//! trait, not a part of either plant).

use crate::error::{ParameterError, PneuError, SimulationError};
use crate::integrator::Integrator;
use crate::params::PlantParams;
use crate::plant::hifi::{HiFiParams, HiFiPlant};
use crate::plant::{AnyPlant, AnyState, LumpedPlant, Plant};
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

/// How a [`Linearization`]'s Jacobians were computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JacobianMethod {
    /// Analytic derivatives of the right-hand side (the lumped plant's Eq. 6).
    Exact,
    /// Central differences of the right-hand side (the high-fidelity plant; not of a
    /// simulation), with the relative step given.
    CentralDifference,
}

impl JacobianMethod {
    /// Its name: `"exact"` or `"central-difference"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::CentralDifference => "central-difference",
        }
    }
}

/// Default relative step of the high-fidelity plant's central differences.
pub const DEFAULT_REL_STEP: f64 = 1e-6;

/// The output signals a [`Linearization`] has a row of `C` for.
pub const LINEAR_OUTPUTS: [&str; 5] = ["x", "v", "p_a", "p_l", "p_v"];

/// A plant's right-hand side linearized about a state with the valve voltage held:
/// `dz/dt = f + A (z - z0) + B (u - u0)`, and the outputs `y = C z` (all of
/// [`LINEAR_OUTPUTS`], linear in the state on both plants).
#[derive(Debug, Clone, PartialEq)]
pub struct Linearization {
    /// The state's names, in order.
    pub states: Vec<String>,
    /// The operating point `z0`.
    pub z0: Vec<f64>,
    /// `A = df/dz`, row-major `n x n`.
    pub a: Vec<f64>,
    /// `B = df/du`, length `n` (per volt).
    pub b: Vec<f64>,
    /// The derivative `f(z0, u0)` (zero at an equilibrium).
    pub f: Vec<f64>,
    /// `C`, one row of length `n` per name of [`LINEAR_OUTPUTS`], in that order.
    pub c: Vec<Vec<f64>>,
    /// How `A` and `B` were computed.
    pub method: JacobianMethod,
}

/// Linearizes `plant` about `state` with the voltage `u` held (see [`Linearization`]): the
/// lumped plant by its exact analytic Jacobians ([`LumpedPlant::linearization`];
/// `rel_step` is then not used and must be the default), the high-fidelity plant by central
/// differences of its right-hand side with the relative step `rel_step`
/// ([`HiFiPlant::linearization`]).
pub fn linearize(
    plant: &AnyPlant,
    state: &AnyState,
    u: f64,
    rel_step: f64,
) -> Result<Linearization, ParameterError> {
    if !(u.is_finite() && (U_MIN..=U_MAX).contains(&u)) {
        return Err(ParameterError::new("u", u, "a valve voltage in [0, 10] V"));
    }
    match (plant, state) {
        (AnyPlant::Lumped(p), AnyState::Lumped(s)) => {
            if rel_step != DEFAULT_REL_STEP {
                return Err(ParameterError::new(
                    "rel_step",
                    rel_step,
                    format!(
                        "the default {DEFAULT_REL_STEP} (the lumped plant's Jacobians are exact)"
                    ),
                ));
            }
            p.validate_state(s)?;
            let (a, b, f) = p.linearization(s, u);
            let row =
                |i: usize| -> Vec<f64> { (0..4).map(|j| f64::from(u8::from(i == j))).collect() };
            Ok(Linearization {
                states: ["x", "v", "p_a", "p_l"]
                    .iter()
                    .map(|n| n.to_string())
                    .collect(),
                z0: vec![s.x, s.v, s.p_a, s.p_l],
                // nalgebra is column-major: transpose to rows.
                a: a.transpose().iter().copied().collect(),
                b: b.iter().copied().collect(),
                f: f.iter().copied().collect(),
                c: vec![row(0), row(1), row(2), row(3), row(3)],
                method: JacobianMethod::Exact,
            })
        }
        (AnyPlant::HighFidelity(p), AnyState::HighFidelity(s)) => {
            let (n, a, b, f) = p.linearization(s, u, rel_step)?;
            let nodes = p.n_segments();
            let dim = s.y_len();
            let mut states: Vec<String> = ["x", "v", "p_a"].iter().map(|n| n.to_string()).collect();
            states.extend((1..=nodes).map(|k| format!("p_{k}")));
            states.extend((1..=dim.saturating_sub(3 + nodes)).map(|k| format!("line_{k}")));
            if n > dim {
                states.push("spool".to_string());
            }
            let mut z0: Vec<f64> = s.y_values().to_vec();
            if n > dim {
                z0.push(s.spool_position());
            }
            let unit =
                |i: usize| -> Vec<f64> { (0..n).map(|j| f64::from(u8::from(i == j))).collect() };
            let mean: Vec<f64> = (0..n)
                .map(|j| {
                    if j >= 3 && j < 3 + nodes {
                        1.0 / nodes as f64
                    } else {
                        0.0
                    }
                })
                .collect();
            Ok(Linearization {
                states,
                z0,
                a,
                b,
                f,
                c: vec![unit(0), unit(1), unit(2), mean, unit(3)],
                method: JacobianMethod::CentralDifference,
            })
        }
        _ => Err(ParameterError::other(
            "state",
            "a state of the other plant kind",
            "a state of this plant",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::PlantKind;
    use crate::PlantState;

    fn plant(kind: PlantKind) -> (AnyPlant, AnyState) {
        let p = AnyPlant::new(kind, PlantParams::default(), None, None).unwrap();
        let s = p.start_state(None, 0.0).unwrap();
        (p, s)
    }

    /// B of the lumped plant against a central difference of its derivative in `u` (off
    /// the kinks), and the rest point is an equilibrium of both plants.
    #[test]
    fn lumped_input_column_matches_a_difference_and_rest_is_an_equilibrium() {
        let (p, _) = plant(PlantKind::Lumped);
        let AnyPlant::Lumped(lp) = &p else {
            unreachable!()
        };
        let s = PlantState {
            t: 0.0,
            x: 0.01,
            v: 0.02,
            p_a: 2.9e5,
            p_l: 3.1e5,
        };
        for u in [6.5, 3.5] {
            let lin = linearize(&p, &AnyState::Lumped(s), u, DEFAULT_REL_STEP).unwrap();
            let y = Vector4::new(s.x, s.v, s.p_a, s.p_l);
            let h = 1e-6;
            let fd = (lp.derivative(&y, lp.valve().area_from_voltage(u + h))
                - lp.derivative(&y, lp.valve().area_from_voltage(u - h)))
                / (2.0 * h);
            assert!(
                (lin.b[3] - fd[3]).abs() <= 1e-7 * fd[3].abs(),
                "{} {}",
                lin.b[3],
                fd[3]
            );
        }
        for kind in [PlantKind::Lumped, PlantKind::HighFidelity] {
            let (p, s) = plant(kind);
            let lin = linearize(&p, &s, 5.0, DEFAULT_REL_STEP).unwrap();
            assert_eq!(lin.states.len(), lin.b.len());
            assert_eq!(lin.a.len(), lin.b.len() * lin.b.len());
            assert!(
                lin.f.iter().take(3).all(|v| v.abs() < 1e-6),
                "{:?}",
                &lin.f[..3]
            );
        }
    }

    #[test]
    fn bad_arguments_are_refused() {
        let (p, s) = plant(PlantKind::Lumped);
        assert_eq!(
            linearize(&p, &s, 11.0, DEFAULT_REL_STEP).unwrap_err().field,
            "u"
        );
        assert_eq!(linearize(&p, &s, 5.0, 1e-5).unwrap_err().field, "rel_step");
        let (h, hs) = plant(PlantKind::HighFidelity);
        assert_eq!(linearize(&h, &hs, 5.0, 0.5).unwrap_err().field, "rel_step");
        assert_eq!(
            linearize(&h, &s, 5.0, DEFAULT_REL_STEP).unwrap_err().field,
            "state"
        );
    }
}
