"""The default 10 s lumped loop against the numba RK4-20 replica, paired in one process
(issue 25: the target is >= 8x).

    python benches/lumped_loop.py               # 9 pairs
    python benches/lumped_loop.py --pairs 21
    python benches/lumped_loop.py --substeps    # where a period's time goes

Each pair times 5 runs of pneumri's default loop (``simulate("sine", record=False)``:
the line-preview controller on the lumped plant, metrics only; their median) and of the
DSC (``controller="dsc"``, the law the replica runs), then one run of the numba replica of
``benches/replica.py`` (DSC, RK4 with 20 substeps, ``benches/compare.py``), so that both
sides of a ratio see the same machine load. Prints every pair, the median ratios and the
load average. For a before/after table, run it alternately with ``PYTHONPATH`` pointing
at the old and the new build. It never asserts timings. Needs numba.

``--substeps`` instead times the default loop with a fixed number of RK4 substeps per
period (``integrator=("rk4-fixed", n)``, n = 2, 3, 4, 8; CPU time, median of 7 runs, 3
rounds) beside the default integrator, and prints the straight line through n = 2 and 8:
the cost of one substep and the rest of a period (the controller step, the loop, the
metrics). Needs no numba.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import compare  # benches/compare.py, beside this file

import pneumri


def median_time(fn, runs: int) -> tuple[float, float]:
    """Median wall time and median CPU time of the process (all its threads: pneumri
    runs in a thread of its own) over ``runs`` calls, s."""
    wall, cpu = [], []
    for _ in range(runs):
        c0, start = time.process_time(), time.perf_counter()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def substeps() -> None:
    """The default loop's time over fixed substep counts: cost per substep and the rest."""
    cases = [("default", {})] + [
        (f"rk4-fixed {n}", {"integrator": ("rk4-fixed", n)}) for n in (2, 3, 4, 8)
    ]
    cpu: dict[str, list[float]] = {name: [] for name, _ in cases}
    for _ in range(3):
        for name, kw in cases:
            cpu[name].append(
                median_time(lambda kw=kw: pneumri.simulate("sine", record=False, **kw), 7)[1]
            )
    steps = pneumri.simulate("sine", record=False).metrics["steps"]
    per = {name: statistics.median(t) / steps for name, t in cpu.items()}
    sub = pneumri.simulate("sine", record=False).warnings["total_substeps"] / steps
    for name, t in per.items():
        print(
            f"{name}: {t * 1e9:.1f} ns per period (rounds {[round(x * 1e3, 3) for x in cpu[name]]} ms)"
        )
    slope = (per["rk4-fixed 8"] - per["rk4-fixed 2"]) / 6
    rest = per["rk4-fixed 2"] - 2 * slope
    print(
        f"one substep {slope * 1e9:.1f} ns, the rest of a period {rest * 1e9:.1f} ns; the "
        f"default integrator takes {sub:.2f} substeps per period: {rest * 1e9:.0f} + "
        f"{sub:.2f} x {slope * 1e9:.0f} = {(rest + sub * slope) * 1e9:.0f} ns against "
        f"{per['default'] * 1e9:.0f} ns measured; load {os.getloadavg()}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=9)
    ap.add_argument("--substeps", action="store_true", help="where a period's time goes")
    args = ap.parse_args()
    if args.substeps:
        substeps()
        return
    model = compare.replica.compiled()
    if model is None:
        sys.exit("numba is not installed (pip install numba)")
    print(f"pneumri from {pneumri.__file__}; load average {os.getloadavg()}")
    compare.run_plain(0.002, compare.N_SUB, record=True, model=model)  # compile
    default = lambda: pneumri.simulate("sine", record=False)
    dsc = lambda: pneumri.simulate("sine", controller="dsc", record=False)
    numba = lambda: compare.run_plain(compare.DURATION, compare.N_SUB, record=False, model=model)
    rows = []
    for _ in range(args.pairs):
        pair = [median_time(default, 5), median_time(dsc, 5), median_time(numba, 1)]
        rows.append(pair)
        (w_def, c_def), (w_dsc, c_dsc), (w_nb, c_nb) = pair
        print(
            f"wall: default {w_def * 1e3:.3f} ms, dsc {w_dsc * 1e3:.3f} ms, numba RK4-20 "
            f"{w_nb * 1e3:.2f} ms ({w_nb / w_def:.2f}x, {w_nb / w_dsc:.2f}x); cpu: "
            f"{c_def * 1e3:.3f}, {c_dsc * 1e3:.3f}, {c_nb * 1e3:.2f} ms "
            f"({c_nb / c_def:.2f}x, {c_nb / c_dsc:.2f}x)"
        )
    for j, clock in enumerate(("wall", "cpu")):

        def med(i: int, j: int = j) -> float:
            return statistics.median(r[i][j] for r in rows)

        r_def = [r[2][j] / r[0][j] for r in rows]
        r_dsc = [r[2][j] / r[1][j] for r in rows]
        print(
            f"{clock}: median default {med(0) * 1e3:.3f} ms, dsc {med(1) * 1e3:.3f} ms, numba "
            f"{med(2) * 1e3:.2f} ms; paired numba / default {statistics.median(r_def):.2f}x "
            f"[{min(r_def):.2f}, {max(r_def):.2f}], numba / dsc {statistics.median(r_dsc):.2f}x "
            f"[{min(r_dsc):.2f}, {max(r_dsc):.2f}] (target >= 8x)"
        )
    print(f"load average {os.getloadavg()}")


if __name__ == "__main__":
    main()
