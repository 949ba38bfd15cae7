"""Robustness beyond the training cases: random plants in :data:`ROBUSTNESS_RANGES` and
references the gains were not tuned on (:func:`robustness`, :func:`spread`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .. import scenarios
from .._api import simulate_many
from .._core import DscGains
from .scoring import PAPER_TARGETS

#: Ranges of the held-out robustness plants: true friction and disturbance inside the
#: controller's a-priori bounds (Table 1) where a 10 mm-bore cylinder can still be
#: tracked to millimetres, and other tank pressures.
ROBUSTNESS_RANGES: dict[str, tuple[float, float]] = {
    "b": (0.0, 15.0),
    "F_f": (0.0, 5.0),
    "d_f": (-5.0, 5.0),
    "p_b": (2.5e5, 3.5e5),
}


def held_out_references(dt: float = scenarios.DT):
    """References the default gains were not tuned on, as ``(name, Reference)``: slower
    and faster sines, a smaller amplitude, and a smooth random multi-sine."""
    from .._api import Reference

    t = np.arange(round(10.0 / dt)) * dt
    refs = []
    for name, amp, f in (
        ("sine 0.25 Hz 62.5 mm", 0.0625, 0.25),
        ("sine 1 Hz 30 mm", 0.030, 1.0),
        ("sine 0.5 Hz 20 mm", 0.020, 0.5),
    ):
        w = 2 * np.pi * f
        refs.append(
            (
                name,
                Reference.from_arrays(
                    t, -amp * np.cos(w * t), amp * w * np.sin(w * t), amp * w * w * np.cos(w * t)
                ),
            )
        )
    # Multi-sine 0.1-0.8 Hz with fixed phases, started at rest by a quintic blend.
    rng = np.random.default_rng(2024)
    freqs = np.array([0.13, 0.29, 0.47, 0.71])
    amps = np.array([0.025, 0.015, 0.008, 0.004])
    phases = rng.uniform(0, 2 * np.pi, freqs.size)
    w = 2 * np.pi * freqs[:, None]
    arg = w * t + phases[:, None]
    x = (amps[:, None] * (np.sin(arg) - np.sin(phases)[:, None])).sum(0)
    dx = (amps[:, None] * w * np.cos(arg)).sum(0)
    ddx = (-amps[:, None] * w * w * np.sin(arg)).sum(0)
    u = np.clip(t / 1.0, 0, 1)
    s, ds, dds = (
        10 * u**3 - 15 * u**4 + 6 * u**5,
        30 * u**2 * (1 - u) ** 2,
        60 * u * (1 - u) * (1 - 2 * u),
    )
    ds, dds = ds / 1.0, dds / 1.0
    refs.append(
        (
            "multi-sine",
            Reference.from_arrays(t, s * x, ds * x + s * dx, dds * x + 2 * ds * dx + s * ddx),
        )
    )
    return refs


def robustness(
    gains: DscGains | None = None,
    *,
    n_plants: int = 24,
    seed: int = 11,
    ranges: Mapping[str, tuple[float, float]] = ROBUSTNESS_RANGES,
    include_held_out_references: bool = True,
    controller: str = "dsc",
    workers: int | None = None,
) -> list[dict[str, Any]]:
    """Runs ``gains`` on ``n_plants`` random plants (uniform in ``ranges``, seeded) on the
    paper's three references and, optionally, on references it was not tuned on. Returns
    one row per run with the plant's values and the metrics (SI units)."""
    gains = gains or DscGains()
    rng = np.random.default_rng(seed)
    plants = []
    for _ in range(n_plants):
        plants.append({k: float(rng.uniform(lo, hi)) for k, (lo, hi) in ranges.items()})
    refs: list[tuple[str, Any]] = [(r, r) for r in PAPER_TARGETS]
    if include_held_out_references:
        refs += held_out_references()
    runs, labels = [], []
    for i, p in enumerate(plants):
        for name, ref in refs:
            runs.append(
                {
                    "reference": ref,
                    "params": p,
                    "gains": gains,
                    "controller": controller,
                    "record": False,
                }
            )
            labels.append((i, p, name))
    rows = []
    for (i, p, name), res in zip(labels, simulate_many(runs, workers=workers)):
        m = res.metrics
        rows.append(
            {
                "plant": i,
                **p,
                "reference": name,
                "tuned_on": name in PAPER_TARGETS,
                "max_abs_error": m["max_abs_error"],
                "steady_error": m["steady_error"],
                "rms_error": m["rms_error"],
                "valve_saturation": m["valve_saturation"],
            }
        )
    return rows


def spread(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per reference: median, 90th percentile and max of max/steady error and saturation."""
    out = []
    for name in dict.fromkeys(r["reference"] for r in rows):
        sel = [r for r in rows if r["reference"] == name]
        row = {"reference": name, "runs": len(sel), "tuned_on": sel[0]["tuned_on"]}
        for key in ("max_abs_error", "steady_error", "valve_saturation"):
            v = np.array([r[key] for r in sel], dtype=float)
            row[key] = {
                "median": float(np.median(v)),
                "p90": float(np.quantile(v, 0.9)),
                "max": float(v.max()),
            }
        out.append(row)
    return out
