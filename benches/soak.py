"""Soak: one simulated hour (3.6 million 1 ms steps) of the ``sine`` reference through the
step API (``pneumri.Controller`` + ``pneumri.Plant``), the way a real-time host runs, for
any controller on either plant.

Every 5 simulated minutes it prints the window's max tracking error, the pressure
estimate's error, the adaptive estimates and the process's resident memory, then checks:
errors bounded (every window within 1.5x of the first steady window), estimates inside
their bounds and not drifting (between the second window and the last, ``b^`` moves less
than 2 N s/m and ``F^`` less than 0.5 N: a controller that leans on its friction estimate
cannot afford more), no drift of the pressure estimate (its error does not grow), memory
flat (RSS growth < 5 MB after the first window). Exit status 1 if a check fails.

    python benches/soak.py [--minutes 60] [--controller dsc] [--plant high-fidelity]

The default controller is the default everywhere (line-preview); its pressure figure is
the error of its reconstruction ``p_a_rec`` against the chamber pressure ``est_delay``
earlier.
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import time

import pneumri


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--window", type=float, default=300.0, help="report window, s")
    ap.add_argument("--controller", default=pneumri.DEFAULT_CONTROLLER,
                    choices=pneumri.CONTROLLER_NAMES)  # fmt: skip
    ap.add_argument("--plant", default="lumped", choices=pneumri.PLANT_NAMES)
    args = ap.parse_args()
    print(f"soak: controller {args.controller}, {args.plant} plant, {args.minutes:g} min")
    dt = 1e-3
    p_eq = pneumri.PlantParams().rest_pressure()
    amp, w = 0.0625, math.pi
    ctrl = pneumri.Controller(controller=args.controller)
    g = ctrl.gains  # the law's bounds of its estimates
    # The DSC's observer estimates the present p_a; line-preview reconstructs p_a as it was
    # est_delay ago (p_a_rec): its error is taken against the plant's p_a of then.
    line_preview = args.controller == "line-preview"
    lag = round(g.est_delay / dt) if line_preview else 0
    past = [p_eq] * (lag + 1)
    plant = pneumri.Plant(state0=(-amp, 0.0, p_eq, p_eq), plant=args.plant)
    x, p_v = plant.measure()
    steps = round(args.minutes * 60 / dt)
    per_window = round(args.window / dt)
    rows = []
    wmax = obs_a = 0.0
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * dt
        c, s = math.cos(w * t), math.sin(w * t)
        x_d = -amp * c
        p = plant.state[2] if ctrl.measures == "p_a" else p_v
        past[k % len(past)] = plant.state[2]
        u = ctrl.step(x, p, x_d, amp * w * s, amp * w * w * c)
        if (k + 1) % 50 == 0:
            if line_preview:
                if k >= lag:
                    obs_a = max(obs_a, abs(past[(k - lag) % len(past)] - ctrl.p_a_rec))
            else:
                obs_a = max(obs_a, abs(plant.state[2] - ctrl.p_a_hat))
        x, p_v = plant.step(u)
        # Error against the reference at the plant's new time.
        e = abs(x + amp * math.cos(w * (t + dt)))
        wmax = max(wmax, e)
        if (k + 1) % per_window == 0:
            st = ctrl.state
            rows.append((t + dt, wmax, obs_a, st["b_hat"], st["F_f_hat"], st["d_f_hat"], rss_mb()))
            print(
                f"t = {t + dt:7.0f} s  max|e| {wmax * 1e3:6.3f} mm  max|p_a - p^_a| {obs_a:8.1f} Pa"
                f"  b^ {st['b_hat']:6.2f}  F^ {st['F_f_hat']:5.2f}  d^ {st['d_f_hat']:6.2f}"
                f"  RSS {rows[-1][-1]:6.1f} MB  ({time.perf_counter() - t0:.0f} s wall)",
                flush=True,
            )
            wmax = obs_a = 0.0
    ok = True
    first = rows[1][1] if len(rows) > 1 else rows[0][1]
    if any(r[1] > 1.5 * first + 2e-4 for r in rows[1:]):
        print("FAIL: tracking error grew")
        ok = False
    if not all(
        g.b_min <= r[3] <= g.b_max
        and g.F_f_min <= r[4] <= g.F_f_max
        and g.d_f_min <= r[5] <= g.d_f_max
        for r in rows
    ):
        print("FAIL: estimate out of bounds")
        ok = False
    if len(rows) > 2 and (
        abs(rows[-1][3] - rows[1][3]) > 2.0 or abs(rows[-1][4] - rows[1][4]) > 0.5
    ):
        print(
            f"FAIL: estimates drifted (b^ {rows[1][3]:.2f} -> {rows[-1][3]:.2f} N s/m, "
            f"F^ {rows[1][4]:.2f} -> {rows[-1][4]:.2f} N)"
        )
        ok = False
    if len(rows) > 2 and rows[-1][2] > 1.05 * rows[1][2] + 50.0:
        print("FAIL: observer error grew")
        ok = False
    if rows[-1][6] - rows[0][6] > 5.0:
        print("FAIL: memory grew")
        ok = False
    wall = time.perf_counter() - t0
    print(f"{steps} steps in {wall:.1f} s wall ({wall / steps * 1e6:.2f} us per step incl. Python)")
    print("soak: OK" if ok else "soak: FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
