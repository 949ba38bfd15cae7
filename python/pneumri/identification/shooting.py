"""Multiple shooting: the windows of a log simulated through the Rust core from the
states measured at their starts (``_Shooter``, what :func:`identify` minimises over), and
:func:`predict`, a model's window-by-window :class:`Prediction` of a log."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _core
from .._core import PlantParams, SimulationError
from ..validation import (
    error,
    hifi_options,
    integrator_spec,
    plant_params_arg,
    real_where,
    worker_count,
)
from .logs import load_log

#: Default residual weights, 1 / (the scale of one channel's error): about twice the
#: high-fidelity plant's sensor noise, so the weighted residual of a perfect model is
#: about 0.5 in every channel and the channels count alike.
DEFAULT_WEIGHTS = {"x": 1.0 / 1e-5, "p_v": 1.0 / 1e3, "p_a": 1.0 / 1e3}


@dataclass
class Prediction:
    """Multiple-shooting prediction of a log: each window of ``window`` s simulated from
    the state measured at its start. ``x``, ``p_v`` (and ``p_a``) are the predictions at
    the log's samples (NaN where not predicted: each window's first sample and the tail
    shorter than a window); ``rms`` the RMS error per channel (m, Pa)."""

    t: np.ndarray
    x: np.ndarray
    p_v: np.ndarray
    p_a: np.ndarray
    measured: dict[str, np.ndarray]
    window: float
    rms: dict[str, float]


def _savgol(y: np.ndarray, half: int, deriv: int, dt: float) -> np.ndarray:
    from scipy.signal import savgol_filter

    w = min(2 * half + 1, y.size - (1 - y.size % 2))
    return savgol_filter(y, w, 2, deriv=deriv, delta=dt, mode="interp")


#: Where the windows start (``identify(..., start=...)``): the measured state (a uniform line
#: at the measured ``p_v``), or the kinematic replay's state (one pass over the log); a
#: number is a kinematic burn-in of that many seconds before each window.
START_MODES = ("measured", "replay")

#: Time constant of the kinematic replay's correction toward the logged ``p_v``, s: slow
#: beside the line's transit (about 30 ms on 10 m) so that the waves are the model's, fast
#: beside a log's length so that a start far off (or a valve choked, whose inflow does not
#: feel the pressure) is forgotten; it filters the 200 Pa sensor noise to about 20 Pa.
REPLAY_TAU = 0.05

#: The log's first seconds that only settle the replay (10 correction time constants, 3 of
#: the 10 m line's first mode): no window starts before.
REPLAY_SETTLE = 0.5


def start_mode(start, plant: str):
    """The checked ``start`` of :func:`identify`/:func:`predict`: ``"measured"``,
    ``"replay"`` or a burn-in in s; None is ``"replay"`` on the high-fidelity plant and
    ``"measured"`` on the lumped one."""
    if start is None:
        return "replay" if plant == "high-fidelity" else "measured"
    if isinstance(start, str):
        if start not in START_MODES:
            raise error("start", start, f"one of {', '.join(START_MODES)}, or a burn-in in s")
        return start
    return real_where(
        "start", start, lambda v: 0.0 < v <= 10.0, "a burn-in in (0, 10] s, or a mode name"
    )


class _Shooter:
    """The windows of a log and their simulation for a parameter set."""

    def __init__(self, log, window, plant, hifi, weights, workers, integrator, start="measured"):
        self.log = log
        self.dt = float(log["t"][1] - log["t"][0])
        n = log["t"].size
        self.W = max(2, round(window / self.dt))
        if self.W >= n:
            raise error("window", window, f"a window shorter than the log ({n * self.dt:g} s)")
        # From the replay, the windows start once it has forgotten its own start.
        first = 0 if start == "measured" else round(REPLAY_SETTLE / self.dt)
        if first + self.W >= n:
            raise error(
                "window",
                window,
                f"a window that fits in the log ({n * self.dt:g} s) after the replay's "
                f"first {REPLAY_SETTLE:g} s",
            )
        self.starts = list(range(first, n - self.W, self.W))
        self.plant, self.hifi, self.integ = plant, hifi_options(hifi), integrator_spec(integrator)
        self.workers = workers
        self.u = np.ascontiguousarray(log["u"], dtype=np.float64)
        self.x0 = _savgol(log["x"], 10, 0, self.dt)
        self.v0 = _savgol(log["x"], 10, 1, self.dt)
        self.pv0 = _savgol(log["p_v"], 5, 0, self.dt)
        self.pa0 = _savgol(log["p_a"], 5, 0, self.dt) if "p_a" in log else None
        self.start = start
        # The kinematic replay's motion: one sample more than u (the last repeated).
        self.x_k = np.ascontiguousarray(np.append(self.x0, self.x0[-1]))
        self.v_k = np.ascontiguousarray(np.append(self.v0, self.v0[-1]))
        pv = np.asarray(log["p_v"], dtype=np.float64)
        self.pv_k = np.ascontiguousarray(np.append(pv, pv[-1]))
        self.channels = ["x", "p_v"] + (["p_a"] if "p_a" in log else [])
        self.weights = weights
        idx = np.concatenate([np.arange(k + 1, k + self.W + 1) for k in self.starts])
        self.idx = idx
        self.meas = {c: log[c][idx] for c in self.channels}

    def size(self, channels) -> int:
        """The length of the residual vector over ``channels``."""
        return sum(self.meas[c].size for c in channels if c in self.channels)

    def labels(self, channels) -> np.ndarray:
        """The window of each residual (the rows of :meth:`residual` over ``channels``)."""
        nw = len(self.starts)
        used = [c for c in channels if c in self.channels]
        return np.tile(np.repeat(np.arange(nw), self.W), len(used))

    def sparsity(self, n_global: int, channels) -> Any:
        """Jacobian sparsity of the residuals in (globals, one start offset per window):
        every row depends on the globals and on its own window's offset (built in
        ``O(rows x (n_global + 1))``, never densely)."""
        from scipy.sparse import coo_matrix

        nw = len(self.starts)
        lab = self.labels(channels)
        n = lab.size
        rows = np.concatenate([np.repeat(np.arange(n), n_global), np.arange(n)])
        cols = np.concatenate([np.tile(np.arange(n_global), n), n_global + lab])
        data = np.ones(rows.size, dtype=np.int8)
        return coo_matrix((data, (rows, cols)), shape=(n, n_global + nw)).tocsr()

    def state0(self, p: PlantParams, k: int) -> tuple[float, float, float, float]:
        half = p.L_c / 2
        x = float(min(max(self.x0[k], -half), half))
        v = float(self.v0[k])
        if abs(x) >= half - 1e-6:
            v = 0.0
        p_l = float(self.pv0[k])
        if self.pa0 is not None:
            p_a = float(self.pa0[k])
        else:
            a = p_l * p.A_l * p.D_l**2 / (32 * p.R * p.T_s * p.L_l * p.mu)
            rta = p.R * p.T_s * a
            p_a = p_l * rta / max(rta + p.A_a * v, 0.1 * rta)
        return (x, v, p_a, p_l)

    def run(self, p: PlantParams, offsets=None) -> dict[str, np.ndarray]:
        if offsets is None:
            offsets = np.zeros(len(self.starts))
        if self.start != "measured":
            return self._run_replay(p, offsets)

        states = []
        for k, dp in zip(self.starts, offsets):
            x, v, p_a, p_l = self.state0(p, k)
            states.append((x, v, p_a + float(dp), p_l + float(dp)))
        # One batched call of the core (GIL released once, windows over `workers` threads).
        x, p_v, p_a = _core.open_loop_windows(
            self.u,
            self.starts,
            self.W,
            states,
            p,
            self.dt,
            self.integ,
            plant=self.plant,
            hifi=self.hifi,
            workers=self.workers,
        )
        return {"x": x, "p_v": p_v, "p_a": p_a}

    def _run_replay(self, p: PlantParams, offsets) -> dict[str, np.ndarray]:
        """The windows started from the kinematic replay's state (``_core.line_state_windows``:
        the model's line and chamber driven by the logged ``u``, the piston moved along the
        smoothed logged ``x``), the chamber pressure moved by the window's offset."""
        if self.start == "replay":
            burn_in, init = None, [self.state0(p, 0)]
        else:
            burn_in = max(1, round(float(self.start) / self.dt))
            init = [self.state0(p, max(k - burn_in, 0)) for k in self.starts]
        x, p_v, p_a = _core.line_state_windows(
            self.u,
            self.x_k,
            self.v_k,
            self.pv_k,
            self.starts,
            self.W,
            init,
            p,
            self.dt,
            self.integ,
            plant=self.plant,
            hifi=self.hifi,
            workers=self.workers,
            burn_in=burn_in,
            offsets=[float(d) for d in offsets],
            tau=REPLAY_TAU,
        )
        return {"x": x, "p_v": p_v, "p_a": p_a}

    def residual(self, p: PlantParams, channels, offsets=None) -> np.ndarray:
        try:
            sim = self.run(p, offsets)
        except SimulationError:
            # A parameter set whose replay goes non-finite: a large, finite residual, so
            # the trust region shrinks away from it.
            return np.full(self.size(channels), 1e4)
        parts = [self.weights[c] * (sim[c] - self.meas[c]) for c in channels if c in self.channels]
        return np.concatenate(parts)


def _prediction(sh: _Shooter, p: PlantParams, offsets=None) -> Prediction:
    sim = sh.run(p, offsets)
    n = sh.log["t"].size
    out = {c: np.full(n, np.nan) for c in ("x", "p_v", "p_a")}
    for c, arr in out.items():
        arr[sh.idx] = sim[c]
    rms = {
        c: float(np.sqrt(np.mean((sim[c] - sh.meas[c]) ** 2)))
        for c in sh.channels
    }  # fmt: skip
    return Prediction(
        t=sh.log["t"],
        x=out["x"],
        p_v=out["p_v"],
        p_a=out["p_a"],
        measured={c: sh.log[c] for c in sh.channels},
        window=sh.W * sh.dt,
        rms=rms,
    )


def predict(
    log: Any,
    *,
    params: PlantParams | Mapping[str, float] | None = None,
    window: float = 1.0,
    plant: str = "lumped",
    hifi: Mapping[str, float] | None = None,
    workers: int | None = None,
) -> Prediction:
    """A model's multiple-shooting prediction of ``log``: windows of ``window`` s, each
    simulated open loop from the state measured at its start (as :func:`identify` does),
    with the RMS error per channel. A window as long as the log is a plain open-loop
    replay (which drifts on closed-loop logs: see the module docstring)."""
    data = load_log(log)
    params = plant_params_arg("params", params) or PlantParams()
    window = real_where(
        "window", window, lambda v: 0.01 <= v <= 100, "a window length in [0.01, 100] s"
    )
    sh = _Shooter(
        data, window, plant, None if hifi is None else dict(hifi), DEFAULT_WEIGHTS,
        worker_count(workers), None,
    )  # fmt: skip
    return _prediction(sh, params)
