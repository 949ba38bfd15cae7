"""A public, seeded benchmark of rigs and references: the envelope a controller is judged on.

The paper's three references on the nominal plant say little about a controller on a rig
that is not the nominal one, or on a trajectory it was not tuned on. This module draws a
family of rigs quasi-randomly over the envelope (:data:`ENVELOPE`: damping, Coulomb
friction, load, line length, valve size, dead volume, back pressure) and a family of
references within the paper's envelope (:data:`REFERENCE_ENVELOPE`: stroke, frequency,
speed, acceleration) of four kinds (multisines, needle-insertion ramp-and-hold profiles,
slow passes through zero speed without a reversal, chirps), each in two disjoint sets:
``"tuning"`` (to design and tune on) and ``"held-out"`` (to report on, never to tune on).
:func:`benchmark` runs every (rig, reference) case of a set with a controller whose model
is the rig (the truth) and returns a table of the metrics and of their ratios to the
targets (the paper's ``sine`` figures on the lumped plant, ``HIFI_TARGET_FACTOR`` times them
on the high-fidelity plant); :func:`summary` gives the distribution (median, 90th
percentile, worst) of the ratio per controller and plant.

Everything is a pure function of its arguments: the rigs are points of a Halton sequence
(the tuning set its points 1..n, the held-out set its points 1001..1000+n), the references
come from a seeded generator per set, so a case is the same on every machine.
"""

from __future__ import annotations

import inspect
import math
import sys
import types
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _core
from ._api import Reference, simulate_many
from ._core import PlantParams
from .scenarios import COMMAND_VARIATION_LIMIT, HIFI_TARGET_FACTOR, PAPER_TARGETS, SATURATION_LIMIT
from .validation import error, integer, worker_count

#: The envelope of rigs: field -> (low, high, scale). ``"log"`` draws log-uniformly,
#: ``"linear"`` uniformly; ``A_max`` and ``V_a0`` are factors on the nominal plant's.
ENVELOPE: dict[str, tuple[float, float, str]] = {
    "b": (0.5, 15.0, "log"),
    "F_f": (0.05, 4.5, "log"),
    "d_f": (-5.0, 5.0, "linear"),
    "L_l": (5.0, 15.0, "linear"),
    "A_max": (0.7, 1.3, "linear"),
    "V_a0": (0.5, 2.0, "log"),
    "p_b": (2.5e5, 3.5e5, "linear"),
}

#: The envelope of references (the paper's): ``|x_d| <= stroke`` (m), frequencies up to
#: ``freq`` (Hz), ``|dx_d| <= speed`` (m/s), ``|ddx_d| <= accel`` (m/s^2).
REFERENCE_ENVELOPE: dict[str, float] = {"stroke": 0.0625, "freq": 1.2, "speed": 0.2, "accel": 1.0}

#: The kinds of reference, drawn in turn.
REFERENCE_KINDS = ("multisine", "ramp-hold", "slow-pass", "chirp")

#: The two disjoint sets.
SPLITS = ("tuning", "held-out")

#: Length of a benchmark reference, s (the paper's: 10 s, the steady window from 5 s).
DURATION = 10.0

_DT = 1e-3
_PRIMES = (2, 3, 5, 7, 11, 13, 17)
_HALTON_OFFSET = {"tuning": 1, "held-out": 1001}
_REFERENCE_SEED = {"tuning": 20261218, "held-out": 73513}


def _split(split: Any) -> str:
    if not isinstance(split, str) or split not in SPLITS:
        raise error("split", split, f"one of {', '.join(SPLITS)}")
    return split


def _halton(index: int, base: int) -> float:
    """The radical inverse of ``index`` in ``base`` (a Halton coordinate in [0, 1))."""
    f, r = 1.0, 0.0
    while index > 0:
        f /= base
        r += f * (index % base)
        index //= base
    return r


def rigs(split: str = "held-out", n: int = 16) -> list[dict[str, float]]:
    """``n`` rigs of the set ``split``: dicts of the :class:`PlantParams` fields that differ
    from the nominal plant (``b``, ``F_f``, ``d_f``, ``L_l``, ``A_max``, ``V_a0``,
    ``p_b``), quasi-random over :data:`ENVELOPE` (a Halton sequence; the sets use disjoint
    points)."""
    split = _split(split)
    n = integer("n", n, 1, 100_000)
    nominal = PlantParams()
    out = []
    for i in range(n):
        k = _HALTON_OFFSET[split] + i
        rig = {}
        for (name, (lo, hi, scale)), base in zip(ENVELOPE.items(), _PRIMES):
            u = _halton(k, base)
            v = (
                math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
                if scale == "log"
                else lo + u * (hi - lo)
            )
            if name in ("A_max", "V_a0"):
                v *= getattr(nominal, name)
            rig[name] = float(v)
        out.append(rig)
    return out


@dataclass(frozen=True)
class BenchmarkReference:
    """A benchmark reference: its name (``kind-index``), kind, the sampled trajectory and
    its derivatives (analytic, at the 1 ms control period), and the :class:`Reference`."""

    name: str
    kind: str
    t: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    ddx: np.ndarray

    @property
    def reference(self) -> Reference:
        return Reference.from_arrays(self.t, self.x, self.dx, self.ddx)


def _smoothstep(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quintic ``s = 6 tau^5 - 15 tau^4 + 10 tau^3`` on [0, 1] (0 before, 1 after) and
    its first two derivatives in ``tau``."""
    c = np.clip(tau, 0.0, 1.0)
    inside = (tau > 0.0) & (tau < 1.0)
    s = c**3 * (10.0 - 15.0 * c + 6.0 * c * c)
    ds = np.where(inside, 30.0 * c * c * (1.0 - c) ** 2, 0.0)
    dds = np.where(inside, 60.0 * c * (1.0 - c) * (1.0 - 2.0 * c), 0.0)
    return s, ds, dds


def _fade(t: np.ndarray, x: np.ndarray, dx: np.ndarray, ddx: np.ndarray, length: float):
    """``x`` faded in from 0 over ``length`` s (product with the quintic smoothstep): a
    reference that starts at rest, where the plant starts."""
    s, ds, dds = _smoothstep(t / length)
    ds, dds = ds / length, dds / length**2
    return s * x, ds * x + s * dx, dds * x + 2.0 * ds * dx + s * ddx


def _within(
    centre: float, x: np.ndarray, dx: np.ndarray, ddx: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The deviation ``x`` about ``centre``, scaled down (never up) so that the reference
    stays inside :data:`REFERENCE_ENVELOPE`."""
    env = REFERENCE_ENVELOPE
    room = env["stroke"] - abs(centre)
    peaks = [
        np.max(np.abs(x)) / room,
        np.max(np.abs(dx)) / env["speed"],
        np.max(np.abs(ddx)) / env["accel"],
    ]
    k = 1.0 / max(1.0, *peaks)
    return centre + k * x, k * dx, k * ddx


def _multisine(rng, t):
    env = REFERENCE_ENVELOPE
    freqs = np.sort(rng.uniform(0.1, env["freq"], 3))
    amps = rng.uniform(0.3, 1.0, 3) / np.arange(1, 4)
    phases = rng.uniform(0.0, 2.0 * np.pi, 3)
    w = 2.0 * np.pi * freqs
    x = sum(a * np.sin(wi * t + p) for a, wi, p in zip(amps, w, phases))
    dx = sum(a * wi * np.cos(wi * t + p) for a, wi, p in zip(amps, w, phases))
    ddx = sum(-a * wi * wi * np.sin(wi * t + p) for a, wi, p in zip(amps, w, phases))
    x, dx, ddx = _fade(t, x, dx, ddx, 1.0)
    return _within(
        rng.uniform(-0.01, 0.01),
        0.06 * x / max(1e-12, np.max(np.abs(x))),
        0.06 * dx / max(1e-12, np.max(np.abs(x))),
        0.06 * ddx / max(1e-12, np.max(np.abs(x))),
    )


def _ramp_hold(rng, t):
    """A needle-insertion profile: holds and smooth (quintic) moves between random depths
    at random fractions of the speed and acceleration limits."""
    env = REFERENCE_ENVELOPE
    x, dx, ddx = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
    pos, start = 0.0, rng.uniform(0.3, 1.0)
    while start < t[-1]:
        target = rng.uniform(-0.055, 0.055)
        d = target - pos
        speed = rng.uniform(0.2, 0.9) * env["speed"]
        accel = rng.uniform(0.2, 0.9) * env["accel"]
        length = max(1.875 * abs(d) / speed, math.sqrt(5.7735 * abs(d) / accel), 0.05)
        s, ds, dds = _smoothstep((t - start) / length)
        x += d * s
        dx += d * ds / length
        ddx += d * dds / length**2
        pos = target
        start += length + rng.uniform(0.4, 2.0)
    return _within(0.0, x, dx, ddx)


def _slow_pass(rng, t):
    """A pass across the stroke whose speed ``V (1 - cos(w t))`` touches zero every period
    without reversing: the piston stops and starts again in the same direction."""
    f = rng.uniform(0.2, 0.8)
    w = 2.0 * np.pi * f
    span = rng.uniform(0.06, 0.11) * rng.choice([-1.0, 1.0])
    v0 = span / t[-1]
    x = v0 * (t - np.sin(w * t) / w) - 0.5 * span
    dx = v0 * (1.0 - np.cos(w * t))
    ddx = v0 * w * np.sin(w * t)
    # Start at rest where the pass starts: the first stop is at t = 0.
    return _within(0.0, x, dx, ddx)


def _chirp(rng, t):
    """A linear chirp from 0.1 Hz to up to the envelope's frequency, faded in."""
    f0, f1 = 0.1, rng.uniform(0.6, REFERENCE_ENVELOPE["freq"])
    k = (f1 - f0) / t[-1]
    phase = 2.0 * np.pi * (f0 * t + 0.5 * k * t * t)
    w = 2.0 * np.pi * (f0 + k * t)
    x = np.sin(phase)
    dx = w * np.cos(phase)
    ddx = 2.0 * np.pi * k * np.cos(phase) - w * w * np.sin(phase)
    x, dx, ddx = _fade(t, x, dx, ddx, 1.0)
    return _within(rng.uniform(-0.01, 0.01), 0.06 * x, 0.06 * dx, 0.06 * ddx)


_MAKERS = {
    "multisine": _multisine,
    "ramp-hold": _ramp_hold,
    "slow-pass": _slow_pass,
    "chirp": _chirp,
}


def references(split: str = "held-out", n: int = 4) -> list[BenchmarkReference]:
    """``n`` references of the set ``split``, the kinds of :data:`REFERENCE_KINDS` in turn,
    each :data:`DURATION` s at the 1 ms period, inside :data:`REFERENCE_ENVELOPE`."""
    split = _split(split)
    n = integer("n", n, 1, 10_000)
    rng = np.random.default_rng(_REFERENCE_SEED[split])
    t = np.arange(round(DURATION / _DT)) * _DT
    out = []
    for i in range(n):
        kind = REFERENCE_KINDS[i % len(REFERENCE_KINDS)]
        x, dx, ddx = _MAKERS[kind](rng, t)
        out.append(BenchmarkReference(f"{kind}-{i}", kind, t, x, dx, ddx))
    return out


def targets(plant: str) -> tuple[float, float]:
    """The targets ``(max_abs_error, steady_error)``, m, of a benchmark case on ``plant``:
    the paper's ``sine`` figures on the lumped plant, ``HIFI_TARGET_FACTOR`` times them on
    the high-fidelity plant."""
    if plant not in _core.PLANT_NAMES:
        raise error("plant", plant, f"one of {', '.join(_core.PLANT_NAMES)}")
    sine = PAPER_TARGETS["sine"]
    factor = HIFI_TARGET_FACTOR if plant == "high-fidelity" else 1.0
    return factor * sine["max_abs_error"], factor * sine["steady_error"]


def benchmark(
    controller: str = _core.DEFAULT_CONTROLLER,
    *,
    plant: str = "lumped",
    split: str = "held-out",
    n_rigs: int = 16,
    n_references: int = 4,
    gains: Any = None,
    workers: int | None = None,
    **simulate_kwargs: Any,
):
    """Runs every (rig, reference) case of the set ``split`` with ``controller`` on
    ``plant``, the controller's model equal to the rig (``model=None``: the truth), and
    returns a pandas DataFrame, one row per case: the rig's fields, ``reference``,
    ``kind``, the metrics (SI units), ``ratio_max``, ``ratio_steady`` (the errors over
    :func:`targets`), ``ratio`` (the larger), and ``meets`` (both ratios <= 1, valve
    saturation <= ``SATURATION_LIMIT``, command variation <= ``COMMAND_VARIATION_LIMIT``).
    ``gains`` and the other keywords go to every run (``simulate``'s). Needs pandas."""
    try:
        import pandas as pd
    except ImportError as exc:
        raise ImportError(f"benchmark() needs pandas ({exc}); pip install pandas") from exc
    workers = worker_count(workers)
    the_rigs = rigs(split, n_rigs)
    refs = references(split, n_references)
    t_max, t_steady = targets(plant)
    runs, keys = [], []
    for i, rig in enumerate(the_rigs):
        for ref in refs:
            runs.append(
                {
                    "reference": ref.reference,
                    "controller": controller,
                    "plant": plant,
                    "params": rig,
                    "gains": gains,
                    "record": False,
                    **simulate_kwargs,
                }
            )
            keys.append((i, rig, ref))
    results = simulate_many(runs, workers=workers, errors="return")
    rows = []
    for (i, rig, ref), res in zip(keys, results):
        row: dict[str, Any] = {"rig": i, **rig, "reference": ref.name, "kind": ref.kind}
        if isinstance(res, Exception):
            row.update(error=str(res), ratio=math.inf, meets=False)
            rows.append(row)
            continue
        m = res.metrics
        row.update(
            {
                k: m[k]
                for k in (
                    "max_abs_error",
                    "steady_error",
                    "rms_error",
                    "valve_saturation",
                    "command_variation",
                    "fault_steps",
                )
            }
        )
        row["ratio_max"] = m["max_abs_error"] / t_max
        row["ratio_steady"] = m["steady_error"] / t_steady
        row["ratio"] = max(row["ratio_max"], row["ratio_steady"])
        row["meets"] = bool(
            row["ratio"] <= 1.0
            and m["valve_saturation"] <= SATURATION_LIMIT
            and m["command_variation"] <= COMMAND_VARIATION_LIMIT
        )
        row["error"] = None
        rows.append(row)
    df = pd.DataFrame(rows)
    df.attrs.update(controller=controller, plant=plant, split=split, targets=(t_max, t_steady))
    return df


def summary(tables: Sequence[Any]) -> list[dict[str, Any]]:
    """Per table of :func:`benchmark`: controller, plant, split, cases, the median, 90th
    percentile and worst ratio to the targets, the share of cases that meet every target,
    the worst valve saturation and command variation."""
    out = []
    for df in tables:
        r = df["ratio"].to_numpy(dtype=float)
        out.append(
            {
                "controller": df.attrs["controller"],
                "plant": df.attrs["plant"],
                "split": df.attrs["split"],
                "cases": len(df),
                "median": float(np.median(r)),
                "p90": float(np.quantile(r, 0.9)),
                "worst": float(np.max(r)),
                "meets": float(df["meets"].mean()),
                "worst_saturation": float(df.get("valve_saturation", np.nan * r).max()),
                "worst_command_variation": float(df.get("command_variation", np.nan * r).max()),
            }
        )
    return out


__all__ = [
    "DURATION",
    "ENVELOPE",
    "REFERENCE_ENVELOPE",
    "REFERENCE_KINDS",
    "SPLITS",
    "BenchmarkReference",
    "benchmark",
    "references",
    "rigs",
    "summary",
    "targets",
]


class _CallableModule(types.ModuleType):
    """The class of this module: calling ``pneumri.benchmark(...)`` calls :func:`benchmark`."""

    def __call__(self, *args, **kwargs):
        return benchmark(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
__signature__ = inspect.signature(benchmark)
