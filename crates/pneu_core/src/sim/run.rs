//! The closed loop on any plant, batches of runs in parallel, and open-loop replays.

use super::metrics::{MetricsAcc, PressureError};
use super::{Metrics, RunSpec, Trace, Warnings};
use crate::controller::line_preview::LINE_HISTORY;
use crate::controller::{Controller, ControllerInput, ControllerKind, LawState, ReferenceAhead};
use crate::error::{ParameterError, PneuError, SimulationError};
use crate::integrator::Integrator;
use crate::params::PlantParams;
use crate::plant::{AnyPlant, LumpedPlant, Plant, PlantState, PlantVisitor};
use crate::reference::{RefSample, Reference};
use crate::scenario::check_dt;
use crate::valve::{U_MAX, U_MIN};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// Control steps between two looks at a run's cancel flag (a relaxed atomic load).
const CANCEL_EVERY: usize = 256;
/// Plant substeps between two looks at the cancel flag, whatever the control steps: a
/// stiff high-fidelity plant takes up to 100000 substeps in one period (seconds of
/// computing), so the flag is also read after every period that brings the substeps since
/// the last look past this (a Ctrl-C is then seen within about this many substeps).
const CANCEL_SUBSTEPS: u64 = 20_000;

/// When to look at the cancel flag: every [`CANCEL_EVERY`] control steps, and after
/// [`CANCEL_SUBSTEPS`] plant substeps.
struct CancelPoll {
    substeps: u64,
}

impl CancelPoll {
    fn new() -> Self {
        Self { substeps: 0 }
    }
    /// Whether to look now, at control step `k`.
    fn due(&mut self, k: usize) -> bool {
        if k % CANCEL_EVERY == 0 || self.substeps >= CANCEL_SUBSTEPS {
            self.substeps = 0;
            true
        } else {
            false
        }
    }
    fn add(&mut self, info: &crate::plant::StepInfo) {
        self.substeps = self.substeps.saturating_add(u64::from(info.substeps));
    }
}

/// A flag that is never set: the runs of the plain entry points.
static NEVER: AtomicBool = AtomicBool::new(false);

/// Result of a closed-loop run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Recorded signals (when `RunSpec::record`).
    pub trace: Option<Trace>,
    /// Metrics of the run.
    pub metrics: Metrics,
    /// Counters of numerical trouble (substep cap hits) and the integrator's work.
    pub warnings: Warnings,
}

fn non_finite(time: f64, signal: &'static str, value: f64) -> PneuError {
    PneuError::Simulation(SimulationError::NonFinite {
        time,
        signal,
        value,
    })
}

/// Runs one closed loop: at each control instant the plant is measured, the controller
/// computes the voltage, the sample is recorded, and the plant is advanced one period with
/// that voltage held.
pub fn simulate(spec: &RunSpec) -> Result<RunResult, PneuError> {
    simulate_cancellable(spec, &NEVER)
}

/// [`simulate`] that stops with [`PneuError::Interrupted`] soon after `cancel` is set
/// (it is read every few hundred control steps).
pub fn simulate_cancellable(spec: &RunSpec, cancel: &AtomicBool) -> Result<RunResult, PneuError> {
    spec.validate()?;
    let plant = AnyPlant::new(spec.plant, spec.params, spec.hifi, spec.integrator)?;
    struct Run<'a>(&'a RunSpec, &'a AtomicBool);
    impl PlantVisitor for Run<'_> {
        type Output = Result<RunResult, PneuError>;
        fn visit<P: Plant + Sync>(self, plant: &P) -> Self::Output
        where
            P::State: Send + Sync,
        {
            run_loop_cancellable(self.0, plant, self.1)
        }
    }
    plant.visit(Run(spec, cancel))
}

/// The closed loop of `simulate` on any plant (the spec's `plant`, `hifi` and
/// `integrator` are the caller's business here: `plant` is what runs). The controller
/// is built from the spec's controller model ([`RunSpec::controller_model`]).
pub fn run_loop<P: Plant>(spec: &RunSpec, plant: &P) -> Result<RunResult, PneuError> {
    run_loop_cancellable(spec, plant, &NEVER)
}

/// Samples of a reference by index, each evaluated once: a ring of the last
/// [`RefWindow::LEN`] samples evaluated (`Reference::at(k, dt)` is a function of `k`
/// alone, so a sample read back is the one evaluated, bit for bit). An index older than
/// the ring is evaluated again (a preview longer than the ring: correct, only slower).
struct RefWindow<'a> {
    reference: &'a Reference,
    dt: f64,
    ring: [RefSample; RefWindow::LEN],
    /// The next index to evaluate: the ring holds `[next - LEN, next)`.
    next: usize,
}

impl<'a> RefWindow<'a> {
    /// Capacity, samples (a power of two): 1.024 s of preview at 1 ms.
    const LEN: usize = 1024;

    fn new(reference: &'a Reference, dt: f64) -> Self {
        Self {
            reference,
            dt,
            ring: [RefSample {
                x: 0.0,
                dx: 0.0,
                ddx: 0.0,
            }; Self::LEN],
            next: 0,
        }
    }

    /// The sample at index `k`.
    #[inline(always)]
    fn at(&mut self, k: usize) -> RefSample {
        if k >= self.next {
            // Jump ahead (the first call, a long preview) without evaluating the gap.
            self.next = self.next.max(k.saturating_sub(Self::LEN - 1));
            while self.next <= k {
                let sample = self.reference.at(self.next, self.dt);
                if let Some(slot) = self.ring.get_mut(self.next % Self::LEN) {
                    *slot = sample;
                }
                self.next += 1;
            }
        } else if k + Self::LEN < self.next {
            return self.reference.at(k, self.dt);
        }
        match self.ring.get(k % Self::LEN) {
            Some(sample) => *sample,
            None => self.reference.at(k, self.dt),
        }
    }
}

/// [`run_loop`] that stops with [`PneuError::Interrupted`] soon after `cancel` is set.
pub fn run_loop_cancellable<P: Plant>(
    spec: &RunSpec,
    plant: &P,
    cancel: &AtomicBool,
) -> Result<RunResult, PneuError> {
    let dt = spec.dt;
    let n = spec.steps();
    let ctrl = Controller::new(spec.controller_model(), spec.gains, spec.controller, dt)?;
    let mut cs = ctrl.initial_state(spec.observer_init)?;
    let mut ps = plant.rest_state(spec.reference.at(0, dt).x)?;
    let mut trace = match spec.record {
        true => Some(Trace::try_with_len(
            super::trace::signals(spec.controller),
            n,
            spec.duration,
        )?),
        false => None,
    };
    // The true p_a of the last samples, for the error of the line-preview law's
    // reconstruction (which estimates p_a `est_delay` ago).
    let rec_delay = ctrl.reconstruction_delay();
    let ahead_steps = ctrl.preview_steps();
    let mut p_a_past = [f64::NAN; LINE_HISTORY + 1];
    let mut acc = MetricsAcc::new();
    let eps = 1e-9 * dt;
    let faults = spec.faults;
    let step = faults.sensor_step;
    let mut x_held = f64::NAN;
    let mut u_held = crate::valve::U_NEUTRAL;
    let mut fault_steps = 0usize;
    let mut warnings = Warnings::default();

    // The reference of the next step is computed before the plant's (latency-bound) step,
    // so that the CPU overlaps the two. Every sample is evaluated once, at the furthest
    // index a step reads, and read back from the window at the nearer ones.
    let mut window = RefWindow::new(&spec.reference, dt);
    let mut r_next = window.at(0);
    let mut poll = CancelPoll::new();
    for k in 0..n {
        let t = k as f64 * dt;
        if poll.due(k) && cancel.load(Ordering::Relaxed) {
            return Err(PneuError::Interrupted { time: t });
        }
        let r = r_next;
        let sensed = plant.measure(&mut ps);
        let (x_sensor, p_v_sensor) = (sensed.x, sensed.p_v);
        let truth = plant.truth(&ps);
        let (x, v, p_a, p_l) = (truth.x, truth.v, truth.p_a, truth.p_l);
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
        // The reference is known: a law that previews it reads it ahead.
        let mut u = match ahead_steps {
            Some((n_p, n_f)) => {
                let friction = window.at(k + n_f);
                let ahead = ReferenceAhead {
                    preview: window.at(k + n_p),
                    friction,
                };
                ctrl.step_ahead(&mut cs, &input, &ahead)
            }
            None => ctrl.step(&mut cs, &input),
        };
        let cmd = cs.frame.command;
        if !cmd.q_d.is_finite() {
            return Err(non_finite(t, "q_d", cmd.q_d));
        }
        if cs.fault() & crate::controller::fault::NUMERIC != 0 {
            return Err(non_finite(t, "controller", cmd.q_d));
        }
        fault_steps += (cs.fault() != 0) as usize;
        match faults.valve_stuck {
            Some(w) if w.contains(t, eps) => u = u_held,
            _ => u_held = u,
        }
        acc.add_command(t, u, dt, eps);
        let a_u = plant.valve().area_from_voltage(u);
        let (b_hat, f_f_hat, d_f_hat) = cs.estimates();
        match &cs.law {
            LawState::Dsc(s) => {
                let (p_a_hat, p_l_hat) = match spec.controller {
                    // A single volume at the measured p_a: that is its estimate of both.
                    ControllerKind::NoLineCompensation => (p_a, p_a),
                    _ => (s.observer.p_a, s.observer.p_l),
                };
                for (signal, value) in [("p_a_hat", p_a_hat), ("p_l_hat", p_l_hat)] {
                    if !value.is_finite() {
                        return Err(non_finite(t, signal, value));
                    }
                }
                let pressure = PressureError::Observer(p_a - p_a_hat, p_l - p_l_hat);
                acc.add(t, x - r.x, cmd.saturated, pressure, step, eps);
                if let Some(tr) = trace.as_mut() {
                    let row = [
                        t, x, v, r.x, p_a, p_l, p_a_hat, p_l_hat, u, a_u, b_hat, f_f_hat, d_f_hat,
                        x_meas, p_v_sensor,
                    ];
                    tr.put(k, &row);
                }
            }
            LawState::LinePreview(s) => {
                let p_a_rec = s.p_a_rec;
                if !p_a_rec.is_finite() {
                    return Err(non_finite(t, "p_a_rec", p_a_rec));
                }
                let len = p_a_past.len();
                if let Some(slot) = p_a_past.get_mut(k % len) {
                    *slot = p_a;
                }
                let pressure = match rec_delay {
                    Some(d) if k >= d && cs.fault() == 0 => p_a_past
                        .get((k - d) % len)
                        .map_or(PressureError::None, |p| {
                            PressureError::Reconstruction(p - p_a_rec)
                        }),
                    _ => PressureError::None,
                };
                acc.add(t, x - r.x, cmd.saturated, pressure, step, eps);
                if let Some(tr) = trace.as_mut() {
                    let row = [
                        t, x, v, r.x, p_a, p_l, p_a_rec, u, a_u, b_hat, f_f_hat, d_f_hat, x_meas,
                        p_v_sensor,
                    ];
                    tr.put(k, &row);
                }
            }
        }
        let sag = match faults.supply_sag {
            Some((w, p_s)) if w.contains(t, eps) => Some(p_s),
            _ => None,
        };
        r_next = window.at(k + 1);
        let Some(info) = plant.step_cancellable(&mut ps, u, dt, sag, cancel)? else {
            return Err(PneuError::Interrupted { time: t });
        };
        poll.add(&info);
        warnings.add(info);
    }
    let mut metrics = acc.finish(step);
    metrics.fault_steps = fault_steps;
    Ok(RunResult {
        trace,
        metrics,
        warnings,
    })
}

/// Runs many closed loops on `workers` threads (all cores when `None`). Each run is
/// independent and deterministic, so the results equal serial runs bit for bit, in order.
/// The threads are bounded by the work and the machine: at most one per run and one per
/// core, whatever `workers` asks for.
pub fn simulate_many(
    specs: &[RunSpec],
    workers: Option<usize>,
) -> Vec<Result<RunResult, PneuError>> {
    simulate_many_cancellable(specs, workers, &NEVER)
}

/// [`simulate_many`] whose runs stop with [`PneuError::Interrupted`] soon after `cancel`
/// is set (runs not yet started stop at once).
pub fn simulate_many_cancellable(
    specs: &[RunSpec],
    workers: Option<usize>,
    cancel: &AtomicBool,
) -> Vec<Result<RunResult, PneuError>> {
    let one = |s: &RunSpec| simulate_cancellable(s, cancel);
    let run = || specs.par_iter().map(one).collect::<Vec<_>>();
    match workers {
        Some(w) => {
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            let threads = w.min(specs.len()).min(cores).max(1);
            if threads == 1 {
                return specs.iter().map(one).collect();
            }
            match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
                Ok(pool) => pool.install(run),
                Err(_) => specs.iter().map(one).collect(),
            }
        }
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
    /// Line pressures, Pa (the mean over the line's nodes on the high-fidelity plant).
    pub p_l: Vec<f64>,
    /// Valve-port pressures, Pa (true values; `p_l` on the lumped plant).
    pub p_v: Vec<f64>,
    /// Position sensor readings, m (the true position on the lumped plant).
    pub x_sensor: Vec<f64>,
    /// Valve-port pressure sensor readings, Pa (exact on the lumped plant).
    pub p_v_sensor: Vec<f64>,
    /// Counters of numerical trouble over the replay.
    pub warnings: Warnings,
}

/// Drives the lumped plant with valve voltages `u` (each held for one period `dt`) from
/// `state0` (default: at rest at mid-stroke in force balance); see [`open_loop_plant`].
pub fn open_loop(
    params: PlantParams,
    integrator: Integrator,
    state0: Option<PlantState>,
    u: &[f64],
    dt: f64,
) -> Result<OpenLoopTrace, PneuError> {
    open_loop_cancellable(params, integrator, state0, u, dt, &NEVER)
}

/// [`open_loop`] that stops with [`PneuError::Interrupted`] soon after `cancel` is set.
pub fn open_loop_cancellable(
    params: PlantParams,
    integrator: Integrator,
    state0: Option<PlantState>,
    u: &[f64],
    dt: f64,
    cancel: &AtomicBool,
) -> Result<OpenLoopTrace, PneuError> {
    let plant = LumpedPlant::new(params, integrator)?;
    let s = match state0 {
        Some(s) => {
            plant.validate_state(&s)?;
            s
        }
        None => plant.rest_state(0.0)?,
    };
    open_loop_plant_cancellable(&plant, s, u, dt, cancel)
}

/// Drives any plant with valve voltages `u` (each held for one period `dt`) from `state0`:
/// `len(u) + 1` samples of the true signals and of the sensor readings, the sensors read
/// once per sample as the closed loop reads them (so a replay of a run's voltages from
/// the run's start state reproduces its plant trajectory and noise).
pub fn open_loop_plant<P: Plant>(
    plant: &P,
    state0: P::State,
    u: &[f64],
    dt: f64,
) -> Result<OpenLoopTrace, PneuError> {
    open_loop_plant_cancellable(plant, state0, u, dt, &NEVER)
}

/// [`open_loop_plant`] that stops with [`PneuError::Interrupted`] soon after `cancel` is
/// set.
pub fn open_loop_plant_cancellable<P: Plant>(
    plant: &P,
    state0: P::State,
    u: &[f64],
    dt: f64,
    cancel: &AtomicBool,
) -> Result<OpenLoopTrace, PneuError> {
    check_dt("dt", dt)?;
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
    let mut s = state0;
    let cap = u.len() + 1;
    let mut out = OpenLoopTrace {
        t: Vec::new(),
        x: Vec::new(),
        v: Vec::new(),
        p_a: Vec::new(),
        p_l: Vec::new(),
        p_v: Vec::new(),
        x_sensor: Vec::new(),
        p_v_sensor: Vec::new(),
        warnings: Warnings::default(),
    };
    for column in [
        &mut out.t,
        &mut out.x,
        &mut out.v,
        &mut out.p_a,
        &mut out.p_l,
        &mut out.p_v,
        &mut out.x_sensor,
        &mut out.p_v_sensor,
    ] {
        column.try_reserve_exact(cap).map_err(|_| {
            ParameterError::other(
                "u",
                format!("{} samples", u.len()),
                "a replay whose 8 output arrays fit in memory",
            )
        })?;
    }
    let record = |out: &mut OpenLoopTrace, s: &mut P::State, k: usize, t0: f64| {
        let m = plant.measure(s);
        let tr = plant.truth(s);
        out.t.push(t0 + k as f64 * dt);
        out.x.push(tr.x);
        out.v.push(tr.v);
        out.p_a.push(tr.p_a);
        out.p_l.push(tr.p_l);
        out.p_v.push(tr.p_v);
        out.x_sensor.push(m.x);
        out.p_v_sensor.push(m.p_v);
    };
    let t0 = plant.time(&s);
    record(&mut out, &mut s, 0, t0);
    let mut poll = CancelPoll::new();
    for (k, &uk) in u.iter().enumerate() {
        if poll.due(k) && cancel.load(Ordering::Relaxed) {
            return Err(PneuError::Interrupted {
                time: t0 + k as f64 * dt,
            });
        }
        let Some(info) = plant.step_cancellable(&mut s, uk, dt, None, cancel)? else {
            return Err(PneuError::Interrupted {
                time: t0 + k as f64 * dt,
            });
        };
        poll.add(&info);
        out.warnings.add(info);
        record(&mut out, &mut s, k + 1, t0);
    }
    Ok(out)
}

/// The three columns of [`open_loop_windows`]: true `x`, `p_v`, `p_a`.
pub type WindowColumns = (Vec<f64>, Vec<f64>, Vec<f64>);

/// Replays `window` steps of the voltage log `u` from each start index of `starts`, each
/// from its state of `states` (`(x, v, p_a, p_l)`, as [`AnyPlant::start_state`]), on
/// `plant`: the open-loop windows of multiple shooting (`pneumri.identify`). Returns the
/// true `(x, p_v, p_a)` at the `window` samples after each start, window after window
/// (`starts.len() * window` values each). The windows are independent: they run on
/// `workers` threads (`None`: the cores; never more than windows) in contiguous chunks,
/// and the result is the same for any number of threads. Stops with
/// [`PneuError::Interrupted`] soon after `cancel` is set.
#[allow(clippy::too_many_arguments)]
pub fn open_loop_windows(
    plant: &AnyPlant,
    states: &[(f64, f64, f64, f64)],
    u: &[f64],
    starts: &[usize],
    window: usize,
    dt: f64,
    workers: Option<usize>,
    cancel: &AtomicBool,
) -> Result<WindowColumns, PneuError> {
    if states.len() != starts.len() {
        return Err(ParameterError::other(
            "states",
            format!("{} states", states.len()),
            format!("one state per start ({})", starts.len()),
        )
        .into());
    }
    check_windows(u.len(), starts, window)?;
    let workers = window_workers(workers, starts.len())?;
    let s0 = states
        .iter()
        .map(|&s| plant.start_state(Some(s), 0.0))
        .collect::<Result<Vec<_>, _>>()?;
    // The replay runs on the `AnyPlant`: its match per period is negligible beside a
    // period's substeps.
    replay_windows(plant, &s0, u, starts, window, dt, workers, cancel)
}

/// Checks the windows of a replay: `window` >= 1 samples of `u` (`n_u` of them) after
/// every start.
pub(super) fn check_windows(n_u: usize, starts: &[usize], window: usize) -> Result<(), PneuError> {
    if window == 0 {
        return Err(ParameterError::other("window", "0", "at least 1 step").into());
    }
    if let Some(i) = starts.iter().position(|&k| k.saturating_add(window) > n_u) {
        return Err(ParameterError::other(
            format!("starts[{i}]"),
            format!("{}", starts.get(i).copied().unwrap_or(0)),
            format!("a start with {window} samples of u after it ({n_u} in u)"),
        )
        .into());
    }
    Ok(())
}

/// The threads of a replay of `n` windows: `workers` (None: the cores), never more than
/// windows; 0 is refused.
pub(super) fn window_workers(workers: Option<usize>, n: usize) -> Result<usize, PneuError> {
    let w = match workers {
        Some(0) => return Err(ParameterError::other("workers", "0", "None or an int >= 1").into()),
        Some(w) => w,
        None => std::thread::available_parallelism().map_or(1, |w| w.get()),
    };
    Ok(w.min(n.max(1)))
}

/// The windows of [`open_loop_windows`] on `plant`, split into `workers` contiguous chunks.
#[allow(clippy::too_many_arguments)]
pub(super) fn replay_windows<P>(
    pl: &P,
    states: &[P::State],
    u: &[f64],
    starts: &[usize],
    window: usize,
    dt: f64,
    workers: usize,
    cancel: &AtomicBool,
) -> Result<WindowColumns, PneuError>
where
    P: Plant + Sync,
    P::State: Send + Sync,
{
    let one = |i: usize| -> Result<WindowColumns, PneuError> {
        let (Some(&k), Some(s0)) = (starts.get(i), states.get(i)) else {
            return Ok((Vec::new(), Vec::new(), Vec::new()));
        };
        let seg = u.get(k..k + window).unwrap_or(&[]);
        let tr = open_loop_plant_cancellable(pl, s0.clone(), seg, dt, cancel)?;
        let tail = |v: Vec<f64>| v.get(1..).map(<[f64]>::to_vec).unwrap_or_default();
        Ok((tail(tr.x), tail(tr.p_v), tail(tr.p_a)))
    };
    let n = starts.len();
    let chunk = n.div_ceil(workers.max(1)).max(1);
    let parts: Vec<Result<Vec<WindowColumns>, PneuError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..n)
            .step_by(chunk)
            .map(|lo| {
                let one = &one;
                scope.spawn(move || (lo..(lo + chunk).min(n)).map(one).collect())
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(ParameterError::other("windows", "a replay", "no panic").into())
                })
            })
            .collect()
    });
    let (mut x, mut p_v, mut p_a) = (
        Vec::with_capacity(n * window),
        Vec::with_capacity(n * window),
        Vec::with_capacity(n * window),
    );
    for part in parts {
        for (a, b, c) in part? {
            x.extend(a);
            p_v.extend(b);
            p_a.extend(c);
        }
    }
    Ok((x, p_v, p_a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrator::Integrator;
    use crate::params::PlantParams;

    #[test]
    fn a_set_cancel_flag_stops_runs() {
        let spec = RunSpec::new(crate::reference::Reference::sine());
        let cancel = AtomicBool::new(true);
        let e = simulate_cancellable(&spec, &cancel).unwrap_err();
        assert!(matches!(e, PneuError::Interrupted { time } if time == 0.0));
        let many = simulate_many_cancellable(&[spec.clone(), spec], Some(2), &cancel);
        assert!(many
            .iter()
            .all(|r| matches!(r, Err(PneuError::Interrupted { .. }))));
    }

    #[test]
    fn workers_are_bounded_by_the_work() {
        let mut spec = RunSpec::new(crate::reference::Reference::sine());
        spec.duration = 0.01;
        // A million workers asked for two runs: two threads, the same results.
        let many = simulate_many(&[spec.clone(), spec.clone()], Some(1_000_000));
        let one = simulate(&spec).unwrap();
        assert!(many.iter().all(|r| r.as_ref().unwrap() == &one));
    }

    /// The reference window reads back exactly what `Reference::at` gives for any pattern
    /// of indices: ahead and behind in a period, a jump past the ring, an index older than
    /// the ring (evaluated again), on an analytic and a piecewise reference.
    #[test]
    fn the_reference_window_returns_every_sample_bit_for_bit() {
        use crate::reference::Reference;
        let dt = 1e-3;
        for reference in [Reference::sine(), Reference::smooth_square()] {
            let mut w = RefWindow::new(&reference, dt);
            let mut check = |k: usize| assert_eq!(w.at(k), reference.at(k, dt), "index {k}");
            for k in 0..3000 {
                check(k + 43);
                check(k + 70);
                check(k);
                check(k + 1);
            }
            // A jump far past the ring, then back into it and behind it.
            for k in [
                10_000,
                9_990,
                10_000 - RefWindow::LEN + 1,
                10_000 - RefWindow::LEN,
                5,
                10_001,
            ] {
                check(k);
            }
        }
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

#[cfg(test)]
mod cancel_tests {
    use super::*;

    /// The cancel flag is read every CANCEL_EVERY control steps, and also after any step
    /// that brings the substeps since the last look to CANCEL_SUBSTEPS: a period of
    /// 100000 substeps is followed by a look.
    #[test]
    fn the_flag_is_read_after_many_substeps() {
        let mut poll = CancelPoll::new();
        assert!(poll.due(0));
        let small = crate::plant::StepInfo {
            substeps: 2,
            capped: false,
        };
        let big = crate::plant::StepInfo {
            substeps: 100_000,
            capped: true,
        };
        let looks = (1..CANCEL_EVERY)
            .filter(|&k| {
                poll.add(&small);
                poll.due(k)
            })
            .count();
        assert_eq!(looks, 0);
        for k in 1..5 {
            poll.add(&big);
            assert!(poll.due(CANCEL_EVERY + k), "after a stiff period {k}");
        }
    }
}
