"""System identification: from a rig's log to the ``PlantParams`` of its model.

Three parts (docs/identification.md walks through them):

- :func:`excitation` designs what to send to the rig: valve voltages for open-loop
  pressure tests (``"steps"``, ``"chirp"``, ``"multisine"``) and references for a
  closed-loop log (``"ramps"``, ``"closed-loop"``), each with its stated guarantees.
- :func:`simulate_log` records such a log on a simulated plant (the rehearsal of a rig
  session, and what the tests fit), with the high-fidelity plant's sensor noise.
- :func:`identify` fits chosen ``PlantParams`` fields to a log of ``t, u, x, p_v`` (and
  ``p_a`` where a test bench has that sensor) by **multiple shooting**: the log is cut into
  short windows (0.25 s by default), each window is simulated through the Rust core from
  the state measured at its start, and ``scipy.optimize.least_squares`` minimises the
  weighted prediction errors of ``x`` and ``p_v`` over all windows.

Why multiple shooting: open loop, this piston is nearly neutrally stable (chamber A is a
small volume behind a large line, a weak gas spring), so a replay of a whole closed-loop
log's voltages (output error) drifts to an end stop within seconds for any parameter
error, and its cost is then flat or discontinuous in the parameters. Restarting every
window from the measured state bounds the drift to what a window can accumulate, keeps
the cost smooth, and does not need the controller (a log recorded under any controller,
or by hand, is fitted the same way). The unmeasured states at a window's start are
estimated consistently with the model: ``v`` from a local quadratic fit of the measured
positions, ``p_l`` from the measured ``p_v`` (the lumped plant's valve port sees the
line's mean pressure) and ``p_a`` from the chamber's quasi-steady balance (Eq. 2 with
``dp_a/dt = 0``: the lumped chamber follows the line within about 0.4 ms, so a free
``p_a`` per window would not be determined) or from the measured ``p_a`` when the log has
it.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _core
from ._core import DscGains, ParameterError, PlantParams, SimulationError
from .validation import (
    error,
    hifi_options,
    integer,
    integrator_spec,
    plant_params_arg,
    real,
    worker_count,
)

__all__ = [
    "ADEQUACY_FACTOR",
    "DEFAULT_FIELDS",
    "DEFAULT_WEIGHTS",
    "EXCITATION_KINDS",
    "LOG_COLUMNS",
    "VALVE_LINE_FIELDS",
    "Excitation",
    "IdentificationResult",
    "ModelInadequacyWarning",
    "Prediction",
    "excitation",
    "identify",
    "load_log",
    "load_params",
    "predict",
    "simulate_log",
]

# --------------------------------------------------------------------------- excitation

#: Kinds of :func:`excitation`: name -> (what it drives, what it is for).
EXCITATION_KINDS: dict[str, str] = {
    "steps": "open loop (valve voltages): steps and holds around neutral, valve and line",
    "chirp": "open loop (valve voltages): a logarithmic frequency sweep, valve and line",
    "multisine": "open loop (valve voltages): a flat-spectrum multisine, valve and line",
    "ramps": "closed loop (a reference): constant-velocity ramps through the stroke, friction",
    "closed-loop": "closed loop (a reference): ramps, holds and a multisine, plus dither on u",
}

#: Half the stroke of the default cylinder, m (``PlantParams().L_c / 2``).
_HALF_STROKE = PlantParams().L_c / 2


@dataclass
class Excitation:
    """An excitation of :func:`excitation`: ``t`` (s, ``dt`` apart), and either ``u``
    (valve voltages, V; open-loop kinds) or the reference ``x_d``, ``dx_d``, ``ddx_d``
    (m, m/s, m/s^2; closed-loop kinds) with an optional ``dither`` (V, to add to the
    controller's output before the valve). ``guarantees`` states, in words, what the
    signal keeps within bounds and what it does not."""

    kind: str
    t: np.ndarray
    dt: float
    u: np.ndarray | None = None
    x_d: np.ndarray | None = None
    dx_d: np.ndarray | None = None
    ddx_d: np.ndarray | None = None
    dither: np.ndarray | None = None
    guarantees: str = ""

    @property
    def closed_loop(self) -> bool:
        """True for a reference (run it under a controller), False for valve voltages."""
        return self.x_d is not None

    @property
    def reference(self):
        """The reference as a :class:`pneumri.Reference` (closed-loop kinds only)."""
        from ._api import Reference

        if self.x_d is None:
            raise error("reference", self.kind, "a closed-loop kind (ramps, closed-loop)")
        return Reference.from_arrays(self.t, self.x_d, self.dx_d, self.ddx_d)

    def to_dict(self) -> dict[str, np.ndarray]:
        """The signals as a dict of arrays (``t`` and ``u`` or ``x_d, dx_d, ddx_d,
        dither``), e.g. for ``pandas.DataFrame(ex.to_dict())``."""
        keys = ("u",) if self.u is not None else ("x_d", "dx_d", "ddx_d", "dither")
        out = {"t": self.t}
        for k in keys:
            v = getattr(self, k)
            if v is not None:
                out[k] = v
        return out


def _real_where(name: str, value: Any, ok: Callable[[float], bool], allowed: str) -> float:
    """``value`` as a float for which ``ok`` holds, else a ParameterError naming ``name``
    with ``allowed``."""
    v = real(name, value, allowed)
    if not ok(v):
        raise error(name, v, allowed)
    return v


def _smooth_path(points: list[tuple[float, float]], dt: float, accel: float):
    """A piecewise-linear path of ``(duration, target)`` segments starting at 0, followed
    with the acceleration limited to ``accel``: returns ``x, v, a`` sampled every ``dt``.
    Each segment is a trapezoidal (or triangular) move of its duration, so the velocity
    of the move is the segment's ``|target - start| / duration`` once cruising."""
    xs: list[np.ndarray] = []
    x_start = 0.0
    for duration, target in points:
        n = max(1, round(duration / dt))
        tt = np.arange(1, n + 1) * dt
        dist = target - x_start
        T = n * dt
        if dist == 0.0:
            xs.append(np.full(n, x_start))
            continue
        # Trapezoid of total time T: accelerate for ta at accel, cruise, decelerate.
        d = abs(dist)
        disc = T * T - 4.0 * d / accel
        ta = T / 2.0 if disc <= 0 else (T - math.sqrt(disc)) / 2.0
        a = d / (ta * (T - ta))  # exact for the chosen ta (<= accel unless T is too short)
        vmax = a * ta
        s = np.where(
            tt < ta,
            0.5 * a * tt**2,
            np.where(
                tt < T - ta,
                0.5 * a * ta**2 + vmax * (tt - ta),
                d - 0.5 * a * np.maximum(T - tt, 0.0) ** 2,
            ),
        )
        xs.append(x_start + np.sign(dist) * s)
        x_start = target
    x = np.concatenate([[0.0], *xs])
    v = np.gradient(x, dt)
    acc = np.gradient(v, dt)
    return x, v, acc


def _multisine(t: np.ndarray, f_lo: float, f_hi: float, n: int, rng) -> np.ndarray:
    """Unit-peak multisine: ``n`` log-spaced tones in ``[f_lo, f_hi]``, random phases."""
    freqs = np.geomspace(f_lo, f_hi, n)
    phases = rng.uniform(0, 2 * np.pi, n)
    s = np.sum(np.sin(2 * np.pi * freqs[:, None] * t[None, :] + phases[:, None]), axis=0)
    peak = float(np.max(np.abs(s))) if s.size else 1.0
    return s / (peak if peak > 0 else 1.0)


def excitation(
    kind: str,
    *,
    duration: float,
    dt: float = 0.001,
    seed: int = 0,
    amplitude: float | None = None,
    levels: Sequence[float] = (0.15, 0.3, 0.6),
    hold: float = 0.5,
    f_min: float = 0.2,
    f_max: float = 20.0,
    tones: int = 12,
    speeds: Sequence[float] = (0.005, 0.01, 0.02, 0.04, 0.08),
    stroke_fraction: float = 0.6,
    accel: float = 1.0,
    dither: float = 0.0,
) -> Excitation:
    """An excitation signal of ``duration`` s sampled every ``dt`` s (``seed`` seeds the
    random phases and the dither). Kinds (:data:`EXCITATION_KINDS`):

    Open loop, valve voltages ``u`` (V), for the valve and the line (``A_max``, ``C_d0``,
    ``C_d1``, ``L_l``, ``V_l``) from the pressure response:

    - ``"steps"``: steps of ``+-levels`` V around the neutral 5 V, each held ``hold`` s,
      the sign alternating so the pressure visits several levels.
    - ``"chirp"``: ``5 + amplitude sin(phase)``, the frequency sweeping ``f_min`` to
      ``f_max`` Hz logarithmically (default amplitude 0.3 V).
    - ``"multisine"``: ``tones`` log-spaced sines in ``[f_min, f_max]``, random phases,
      peak ``amplitude`` V (default 0.3 V).

    **Guarantee of the open-loop kinds:** ``|u - 5| <= amplitude`` (or ``max(levels)``),
    so the valve opening stays within that fraction of ``A_max`` (0.6 V is 12 %), and the
    pressures stay between the exhaust and the supply. **Not guaranteed: the position.**
    Open loop, this piston runs to an end stop within a second or two (its chamber is a
    weak gas spring behind the line). On a rig run them only with the rod free to travel
    to a stop that takes the full pressure force ``p_s A_a`` (about 47 N on the default
    cylinder) and the impact at up to about 0.3 m/s, or with the piston clamped; the
    windows at a stop then still identify the valve and the line from ``p_v``.

    Closed loop, a reference ``x_d`` for a position controller, for friction and load
    (``b``, ``F_f``, ``d_f``, ``p_b``) and everything else at once:

    - ``"ramps"``: constant-velocity moves at each of ``speeds`` (m/s) in both
      directions, with 0.2 s holds, each speed given an equal share of the time: the slow
      ones sweep a band around the middle, the fast ones up to ``+-stroke_fraction`` of
      the half stroke; repeated to fill ``duration``; acceleration limited to ``accel``
      m/s^2.
    - ``"closed-loop"``: the ramps over 60 % of ``duration``, then a band-limited
      multisine in position (``f_min`` .. ``min(f_max, 2)`` Hz, amplitude ``amplitude`` m,
      default a third of the span, scaled down where needed to keep the speed and
      acceleration limits) for velocities of every level and sign; ``dither`` (V, default 0)
      is a seeded multisine of that peak to add to the controller's output, which
      excites the valve and the line where the controller alone would hold it still.

    **Guarantee of the closed-loop kinds:** ``|x_d| <= stroke_fraction * L_c / 2`` (the
    default 0.6 keeps 30 mm from each stop), ``|dx_d| <= max(speeds)``, ``|ddx_d| <=
    accel`` (a little more where a move is too short for its speed), ``|dither| <=
    dither``. The piston stays in the stroke only as well as the controller tracks: keep
    its tracking error below the margin (the DSC, ``simulate_log``'s default, stays within about 1 mm on
    the default ``closed-loop`` reference on the lumped plant, within about 10 mm on the
    high-fidelity one) and ``dither`` small (0.1-0.3 V).

    Returns an :class:`Excitation`. Bad arguments are a :class:`pneumri.ParameterError`
    naming the argument, its value and what is allowed."""
    if not isinstance(kind, str) or kind not in EXCITATION_KINDS:
        raise error("kind", kind, "one of " + ", ".join(EXCITATION_KINDS))
    duration = _real_where(
        "duration", duration, lambda v: 0 < v <= 3600, "a duration in (0, 3600] s"
    )
    dt = _real_where("dt", dt, lambda v: 0 < v <= 0.01, "a sample period in (0, 0.01] s")
    seed = integer("seed", seed, 0)
    rng = np.random.default_rng(seed)
    n = round(duration / dt)
    if n < 2:
        raise error("duration", duration, f"at least 2 samples of dt = {dt} s")
    t = np.arange(n) * dt
    f_min = real("f_min", f_min, "a frequency in (0, 500] Hz")
    f_max = real("f_max", f_max, "a frequency in (f_min, 500] Hz")
    if not 0 < f_min <= 500:
        raise error("f_min", f_min, "a frequency in (0, 500] Hz")
    if not f_min < f_max <= min(500.0, 0.5 / dt):
        raise error("f_max", f_max, f"a frequency in (f_min, {min(500.0, 0.5 / dt):g}] Hz")
    tones = integer("tones", tones, 1, 1000)
    dither = _real_where("dither", dither, lambda v: 0 <= v <= 2, "a dither peak in [0, 2] V")

    if kind in ("steps", "chirp", "multisine"):
        if dither:
            raise error("dither", dither, "0 for an open-loop kind (dither is added to u)")
        if kind == "steps":
            lv = _levels(levels)
            hold = real("hold", hold, "a hold time in [dt, duration] s")
            if not dt <= hold <= duration:
                raise error("hold", hold, f"a hold time in [{dt}, {duration}] s")
            k = max(1, round(hold / dt))
            seq = []
            for i in range(math.ceil(n / k)):
                level = lv[(i // 2) % len(lv)]
                seq.append(5.0 + (level if i % 2 == 0 else -level))
            u = np.repeat(np.array(seq), k)[:n]
            peak = max(lv)
        else:
            peak = _amplitude(amplitude, 0.3, 4.5, "V")
            if kind == "chirp":
                T = t[-1] if t[-1] > 0 else dt
                r = f_max / f_min
                phase = 2 * np.pi * f_min * T / math.log(r) * (np.exp(t / T * math.log(r)) - 1)
                u = 5.0 + peak * np.sin(phase)
            else:
                u = 5.0 + peak * _multisine(t, f_min, f_max, tones, rng)
        return Excitation(
            kind=kind,
            t=t,
            dt=dt,
            u=np.clip(u, 0.0, 10.0),
            guarantees=(
                f"|u - 5| <= {peak:g} V (valve opening within {peak / 5 * 100:.0f} % of "
                "A_max); the position is NOT bounded: open loop the piston reaches an end "
                "stop within seconds (run with the rod free to a rated stop, or clamped)"
            ),
        )

    # Closed-loop kinds: a reference.
    if isinstance(speeds, (str, bytes)) or not isinstance(speeds, Sequence) or not speeds:
        raise error("speeds", speeds, "a non-empty list of speeds in (0, 0.5] m/s")
    sp = [real("speeds", s, "speeds in (0, 0.5] m/s") for s in speeds]
    if not all(0 < s <= 0.5 for s in sp):
        raise error("speeds", tuple(speeds), "speeds in (0, 0.5] m/s")
    stroke_fraction = _real_where(
        "stroke_fraction", stroke_fraction, lambda v: 0 < v <= 0.9, "a fraction in (0, 0.9]"
    )
    accel = _real_where(
        "accel", accel, lambda v: 0 < v <= 50, "an acceleration limit in (0, 50] m/s^2"
    )
    span = stroke_fraction * _HALF_STROKE
    pts: list[tuple[float, float]] = []
    total, x_at = 0.0, 0.0
    ramp_time = duration if kind == "ramps" else 0.6 * duration
    # Each speed gets an equal share of the ramp time: slow speeds sweep a band around
    # the middle, fast ones the whole span (each move cruises at its speed).
    per_move = max(ramp_time / (2 * len(sp)) - 0.2 - max(sp) / accel, 0.2)
    while total < ramp_time:
        for s in sp:
            a_s = min(span, 0.5 * s * per_move)
            for target in (a_s, -a_s):
                d = abs(target - x_at)
                move = d / s + s / accel
                pts.append((move, target))
                pts.append((0.2, target))
                total += move + 0.2
                x_at = target
    x, v, a = _smooth_path(pts, dt, accel)
    # Back to the middle before the multisine (or at the end).
    if x.size < n and kind == "closed-loop":
        xb, _, _ = _smooth_path([(abs(x[-1]) / max(sp) + 1.0, -x[-1])], dt, accel)
        x = np.concatenate([x, x[-1] + xb[1:]])
    if x.size < n:
        m_rest = n - x.size
        if kind == "closed-loop":
            amp = _amplitude(amplitude, span / 3, span, "m")
            tt = np.arange(1, m_rest + 1) * dt
            ms = amp * _multisine(tt, f_min, min(f_max, 2.0), tones, rng)
            ramp_in = np.clip(tt / 1.0, 0, 1) * np.clip((tt[-1] - tt) / 1.0, 0, 1)
            part = ms * ramp_in
            if part.size > 2:
                # Within the stated speed and acceleration limits by construction.
                vp = np.gradient(part, dt)
                ap = np.gradient(vp, dt)
                part *= min(
                    1.0,
                    max(sp) / max(float(np.max(np.abs(vp))), 1e-12),
                    accel / max(float(np.max(np.abs(ap))), 1e-12),
                )
            x = np.concatenate([x, x[-1] + part])
        else:
            x = np.concatenate([x, np.full(m_rest, x[-1])])
    x = np.clip(x[:n], -span, span)
    v = np.gradient(x, dt)
    a = np.gradient(v, dt)
    dith = None
    if dither > 0:
        dith = dither * _multisine(t, 5.0, min(40.0, 0.25 / dt), 16, rng)
    return Excitation(
        kind=kind,
        t=t,
        dt=dt,
        x_d=x,
        dx_d=v,
        ddx_d=a,
        dither=dith,
        guarantees=(
            f"|x_d| <= {span * 1e3:.1f} mm (stroke +-{_HALF_STROKE * 1e3:.0f} mm), "
            f"|dx_d| <= {max(sp):g} m/s, |ddx_d| about <= {accel:g} m/s^2, "
            f"|dither| <= {dither:g} V; the piston stays in the stroke as well as the "
            "controller tracks"
        ),
    )


def _levels(levels) -> list[float]:
    if isinstance(levels, (str, bytes)) or not isinstance(levels, Sequence) or not levels:
        raise error("levels", levels, "a non-empty list of step sizes in (0, 4.5] V")
    lv = [real("levels", v, "step sizes in (0, 4.5] V") for v in levels]
    if not all(0 < v <= 4.5 for v in lv):
        raise error("levels", tuple(levels), "step sizes in (0, 4.5] V")
    return lv


def _amplitude(amplitude, default: float, high: float, unit: str) -> float:
    if amplitude is None:
        return default
    a = real("amplitude", amplitude, f"an amplitude in (0, {high:g}] {unit}")
    if not 0 < a <= high:
        raise error("amplitude", amplitude, f"an amplitude in (0, {high:g}] {unit}")
    return a


# --------------------------------------------------------------------------- simulated log


def simulate_log(
    ex: Excitation,
    *,
    params: PlantParams | Mapping[str, float] | None = None,
    plant: str = "lumped",
    hifi: Mapping[str, float] | None = None,
    gains: DscGains | None = None,
    controller: str = "dsc",
    noise: bool = True,
    seed: int = 0,
    p_a: bool = False,
) -> dict[str, np.ndarray]:
    """Records a log of ``ex`` on a simulated plant, the way a rig's data logger would:
    columns ``t, u, x, p_v`` (and ``p_a`` with ``p_a=True``), row ``k`` holding the
    readings at ``t_k`` and the voltage then applied for one period. A closed-loop
    excitation runs under ``controller`` (with ``gains``; the controller starts at rest
    at ``x_d(0)`` with its default model) with the dither added to its output; an
    open-loop one replays ``u`` from rest at mid-stroke.

    Sensor noise as the high-fidelity plant's (docs/model.md, section 9): on
    ``plant="high-fidelity"`` the plant's own seeded sensors (``hifi["seed"]``); on the
    lumped plant, with ``noise=True``, the same model added here (position: Gaussian with
    standard deviation ``x_noise`` = 5 um, then quantised to ``x_quantum`` = 1 um;
    pressure: Gaussian with ``p_noise`` = 200 Pa; ``p_a`` gets the pressure noise too),
    seeded by ``seed``."""
    if not isinstance(ex, Excitation):
        raise error("ex", type(ex).__name__, "a pneumri.Excitation (pneumri.excitation(...))")
    params = plant_params_arg("params", params) or PlantParams()
    seed = integer("seed", seed, 0)
    rng = np.random.default_rng(seed)
    n = ex.t.size
    kw: dict[str, Any] = {"plant": plant, "dt": ex.dt}
    if hifi is not None:
        kw["hifi"] = dict(hifi)
    hf = plant == "high-fidelity"
    if ex.closed_loop:
        assert ex.x_d is not None and ex.dx_d is not None
        # At rest in force balance at x_d(0): the rest pressures do not depend on x.
        rest = _core.Plant(params, None, **kw).state
        pl = _core.Plant(params, (float(ex.x_d[0]), 0.0, rest[2], rest[3]), **kw)
        ctl = _core.Controller(gains=gains, controller=controller, dt=ex.dt)
    else:
        pl = _core.Plant(params, None, **kw)
    p_noise = _core.HIFI_DEFAULTS["p_noise"] if noise else 0.0

    def read(reading):
        if hf:
            return reading
        s = pl.state
        return float(_noisy_x(s[0], rng, noise)), s[3] + (
            rng.normal(0.0, p_noise) if noise else 0.0
        )

    u_log = np.empty(n)
    x_log = np.empty(n)
    p_log = np.empty(n)
    pa_log = np.empty(n)
    xm, pm = read(pl.measure() if hf else None)
    for k in range(n):
        pa_log[k] = pl.state[2]
        if ex.closed_loop:
            u = ctl.step(xm, pm, float(ex.x_d[k]), float(ex.dx_d[k]))
            if ex.dither is not None:
                u = min(10.0, max(0.0, u + float(ex.dither[k])))
        else:
            assert ex.u is not None
            u = float(ex.u[k])
        u_log[k], x_log[k], p_log[k] = u, xm, pm
        xm, pm = read(pl.step(u))
    if noise:
        pa_log = pa_log + rng.normal(0.0, _core.HIFI_DEFAULTS["p_noise"], n)
    out = {"t": ex.t.copy(), "u": u_log, "x": x_log, "p_v": p_log}
    if p_a:
        out["p_a"] = pa_log
    return out


def _noisy_x(x, rng, noise: bool):
    """The position sensor model of the high-fidelity plant: Gaussian noise, then
    quantisation (applied to a scalar or an array)."""
    if not noise:
        return x
    q = _core.HIFI_DEFAULTS["x_quantum"]
    return np.round((x + rng.normal(0.0, _core.HIFI_DEFAULTS["x_noise"], np.shape(x))) / q) * q


# --------------------------------------------------------------------------- logs

#: Columns a log must have (``p_a`` is optional).
LOG_COLUMNS = ("t", "u", "x", "p_v")


def load_log(log: Any) -> dict[str, np.ndarray]:
    """A log as a dict of float arrays ``t, u, x, p_v`` (and ``p_a`` if present): from a
    pandas DataFrame, a dict of arrays, or a CSV/Parquet file path (CSV with a header row;
    Parquet needs pandas and pyarrow). ``t`` must be evenly spaced (s), ``u`` in [0, 10]
    V, ``x`` in m, pressures absolute in Pa. A problem is a :class:`ParameterError`
    naming the column."""
    if isinstance(log, (str, os.PathLike)):
        path = os.fspath(log)
        if not os.path.isfile(path):
            raise error("log", path, "an existing CSV or Parquet file")
        if path.lower().endswith(".parquet"):
            import pandas as pd

            log = pd.read_parquet(path)
        elif path.lower().endswith(".csv"):
            data = np.genfromtxt(path, delimiter=",", names=True, dtype=float, encoding="utf-8")
            if data.dtype.names is None:
                raise error("log", path, "a CSV file with a header row t,u,x,p_v[,p_a]")
            log = {name: np.atleast_1d(data[name]) for name in data.dtype.names}
        else:
            raise error("log", path, "a file name ending in .csv or .parquet")
    if hasattr(log, "columns") and hasattr(log, "reset_index"):
        df = log
        if "t" not in df.columns and getattr(df.index, "name", None) == "t":
            df = df.reset_index()
        log = {str(c): df[c].to_numpy() for c in df.columns}
    if not isinstance(log, Mapping):
        raise error(
            "log", type(log).__name__, "a DataFrame, a dict of arrays or a CSV/Parquet path"
        )
    out: dict[str, np.ndarray] = {}
    for c in (*LOG_COLUMNS, "p_a"):
        if c not in log:
            if c == "p_a":
                continue
            raise error(f"log.{c}", None, f"a column {c} (the log needs {', '.join(LOG_COLUMNS)})")
        try:
            arr = np.asarray(log[c], dtype=float)
        except (TypeError, ValueError):
            raise error(f"log.{c}", type(log[c]).__name__, "a column of numbers") from None
        if arr.ndim != 1:
            raise error(f"log.{c}", f"shape {arr.shape}", "a 1-D column")
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise error(f"log.{c}[{bad[0]}]", float(arr[bad[0]]), "finite values")
        out[c] = arr
    n = out["t"].size
    for c, arr in out.items():
        if arr.size != n:
            raise error(f"log.{c}", f"length {arr.size}", f"the length of t, {n}")
    if n < 50:
        raise error("log.t", f"length {n}", "at least 50 samples")
    dt = float(out["t"][1] - out["t"][0])
    if not dt > 0:
        raise error("log.t", f"step {dt}", "increasing, evenly spaced times")
    steps = np.diff(out["t"])
    worst = int(np.argmax(np.abs(steps - dt)))
    if abs(steps[worst] - dt) > 1e-6 * dt + 1e-12:
        raise error(
            f"log.t[{worst + 1}]", float(out["t"][worst + 1]), f"evenly spaced samples ({dt} s)"
        )
    if not 0 < dt <= 0.01:
        raise error("log.t", f"step {dt}", "a sample period in (0, 0.01] s")
    bad = np.flatnonzero((out["u"] < 0) | (out["u"] > 10))
    if bad.size:
        raise error(f"log.u[{bad[0]}]", float(out["u"][bad[0]]), "valve voltages in [0, 10] V")
    for c in ("p_v", "p_a"):
        if c in out and np.any(out[c] <= 0):
            i = int(np.flatnonzero(out[c] <= 0)[0])
            raise error(f"log.{c}[{i}]", float(out[c][i]), "absolute pressures > 0 Pa")
    return out


# --------------------------------------------------------------------------- params files


def load_params(path: str | os.PathLike, base: PlantParams | None = None) -> PlantParams:
    """``PlantParams`` from a JSON file: the output of ``pneumri identify --out`` (its
    ``"params"`` object) or a plain object of fields; fields not in the file keep
    ``base``'s values (default ``PlantParams()``). An unknown field is a
    :class:`ParameterError` naming it."""
    p = os.fspath(path)
    try:
        with open(p, encoding="utf-8") as f:
            data = json.load(f)
    except json.JSONDecodeError as exc:
        raise error("--params", p, f"a JSON file ({exc})") from None
    if isinstance(data, Mapping) and isinstance(data.get("params"), Mapping):
        data = data["params"]
    if not isinstance(data, Mapping):
        raise error("--params", p, "a JSON object of PlantParams fields")
    known = PlantParams().to_dict()
    for k, v in data.items():
        if k not in known:
            raise error(f"params.{k}", v, f"a PlantParams field: {', '.join(known)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise error(f"params.{k}", v, "a number")
    base = base or PlantParams()
    return base.replace(**{k: float(v) for k, v in data.items()})


# --------------------------------------------------------------------------- identify

#: Fields :func:`identify` fits by default.
DEFAULT_FIELDS = ("b", "F_f", "d_f", "A_max")

#: Fields of the valve and the line, fitted first from the pressure response (stage 1).
VALVE_LINE_FIELDS = ("A_max", "C_d0", "C_d1", "C_1", "p_r", "L_l", "V_l", "A_l", "D_l", "mu")

#: Fields that may be zero or negative (the others are fitted as positive).
_SIGNED = ("d_f",)

#: Fields that friction and load need motion for.
_MOTION_FIELDS = ("b", "F_f")

#: Default residual weights, 1 / (the scale of one channel's error): about twice the
#: high-fidelity plant's sensor noise, so the weighted residual of a perfect model is
#: about 0.5 in every channel and the channels count alike.
DEFAULT_WEIGHTS = {"x": 1.0 / 1e-5, "p_v": 1.0 / 1e3, "p_a": 1.0 / 1e3}

#: Speed above which a sample counts as moving for the friction fields, m/s.
MOTION_SPEED = 0.005

#: A channel whose RMS prediction error exceeds this many times its residual scale
#: (``1 / weight``: 10 um, 1 kPa by default, i.e. 5-10x the sensor noise) is reported as
#: not explained by the model.
ADEQUACY_FACTOR = 5.0


class ModelInadequacyWarning(UserWarning):
    """The fitted model leaves prediction errors far above the sensor noise: it does not
    describe the log, and its fitted fields may be biased."""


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


@dataclass
class IdentificationResult:
    """The result of :func:`identify`.

    ``params`` is the fitted ``PlantParams`` (the fields not fitted as given);
    ``values``, ``se`` (standard errors from the least-squares Jacobian ``J`` at the
    solution: the window-clustered sandwich ``B M B``, ``B = (J^T J)^-1``, ``M`` the sum
    over windows of ``g g^T``, ``g = J_w^T r_w``, so residuals correlated within a window
    count once per window; never below the white-residual ``s^2 (J^T J)^-1``) and
    ``rel_se`` (the
    standard error over ``max(|value|, the field's default)``) per fitted field;
    ``correlation`` the correlation matrix of the estimates (in ``fields`` order);
    ``initial`` the starting values; ``rms`` the fit's RMS prediction error per channel
    (m, Pa); ``residuals`` the weighted residual vector; ``stages`` a record of each
    least-squares stage; ``prediction`` the fit's multiple-shooting prediction of the log
    (:class:`Prediction`, for :meth:`plot`)."""

    params: PlantParams
    fields: tuple[str, ...]
    values: dict[str, float]
    se: dict[str, float]
    rel_se: dict[str, float]
    correlation: np.ndarray
    initial: dict[str, float]
    rms: dict[str, float]
    residuals: np.ndarray
    window: float
    plant: str
    stages: list[dict[str, Any]] = field(default_factory=list)
    prediction: Prediction | None = None
    method: str = "multiple shooting"
    #: The fitted start-pressure corrections of the windows, Pa (``free_start=True``).
    start_offsets: np.ndarray | None = None
    #: Why the fitted model may not describe the log (also issued as
    #: :class:`ModelInadequacyWarning`): a channel's RMS error above
    #: :data:`ADEQUACY_FACTOR` times its residual scale.
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """A table of the fitted fields: value, standard error, start value."""
        lines = [f"{'field':8} {'value':>12} {'std err':>11} {'rel':>7} {'start':>12}"]
        for f in self.fields:
            lines.append(
                f"{f:8} {self.values[f]:12.5g} {self.se[f]:11.3g} "
                f"{self.rel_se[f] * 100:6.2f}% {self.initial[f]:12.5g}"
            )
        lines.append(
            f"rms prediction error ({self.method}, {self.window:g} s windows): "
            + ", ".join(
                f"{k} {v * 1e3:.3f} mm" if k == "x" else f"{k} {v / 1e3:.3f} kPa"
                for k, v in self.rms.items()
            )
        )
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``params`` (every PlantParams field), ``identified`` (value,
        standard error per fitted field), ``rms``, ``window``, ``plant``, ``method``."""
        return {
            "params": self.params.to_dict(),
            "identified": {
                f: {"value": self.values[f], "se": self.se[f], "start": self.initial[f]}
                for f in self.fields
            },
            "rms": self.rms,
            "window": self.window,
            "plant": self.plant,
            "method": self.method,
        }

    def save(self, path: str | os.PathLike) -> None:
        """Writes :meth:`to_dict` as JSON (read back with :func:`load_params`)."""
        with open(path, "w", encoding="utf-8") as f:
            json.dump(self.to_dict(), f, indent=2)

    def predict(self, log: Any, *, window: float = 1.0, workers: int | None = None) -> Prediction:
        """The fitted model's multiple-shooting prediction of another ``log`` (windows of
        ``window`` s from the measured state, as in the fit): use a held-out log."""
        return predict(log, params=self.params, window=window, plant=self.plant, workers=workers)

    def plot(self, ax=None):
        """Plots the log against the fit's window predictions (position, valve pressure)
        and their errors; needs matplotlib. Returns the figure."""
        import matplotlib.pyplot as plt

        pr = self.prediction
        if pr is None:
            raise error("prediction", None, "a result with its prediction")
        if ax is None:
            fig, ax = plt.subplots(3, 1, sharex=True, figsize=(9, 7))
        else:
            fig = ax[0].figure
        ax[0].plot(pr.t, pr.measured["x"] * 1e3, lw=0.8, label="log")
        ax[0].plot(pr.t, pr.x * 1e3, lw=0.8, label="model (windows)")
        ax[0].set_ylabel("x [mm]")
        ax[0].legend(loc="upper right")
        ax[1].plot(pr.t, pr.measured["p_v"] / 1e5, lw=0.8, label="log")
        ax[1].plot(pr.t, pr.p_v / 1e5, lw=0.8, label="model (windows)")
        ax[1].set_ylabel("p_v [bar]")
        ax[2].plot(pr.t, (pr.x - pr.measured["x"]) * 1e3, lw=0.6, label="x error [mm]")
        ax[2].plot(pr.t, (pr.p_v - pr.measured["p_v"]) / 1e3, lw=0.6, label="p_v error [kPa]")
        ax[2].set_ylabel("error")
        ax[2].set_xlabel("t [s]")
        ax[2].legend(loc="upper right")
        fig.suptitle(
            f"identify ({self.method}, {self.window:g} s windows): "
            + ", ".join(f"{f}={self.values[f]:.4g}" for f in self.fields)
        )
        return fig


def _savgol(y: np.ndarray, half: int, deriv: int, dt: float) -> np.ndarray:
    from scipy.signal import savgol_filter

    w = min(2 * half + 1, y.size - (1 - y.size % 2))
    return savgol_filter(y, w, 2, deriv=deriv, delta=dt, mode="interp")


class _Shooter:
    """The windows of a log and their simulation for a parameter set."""

    def __init__(self, log, window, plant, hifi, weights, workers, integrator):
        self.log = log
        self.dt = float(log["t"][1] - log["t"][0])
        n = log["t"].size
        self.W = max(2, round(window / self.dt))
        if self.W >= n:
            raise error("window", window, f"a window shorter than the log ({n * self.dt:g} s)")
        self.starts = list(range(0, n - self.W, self.W))
        self.plant, self.hifi, self.integ = plant, hifi_options(hifi), integrator_spec(integrator)
        self.workers = workers
        self.u = np.ascontiguousarray(log["u"], dtype=np.float64)
        self.x0 = _savgol(log["x"], 10, 0, self.dt)
        self.v0 = _savgol(log["x"], 10, 1, self.dt)
        self.pv0 = _savgol(log["p_v"], 5, 0, self.dt)
        self.pa0 = _savgol(log["p_a"], 5, 0, self.dt) if "p_a" in log else None
        self.channels = ["x", "p_v"] + (["p_a"] if "p_a" in log else [])
        self.weights = weights
        idx = np.concatenate([np.arange(k + 1, k + self.W + 1) for k in self.starts])
        self.idx = idx
        self.meas = {c: log[c][idx] for c in self.channels}

    def size(self, channels) -> int:
        """The length of the residual vector over ``channels``."""
        return sum(self.meas[c].size for c in channels if c in self.channels)

    def sparsity(self, n_global: int, channels) -> Any:
        """Jacobian sparsity of the residuals in (globals, one start offset per window)."""
        from scipy.sparse import lil_matrix

        nw = len(self.starts)
        used = [c for c in channels if c in self.channels]
        S = lil_matrix((len(used) * nw * self.W, n_global + nw), dtype=int)
        S[:, :n_global] = 1
        for ci in range(len(used)):
            for j in range(nw):
                r0 = (ci * nw + j) * self.W
                S[r0 : r0 + self.W, n_global + j] = 1
        return S.tocsr()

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

    def residual(self, p: PlantParams, channels, offsets=None) -> np.ndarray:
        try:
            sim = self.run(p, offsets)
        except SimulationError:
            # A parameter set whose replay goes non-finite: a large, finite residual, so
            # the trust region shrinks away from it.
            return np.full(self.size(channels), 1e4)
        parts = [self.weights[c] * (sim[c] - self.meas[c]) for c in channels if c in self.channels]
        return np.concatenate(parts)


def _weights(weights) -> dict[str, float]:
    w = dict(DEFAULT_WEIGHTS)
    if weights is None:
        return w
    if not isinstance(weights, Mapping):
        raise error("weights", weights, "a dict channel -> weight (channels x, p_v, p_a)")
    for k, v in weights.items():
        if k not in w:
            raise error(f"weights.{k}", v, "a channel of x, p_v, p_a")
        v = _real_where(
            f"weights.{k}", v, lambda w: w >= 0, "a weight >= 0 (1/m for x, 1/Pa for pressures)"
        )
        w[k] = v
    return w


def _fields(fields) -> tuple[str, ...]:
    known = PlantParams().to_dict()
    if isinstance(fields, str):
        fields = tuple(f.strip() for f in fields.split(",") if f.strip())
    if not isinstance(fields, Sequence) or not fields:
        raise error("fields", fields, "a non-empty list of PlantParams fields")
    out: list[str] = []
    for f in fields:
        if not isinstance(f, str) or f not in known:
            raise error("fields", f, f"PlantParams fields: {', '.join(known)}")
        if f in out:
            raise error("fields", f, "each field once")
        out.append(f)
    if "d_f" in out and "p_b" in out:
        raise error(
            "fields",
            "d_f and p_b",
            "at most one of d_f and p_b (both are a constant force on the piston: "
            "p_b A_b + d_f is all a log determines)",
        )
    return tuple(out)


def identify(
    log: Any,
    *,
    fields: Sequence[str] | str = DEFAULT_FIELDS,
    params: PlantParams | Mapping[str, float] | None = None,
    plant: str = "lumped",
    weights: Mapping[str, float] | None = None,
    window: float = 0.25,
    staged: bool = True,
    max_rel_se: float = 0.1,
    max_corr: float = 0.99,
    check: bool = True,
    workers: int | None = None,
    hifi: Mapping[str, float] | None = None,
    max_nfev: int = 60,
    integrator=None,
    free_start: bool = True,
) -> IdentificationResult:
    """Fits the ``PlantParams`` ``fields`` of ``plant`` to ``log`` (see :func:`load_log`:
    a DataFrame, dict of arrays or CSV/Parquet path with ``t, u, x, p_v`` and optionally
    ``p_a``), starting from ``params`` (default ``PlantParams()``: also the values of the
    fields not fitted, so give what you know of the rig, e.g. its bore, line and supply).

    **Method: multiple shooting** (the module docstring says why): windows of ``window``
    s, all simulated by one batched call of the Rust core (``_core.open_loop_windows``,
    GIL released, ``workers`` threads, default the cores) from the state measured at
    their starts; the residuals are the predicted minus the logged ``x``, ``p_v`` (and
    ``p_a``) over every window, multiplied by ``weights`` (per channel, default
    :data:`DEFAULT_WEIGHTS`: 1e5 /m and 1e-3 /Pa), minimised by
    ``scipy.optimize.least_squares`` (trust region, at most ``max_nfev`` evaluations per
    stage; fields within a factor 10 of their start, friction from 0, ``d_f`` free). With
    ``free_start=True`` (default) each window's start pressure is corrected by a fitted
    offset (a sparse Jacobian block): the measured start pressure carries the sensor's
    noise, which otherwise drifts the piston within a window and biases ``b``. Only the
    logged ``u`` is replayed, so logs recorded open loop or under any controller work.
    ``plant="high-fidelity"`` (options ``hifi``) starts each window from a uniform line at
    the measured ``p_v``, which misses the waves in flight: not recommended
    (docs/identification.md).

    **Staging** (``staged=True``): first the valve and line fields in ``fields``
    (:data:`VALVE_LINE_FIELDS`) from the pressure channels alone, then the others
    (friction, load, mass, dead volume) from all channels with the first stage's values,
    then all together from all channels; the standard errors are those of the last stage.
    When every field is a valve or line field (an open-loop pressure test), the pressure
    channels alone are fitted: the motion such a test makes is set by the friction, which
    is not being fitted.

    **Refusals** (``check=True``), as a :class:`pneumri.ParameterError` (a ValueError)
    naming the field: ``b`` or ``F_f`` when the log has almost no motion (fewer than 2 % of
    its samples faster than 5 mm/s, or motion in one direction only for ``F_f``); any
    field whose residuals do not depend on it; and any field whose relative standard error
    exceeds ``max_rel_se`` (default 10 %), first predicted at the start (residuals at the
    sensor-noise level), then from the fit; any field the fit drove to its bound (a factor
    10 from the start; 0 for friction); and a field whose estimate is correlated beyond
    ``max_corr`` (0.99) with an earlier field's in ``fields`` (``A_max`` and ``L_l``: a
    change of ``L_l`` changes ``V_l`` too, and a pressure response sees ``A_max / V_l``).
    The relative standard error includes the correlation with the other fields. ``d_f``
    and ``p_b`` are refused together (a constant force is all the log sees of either). The
    errors raised after the fit carry the fit as ``.result``.

    Returns an :class:`IdentificationResult`."""
    try:
        from scipy.optimize import least_squares
    except ImportError as exc:
        raise ImportError(
            f"pneumri.identify needs scipy ({exc}): pip install 'pneumri[identify]'"
        ) from None

    data = load_log(log)
    fields = _fields(fields)
    params = plant_params_arg("params", params) or PlantParams()
    if not isinstance(plant, str) or plant not in _core.PLANT_NAMES:
        raise error("plant", plant, f"one of {', '.join(_core.PLANT_NAMES)}")
    w = _weights(weights)
    window = _real_where(
        "window", window, lambda v: 0.01 <= v <= 10, "a window length in [0.01, 10] s"
    )
    max_rel_se = _real_where("max_rel_se", max_rel_se, lambda v: v > 0, "a fraction > 0")
    max_corr = _real_where("max_corr", max_corr, lambda v: 0 < v <= 1, "a correlation in (0, 1]")
    max_nfev = integer("max_nfev", max_nfev, 1, 100_000)
    workers = worker_count(workers)
    hifi_d = None if hifi is None else dict(hifi)
    if plant != "high-fidelity" and hifi_d is not None:
        raise error("hifi", hifi, "None with plant = lumped")
    sh = _Shooter(data, window, plant, hifi_d, w, workers, integrator)
    defaults = PlantParams().to_dict()
    start = params.to_dict()
    scale = {
        f: max(abs(start[f]), abs(defaults[f]) if f in _SIGNED else 0.0) or 1.0 for f in fields
    }
    typical = {f: max(abs(start[f]), abs(defaults[f])) for f in fields}

    if check:
        _check_motion(fields, sh)

    nw = len(sh.starts)
    #: The free start pressure of each window is fitted in kPa.
    off_unit = 1e3

    def to_params(z, names, base):
        return base.replace(**{f: float(zi) * scale[f] for f, zi in zip(names, z)})

    def bounds(names):
        # Within a factor 10 of the start (friction from 0): far beyond any rig's
        # uncertainty about its own parts, and it keeps the replays finite.
        lo, hi = [], []
        for f in names:
            if f in _SIGNED:
                lo.append(-np.inf)
                hi.append(np.inf)
            elif f in _MOTION_FIELDS:
                lo.append(0.0)
                hi.append(10.0 * typical[f] / scale[f])
            else:
                lo.append(0.1 * start[f] / scale[f])
                hi.append(10.0 * start[f] / scale[f])
        return lo + [-np.inf] * (nw if free_start else 0), hi + [np.inf] * (nw if free_start else 0)

    def split(z, names):
        g = len(names)
        offs = z[g:] * off_unit if free_start else None
        return z[:g], offs

    def fit(names, channels, base, offsets):
        def fun(z):
            zg, offs = split(z, names)
            try:
                p = to_params(zg, names, base)
            except ParameterError:
                # A combination PlantParams refuses (e.g. a discharge coefficient <= 0):
                # a large, finite residual, so the trust region shrinks away from it.
                return np.full(sh.size(channels), 1e4)
            return sh.residual(p, channels, offs)

        z0 = np.array([getattr(base, f) / scale[f] for f in names])
        lo, hi = bounds(names)
        g = len(names)
        z0 = np.clip(z0, np.array(lo[:g]) + 1e-9, np.array(hi[:g]) - 1e-9)
        if free_start:
            z0 = np.concatenate([z0, offsets / off_unit])
        r = least_squares(
            fun,
            z0,
            bounds=(lo, hi),
            diff_step=1e-3,
            method="trf",
            max_nfev=max_nfev,
            jac_sparsity=sh.sparsity(len(names), channels) if free_start else None,
        )
        zg, offs = split(r.x, names)
        return r, to_params(zg, names, base), (offs if free_start else offsets)

    def jacobian(names, base, channels, offsets):
        """Dense Jacobian in (fields, window offsets) by forward differences."""
        z0 = np.array([getattr(base, f) / scale[f] for f in names])
        r0 = sh.residual(base, channels, offsets)
        cols = []
        for i in range(len(names)):
            z = z0.copy()
            h = 1e-3 * max(1.0, abs(z[i]))
            z[i] += h
            cols.append((sh.residual(to_params(z, names, base), channels, offsets) - r0) / h)
        if free_start:
            h = 1e-3
            d = (sh.residual(base, channels, offsets + h * off_unit) - r0) / h
            S = sh.sparsity(0, channels).toarray().astype(bool)
            cols.extend(np.where(S[:, j], d, 0.0) for j in range(nw))
        return np.column_stack(cols)

    all_channels = tuple(sh.channels)
    vl = [f for f in fields if f in VALVE_LINE_FIELDS]
    other = [f for f in fields if f not in VALVE_LINE_FIELDS]
    final_channels = ("p_v", "p_a") if staged and not other else all_channels
    offsets = np.zeros(nw)
    if check:
        J0 = jacobian(list(fields), params, final_channels, offsets)
        JtJ0 = J0.T @ J0
        se0 = _se(JtJ0, 1.0)
        for i, f in enumerate(fields):
            if not JtJ0[i, i] > 0:
                raise error(
                    f,
                    start[f],
                    "a field the log determines: the log's predictions do not depend on it",
                )
        cov0 = _cov(JtJ0, 1.0)
        for i, f in enumerate(fields):
            _check_corr(f, i, list(fields), cov0, max_corr, start[f], None)
        for i, f in enumerate(fields):
            rel = se0[i] * scale[f] / typical[f]
            if not rel <= max_rel_se:
                raise error(
                    f,
                    start[f],
                    "a field the log determines: even at the sensor-noise level its "
                    f"relative standard error would be {_pct(rel)} (limit "
                    f"{max_rel_se * 100:g} %): " + _why(f, JtJ0, i, list(fields)),
                )

    stages: list[dict[str, Any]] = []
    current = params
    plan: list[tuple[list[str], tuple[str, ...]]] = []
    if staged and vl and other:
        plan += [(vl, ("p_v", "p_a")), (other, all_channels)]
    if staged and not other:
        # Valve and line only: the pressure channels alone (an open-loop pressure test's
        # motion to the stop is friction's business, which is not being fitted).
        plan.append((list(fields), ("p_v", "p_a")))
    else:
        plan.append((list(fields), all_channels))
    for names, channels in plan:
        r, current, offsets = fit(names, channels, current, offsets)
        stages.append(
            {
                "fields": names,
                "channels": [c for c in channels if c in sh.channels],
                "nfev": int(r.nfev),
                "cost": float(r.cost),
                "status": int(r.status),
            }
        )
    n_p = len(fields) + (nw if free_start else 0)
    s2 = 2 * r.cost / max(r.fun.size - n_p, 1)
    J = r.jac
    JtJ = np.asarray((J.T @ J).toarray() if hasattr(J, "toarray") else J.T @ J)
    cov_white = _cov(JtJ, s2)
    cov = _cluster_cov(J, r.fun, JtJ, sh, cov_white)[: len(fields), : len(fields)]
    se_z = np.sqrt(np.where(np.isfinite(np.diag(cov)), np.abs(np.diag(cov)), np.inf))
    d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    with np.errstate(invalid="ignore"):
        corr = cov / np.outer(d, d)
    values = {f: getattr(current, f) for f in fields}
    se = {f: float(se_z[i] * scale[f]) for i, f in enumerate(fields)}
    rel_se = {f: se[f] / max(abs(values[f]), typical[f]) for f in fields}
    pred = _prediction(sh, current, offsets)
    notes = []
    for c, v in pred.rms.items():
        if c not in stages[-1]["channels"]:
            continue
        scale_c = 1.0 / w[c] if w[c] > 0 else math.inf
        if v > ADEQUACY_FACTOR * scale_c:
            unit = f"{v * 1e3:.3g} mm" if c == "x" else f"{v / 1e3:.3g} kPa"
            ref = f"{scale_c * 1e3:.3g} mm" if c == "x" else f"{scale_c / 1e3:.3g} kPa"
            notes.append(
                f"the fitted model leaves {c} errors of {unit} RMS, more than "
                f"{ADEQUACY_FACTOR:g}x its residual scale ({ref}, 1/weight): it does not "
                "describe this log (e.g. a line with waves fitted with the lumped model), "
                "and the fitted fields may be biased"
            )
    if notes:
        warnings.warn("; ".join(notes), ModelInadequacyWarning, stacklevel=2)
    result = IdentificationResult(
        params=current,
        fields=fields,
        values=values,
        se=se,
        rel_se=rel_se,
        correlation=corr,
        initial={f: start[f] for f in fields},
        rms=pred.rms,
        residuals=r.fun,
        window=sh.W * sh.dt,
        plant=plant,
        stages=stages,
        prediction=pred,
        start_offsets=offsets.copy(),
        warnings=notes,
    )
    if check:
        for i, f in enumerate(fields):
            if r.active_mask[i] != 0:
                err = error(
                    f,
                    values[f],
                    "a field the log determines: the fit ran to its bound (a factor 10 "
                    "from the start, or 0), so the log or the other fields' values do "
                    "not explain it; fit the fields that set the same force or flow "
                    "together, or give a better start",
                )
                err.result = result
                raise err
        # Correlated pairs first (the later field of the pair is named), then the rest.
        for i, f in enumerate(fields):
            _check_corr(f, i, list(fields), cov, max_corr, values[f], result)
        for i, f in enumerate(fields):
            if not rel_se[f] <= max_rel_se:
                err = error(
                    f,
                    values[f],
                    "a field the log determines: its fitted relative standard error is "
                    f"{_pct(rel_se[f])} (limit {max_rel_se * 100:g} %): "
                    + _why(f, JtJ, i, list(fields)),
                )
                err.result = result
                raise err
    return result


def _check_corr(f, i, names, cov, max_corr, value, result) -> None:
    """Refuses field ``i`` when its estimate is correlated beyond ``max_corr`` with an
    earlier field's (the pair is then determined only as a combination)."""
    d = np.sqrt(np.abs(np.diag(cov[: len(names), : len(names)])))
    for j in range(i):
        if not (np.isfinite(d[i]) and np.isfinite(d[j]) and d[i] > 0 and d[j] > 0):
            continue
        c = abs(float(cov[i, j])) / (d[i] * d[j])
        if c > max_corr:
            err = error(
                f,
                value,
                f"a field the log determines apart from the others: its estimate is {c:.4f} "
                f"correlated with {names[j]}'s (limit max_corr = {max_corr:g}), so the log "
                "sets only a combination of the two; fit one of them with the other known"
                + (
                    " (L_l also sets V_l = A_l L_l, and a pressure response sees A_max / V_l)"
                    if {f, names[j]} == {"A_max", "L_l"}
                    else ""
                ),
            )
            if result is not None:
                err.result = result
            raise err


def _pct(rel: float) -> str:
    return "unbounded" if not math.isfinite(rel) else f"{rel * 100:.3g} %"


def _why(f: str, JtJ: np.ndarray, i: int, names: list[str]) -> str:
    """Why a field is not determined: a weak column or a column nearly parallel to
    another field's (the largest cosine between the Jacobian's columns)."""
    diag = np.diag(JtJ)
    best, other = 0.0, None
    for j in range(len(names)):
        if j != i and diag[i] > 0 and diag[j] > 0:
            c = abs(float(JtJ[i, j])) / math.sqrt(diag[i] * diag[j])
            if c > best:
                best, other = c, names[j]
    if other is not None and best > 0.99:
        return (
            f"its effect on the log is {best:.4f} correlated with {other}'s (fit one of "
            "them, or log what tells them apart)"
        )
    if f in ("V_a0", "L_l", "m", "A_a"):
        return (
            "it changes the predictions too little over this log (the lumped chamber "
            "follows the line within a millisecond); log p_a, or fix it from a drawing"
        )
    return "it changes the predictions too little over this log (excite it more)"


def _cov(JtJ: np.ndarray, s2: float) -> np.ndarray:
    """``s2 (J^T J)^-1`` by eigendecomposition; directions of a (numerically) null space
    make every field with a component in them unbounded (inf)."""
    w, V = np.linalg.eigh(0.5 * (JtJ + JtJ.T))
    tol = max(float(w.max()), 0.0) * 1e-12 if w.size else 0.0
    ok = w > tol
    cov = (V[:, ok] / w[ok]) @ V[:, ok].T
    if np.any(~ok):
        bad = np.any(np.abs(V[:, ~ok]) > 1e-6, axis=1)
        cov[bad, :] = np.inf
        cov[:, bad] = np.inf
    return s2 * cov


def _cluster_cov(J, res, JtJ, sh, cov_white) -> np.ndarray:
    """The window-clustered ("sandwich") covariance ``B M B``: ``B = (J^T J)^-1``, ``M =
    sum_w g_w g_w^T`` with ``g_w = J_w^T r_w`` the gradient of window ``w``'s residuals.
    Residuals correlated within a window (start-state errors, quantisation) count once
    per window, not once per sample; never smaller than the white-residual covariance."""
    from scipy.sparse import csr_matrix

    nw, W = len(sh.starts), sh.W
    rows = np.arange(res.size)
    A = csr_matrix((np.ones(res.size), ((rows // W) % nw, rows)), shape=(nw, res.size))
    Jr = J.multiply(res[:, None]) if hasattr(J, "multiply") else J * res[:, None]
    G = A @ Jr
    G = G.toarray() if hasattr(G, "toarray") else np.asarray(G)
    M = G.T @ G
    B = _cov(JtJ, 1.0)
    if not np.all(np.isfinite(B)):
        return cov_white
    cov = B @ M @ B
    # never claim more than the white estimate
    d = np.maximum(np.abs(np.diag(cov)), np.abs(np.diag(cov_white)))
    scale = np.sqrt(d / np.maximum(np.abs(np.diag(cov)), 1e-300))
    return cov * np.outer(scale, scale)


def _se(JtJ: np.ndarray, s: float) -> np.ndarray:
    c = np.diag(_cov(JtJ, s * s))
    return np.sqrt(np.where(np.isfinite(c), np.abs(c), np.inf))


def _check_motion(fields, sh: _Shooter) -> None:
    v = sh.v0
    moving = np.abs(v) > MOTION_SPEED
    frac = float(np.mean(moving))
    for f in fields:
        if f not in _MOTION_FIELDS:
            continue
        if frac < 0.02:
            raise error(
                f,
                getattr(PlantParams(), f),
                "a field the log determines: friction needs motion, and the piston moves "
                f"faster than {MOTION_SPEED * 1e3:g} mm/s in {frac * 100:.2g} % of the "
                f"samples (max |v| {float(np.max(np.abs(v))) * 1e3:.3g} mm/s; at least 2 % "
                "is needed): log motion through the stroke (pneumri.excitation('ramps'))",
            )
        if f == "F_f" and (not np.any(v > MOTION_SPEED) or not np.any(v < -MOTION_SPEED)):
            raise error(
                f,
                getattr(PlantParams(), f),
                "a field the log determines: Coulomb friction needs motion in both "
                "directions, and the log moves one way only",
            )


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
    window = _real_where(
        "window", window, lambda v: 0.01 <= v <= 100, "a window length in [0.01, 100] s"
    )
    sh = _Shooter(
        data, window, plant, None if hifi is None else dict(hifi), DEFAULT_WEIGHTS,
        worker_count(workers), None,
    )  # fmt: skip
    return _prediction(sh, params)


# ParameterError is what a refusal raises: a ValueError with .field, .value, .allowed.
assert issubclass(ParameterError, ValueError)
