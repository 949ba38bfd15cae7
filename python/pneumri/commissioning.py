"""Commissioning a rig: :func:`commission` runs a safe closed-loop excitation on a rig whose
plant is not known, identifies the plant through the line from what it logged, and returns
the model (and a configured controller) to run it with.

The rig is any object with ``measure() -> (x, p_v)`` and ``step(u) -> (x, p_v)`` at the
controller's period (a :class:`pneumri.Plant` is one; a hardware wrapper that writes the
valve voltage, waits for the period and reads the two sensors is another).

What it guarantees (docs/commissioning.md gives the measurements behind each):

- **Bounded rig time**: at most ``duration`` s of excitation (default 30 s, at most 60 s)
  plus the approach move from where the piston rests to the excitation's start (at most
  :data:`MAX_APPROACH` s); the total is checked before the first command.
- **Away from the end stops**: the excitation's reference stays within
  :data:`STROKE_FRACTION` of the half stroke (37.5 mm of 75 mm) and the loop runs the
  line-preview law with :func:`commissioning_gains` (a fifth of the default's
  proportional and derivative gains, a twentieth of its integral gain, a Coulomb switch ten
  times as soft: a low-bandwidth loop that the model's errors cannot destabilize); a
  reading closer than :data:`STOP_MARGIN` (10 mm) to an end stop aborts. Measured with the default model on a 3 x 3 x 3 x 3 grid of
  the envelope (b 0.5-15 N s/m, F_f 0.05-4.5 N, d_f -5..5 N, line 5-15 m), the tuner's
  corners and lines of 6 and 14 m, both plants (92 rigs each): the piston came no closer
  than 35.0 mm to a stop (``benches/commission_envelope.py``; ``tests/test_commission.py``
  checks the envelope's 16 corners).
- **Clean aborts**: Ctrl-C, a reading outside the stroke or the supply range (or not two
  finite numbers), a rig call that raises or answers after more than ``timeout`` s: the
  valve is sent to its neutral 5 V (where the rig still answers), and
  :class:`CommissionError` carries the reason and the log so far.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _core
from ._ahead import reference_ahead
from ._core import LinePreviewGains, ParameterError, PlantParams
from .identification import DEFAULT_FIELDS, IdentificationResult, excitation, identify
from .identification.design import Excitation
from .validation import error, integer, plant_params_arg, real_where

#: The longest excitation :func:`commission` runs, s of rig time.
MAX_DURATION = 60.0
#: The default excitation, s.
DEFAULT_DURATION = 30.0
#: The longest approach move from the piston's rest to the excitation's start, s.
MAX_APPROACH = 5.0
#: Speed of the approach move at its fastest, m/s.
APPROACH_SPEED = 0.02
#: The excitation's reference stays within this fraction of the half stroke.
STROKE_FRACTION = 0.5
#: Peak of the seeded dither added to the commanded voltage during the excitation, V (a
#: multisine of 5-40 Hz, 1 % of the valve's range: it excites the valve and the line
#: above the loop's bandwidth; ``seed`` draws its phases).
DITHER = 0.1
#: The commissioning loop's gains: these fractions of the default line-preview gains.
GAIN_FRACTIONS = {"kp": 0.2, "kd": 0.2, "ki": 0.05}
#: The commissioning loop's prior spreads of the friction estimates (``b_spread`` N s/m,
#: ``F_f_spread`` N): wide, because the model it starts from may be anywhere in the
#: envelope (the default controller's tighter spreads are for a model that is right).
PRIOR_SPREADS = {"b_spread": 10.0, "F_f_spread": 5.0}
#: The commissioning loop's Coulomb switch width, m/s (``friction_width``; the default
#: controller's is 0.41 mm/s): spread over +-4 mm/s, because the friction it compensates
#: is the model's, not yet the rig's (with the default width the piston came within
#: 10.1 mm of a stop on the envelope, with this one 35.0 mm: benches/commission_envelope.py).
FRICTION_WIDTH = 0.004
#: The line-preview options a rig with a real (distributed) line runs with after
#: commissioning through the line (``plant="high-fidelity"``): the line's laminar drop in
#: the estimator's reconstruction and its rate gate (docs/controllers.md, "The estimator
#: started at the truth"). A commissioning on the lumped model keeps the defaults.
REAL_LINE_GAINS = {"est_line_drop": 1.0, "est_rate_gate": 0.3}
#: A reading closer than this to an end stop aborts, m.
STOP_MARGIN = 0.010
#: The valve's neutral command, V: where every abort leaves it.
NEUTRAL_U = 5.0
#: The readings' plausible pressure range: from this fraction of the atmosphere to the
#: supply plus :data:`SUPPLY_MARGIN` (Pa).
P_LOW_FRACTION = 0.8
SUPPLY_MARGIN = 0.5e5


class CommissionError(RuntimeError):
    """Commissioning stopped: ``reason`` says why, ``log`` holds what was logged (a
    DataFrame with ``t, u, x, p_v``, possibly empty), ``neutral`` whether the valve was
    sent to 5 V."""

    def __init__(self, reason: str, log: Any, neutral: bool) -> None:
        super().__init__(
            f"commissioning stopped: {reason} "
            f"({len(log)} samples logged; valve {'at 5 V' if neutral else 'not reached'})"
        )
        self.reason = reason
        self.log = log
        self.neutral = neutral


@dataclass
class CommissionResult:
    """What :func:`commission` found: ``params`` (the identified model, a ``PlantParams``
    for ``model=``), ``gains`` (the line-preview gains to use: the defaults, whose feedback
    follows the model, with :data:`REAL_LINE_GAINS` when the fit was through the line), ``log`` (the excitation's log, a DataFrame ``t, u, x, x_d, p_v``),
    ``identification`` (the fit), ``model`` (the model it started from), ``excitation``
    and ``settings``."""

    params: PlantParams
    gains: LinePreviewGains
    log: Any
    identification: IdentificationResult
    model: PlantParams
    excitation: Excitation
    settings: dict[str, Any] = field(default_factory=dict)

    def controller(self, dt: float | None = None):
        """A :class:`pneumri.Controller` (line-preview) with the commissioned model and
        gains."""
        return _core.Controller(
            model=self.params, gains=self.gains, controller="line-preview", dt=dt
        )

    @property
    def min_stop_distance(self) -> float:
        """The closest the piston came to an end stop during the excitation, m."""
        half = 0.5 * self.model.L_c
        return float(half - np.max(np.abs(self.log["x"].to_numpy())))

    def summary(self) -> str:
        """The fitted fields beside the start model's, with their standard errors, the rig
        time and the closest approach to an end stop."""
        head = (
            f"commissioned on {self.settings['plant']} model, "
            f"{self.settings['rig_time']:.1f} s of rig time "
            f"(approach {self.settings['approach']:.1f} s), closest to an end stop "
            f"{self.min_stop_distance * 1e3:.1f} mm"
        )
        lines = [
            head,
            f"{'field':>8} {'start':>12} {'identified':>12} {'std err':>10}",
        ]
        for f in self.identification.fields:
            lines.append(
                f"{f:>8} {getattr(self.model, f):>12.5g} {self.identification.values[f]:>12.5g} "
                f"{self.identification.se[f]:>10.2g}"
            )
        rms = self.identification.rms
        lines.append("residual RMS: " + ", ".join(f"{c} {v:.3g}" for c, v in sorted(rms.items())))
        return "\n".join(lines)

    def plot(self, path: str | None = None):
        """The excitation (x and x_d, mm; u, V; p_v, kPa) and the identified model's
        prediction of the log; written to ``path`` if given. Returns the figure."""
        import matplotlib

        if path is not None:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        log = self.log
        t = log["t"].to_numpy()
        pred = self.identification.prediction
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True, constrained_layout=True)
        axes[0].plot(t, log["x_d"] * 1e3, "k--", lw=1, label="x_d (excitation)")
        axes[0].plot(t, log["x"] * 1e3, lw=1, label="x (measured)")
        if pred is not None:
            axes[0].plot(pred.t, pred.x * 1e3, lw=1, label="x (identified model, windows)")
        axes[0].set_ylabel("mm")
        axes[0].legend(loc="upper right", fontsize=8)
        axes[1].plot(t, log["u"], lw=0.8)
        axes[1].set_ylabel("u, V")
        axes[2].plot(t, log["p_v"] / 1e3, lw=0.8, label="p_v (measured)")
        if pred is not None:
            axes[2].plot(pred.t, pred.p_v / 1e3, lw=0.8, label="p_v (identified model)")
        axes[2].set_ylabel("kPa")
        axes[2].set_xlabel("t, s")
        axes[2].legend(loc="upper right", fontsize=8)
        fig.suptitle(
            f"Commissioning: {self.settings['plant']} model, line-preview controller, "
            f"{self.settings['rig_time']:.0f} s of rig time"
        )
        if path is not None:
            fig.savefig(path)
            plt.close(fig)
        return fig

    def save(self, path) -> None:
        """Writes the commissioned model and gains in one file: a parameter file
        (``{"params": {...}}``, what :func:`pneumri.load_params`, ``--params`` and the C
        ABI's ``pneu_config_load_params`` read) that is also a gains file (``"controller":
        "line-preview", "gains": {...}``, what :func:`pneumri.load_gains`, ``--gains`` and
        ``pneu_config_load_gains`` read; each reader ignores the other's entries), with the
        fit's standard errors beside them."""
        import json
        import os

        from .gains_file import gains_document

        doc = {
            "params": self.params.to_dict(),
            **gains_document("line-preview", self.gains),
            "identified": {
                f: {"value": self.identification.values[f], "se": self.identification.se[f]}
                for f in self.identification.fields
            },
            "commissioning": {
                k: v for k, v in self.settings.items() if isinstance(v, (int, float, str))
            },
        }
        with open(os.fspath(path), "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=2)
            f.write("\n")


def commissioning_gains() -> LinePreviewGains:
    """The line-preview gains of the commissioning loop: the defaults with ``kp``, ``kd``
    and ``ki`` scaled by :data:`GAIN_FRACTIONS`, the estimator's prior spreads
    :data:`PRIOR_SPREADS` and the Coulomb switch's width :data:`FRICTION_WIDTH`."""
    g = LinePreviewGains()
    return g.replace(
        **{k: f * getattr(g, k) for k, f in GAIN_FRACTIONS.items()},
        **PRIOR_SPREADS,
        friction_width=FRICTION_WIDTH,
    )


def _approach(x0: float, x1: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A minimum-jerk move from ``x0`` to ``x1`` (at most :data:`APPROACH_SPEED`, at least
    1 s): ``x_d, dx_d, ddx_d`` with exact derivatives, the last sample at ``x1``."""
    d = x1 - x0
    T = max(1.0, 1.875 * abs(d) / APPROACH_SPEED)
    n = max(1, round(T / dt))
    s = np.arange(n) * dt / T
    x = x0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    v = d / T * (30 * s**2 - 60 * s**3 + 30 * s**4)
    a = d / T**2 * (60 * s - 180 * s**2 + 120 * s**3)
    return x, v, a


def _reading(value: Any, what: str) -> tuple[float, float]:
    """A rig's answer as two finite floats, or a ValueError saying what came back."""
    try:
        x, p = value
        x, p = float(x), float(p)
    except (TypeError, ValueError):
        raise ValueError(f"{what} returned {value!r}, not (x, p_v)") from None
    if not (math.isfinite(x) and math.isfinite(p)):
        raise ValueError(f"{what} returned a non-finite reading ({x!r}, {p!r})")
    return x, p


def commission(
    rig: Any,
    *,
    model: PlantParams | Mapping[str, float] | None = None,
    duration: float | None = None,
    seed: int = 0,
    plant: str = "high-fidelity",
    fields: Sequence[str] | str = DEFAULT_FIELDS,
    dt: float = 1e-3,
    timeout: float | None = 1.0,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> CommissionResult:
    """Commissions ``rig`` (see the module): from ``model`` (default ``PlantParams()``;
    give what you know: bore, stroke, line length and diameter, supply), runs
    :func:`run_excitation` (the ``closed-loop`` excitation, ``duration`` s, default 30, at
    most 60, under the line-preview controller with that model, after a minimum-jerk
    approach from where the piston rests; ``seed`` draws the phases of the excitation's
    position multisine and of the dither), then
    ``identify(log, fields=fields, params=model, plant=plant)`` (the fit through the line
    on ``plant="high-fidelity"``, the default). ``dt``: the rig's period (the
    controller's); ``timeout``: the longest a rig call may take, s (None: no watchdog,
    calls run on this thread); ``progress``: called with a line of text at each phase.
    Returns a :class:`CommissionResult`; raises :class:`CommissionError` on an abort (see
    the module) and :class:`pneumri.ParameterError` for bad arguments (before the rig is
    touched)."""
    if plant not in _core.PLANT_NAMES:
        raise error("plant", plant, f"one of {', '.join(_core.PLANT_NAMES)}")
    model = plant_params_arg("model", model) or PlantParams()
    log, info = run_excitation(
        rig, model=model, duration=duration, seed=seed, dt=dt, timeout=timeout,
        progress=progress,
    )  # fmt: skip
    say = progress or (lambda _msg: None)
    # The fit uses the excitation only (the approach is a slow move, little information).
    n0 = info["approach_samples"]
    fit_log = {c: log[c].to_numpy()[n0:] for c in ("t", "u", "x", "p_v")}
    fit_log["t"] = fit_log["t"] - fit_log["t"][0]
    say(f"identifying {', '.join(fields) if not isinstance(fields, str) else fields} ...")
    # The readings were guarded against the supply range, so they are absolute; the gauge
    # heuristic (the model's force balance) would mistake an unknown load for gauge.
    # Windows from the replay of the line's state on either plant: on the lumped plant too
    # it is 10-30x faster than the measured start and as accurate (docs/commissioning.md).
    ident = identify(
        fit_log,
        fields=fields,
        params=model,
        plant=plant,
        workers=workers,
        check_units=False,
        start="replay",
    )
    return CommissionResult(
        params=ident.params,
        gains=LinePreviewGains(**(REAL_LINE_GAINS if plant == "high-fidelity" else {})),
        log=log,
        identification=ident,
        model=model,
        excitation=info["excitation"],
        settings={"plant": plant, **{k: v for k, v in info.items() if k != "excitation"}},
    )


def run_excitation(
    rig: Any,
    *,
    model: PlantParams | Mapping[str, float] | None = None,
    duration: float | None = None,
    seed: int = 0,
    dt: float = 1e-3,
    timeout: float | None = 1.0,
    progress: Callable[[str], None] | None = None,
):
    """The rig part of :func:`commission` alone (its arguments; no fit): the approach and
    the excitation under the commissioning loop, with the seeded dither (:data:`DITHER`)
    added to the command, every guard and abort of the module. Returns ``(log, info)``:
    the log (DataFrame ``t, u, x, x_d, p_v``, ``u`` the applied voltage) and ``info``
    (``excitation``, ``duration``, ``approach`` s, ``approach_samples``, ``rig_time``,
    ``wall_time``, ``seed``, ``dt``, ``stroke_fraction``, ``stop_margin``)."""
    for name in ("measure", "step"):
        if not callable(getattr(rig, name, None)):
            raise error("rig", type(rig).__name__, "an object with measure() and step(u)")
    model = plant_params_arg("model", model) or PlantParams()
    duration = DEFAULT_DURATION if duration is None else duration
    duration = real_where(
        "duration",
        duration,
        lambda v: 5.0 <= v <= MAX_DURATION,
        f"an excitation of 5 to {MAX_DURATION:g} s of rig time",
    )
    seed = integer("seed", seed, 0)
    dt = real_where("dt", dt, lambda v: 1e-4 <= v <= 1e-2, "a period in [1e-4, 1e-2] s")
    if timeout is not None:
        timeout = real_where("timeout", timeout, lambda v: v > 0, "None or a time > 0 s")
    say = progress or (lambda _msg: None)
    if progress is not None and not callable(progress):
        raise error("progress", progress, "None or a callable taking a str")
    half = 0.5 * model.L_c
    ex = excitation(
        "closed-loop",
        duration=duration,
        seed=seed,
        stroke_fraction=STROKE_FRACTION,
        dither=DITHER,
        dt=dt,
    )
    ctl = _core.Controller(
        model=model, gains=commissioning_gains(), controller="line-preview", dt=dt
    )
    p_lo, p_hi = P_LOW_FRACTION * model.p_0, model.p_s + SUPPLY_MARGIN

    pool = ThreadPoolExecutor(max_workers=1) if timeout is not None else None
    rows: list[tuple[float, float, float, float, float]] = []
    neutral = False

    def call(fn, *args):
        if pool is None:
            return fn(*args)
        fut = pool.submit(fn, *args)
        try:
            return fut.result(timeout=timeout)
        except FutureTimeout:
            raise TimeoutError(f"the rig did not answer within {timeout:g} s") from None

    def frame():
        import pandas as pd

        return pd.DataFrame(rows, columns=["t", "u", "x", "x_d", "p_v"])

    def stop(reason: str, answering: bool = True):
        nonlocal neutral
        if answering:
            try:
                call(rig.step, NEUTRAL_U)
                neutral = True
            except Exception:  # noqa: BLE001 - the abort's reason is the first failure
                neutral = False
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        return CommissionError(reason, frame(), neutral)

    try:
        x, p = _reading(call(rig.measure), "rig.measure()")
    except TimeoutError as exc:
        raise stop(str(exc), answering=False) from None
    except ValueError as exc:
        raise stop(str(exc)) from None
    if abs(x) > half:
        raise stop(f"x = {x:g} m: outside the stroke (|x| <= {half:g} m; a position in mm?)")
    ax, av, aa = _approach(x, float(ex.x_d[0]), dt)
    approach = ax.size * dt
    if approach > MAX_APPROACH:
        raise stop(f"the approach from x = {x:g} m would take {approach:.1f} s")
    x_d = np.concatenate([ax, ex.x_d])
    dx_d = np.concatenate([av, ex.dx_d])
    ddx_d = np.concatenate([aa, ex.ddx_d])
    dither = np.concatenate([np.zeros(ax.size), ex.dither])
    # The stop guard: 10 mm from an end stop; a piston resting closer (at a stop) is
    # allowed back out, but never further in.
    limit = max(half - STOP_MARGIN, abs(x) + 0.002)
    say(f"approach {approach:.1f} s, then {duration:g} s of excitation")
    t0 = time.perf_counter()
    try:
        for k in range(x_d.size):
            if not (p_lo <= p <= p_hi):
                raise stop(
                    f"p_v = {p:g} Pa at t = {k * dt:g} s: outside the supply range "
                    f"[{p_lo:g}, {p_hi:g}] Pa (absolute pressures in Pa?)"
                )
            if abs(x) > limit:
                raise stop(
                    f"x = {x:g} m at t = {k * dt:g} s: closer than {STOP_MARGIN * 1e3:g} mm "
                    f"to an end stop (|x| <= {half - STOP_MARGIN:g} m)"
                )
            if abs(x) <= half - STOP_MARGIN:
                limit = half - STOP_MARGIN
            ahead = reference_ahead(ctl, x_d, dx_d, ddx_d, k)
            u = ctl.step(x, p, float(x_d[k]), float(dx_d[k]), float(ddx_d[k]), ahead=ahead)
            u = min(10.0, max(0.0, u + float(dither[k])))
            rows.append((k * dt, u, x, float(x_d[k]), p))
            try:
                x, p = _reading(call(rig.step, u), "rig.step(u)")
            except TimeoutError as exc:
                raise stop(str(exc), answering=False) from None
            except ValueError as exc:
                raise stop(str(exc)) from None
    except KeyboardInterrupt:
        raise stop("interrupted (Ctrl-C)") from None
    except CommissionError:
        raise
    except Exception as exc:
        raise stop(f"the rig raised {type(exc).__name__}: {exc}") from exc
    try:
        call(rig.step, NEUTRAL_U)
    except Exception as exc:
        raise stop(f"the rig failed after the excitation: {exc}", answering=False) from exc
    if pool is not None:
        pool.shutdown(wait=False)
    wall = time.perf_counter() - t0
    return frame(), {
        "excitation": ex,
        "duration": duration,
        "approach": approach,
        "approach_samples": ax.size,
        "rig_time": (x_d.size + 1) * dt,
        "wall_time": wall,
        "seed": seed,
        "dt": dt,
        "stroke_fraction": STROKE_FRACTION,
        "stop_margin": STOP_MARGIN,
    }


# --------------------------------------------------------------------------- acceptance

#: The references of :func:`acceptance`: the paper's three (its figures the targets) and
#: two held-out references of :mod:`pneumri.benchmark` (its lumped targets).
ACCEPTANCE_REFERENCES = ("sine", "smooth-square", "periodic-4s", "multisine-0", "ramp-hold-1")
#: A run of :func:`acceptance` passes within this factor of its targets ...
ACCEPTANCE_FACTOR = 2.0
#: ... with the valve saturated at most this fraction of the time ...
MAX_SATURATION = 0.25
#: ... and the command varying at most this much, V/s.
MAX_VARIATION = 100.0
#: The identified fields whose errors :func:`acceptance` reports (``d_f`` as the constant
#: force ``p_b A_b + d_f``: all a log sees of ``d_f`` and ``p_b``).
ACCEPTANCE_FIELDS = ("b", "F_f", "d_f", "A_max")


def acceptance_rigs() -> dict[str, dict[str, float]]:
    """The rigs of :func:`acceptance` (the truth, as fields on ``PlantParams()``): every
    corner of ``pneumri.tune.DEFAULT_CORNERS`` (``"corner 0"`` ...) and the nominal rig
    with lines of 6 and 14 m (``"line 6 m"``, ``"line 14 m"``)."""
    from . import tune

    rigs = {f"corner {i}": dict(c) for i, c in enumerate(tune.DEFAULT_CORNERS)}
    rigs.update({"line 6 m": {"L_l": 6.0}, "line 14 m": {"L_l": 14.0}})
    return rigs


def _acceptance_targets(references) -> dict[str, tuple[Any, tuple[float, float]]]:
    """``name -> (reference for simulate, (max, steady) target in m)``."""
    from . import benchmark, tune

    held = {r.name: r for r in benchmark.references("held-out")}
    known = [*tune.PAPER_TARGETS, *held]
    names = ACCEPTANCE_REFERENCES if references is None else references
    if isinstance(names, str) or not isinstance(names, Sequence) or not names:
        raise error("references", names, "a non-empty list of names of " + ", ".join(known))
    out: dict[str, tuple[Any, tuple[float, float]]] = {}
    for n in names:
        if n in tune.PAPER_TARGETS:
            out[n] = (n, tune.PAPER_TARGETS[n])
        elif n in held:
            out[n] = (held[n].reference, benchmark.targets("lumped"))
        else:
            raise error("references", n, "names of " + ", ".join(known))
    return out


def _acceptance_rig_list(rigs) -> dict[str, PlantParams]:
    """``name -> truth`` from ``rigs`` (None, names of :func:`acceptance_rigs`, or a
    mapping name -> PlantParams fields)."""
    defaults = acceptance_rigs()
    if rigs is None:
        rigs = defaults
    elif isinstance(rigs, Sequence) and not isinstance(rigs, str) and rigs:
        for r in rigs:
            if r not in defaults:
                raise error("rigs", r, "names of " + ", ".join(defaults) + ", or a dict")
        rigs = {r: defaults[r] for r in rigs}
    if not isinstance(rigs, Mapping) or not rigs:
        raise error("rigs", rigs, "None, names of the default rigs or a dict name -> fields")
    out = {}
    for name, fields in rigs.items():
        if not isinstance(fields, Mapping):
            raise error(f"rigs[{name!r}]", fields, "a dict of PlantParams fields")
        out[str(name)] = PlantParams().replace(**dict(fields))
    return out


def acceptance(
    plants: Sequence[str] | str = ("lumped", "high-fidelity"),
    rigs: Sequence[str] | Mapping[str, Mapping[str, float]] | None = None,
    references: Sequence[str] | None = None,
    *,
    duration: float | None = None,
    seed: int = 0,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
):
    """The commissioning acceptance: on each of ``plants``, each rig of ``rigs`` (default
    :func:`acceptance_rigs`; names of those, or a dict name -> ``PlantParams`` fields of
    the truth) is a ``pneumri.Plant`` of that kind (its own sensor noise on the
    high-fidelity plant), commissioned with :func:`commission` (``duration``, ``seed``,
    ``workers``) from ``PlantParams()`` with the rig's line length given (what a user
    knows), then tracks each of ``references`` (default :data:`ACCEPTANCE_REFERENCES`;
    names of the paper's references or of the benchmark's held-out ones) with the default
    controller, the commissioned model and gains (``simulate_many``). A run passes when its
    max and steady errors are within :data:`ACCEPTANCE_FACTOR` times its targets (the
    paper's figures; the benchmark's lumped targets for held-out references), the valve
    saturates at most :data:`MAX_SATURATION` of the time and the command varies at most
    :data:`MAX_VARIATION` V/s.

    Returns a ``pandas.DataFrame``, one row per plant x rig x reference: ``plant, rig,
    reference``; the identification's ``b_error, F_f_error, A_max_error`` (relative),
    ``force_error`` (N, of ``p_b A_b + d_f``) and the fitted ``b, F_f, d_f, A_max``; the
    run's ``max_abs_error, steady_error`` (m), ``target_max, target_steady`` (m, before
    the factor), ``valve_saturation`` (fraction), ``command_variation`` (V/s), ``passed``;
    ``rig_time`` (s) and ``commission_error`` ("" or why commissioning failed; the run's
    columns are then NaN and ``passed`` False). :func:`acceptance_markdown` prints it."""
    import pandas as pd

    from ._api import simulate_many

    plant_list = [plants] if isinstance(plants, str) else plants
    if not isinstance(plant_list, Sequence) or not plant_list:
        raise error("plants", plants, f"a list of {', '.join(_core.PLANT_NAMES)}")
    for p in plant_list:
        if p not in _core.PLANT_NAMES:
            raise error("plants", p, f"names of {', '.join(_core.PLANT_NAMES)}")
    truths = _acceptance_rig_list(rigs)
    refs = _acceptance_targets(references)
    if progress is not None and not callable(progress):
        raise error("progress", progress, "None or a callable taking a str")
    say = progress or (lambda _msg: None)
    nan = float("nan")
    rows: list[dict[str, Any]] = []
    for plant in plant_list:
        for name, truth in truths.items():
            say(f"{plant}: commissioning {name} ...")
            base: dict[str, Any] = {"plant": plant, "rig": name}
            try:
                com = commission(
                    _core.Plant(truth, plant=plant),
                    model=PlantParams().replace(L_l=truth.L_l),
                    duration=duration,
                    seed=seed,
                    plant=plant,
                    workers=workers,
                )
            except (CommissionError, ValueError) as exc:
                for ref in refs:
                    rows.append(
                        {**base, "reference": ref, "passed": False, "commission_error": str(exc)}
                    )
                continue
            est = com.params
            base.update({f"{f}_error": getattr(est, f) / getattr(truth, f) - 1
                         for f in ("b", "F_f", "A_max")})  # fmt: skip
            base["force_error"] = (est.d_f + est.p_b * est.A_b) - (
                truth.d_f + truth.p_b * truth.A_b
            )
            base.update({f: getattr(est, f) for f in ACCEPTANCE_FIELDS})
            base["rig_time"] = com.settings["rig_time"]
            runs = simulate_many(
                [
                    {"reference": r, "plant": plant, "params": truth, "model": est,
                     "gains": com.gains}
                    for r, _ in refs.values()
                ],
                workers=workers,
            )  # fmt: skip
            for (ref, (_, (t_max, t_ss))), res in zip(refs.items(), runs):
                m = res.metrics
                ok = (
                    m["max_abs_error"] <= ACCEPTANCE_FACTOR * t_max
                    and m["steady_error"] <= ACCEPTANCE_FACTOR * t_ss
                    and m["valve_saturation"] <= MAX_SATURATION
                    and m["command_variation"] <= MAX_VARIATION
                )
                rows.append({**base, "reference": ref,
                             **{k: m[k] for k in ("max_abs_error", "steady_error",
                                                  "valve_saturation", "command_variation")},
                             "target_max": t_max, "target_steady": t_ss,
                             "passed": bool(ok), "commission_error": ""})  # fmt: skip
    columns = ["plant", "rig", "reference", "b_error", "F_f_error", "A_max_error",
               "force_error", *ACCEPTANCE_FIELDS, "max_abs_error", "steady_error",
               "target_max", "target_steady", "valve_saturation", "command_variation",
               "passed", "rig_time", "commission_error"]  # fmt: skip
    df = pd.DataFrame(rows, columns=columns)
    num = [c for c in columns if c not in ("plant", "rig", "reference", "passed",
                                           "commission_error")]  # fmt: skip
    df[num] = df[num].astype(float).fillna(nan)
    df["passed"] = df["passed"].astype(bool)
    return df


def acceptance_markdown(df) -> list[str]:
    """The table of :func:`acceptance` as markdown lines: per plant, a row per rig (the
    identified errors: b, F_f, A_max in %, the constant force in N; max / steady error in
    mm per reference, ``x`` where the run fails; the worst saturation and command
    variation; whether every run passes), then a line counting the passing runs."""
    lines: list[str] = []
    refs = list(dict.fromkeys(df["reference"]))
    for plant, by_plant in df.groupby("plant", sort=False):
        lines += [
            "",
            f"{plant} plant:",
            "",
            "| rig | b % | F_f % | p_b A_b + d_f N | A_max % | "
            + " | ".join(f"{r} max / steady mm" for r in refs)
            + " | worst sat % | worst du V/s | pass |",
            "|---" * (8 + len(refs)) + "|",
        ]
        for rig, g in by_plant.groupby("rig", sort=False):
            first = g.iloc[0]
            if first["commission_error"]:
                lines.append(f"| {rig} | commissioning failed: {first['commission_error']} |")
                continue
            cells = []
            for r in refs:
                row = g[g["reference"] == r].iloc[0]
                cells.append(
                    f"{1e3 * row['max_abs_error']:.2f} / {1e3 * row['steady_error']:.2f}"
                    + ("" if row["passed"] else " x")
                )
            lines.append(
                f"| {rig} | {100 * first['b_error']:+.1f} | {100 * first['F_f_error']:+.1f} | "
                f"{first['force_error']:+.2f} | {100 * first['A_max_error']:+.1f} | "
                + " | ".join(cells)
                + f" | {100 * g['valve_saturation'].max():.1f} | "
                f"{g['command_variation'].max():.0f} | {'yes' if g['passed'].all() else 'no'} |"
            )
        rigs_ok = sum(bool(g["passed"].all()) for _, g in by_plant.groupby("rig"))
        n_rigs, n_ok = by_plant["rig"].nunique(), int(by_plant["passed"].sum())
        lines.append("")
        lines.append(
            f"{plant}: {rigs_ok} of {n_rigs} rigs pass every run; {n_ok} of {len(by_plant)} runs."
        )
    lines.append("")
    lines.append(
        f"{int(df['passed'].sum())} of {len(df)} runs pass (within {ACCEPTANCE_FACTOR:g}x the "
        f"targets, saturation <= {100 * MAX_SATURATION:g} %, command variation <= "
        f"{MAX_VARIATION:g} V/s)."
    )
    return lines


# --------------------------------------------------------------------------- the CLI

#: ``pneumri commission --help``'s epilog.
CLI_EPILOG = """examples:
  pneumri commission --plant high-fidelity --param b=2 --param F_f=1.2 --out rig.json
  pneumri commission --plant high-fidelity --param L_l=14 --model L_l=14 --out rig.json \\
      --log commission.csv --plot commission.png
--params/--param make the simulated rig (the truth); --model-file/--model what is known of
it before commissioning (default: PlantParams()). rig.json is a parameter file for
pneumri simulate --params, pneumri.load_params and the C ABI's pneu_config_load_params."""


def register(sub):
    """Adds ``pneumri commission`` to the sub-commands ``sub`` (:data:`pneumri.cli.COMMANDS`)."""
    from .cli import _Formatter

    p = sub.add_parser(
        "commission",
        help="commission a simulated rig: safe excitation, identification, a model file",
        description="Commissions a simulated rig (pneumri.commission on a pneumri.Plant): a "
        "safe closed-loop excitation from a model that may be far off, the fit through the "
        "line, the identified model written as a parameter file.",
        epilog=CLI_EPILOG,
        formatter_class=_Formatter,
    )
    p.add_argument("--plant", default="high-fidelity", choices=_core.PLANT_NAMES,
                   help="the simulated rig's plant and the model fitted (default high-fidelity)")  # fmt: skip
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a PlantParams field of the simulated rig (repeatable)")  # fmt: skip
    p.add_argument("--params", default=None, metavar="FILE.json",
                   help="the simulated rig's PlantParams from a JSON file (--param on top)")  # fmt: skip
    p.add_argument("--model-file", default=None, metavar="FILE.json",
                   help="what is known of the rig before commissioning, JSON (default "
                   "PlantParams())")  # fmt: skip
    p.add_argument("--model", action="append", default=[], metavar="NAME=VALUE",
                   help="a field of the known model (repeatable; on top of --model-file)")  # fmt: skip
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION,
                   help=f"excitation, s of rig time (default {DEFAULT_DURATION:g}, at most "
                   f"{MAX_DURATION:g})")  # fmt: skip
    p.add_argument("--seed", type=int, default=0,
                   help="the seed of the excitation's multisine and of the dither (default 0)")  # fmt: skip
    p.add_argument("--fields", default=",".join(DEFAULT_FIELDS),
                   help=f"PlantParams fields to identify (default {','.join(DEFAULT_FIELDS)})")  # fmt: skip
    p.add_argument("--out", default="rig.json", help="the model and gains file (JSON)")
    p.add_argument("--log", default=None, metavar="LOG.csv", help="also write the log")
    p.add_argument("--plot", default=None, metavar="FIG.png", help="also save the plot")
    p.set_defaults(run=run_cli)
    return p


def _cli(args) -> int:
    import os

    from .cli import _pairs, plant_params
    from .identification.cli import _check_plot, write_csv

    out_dir = os.path.dirname(os.path.abspath(args.out))
    if os.path.isdir(args.out) or not os.path.isdir(out_dir) or not os.access(out_dir, os.W_OK):
        raise error("--out", args.out, "a file path in an existing, writable directory")
    if args.plot is not None:
        _check_plot(args.plot)
    truth = plant_params(args.params, args.param) or PlantParams()
    try:
        known = plant_params(args.model_file, []) or PlantParams()
    except ParameterError as exc:
        # load_params names its argument --params; here the file is --model-file.
        if exc.field != "--params":
            raise
        raise error("--model-file", args.model_file, exc.allowed) from None
    extra = _pairs("--model", args.model, "a PlantParams field")
    if extra:
        known = known.replace(**extra)
    rig = _core.Plant(truth, plant=args.plant)
    try:
        res = commission(
            rig,
            model=known,
            duration=args.duration,
            seed=args.seed,
            plant=args.plant,
            fields=args.fields,
            progress=lambda m: print(f"pneumri commission: {m}", file=sys.stderr),
        )
    except CommissionError as exc:
        if args.log is not None and len(exc.log):
            write_csv(args.log, {c: exc.log[c].to_numpy() for c in exc.log.columns})
        raise error("rig", "the simulated rig", exc.reason) from None
    res.save(args.out)
    print(res.summary())
    print(f"commissioned model written to {args.out}")
    if args.log is not None:
        write_csv(args.log, {c: res.log[c].to_numpy() for c in res.log.columns})
        print(f"log written to {args.log}")
    if args.plot is not None:
        res.plot(args.plot)
        print(f"plot written to {args.plot}")
    return 0


def run_cli(args) -> int:
    """The body of ``pneumri commission``: exit 0, or 2 after a one-line error."""
    from .cli import report_errors

    return report_errors("pneumri commission", _cli, args)
