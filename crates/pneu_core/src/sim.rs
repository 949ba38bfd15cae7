//! Closed-loop and open-loop runs, their traces and the SCENARIOS.md metrics, and batches
//! of runs in parallel.

use crate::controller::{Controller, ControllerInput, ControllerKind};
use crate::error::{ParameterError, PneuError, SimulationError};
use crate::gains::DscGains;
use crate::integrator::Integrator;
use crate::params::PlantParams;
use crate::plant::{LumpedPlant, PlantState};
use crate::reference::Reference;
use crate::valve::{U_MAX, U_MIN};
use rayon::prelude::*;

/// Which plant a run simulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlantKind {
    /// The paper's lumped model (MODEL.md section 2).
    Lumped,
    /// The high-fidelity plant of MODEL.md section 8 (`crate::hifi`).
    HighFidelity,
}

impl PlantKind {
    /// Names as the Python API spells them.
    pub const NAMES: &'static [&'static str] = &["lumped", "high-fidelity"];

    /// Parses a name of `NAMES`.
    pub fn from_name(name: &str) -> Result<Self, ParameterError> {
        match name {
            "lumped" => Ok(Self::Lumped),
            "high-fidelity" => Ok(Self::HighFidelity),
            _ => Err(ParameterError::other(
                "plant",
                name,
                format!("one of {}", Self::NAMES.join(", ")),
            )),
        }
    }
}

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
    fn contains(&self, t: f64, eps: f64) -> bool {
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
    fn validate(&self) -> Result<(), ParameterError> {
        let check = |name: &str, w: &Window| {
            if w.start.is_finite() && w.end.is_finite() && w.start <= w.end {
                Ok(())
            } else {
                Err(ParameterError::other(
                    name,
                    format!("{w:?}"),
                    "a window with finite start <= end, s",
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

/// Start of the steady-state window of `steady_error`, s (SCENARIOS.md).
pub const STEADY_START: f64 = 5.0;
/// Start of the window of `observer_error`, s.
pub const OBSERVER_START: f64 = 1.0;
/// Time excluded after each sensor-step edge in `steady_error_excl_edges`, s.
pub const EDGE_EXCLUSION: f64 = 0.5;

/// Everything that defines one closed-loop run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Reference trajectory.
    pub reference: Reference,
    /// Faults injected into the run (sensor step, dropout, supply sag, stuck valve).
    pub faults: Faults,
    /// Control law.
    pub controller: ControllerKind,
    /// Plant model.
    pub plant: PlantKind,
    /// Options of the high-fidelity plant (ignored by the lumped one).
    pub hifi: crate::hifi::HiFiParams,
    /// True plant parameters (also the controller's model, except `b`, `F_f`, `d_f`).
    pub params: PlantParams,
    /// Controller gains.
    pub gains: DscGains,
    /// Plant integrator.
    pub integrator: Integrator,
    /// Run length, s; `round(duration/dt)` control steps are taken.
    pub duration: f64,
    /// Initial observer estimate of both pressures, Pa.
    pub observer_init: f64,
    /// Control period, s.
    pub dt: f64,
    /// Whether to record traces (false: metrics only, O(1) memory).
    pub record: bool,
}

impl RunSpec {
    /// The `sine` scenario with default everything.
    pub fn new(reference: Reference) -> Self {
        Self {
            reference,
            faults: Faults::default(),
            controller: ControllerKind::Dsc,
            plant: PlantKind::Lumped,
            hifi: crate::hifi::HiFiParams::default(),
            params: PlantParams::default(),
            gains: DscGains::default(),
            integrator: Integrator::default(),
            duration: 10.0,
            observer_init: 2.0e5,
            dt: 1e-3,
            record: true,
        }
    }

    /// Number of control steps.
    pub fn steps(&self) -> usize {
        (self.duration / self.dt).round() as usize
    }

    /// Checks the whole specification.
    pub fn validate(&self) -> Result<(), ParameterError> {
        self.params.validate()?;
        self.gains.validate()?;
        self.integrator.validate()?;
        if self.plant == PlantKind::HighFidelity {
            self.hifi.validate()?;
        }
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.01) {
            return Err(ParameterError::new(
                "dt",
                self.dt,
                "a control period in (0, 0.01] s",
            ));
        }
        if !(self.duration.is_finite() && self.duration >= self.dt && self.duration <= 1e6) {
            return Err(ParameterError::new(
                "duration",
                self.duration,
                format!("a run length in [dt, 1e6] s (dt = {})", self.dt),
            ));
        }
        if !(self.observer_init.is_finite() && self.observer_init > 0.0) {
            return Err(ParameterError::new(
                "observer_init",
                self.observer_init,
                "a finite pressure > 0 Pa",
            ));
        }
        let n = self.steps();
        if let Some(len) = self.reference.len() {
            if len < n {
                return Err(ParameterError::other(
                    "duration",
                    format!("{} s ({n} steps)", self.duration),
                    format!("at most the reference's length, {len} samples"),
                ));
            }
        }
        self.reference
            .check_inside(n, self.dt, 0.5 * self.params.L_c)?;
        if let Some(p_s) = self.faults.supply_sag.map(|f| f.1) {
            if p_s <= self.params.p_0 {
                return Err(ParameterError::new(
                    "supply_sag.p_s",
                    p_s,
                    "a supply pressure > p_0",
                ));
            }
        }
        self.faults.validate()?;
        Ok(())
    }
}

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
    fn with_capacity(len: usize) -> Self {
        Self {
            len,
            data: vec![0.0; SIGNALS.len() * len],
        }
    }

    #[inline]
    fn put(&mut self, k: usize, row: [f64; 13]) {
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

/// The SCENARIOS.md metrics of one run (SI units). A window that the run does not reach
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
    /// max |p_a - p^_a| over t >= 1 s, Pa.
    pub observer_error: Option<f64>,
    /// max |p_l - p^_l| over t >= 1 s, Pa.
    pub observer_error_p_l: Option<f64>,
    /// With a sensor step: max |x - x_d| over t >= 5 s outside 0.5 s after each edge, m.
    pub steady_error_excl_edges: Option<f64>,
    /// Control steps taken.
    pub steps: usize,
    /// Control steps on which the controller flagged a fault (neutral valve).
    pub fault_steps: usize,
}

/// Streaming accumulator of `Metrics`.
#[derive(Debug, Clone, Copy)]
struct MetricsAcc {
    max_abs: f64,
    steady: Option<f64>,
    sum_sq: f64,
    saturated: usize,
    obs_a: Option<f64>,
    obs_l: Option<f64>,
    excl: Option<f64>,
    n: usize,
}

fn fold_max(acc: Option<f64>, v: f64) -> Option<f64> {
    Some(acc.map_or(v, |a| a.max(v)))
}

impl MetricsAcc {
    fn new() -> Self {
        Self {
            max_abs: 0.0,
            steady: None,
            sum_sq: 0.0,
            saturated: 0,
            obs_a: None,
            obs_l: None,
            excl: None,
            n: 0,
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn add(
        &mut self,
        t: f64,
        e: f64,
        saturated: bool,
        obs_a: f64,
        obs_l: f64,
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
            self.obs_a = fold_max(self.obs_a, obs_a.abs());
            self.obs_l = fold_max(self.obs_l, obs_l.abs());
        }
    }

    fn finish(&self, step: Option<SensorStep>) -> Metrics {
        let n = self.n.max(1) as f64;
        Metrics {
            max_abs_error: self.max_abs,
            steady_error: self.steady,
            rms_error: (self.sum_sq / n).sqrt(),
            valve_saturation: self.saturated as f64 / n,
            observer_error: self.obs_a,
            observer_error_p_l: self.obs_l,
            steady_error_excl_edges: step.and(self.excl),
            steps: self.n,
            fault_steps: 0,
        }
    }
}

/// Metrics of recorded signals (the same definitions as the streaming ones): `t`, true `x`,
/// `x_d`, per-step saturation flags and observer errors.
pub fn metrics_of(
    t: &[f64],
    e: &[f64],
    saturated: &[bool],
    obs_a: &[f64],
    obs_l: &[f64],
    sensor_step: Option<SensorStep>,
    dt: f64,
) -> Metrics {
    let mut acc = MetricsAcc::new();
    let eps = 1e-9 * dt;
    for ((((&t, &e), &s), &a), &l) in t.iter().zip(e).zip(saturated).zip(obs_a).zip(obs_l) {
        acc.add(t, e, s, a, l, sensor_step, eps);
    }
    acc.finish(sensor_step)
}

/// Result of a closed-loop run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Recorded signals (when `RunSpec::record`).
    pub trace: Option<Trace>,
    /// Metrics of the run.
    pub metrics: Metrics,
}

fn non_finite(time: f64, signal: &'static str, value: f64) -> PneuError {
    PneuError::Simulation(SimulationError::NonFinite {
        time,
        signal,
        value,
    })
}

/// What the closed loop needs of a plant: sensor readings, the true signals it records,
/// and one period's step (with an optional sagging supply).
pub trait SimPlant {
    /// Mutable state of the plant.
    type State;
    /// The plant's valve (to record the commanded area).
    fn valve(&self) -> &crate::valve::Valve;
    /// At rest at `x0` in force balance.
    fn rest(&self, x0: f64) -> Result<Self::State, ParameterError>;
    /// Sensor readings `(x, p_v)` (may advance a noise generator held in the state).
    fn sense(&self, s: &mut Self::State) -> (f64, f64);
    /// True `(x, v, p_a, p_l)` (`p_l` the mean line pressure).
    fn truth(&self, s: &Self::State) -> (f64, f64, f64, f64);
    /// One control period with voltage `u`, supply at `p_s` when given.
    fn advance(
        &self,
        s: &mut Self::State,
        u: f64,
        dt: f64,
        p_s: Option<f64>,
    ) -> Result<(), SimulationError>;
}

impl SimPlant for LumpedPlant {
    type State = PlantState;
    fn valve(&self) -> &crate::valve::Valve {
        LumpedPlant::valve(self)
    }
    fn rest(&self, x0: f64) -> Result<PlantState, ParameterError> {
        self.rest_state(x0)
    }
    fn sense(&self, s: &mut PlantState) -> (f64, f64) {
        let m = self.measure(s);
        (m.x, m.p_v)
    }
    fn truth(&self, s: &PlantState) -> (f64, f64, f64, f64) {
        (s.x, s.v, s.p_a, s.p_l)
    }
    fn advance(
        &self,
        s: &mut PlantState,
        u: f64,
        dt: f64,
        p_s: Option<f64>,
    ) -> Result<(), SimulationError> {
        match p_s {
            Some(p_s) => self.step_with_supply(s, u, dt, p_s),
            None => self.step(s, u, dt),
        }
    }
}

/// Runs one closed loop: at each control instant the plant is measured, the controller
/// computes the voltage, the sample is recorded, and the plant is advanced one period with
/// that voltage held.
pub fn simulate(spec: &RunSpec) -> Result<RunResult, PneuError> {
    spec.validate()?;
    match spec.plant {
        PlantKind::Lumped => run_loop(spec, &LumpedPlant::new(spec.params, spec.integrator)?),
        PlantKind::HighFidelity => {
            run_loop(spec, &crate::hifi::HiFiPlant::new(spec.params, spec.hifi)?)
        }
    }
}

/// The closed loop of `simulate` on any plant.
pub fn run_loop<P: SimPlant>(spec: &RunSpec, plant: &P) -> Result<RunResult, PneuError> {
    let dt = spec.dt;
    let n = spec.steps();
    let ctrl = Controller::new(spec.params, spec.gains, spec.controller, dt)?;
    let mut cs = ctrl.initial_state(spec.observer_init)?;
    let mut ps = plant.rest(spec.reference.at(0, dt).x)?;
    let mut trace = spec.record.then(|| Trace::with_capacity(n));
    let mut acc = MetricsAcc::new();
    let eps = 1e-9 * dt;
    let faults = spec.faults;
    let step = faults.sensor_step;
    let mut x_held = f64::NAN;
    let mut u_held = crate::valve::U_NEUTRAL;
    let mut fault_steps = 0usize;

    // The reference of the next step is computed before the plant's (latency-bound) step,
    // so that the CPU overlaps the two.
    let mut r_next = spec.reference.at(0, dt);
    for k in 0..n {
        let t = k as f64 * dt;
        let r = r_next;
        let (x_sensor, p_v_sensor) = plant.sense(&mut ps);
        let (x, v, p_a, p_l) = plant.truth(&ps);
        let offset = match step {
            Some(s) if t >= s.start - eps && t < s.end - eps => s.offset,
            _ => 0.0,
        };
        let mut x_meas = x_sensor + offset;
        match faults.dropout {
            Some(w) if w.contains(t, eps) && x_held.is_finite() => x_meas = x_held,
            _ => x_held = x_meas,
        }
        let input = ControllerInput {
            x: x_meas,
            p_v: p_v_sensor,
            p_a,
            x_d: r.x,
            dx_d: r.dx,
            ddx_d: r.ddx,
        };
        let mut u = ctrl.step(&mut cs, &input);
        let (p_a_hat, p_l_hat) = match spec.controller {
            ControllerKind::Dsc => (cs.observer.p_a, cs.observer.p_l),
            // A single volume at the measured p_a: that is its estimate of both.
            ControllerKind::NoLineCompensation => (p_a, p_a),
        };
        for (signal, value) in [("p_a_hat", p_a_hat), ("p_l_hat", p_l_hat), ("q_d", cs.q_d)] {
            if !value.is_finite() {
                return Err(non_finite(t, signal, value));
            }
        }
        if cs.fault & crate::controller::fault::NUMERIC != 0 {
            return Err(non_finite(t, "controller", cs.q_d));
        }
        fault_steps += (cs.fault != 0) as usize;
        match faults.valve_stuck {
            Some(w) if w.contains(t, eps) => u = u_held,
            _ => u_held = u,
        }
        let a_u = plant.valve().area_from_voltage(u);
        acc.add(
            t,
            x - r.x,
            cs.saturated,
            p_a - p_a_hat,
            p_l - p_l_hat,
            step,
            eps,
        );
        if let Some(tr) = trace.as_mut() {
            tr.put(
                k,
                [
                    t, x, v, r.x, p_a, p_l, p_a_hat, p_l_hat, u, a_u, cs.b_hat, cs.F_f_hat,
                    cs.d_f_hat,
                ],
            );
        }
        let sag = match faults.supply_sag {
            Some((w, p_s)) if w.contains(t, eps) => Some(p_s),
            _ => None,
        };
        r_next = spec.reference.at(k + 1, dt);
        plant.advance(&mut ps, u, dt, sag)?;
    }
    let mut metrics = acc.finish(step);
    metrics.fault_steps = fault_steps;
    Ok(RunResult { trace, metrics })
}

/// Runs many closed loops on `workers` threads (all cores when `None`). Each run is
/// independent and deterministic, so the results equal serial runs bit for bit, in order.
pub fn simulate_many(
    specs: &[RunSpec],
    workers: Option<usize>,
) -> Vec<Result<RunResult, PneuError>> {
    let run = || specs.par_iter().map(simulate).collect::<Vec<_>>();
    match workers {
        Some(w) => match rayon::ThreadPoolBuilder::new()
            .num_threads(w.max(1))
            .build()
        {
            Ok(pool) => pool.install(run),
            Err(_) => specs.iter().map(simulate).collect(),
        },
        None => run(),
    }
}

/// Open-loop trace: `len(u) + 1` samples of time and state.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenLoopTrace {
    /// Times, s.
    pub t: Vec<f64>,
    /// Positions, m.
    pub x: Vec<f64>,
    /// Velocities, m/s.
    pub v: Vec<f64>,
    /// Chamber pressures, Pa.
    pub p_a: Vec<f64>,
    /// Line pressures, Pa.
    pub p_l: Vec<f64>,
}

/// Drives the plant with valve voltages `u` (each held for one period `dt`) from `state0`
/// (default: at rest at mid-stroke in force balance).
pub fn open_loop(
    params: PlantParams,
    integrator: Integrator,
    state0: Option<PlantState>,
    u: &[f64],
    dt: f64,
) -> Result<OpenLoopTrace, PneuError> {
    let plant = LumpedPlant::new(params, integrator)?;
    if !(dt.is_finite() && dt > 0.0 && dt <= 0.01) {
        return Err(ParameterError::new("dt", dt, "a period in (0, 0.01] s").into());
    }
    if let Some(i) = u
        .iter()
        .position(|v| !(v.is_finite() && (U_MIN..=U_MAX).contains(v)))
    {
        return Err(ParameterError::other(
            format!("u[{i}]"),
            format!("{}", u.get(i).copied().unwrap_or(f64::NAN)),
            format!("finite valve voltages in [{U_MIN}, {U_MAX}] V"),
        )
        .into());
    }
    let mut s = match state0 {
        Some(s) => {
            plant.validate_state(&s)?;
            s
        }
        None => plant.rest_state(0.0)?,
    };
    let cap = u.len() + 1;
    let mut out = OpenLoopTrace {
        t: Vec::with_capacity(cap),
        x: Vec::with_capacity(cap),
        v: Vec::with_capacity(cap),
        p_a: Vec::with_capacity(cap),
        p_l: Vec::with_capacity(cap),
    };
    let t0 = s.t;
    let mut push = |s: &PlantState, k: usize| {
        out.t.push(t0 + k as f64 * dt);
        out.x.push(s.x);
        out.v.push(s.v);
        out.p_a.push(s.p_a);
        out.p_l.push(s.p_l);
    };
    push(&s, 0);
    for (k, &uk) in u.iter().enumerate() {
        plant.step(&mut s, uk, dt)?;
        push(&s, k + 1);
    }
    Ok(out)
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
        let m = metrics_of(&t, &e, &sat, &oa, &ol, None, dt);
        assert_eq!(m.max_abs_error, 1e-3);
        assert_eq!(m.steady_error, Some(0.5e-3));
        let rms = ((10.0 * 1e-6 + 10.0 * 0.25e-6) / 20.0f64).sqrt();
        assert!((m.rms_error - rms).abs() < 1e-15);
        assert_eq!(m.valve_saturation, 0.1);
        assert_eq!(m.observer_error, Some(100.0));
        assert_eq!(m.observer_error_p_l, Some(7.0));
        assert_eq!(m.steady_error_excl_edges, None);
        // A short run has no steady window.
        let m = metrics_of(&t[..4], &e[..4], &sat[..4], &oa[..4], &ol[..4], None, dt);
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
        let m = metrics_of(&t, &e, &[false; 100], &z, &z, step, dt);
        assert_eq!(m.steady_error, Some(5e-3));
        assert_eq!(m.steady_error_excl_edges, Some(1e-3));
    }

    #[test]
    fn spec_validation_names_fields() {
        let mut s = RunSpec::new(Reference::sine());
        s.duration = -1.0;
        assert!(matches!(s.validate(), Err(e) if e.field == "duration"));
        let mut s = RunSpec::new(Reference::Sine {
            amplitude: 0.1,
            freq: 0.5,
        });
        s.duration = 1.0;
        assert!(matches!(s.validate(), Err(e) if e.field == "reference"));
        let r = Reference::sampled(vec![0.0; 100], vec![0.0; 100], vec![0.0; 100]).unwrap();
        let mut s = RunSpec::new(r);
        s.duration = 0.2;
        assert!(matches!(s.validate(), Err(e) if e.field == "duration"));
        assert!(PlantKind::from_name("rig").is_err());
    }

    #[test]
    fn open_loop_rejects_bad_voltages() {
        let p = PlantParams::default();
        let e = open_loop(p, Integrator::default(), None, &[5.0, 11.0], 1e-3).unwrap_err();
        assert!(matches!(e, PneuError::Parameter(e) if e.field == "u[1]"));
        let out = open_loop(p, Integrator::default(), None, &[5.0; 10], 1e-3).unwrap();
        assert_eq!(out.t.len(), 11);
    }
}
