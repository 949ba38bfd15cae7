"""Benchmark: the Python-facing costs of issue 4, each measured side by side.

1. ``Controller.step`` round trip from Python (argument conversion, the Rust step, the
   float back), against a Python call of a trivial builtin with the same five float
   arguments in the same loop (the interpreter's own call cost), over blocks of 10^5 steps
   that replay a recorded closed-loop ``sine`` run (realistic inputs, every branch live).
2. ``simulate_many`` parallel efficiency: each repeat runs the same batch with
   ``workers=1`` and ``workers=2`` back to back (paired), efficiency
   ``t_serial / (2 t_parallel)``; results are checked identical.

``python benches/python_api.py [--runs 40] [--repeats 7]``. Timings are never asserted in
tests; the numbers go to the closing note / benches/README.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

import pneumri


def step_round_trip(blocks: int = 7, block: int = 100_000) -> dict:
    """Median ns per ``Controller.step`` call and per baseline call, over ``blocks``."""
    rec = pneumri.simulate("sine")
    sig = {name: rec.trace[i] for i, name in enumerate(rec.signals)}
    x, p = sig["x"], sig["p_l"]
    _, x_d, dx_d, ddx_d = pneumri.Reference("sine").sample()
    n = min(len(x), len(dx_d))
    idx = np.arange(block) % n
    args = [(float(x[i]), float(p[i]), float(x_d[i]), float(dx_d[i]), float(ddx_d[i])) for i in idx]
    ctrl = pneumri.Controller()
    step = ctrl.step

    def baseline(a, b, c, d, e):  # the cost of a 5-argument Python call
        return a

    base_fn = max  # a C builtin taking the same five floats
    t_step, t_base, t_py = [], [], []
    for _ in range(blocks):
        ctrl.reset()
        start = time.perf_counter_ns()
        for a in args:
            step(*a)
        t_step.append((time.perf_counter_ns() - start) / block)
        start = time.perf_counter_ns()
        for a in args:
            base_fn(*a)
        t_base.append((time.perf_counter_ns() - start) / block)
        start = time.perf_counter_ns()
        for a in args:
            baseline(*a)
        t_py.append((time.perf_counter_ns() - start) / block)
    return {
        "step_ns": statistics.median(t_step),
        "builtin_max_ns": statistics.median(t_base),
        "python_function_ns": statistics.median(t_py),
        "blocks": blocks,
        "block": block,
    }


def parallel_efficiency(runs: int = 40, repeats: int = 7) -> dict:
    """Paired serial / 2-worker timings of one ``simulate_many`` batch."""
    batch = [
        {"reference": "sine", "record": False, "params": pneumri.PlantParams(b=5.0 + 0.1 * i)}
        for i in range(runs)
    ]
    serial, parallel = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        a = pneumri.simulate_many(batch, workers=1)
        serial.append(time.perf_counter() - start)
        start = time.perf_counter()
        b = pneumri.simulate_many(batch, workers=2)
        parallel.append(time.perf_counter() - start)
        if any(x.metrics != y.metrics for x, y in zip(a, b)):
            raise SystemExit("simulate_many: parallel results differ from serial")
    eff = [s / (2.0 * p) for s, p in zip(serial, parallel)]
    return {
        "runs": runs,
        "serial_s": serial,
        "parallel_s": parallel,
        "efficiency_median": statistics.median(eff),
        "efficiency_min": min(eff),
        "efficiency_max": max(eff),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--blocks", type=int, default=7)
    args = ap.parse_args(argv)
    rt = step_round_trip(args.blocks)
    print(
        f"Controller.step from Python: {rt['step_ns']:.0f} ns per call (median of "
        f"{rt['blocks']} blocks of {rt['block']}); same loop calling max(5 floats): "
        f"{rt['builtin_max_ns']:.0f} ns, a 5-argument Python function: "
        f"{rt['python_function_ns']:.0f} ns  (target <= 1000 ns: "
        f"{'met' if rt['step_ns'] <= 1000 else 'NOT met'})"
    )
    pe = parallel_efficiency(args.runs, args.repeats)
    print(
        f"simulate_many, {pe['runs']} runs of 10 s: serial median "
        f"{1e3 * statistics.median(pe['serial_s']):.0f} ms, 2 workers "
        f"{1e3 * statistics.median(pe['parallel_s']):.0f} ms; paired efficiency median "
        f"{100 * pe['efficiency_median']:.1f} % [{100 * pe['efficiency_min']:.1f}, "
        f"{100 * pe['efficiency_max']:.1f}] on {os.cpu_count()} cores, load "
        f"{os.getloadavg()[0]:.2f} (target >= 90 %: "
        f"{'met' if pe['efficiency_median'] >= 0.9 else 'NOT met'}); results identical"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
