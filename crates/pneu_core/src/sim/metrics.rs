//! The metrics of a run (the project's scenario definitions): tracking errors over the
//! whole run and the steady window, valve saturation, observer errors, and the warning
//! counters of numerical trouble. Computed while the run streams, in O(1) memory.

use crate::scenario::{EDGE_EXCLUSION, OBSERVER_START, STEADY_START};
use crate::sim::SensorStep;

/// The metrics of one run (docs/scenarios.md) (SI units). A window that the run does not reach
/// gives `None`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metrics {
    /// max |x - x_d| over the run, m (true position, not the sensor reading).
    pub max_abs_error: f64,
    /// max |x - x_d| over t >= 5 s, m.
    pub steady_error: Option<f64>,
    /// RMS of x - x_d over the run, m.
    pub rms_error: f64,
    /// Fraction of control steps whose command hit the valve's limit.
    pub valve_saturation: f64,
    /// max |p_a - p^_a| over t >= 1 s, Pa: the observer's error (the comparison law's
    /// estimate is its measured `p_a`); `None` for a law without an observer.
    pub observer_error: Option<f64>,
    /// max |p_l - p^_l| over t >= 1 s, Pa; `None` for a law without an observer.
    pub observer_error_p_l: Option<f64>,
    /// max |p_a(t - est_delay) - p_a_rec(t)| over t >= 1 s, Pa: the error of the
    /// line-preview law's reconstruction of the chamber pressure in its delayed frame
    /// (`None` for the other laws).
    pub reconstruction_error: Option<f64>,
    /// With a sensor step: max |x - x_d| over t >= 5 s outside 0.5 s after each edge, m.
    pub steady_error_excl_edges: Option<f64>,
    /// How busy the valve command is: mean `|u_k - u_{k-1}| / T` over t >= 5 s, V/s (a
    /// smooth command that follows the 0.5 Hz sine needs some tens of V/s; one that
    /// switches between the valve's limits every step, 10^4).
    pub command_variation: Option<f64>,
    /// Control steps taken.
    pub steps: usize,
    /// Control steps on which the controller flagged a fault (neutral valve).
    pub fault_steps: usize,
}

/// Counters of numerical trouble in a run (MuJoCo's warning counters): nothing stops the
/// run, but a result that needed them deserves a second look.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Warnings {
    /// Control periods whose substep count hit the integrator's cap (`n_max`): the period
    /// was integrated with fewer substeps than the stability rule asked for.
    pub substep_cap: u64,
    /// Most substeps taken in one control period.
    pub max_substeps: u32,
    /// Substeps over the whole run (the plant's cost: a slow run shows here).
    pub total_substeps: u64,
}

impl Warnings {
    /// Counts one plant period.
    #[inline]
    pub fn add(&mut self, info: crate::plant::StepInfo) {
        self.substep_cap += info.capped as u64;
        self.max_substeps = self.max_substeps.max(info.substeps);
        self.total_substeps += info.substeps as u64;
    }
}

/// The error of a controller's pressure estimates at one sample, Pa.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum PressureError {
    /// `p_a - p^_a` and `p_l - p^_l` (an observer, or the comparison law's measured `p_a`).
    Observer(f64, f64),
    /// `p_a(t - est_delay) - p_a_rec(t)` (the line-preview law's reconstruction).
    Reconstruction(f64),
    /// No estimate at this sample (the reconstruction before `est_delay` has passed).
    None,
}

/// Streaming accumulator of `Metrics`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MetricsAcc {
    max_abs: f64,
    steady: Option<f64>,
    sum_sq: f64,
    saturated: usize,
    obs_a: Option<f64>,
    obs_l: Option<f64>,
    rec: Option<f64>,
    excl: Option<f64>,
    n: usize,
    u_prev: f64,
    var_sum: f64,
    var_n: usize,
}

fn fold_max(acc: Option<f64>, v: f64) -> Option<f64> {
    Some(acc.map_or(v, |a| a.max(v)))
}

impl MetricsAcc {
    pub(crate) fn new() -> Self {
        Self {
            max_abs: 0.0,
            steady: None,
            sum_sq: 0.0,
            saturated: 0,
            obs_a: None,
            obs_l: None,
            rec: None,
            excl: None,
            n: 0,
            u_prev: f64::NAN,
            var_sum: 0.0,
            var_n: 0,
        }
    }

    /// Adds the valve command `u` (V) applied at `t`, period `dt`, to `command_variation`:
    /// the pairs `(u_{k-1}, u_k)` with `t_k` in the steady window count.
    #[inline]
    pub(crate) fn add_command(&mut self, t: f64, u: f64, dt: f64, eps: f64) {
        if t >= STEADY_START - eps && self.u_prev.is_finite() {
            self.var_sum += (u - self.u_prev).abs() / dt;
            self.var_n += 1;
        }
        self.u_prev = u;
    }

    /// Adds a sample at `t`: the tracking error `e`, m, the saturation flag, and the
    /// errors of the controller's pressure estimates, Pa.
    pub(crate) fn add(
        &mut self,
        t: f64,
        e: f64,
        saturated: bool,
        pressure: PressureError,
        step: Option<SensorStep>,
        eps: f64,
    ) {
        let a = e.abs();
        self.max_abs = self.max_abs.max(a);
        self.sum_sq += e * e;
        self.n += 1;
        self.saturated += saturated as usize;
        if t >= STEADY_START - eps {
            self.steady = fold_max(self.steady, a);
            if let Some(s) = step {
                let near = |edge: f64| t >= edge - eps && t < edge + EDGE_EXCLUSION - eps;
                if !near(s.start) && !near(s.end) {
                    self.excl = fold_max(self.excl, a);
                }
            }
        }
        if t >= OBSERVER_START - eps {
            match pressure {
                PressureError::Observer(a, l) => {
                    self.obs_a = fold_max(self.obs_a, a.abs());
                    self.obs_l = fold_max(self.obs_l, l.abs());
                }
                PressureError::Reconstruction(r) => self.rec = fold_max(self.rec, r.abs()),
                PressureError::None => {}
            }
        }
    }

    pub(crate) fn finish(&self, step: Option<SensorStep>) -> Metrics {
        let n = self.n.max(1) as f64;
        Metrics {
            max_abs_error: self.max_abs,
            steady_error: self.steady,
            rms_error: (self.sum_sq / n).sqrt(),
            valve_saturation: self.saturated as f64 / n,
            observer_error: self.obs_a,
            observer_error_p_l: self.obs_l,
            reconstruction_error: self.rec,
            steady_error_excl_edges: step.and(self.excl),
            command_variation: (self.var_n > 0).then(|| self.var_sum / self.var_n as f64),
            steps: self.n,
            fault_steps: 0,
        }
    }
}

/// Metrics of recorded signals (the same definitions as the streaming ones): `t`, the error
/// `e = x - x_d` (true `x`), per-step saturation flags, observer errors and the valve
/// commands `u`, V.
#[allow(clippy::too_many_arguments)]
pub fn metrics_of(
    t: &[f64],
    e: &[f64],
    saturated: &[bool],
    obs_a: &[f64],
    obs_l: &[f64],
    u: &[f64],
    sensor_step: Option<SensorStep>,
    dt: f64,
) -> Metrics {
    let mut acc = MetricsAcc::new();
    let eps = 1e-9 * dt;
    let samples = t.iter().zip(e).zip(saturated).zip(obs_a).zip(obs_l).zip(u);
    for (((((&t, &e), &s), &a), &l), &u) in samples {
        acc.add(t, e, s, PressureError::Observer(a, l), sensor_step, eps);
        acc.add_command(t, u, dt, eps);
    }
    acc.finish(sensor_step)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_on_hand_made_signals() {
        // e = 1 mm for t < 5 s, 0.5 mm after; 1 s of 10 saturated; observer errors known.
        let dt = 0.5;
        let t: Vec<f64> = (0..20).map(|k| k as f64 * dt).collect();
        let e: Vec<f64> = t
            .iter()
            .map(|&t| if t < 5.0 { -1e-3 } else { 0.5e-3 })
            .collect();
        let sat: Vec<bool> = (0..20).map(|k| k < 2).collect();
        let oa: Vec<f64> = t
            .iter()
            .map(|&t| if t < 1.0 { 1e5 } else { -100.0 })
            .collect();
        let ol = vec![7.0; 20];
        let u: Vec<f64> = (0..20)
            .map(|k| if k % 2 == 0 { 4.0 } else { 6.0 })
            .collect();
        let m = metrics_of(&t, &e, &sat, &oa, &ol, &u, None, dt);
        assert_eq!(m.max_abs_error, 1e-3);
        assert_eq!(m.steady_error, Some(0.5e-3));
        let rms = ((10.0 * 1e-6 + 10.0 * 0.25e-6) / 20.0f64).sqrt();
        assert!((m.rms_error - rms).abs() < 1e-15);
        assert_eq!(m.valve_saturation, 0.1);
        assert_eq!(m.observer_error, Some(100.0));
        assert_eq!(m.observer_error_p_l, Some(7.0));
        assert_eq!(m.steady_error_excl_edges, None);
        // Every step swings 2 V: 2 V / 0.5 s over the steady window (t >= 5 s, 10 pairs).
        assert_eq!(m.command_variation, Some(4.0));
        // A short run has no steady window.
        let m = metrics_of(
            &t[..4],
            &e[..4],
            &sat[..4],
            &oa[..4],
            &ol[..4],
            &u[..4],
            None,
            dt,
        );
        assert_eq!(m.steady_error, None);
    }

    #[test]
    fn edge_exclusion() {
        let dt = 0.1;
        let t: Vec<f64> = (0..100).map(|k| k as f64 * dt).collect();
        // Spikes of 5 mm right after the edges at 6 s and 8 s, 1 mm elsewhere after 5 s.
        let e: Vec<f64> = t
            .iter()
            .map(|&t| {
                if (6.0..6.3).contains(&t) || (8.0..8.4).contains(&t) {
                    5e-3
                } else {
                    1e-3
                }
            })
            .collect();
        let z = vec![0.0; 100];
        let step = Some(SensorStep {
            start: 6.0,
            end: 8.0,
            offset: 0.01,
        });
        let m = metrics_of(&t, &e, &[false; 100], &z, &z, &z, step, dt);
        assert_eq!(m.command_variation, Some(0.0));
        assert_eq!(m.steady_error, Some(5e-3));
        assert_eq!(m.steady_error_excl_edges, Some(1e-3));
    }
}
