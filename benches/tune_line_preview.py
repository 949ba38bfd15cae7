"""The search that found the line-preview controller's default gains: a seeded random local
search over ``pneumri.tune.LINE_PREVIEW_SPACE`` on ``simulate_many``.

Each candidate runs the three tracking references on both plants (sensor noise on the
high-fidelity one) and, with ``--valve-errors``, with the controller's valve area 20 % off
either way. Its score is the worst, over the runs, of max and steady error over their
targets (the paper's figures on the lumped plant, ``--hifi-factor`` times them on the
high-fidelity plant, twice them with a wrong valve), ``command_variation / 95 V/s`` and
``valve_saturation / 25 %``: a score <= 1 meets every target with a 5 % margin on the
command. Each step perturbs about a third of the fields of the best set (log-normal for the
gains, normal for the times) and keeps the candidate if it scores lower.

    python benches/tune_line_preview.py --iterations 500 [--start best.json] [--valve-errors]

The shipped defaults came from successive runs, each started from the previous best (the
first from hand-set values, the later ones with the valve-area cases).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time

import pneumri
from pneumri import scenarios
from pneumri.tune import LINE_PREVIEW_SPACE

#: Fields searched on a log scale (gains and bandwidths); the others (times, weights) linearly.
LOG_FIELDS = {
    "pv_filter", "friction_width", "kp", "kd", "ki", "omega_v",
    "est_bandwidth", "est_memory", "est_v_min",
}  # fmt: skip


def cases(hifi_factor: float, valve_errors: bool) -> list[dict]:
    out = []
    for plant, factor in (("high-fidelity", hifi_factor), ("lumped", 1.0)):
        out += [{"reference": r, "plant": plant, "factor": factor} for r in scenarios.TRACKING]
    if valve_errors:
        a = pneumri.PlantParams().A_max
        for plant in ("high-fidelity", "lumped"):
            for scale in (1.2, 0.8):
                out += [
                    {"reference": r, "plant": plant, "factor": 2.0, "model": {"A_max": a * scale}}
                    for r in scenarios.TRACKING
                ]
    return out


def score(gains: dict, runs: list[dict]) -> tuple[float, list]:
    res = pneumri.simulate_many(
        [
            {"controller": "line-preview", "gains": gains, "record": False,
             **{k: v for k, v in c.items() if k != "factor"}}
            for c in runs
        ],
        errors="return",
    )  # fmt: skip
    worst, rows = 0.0, []
    for c, r in zip(runs, res):
        if isinstance(r, Exception):
            return math.inf, []
        m, t = r.metrics, scenarios.PAPER_TARGETS[c["reference"]]
        s = max(
            m["max_abs_error"] / (c["factor"] * t["max_abs_error"]),
            m["steady_error"] / (c["factor"] * t["steady_error"]),
            m["command_variation"] / 95.0,
            m["valve_saturation"] / scenarios.SATURATION_LIMIT,
        )
        worst = max(worst, s if math.isfinite(s) else math.inf)
        rows.append((round(m["max_abs_error"] * 1e3, 2), round(m["steady_error"] * 1e3, 2),
                     round(m["command_variation"]), round(m["valve_saturation"] * 100, 1)))  # fmt: skip
    return worst, rows


def perturb(rng: random.Random, best: dict, scale: float) -> dict:
    g = dict(best)
    for k, (lo, hi) in LINE_PREVIEW_SPACE.items():
        if rng.random() < 0.35:
            if k in LOG_FIELDS:
                v = best[k] * math.exp(rng.gauss(0.0, scale))
            else:
                v = best[k] + rng.gauss(0.0, scale) * 0.3 * (hi - lo)
            g[k] = min(max(v, lo), hi)
    return g


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--iterations", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--start", help="JSON file of lp_* gains to start from (default: the shipped ones)"
    )
    ap.add_argument("--hifi-factor", type=float, default=scenarios.HIFI_TARGET_FACTOR)
    ap.add_argument("--valve-errors", action="store_true", help="add the +-20 %% valve-area cases")
    ap.add_argument("--out", help="write the best gains to this JSON file")
    args = ap.parse_args(argv)
    d = pneumri.DscGains()
    start = {}
    if args.start:
        with open(args.start, encoding="utf-8") as f:
            start = json.load(f)
    best = {k: float(start.get(k, getattr(d, k))) for k in LINE_PREVIEW_SPACE}
    runs = cases(args.hifi_factor, args.valve_errors)
    rng = random.Random(args.seed)
    best_score, rows = score(best, runs)
    print(f"start {best_score:.3f} {rows}", flush=True)
    t0 = time.perf_counter()
    for it in range(args.iterations):
        g = perturb(rng, best, 0.3 if it % 3 else 0.12)
        s, r = score(g, runs)
        if s < best_score:
            best, best_score, rows = g, s, r
            print(f"{it} {s:.3f} {r}", flush=True)
    print(
        f"best {best_score:.3f} after {args.iterations} candidates, {time.perf_counter() - t0:.0f} s"
    )
    print(json.dumps(best))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(best, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
