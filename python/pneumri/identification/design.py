"""Excitation design and simulated rig logs: :func:`excitation` (valve voltages for
open-loop pressure tests, references for closed-loop logs, each with its stated
guarantees, as an :class:`Excitation`) and :func:`simulate_log` (such a log recorded on a
simulated plant, with the high-fidelity plant's sensor noise)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _core
from .._ahead import reference_ahead
from .._core import DscGains, PlantParams
from ..validation import (
    boolean,
    error,
    finite_samples,
    hifi_options,
    integer,
    plant_params_arg,
    real,
    real_where,
)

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

#: The most samples an excitation may have: one hour at 1 kHz (3.6 million) and some, a
#: few tens of MB per column; more is refused before anything is allocated.
MAX_SAMPLES = 4_000_000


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

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Refuses signals of another length than ``t`` and NaN or infinite samples (the
        sample named, ``excitation.dither[12]``): at construction and again before a
        run, so an array changed in place is caught too (a ``u`` shorter than ``t`` was
        an IndexError, a NaN dither sample applied as 0 V)."""
        self.t = finite_samples("excitation.t", self.t)
        n = self.t.size
        if n < 2:
            raise error("excitation.t", f"length {n}", "at least 2 samples")
        self.dt = real_where("excitation.dt", self.dt, lambda v: v > 0, "a period > 0 s")
        if (self.u is None) == (self.x_d is None):
            raise error(
                "excitation", self.kind, "either u (open loop) or x_d, dx_d, ddx_d (a reference)"
            )
        for name in ("u", "x_d", "dx_d", "ddx_d", "dither"):
            v = getattr(self, name)
            if v is not None:
                setattr(self, name, finite_samples(f"excitation.{name}", v, n))
        if self.x_d is not None and (self.dx_d is None or self.ddx_d is None):
            raise error("excitation", self.kind, "x_d with dx_d and ddx_d (a reference)")
        if self.u is not None and self.dither is not None:
            raise error("excitation.dither", "an array", "None with u (open loop)")

    @property
    def closed_loop(self) -> bool:
        """True for a reference (run it under a controller), False for valve voltages."""
        return self.x_d is not None

    @property
    def reference(self):
        """The reference as a :class:`pneumri.Reference` (closed-loop kinds only)."""
        from .._api import Reference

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
        # The smaller root of ta (T - ta) = d / accel, in the form without cancellation
        # (T - sqrt(disc) is 0 in floats for a tiny move: a division by zero below).
        ta = T / 2.0 if disc <= 0 else 2.0 * d / accel / (T + math.sqrt(disc))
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
    # One tone at a time: memory of one signal, not tones x samples.
    s = np.zeros_like(t)
    for f, ph in zip(freqs, phases):
        s += np.sin(2 * np.pi * f * t + ph)
    peak = float(np.max(np.abs(s))) if s.size else 1.0
    return s / (peak if peak > 0 else 1.0)


#: The share of a ``closed-loop`` excitation's duration given to its ramps and holds
#: (the move back to the middle included); the multisine has the rest.
_RAMP_SHARE = 0.6


def _ramp_moves(sp, span, per_move, accel, ramp_time, back, strict):
    """The ``(duration, target)`` moves and 0.2 s holds of the ramps: for each speed of
    ``sp`` a move out and one back through the middle, passes repeated while the time
    lasts. ``strict``: no move that would end after ``ramp_time - back`` (the ramps stay
    within their share); otherwise whole passes until ``ramp_time`` is filled."""
    pts: list[tuple[float, float]] = []
    total, x_at = 0.0, 0.0
    while total < ramp_time:
        for s in sp:
            a_s = min(span, 0.5 * s * per_move)
            for target in (a_s, -a_s):
                move = abs(target - x_at) / s + s / accel
                if strict and total + move + 0.2 + back > ramp_time:
                    return pts or [(move, target)]
                pts += [(move, target), (0.2, target)]
                total += move + 0.2
                x_at = target
    return pts


def _position_multisine(m, dt, amp, band, tones, rng, speed, accel) -> np.ndarray:
    """``m`` samples of a position multisine of peak ``amp`` (the tones of
    :func:`_multisine` in ``band`` Hz, phases from ``rng``), faded in and out over up to 1 s with a
    minimum-jerk window (zero speed and acceleration at both ends), scaled down where
    needed to keep ``|v| <= speed`` and ``|a| <= accel``."""
    tt = np.arange(1, m + 1) * dt
    part = amp * _multisine(tt, band[0], band[1], tones, rng)
    fade = min(1.0, 0.5 * m * dt)
    for r in (tt / fade, (tt[-1] + dt - tt) / fade):
        r = np.clip(r, 0.0, 1.0)
        part *= r**3 * (10 - 15 * r + 6 * r * r)
    if m > 2:
        vp = np.gradient(part, dt)
        ap = np.gradient(vp, dt)
        part *= min(
            1.0,
            speed / max(float(np.max(np.abs(vp))), 1e-12),
            accel / max(float(np.max(np.abs(ap))), 1e-12),
        )
    return part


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
    - ``"closed-loop"``: the ramps and holds, and a move back to the middle, within the
      first 60 % of ``duration`` (whole moves only: a pass through the speeds, repeated
      while its moves fit), then for the rest a band-limited multisine in position
      (``tones`` log-spaced tones in ``f_min`` .. ``min(f_max, 2)`` Hz, phases drawn from
      ``seed``, faded in and out over 1 s, peak ``amplitude`` m, default a third of the
      span, scaled down where needed to keep the speed and acceleration limits) for
      velocities of every level and sign; ``dither`` (V, default 0)
      is a seeded multisine of that peak to add to the controller's output, which
      excites the valve and the line where the controller alone would hold it still.

    **Guarantee of the closed-loop kinds:** ``|x_d| <= stroke_fraction * L_c / 2`` (the
    default 0.6 keeps 30 mm from each stop), ``|dx_d| <= max(speeds)``, ``|ddx_d| <=
    accel`` (a little more where a move is too short for its speed), ``|dither| <=
    dither``. The piston stays in the stroke only as well as the controller tracks: keep
    its tracking error below the margin (the DSC, ``simulate_log``'s default, stays within
    about 2 mm on the default 30 s ``closed-loop`` reference on the lumped plant, within
    about 9 mm on the high-fidelity one) and ``dither`` small (0.1-0.3 V).

    At most :data:`MAX_SAMPLES` samples (``duration / dt``; one hour at 1 kHz fits): a
    longer signal is refused before anything is allocated.

    Returns an :class:`Excitation`. Bad arguments are a :class:`pneumri.ParameterError`
    naming the argument, its value and what is allowed."""
    if not isinstance(kind, str) or kind not in EXCITATION_KINDS:
        raise error("kind", kind, "one of " + ", ".join(EXCITATION_KINDS))
    duration = real_where(
        "duration", duration, lambda v: 0 < v <= 3600, "a duration in (0, 3600] s"
    )
    dt = real_where("dt", dt, lambda v: 0 < v <= 0.01, "a sample period in (0, 0.01] s")
    seed = integer("seed", seed, 0)
    rng = np.random.default_rng(seed)
    n = round(duration / dt)
    if n < 2:
        raise error("duration", duration, f"at least 2 samples of dt = {dt} s")
    if n > MAX_SAMPLES:
        # Refused before anything is allocated (a few arrays of n floats each).
        raise error(
            "duration",
            duration,
            f"at most {MAX_SAMPLES:,} samples (MAX_SAMPLES) of dt = {dt:g} s: a duration "
            f"<= {MAX_SAMPLES * dt:g} s at this dt, or a longer dt",
        )
    t = np.arange(n) * dt
    f_min = real("f_min", f_min, "a frequency in (0, 500] Hz")
    f_max = real("f_max", f_max, "a frequency in (f_min, 500] Hz")
    if not 0 < f_min <= 500:
        raise error("f_min", f_min, "a frequency in (0, 500] Hz")
    if not f_min < f_max <= min(500.0, 0.5 / dt):
        raise error("f_max", f_max, f"a frequency in (f_min, {min(500.0, 0.5 / dt):g}] Hz")
    tones = integer("tones", tones, 1, 1000)
    dither = real_where("dither", dither, lambda v: 0 <= v <= 2, "a dither peak in [0, 2] V")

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
    stroke_fraction = real_where(
        "stroke_fraction", stroke_fraction, lambda v: 0 < v <= 0.9, "a fraction in (0, 0.9]"
    )
    accel = real_where(
        "accel", accel, lambda v: 0 < v <= 50, "an acceleration limit in (0, 50] m/s^2"
    )
    span = stroke_fraction * _HALF_STROKE
    closed = kind == "closed-loop"
    ramp_time = duration if not closed else _RAMP_SHARE * duration
    # The move back to the middle after the ramps (closed-loop), within their share.
    back = span / max(sp) + 1.0 if closed else 0.0
    # Each speed gets an equal share of the ramp time: slow speeds sweep a band around
    # the middle, fast ones the whole span (each move cruises at its speed).
    per_move = max((ramp_time - back) / (2 * len(sp)) - 0.2 - max(sp) / accel, 0.2)
    pts = _ramp_moves(sp, span, per_move, accel, ramp_time, back, closed)
    x, v, a = _smooth_path(pts, dt, accel)
    if closed:
        # Back to the middle, then the multisine for the rest of the duration.
        xb, _, _ = _smooth_path([(abs(x[-1]) / max(sp) + 1.0, -x[-1])], dt, accel)
        x = np.concatenate([x, x[-1] + xb[1:]])
        if x.size < n:
            amp = _amplitude(amplitude, span / 3, span, "m")
            band = (f_min, min(f_max, 2.0))
            ms = _position_multisine(n - x.size, dt, amp, band, tones, rng, max(sp), accel)
            x = np.concatenate([x, x[-1] + ms])
    if x.size < n:
        x = np.concatenate([x, np.full(n - x.size, x[-1])])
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
    noise = boolean("noise", noise)
    p_a = boolean("p_a", p_a)
    ex.check()
    rng = np.random.default_rng(seed)
    n = ex.t.size
    kw: dict[str, Any] = {"plant": plant, "dt": ex.dt}
    hifi = hifi_options(hifi)
    if hifi is not None:
        kw["hifi"] = hifi
    hf = plant == "high-fidelity"
    if ex.closed_loop:
        assert ex.x_d is not None and ex.dx_d is not None and ex.ddx_d is not None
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
            ahead = reference_ahead(ctl, ex.x_d, ex.dx_d, ex.ddx_d, k)
            u = ctl.step(
                xm, pm, float(ex.x_d[k]), float(ex.dx_d[k]), float(ex.ddx_d[k]), ahead=ahead
            )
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
