//! Windows of a log started from the line's state, not from a uniform line: the model's
//! line and chamber driven by the logged valve command while the piston is moved along the
//! logged motion (a *kinematic replay*), the state at each window's start taken from it,
//! then each window simulated free ([`line_state_windows`]). On the distributed line the
//! waves in flight at a window's start carry a pressure the valve-end reading does not
//! show; a uniform line at the measured `p_v` misses them. The replay is an open-loop
//! observer of the pneumatic states: its error from a wrong start decays with the line's
//! own damping (the first mode's time constant, about 0.15 s on the 10 m line) but its mass
//! error decays only through the valve's pressure dependence, which a choked inflow does
//! not have: so the replay is corrected by the logged valve-port pressure, every pressure
//! of the line and chamber moved by `dt / tau` of the difference between the logged `p_v`
//! and the model's each period (a Luenberger correction of the line's mean level; the
//! waves' shape is the model's).

use std::sync::atomic::{AtomicBool, Ordering};

use super::run::{check_windows, replay_windows, window_workers, WindowColumns};
use crate::error::{ParameterError, PneuError};
use crate::plant::{AnyPlant, AnyState, Plant};

/// How the replay reaches each window's start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Replay {
    /// One kinematic pass from the log's first sample (started from `init[0]`): every
    /// window starts from the state the whole log before it leads to.
    Continuous,
    /// A kinematic burn-in of this many samples before each window (started from
    /// `init[i]` at sample `starts[i] - burn_in`, clamped to the log's start).
    BurnIn(usize),
}

/// A checked index of `what`.
fn at(v: &[f64], k: usize, what: &str) -> Result<f64, PneuError> {
    v.get(k).copied().ok_or_else(|| {
        ParameterError::other(what, format!("{} samples", v.len()), format!("sample {k}")).into()
    })
}

/// The logged signals a kinematic replay follows: `u` per period, the (smoothed) `x`, `v`
/// and the logged `p_v`, one sample more each; `gain` the share `dt / tau` of the `p_v`
/// difference applied per period (0: none).
struct Follow<'a> {
    u: &'a [f64],
    x: &'a [f64],
    v: &'a [f64],
    p_v: &'a [f64],
    gain: f64,
}

impl Follow<'_> {
    /// Drives `s` from sample `from` to sample `to` (exclusive) with the logged command,
    /// the piston set to the logged motion before every period and the pressures
    /// corrected toward the logged `p_v`; returns the state at `to` with the piston at
    /// the logged motion there.
    fn replay(
        &self,
        pl: &AnyPlant,
        mut s: AnyState,
        from: usize,
        to: usize,
        dt: f64,
        cancel: &AtomicBool,
    ) -> Result<AnyState, PneuError> {
        for k in from..to {
            if k % 1000 == 0 && cancel.load(Ordering::Relaxed) {
                return Err(PneuError::Interrupted { time: pl.time(&s) });
            }
            self.correct(pl, &mut s, k)?;
            pl.step(&mut s, at(self.u, k, "u")?, dt)?;
        }
        self.correct(pl, &mut s, to)?;
        Ok(s)
    }

    fn correct(&self, pl: &AnyPlant, s: &mut AnyState, k: usize) -> Result<(), PneuError> {
        s.set_motion(pl.params(), at(self.x, k, "x")?, at(self.v, k, "v")?);
        if self.gain > 0.0 {
            let e = at(self.p_v, k, "p_v")? - pl.truth(s).p_v;
            s.shift_pressures(self.gain * e);
        }
        Ok(())
    }
}

/// The windows of a log (as [`open_loop_windows`](super::open_loop_windows): `window`
/// samples of `u` from each of `starts`, the true `x`, `p_v`, `p_a` after each step),
/// each started from the kinematic replay's state at its start (see the module), with the
/// chamber pressure moved by `offsets[i]` (Pa; none when `offsets` is empty). `x`, `v`,
/// `p_v`: the logged (smoothed) position and velocity and the logged valve-port pressure,
/// one per sample of `u` and one more; `tau`: the time constant (s) of the replay's
/// pressure correction toward the logged `p_v` (0: none); `init`: the replay's start
/// states `(x, v, p_a, p_l)` (one for [`Replay::Continuous`], one per window for
/// [`Replay::BurnIn`]).
#[allow(clippy::too_many_arguments)]
pub fn line_state_windows(
    plant: &AnyPlant,
    u: &[f64],
    x: &[f64],
    v: &[f64],
    p_v: &[f64],
    tau: f64,
    starts: &[usize],
    window: usize,
    init: &[(f64, f64, f64, f64)],
    replay: Replay,
    offsets: &[f64],
    dt: f64,
    workers: Option<usize>,
    cancel: &AtomicBool,
) -> Result<WindowColumns, PneuError> {
    let n = u.len();
    if x.len() != n + 1 || v.len() != n + 1 || p_v.len() != n + 1 {
        return Err(ParameterError::other(
            "x, v, p_v",
            format!("{}, {} and {} samples", x.len(), v.len(), p_v.len()),
            format!("one more sample than u ({})", n + 1),
        )
        .into());
    }
    if !(tau == 0.0 || (tau.is_finite() && tau >= dt)) {
        return Err(ParameterError::other("tau", format!("{tau}"), "0 or >= dt s").into());
    }
    let follow = Follow {
        u,
        x,
        v,
        p_v,
        gain: if tau > 0.0 { dt / tau } else { 0.0 },
    };
    check_windows(n, starts, window)?;
    if starts.windows(2).any(|w| w.first() >= w.get(1)) {
        return Err(ParameterError::other("starts", "not increasing", "increasing").into());
    }
    if !offsets.is_empty() && offsets.len() != starts.len() {
        return Err(ParameterError::other(
            "offsets",
            format!("{} offsets", offsets.len()),
            format!("none or one per start ({})", starts.len()),
        )
        .into());
    }
    if let Some(d) = offsets.iter().find(|d| !d.is_finite()) {
        return Err(ParameterError::other("offsets", format!("{d}"), "finite Pa").into());
    }
    let need = match replay {
        Replay::Continuous => 1,
        Replay::BurnIn(_) => starts.len(),
    };
    if init.len() != need {
        return Err(ParameterError::other(
            "init",
            format!("{} states", init.len()),
            format!("{need} (one per replay start)"),
        )
        .into());
    }
    let mut s0 = Vec::with_capacity(starts.len());
    match replay {
        Replay::Continuous => {
            let mut s = plant.start_state(init.first().copied(), 0.0)?;
            let mut k0 = 0;
            for &k in starts {
                s = follow.replay(plant, s, k0, k, dt, cancel)?;
                s0.push(s.clone());
                k0 = k;
            }
        }
        Replay::BurnIn(b) => {
            for (&k, &st) in starts.iter().zip(init) {
                let s = plant.start_state(Some(st), 0.0)?;
                s0.push(follow.replay(plant, s, k.saturating_sub(b), k, dt, cancel)?);
            }
        }
    }
    for (s, &d) in s0.iter_mut().zip(offsets) {
        s.add_chamber_pressure(d);
    }
    let workers = window_workers(workers, starts.len())?;
    replay_windows(plant, &s0, u, starts, window, dt, workers, cancel)
}
