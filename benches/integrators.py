"""Integrator comparison: cost of a 10 s closed-loop ``sine`` run against accuracy.

For each plant scheme: the open-loop error against the tight Radau reference of
``tests/reference_model.py`` on the full-stroke voltage sequence of
``tests/test_open_loop_reference.py`` (down to 1.6 mm from x = -L_c/2), the closed-loop
metrics' deviation from a run with RK4 at 200 substeps per period, and the median wall time
of the closed loop, all measured side by side in this process. Prints a table; asserts
nothing.

    python benches/integrators.py [--repeats N]
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import pneumri

ROOT = Path(__file__).resolve().parents[1]

SCHEMES = [
    ("rk4-adaptive h*lambda<=2 (default)", None),
    ("rk4-adaptive h*lambda<=1", ("rk4-adaptive", 1.0, 2, 200)),
    ("rk4-adaptive h*lambda<=2.5", ("rk4-adaptive", 2.5, 1, 200)),
    ("rk4-fixed 4", ("rk4-fixed", 4)),
    ("rk4-fixed 8", ("rk4-fixed", 8)),
    ("rk4-fixed 20", ("rk4-fixed", 20)),
    ("etd4-adaptive 1 (exponential RK4)", ("etd4-adaptive", 2.0, 1, 200)),
    ("etd4-adaptive n>=2", ("etd4-adaptive", 2.0, 2, 200)),
    ("etd4-adaptive n>=8", ("etd4-adaptive", 2.0, 8, 200)),
    ("ros2 1 (Rosenbrock)", ("ros2", 1)),
    ("ros2 2", ("ros2", 2)),
    ("ros2 4", ("ros2", 4)),
]


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    ref = _load("reference_model", ROOT / "tests" / "reference_model.py")
    seqs = _load("olref", ROOT / "tests" / "test_open_loop_reference.py")
    u = seqs.voltage_sequence(seqs.MAIN_SEGMENTS)
    t0 = time.perf_counter()
    expected = ref.solve_open_loop(u, 1e-3)
    print(
        f"Radau reference of the {u.size * 1e-3:.2f} s sequence: {time.perf_counter() - t0:.1f} s"
    )
    fine = pneumri.simulate("sine", integrator=("rk4-fixed", 200), record=False).metrics

    rows = []
    for name, integ in SCHEMES:
        try:
            ol = pneumri.open_loop(u, integrator=integ)
            ex = float(np.max(np.abs(ol.x - expected.x)))
            ep = float(
                max(np.max(np.abs(ol.p_a - expected.p_a)), np.max(np.abs(ol.p_l - expected.p_l)))
            )
        except pneumri.SimulationError as e:
            ex = ep = float("nan")
            print(f"{name}: open loop failed: {e}")
        times = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            m = pneumri.simulate("sine", integrator=integ, record=False).metrics
            times.append(time.perf_counter() - t)
        dev = max(abs(m[k] / fine[k] - 1) for k in ("max_abs_error", "steady_error", "rms_error"))
        rows.append((name, statistics.median(times), ex, ep, dev))

    base = rows[0][1]
    print()
    print(
        f"{'scheme':36} {'10 s loop':>10} {'x default':>10} {'OL |dx|':>10} {'OL |dp|':>10} {'metrics vs fine':>16}"
    )
    print(f"{'':36} {'ms':>10} {'':>10} {'m':>10} {'Pa':>10} {'rel.':>16}")
    for name, t, ex, ep, dev in rows:
        print(f"{name:36} {t * 1e3:10.2f} {t / base:10.2f} {ex:10.2e} {ep:10.2e} {dev:16.2e}")
    print(
        "\nTargets: open loop within 1e-6 m and 10 Pa; closed-loop metrics within 1 % of the fine run."
    )


if __name__ == "__main__":
    main()
