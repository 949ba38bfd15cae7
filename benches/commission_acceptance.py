"""Commissioning acceptance: commission each rig from the default model, then track with the
default controller and the commissioned model.

Rigs (the truth): every corner of ``pneumri.tune.DEFAULT_CORNERS`` and the nominal rig with
lines of 6 and 14 m; on each plant (the rig is a ``pneumri.Plant`` of that kind, its own
sensor noise on the high-fidelity one), ``pneumri.commission(rig, plant=...)`` from
``PlantParams()`` (the line's length given as what a user knows of the rig), then
``pneumri.simulate(ref, plant=..., params=truth, model=commissioned)`` on ``sine``,
``smooth-square``, ``periodic-4s`` and two held-out references of the benchmark
(``multisine-0``, ``ramp-hold-1``). A run passes when its max and steady errors are within
2x the paper's figures (the benchmark's lumped targets for the held-out references), the
valve saturates at most 25 % of the time and the command varies at most 100 V/s.

    python benches/commission_acceptance.py [--plants lumped,high-fidelity] [--rigs N]

Prints a markdown table per plant (max / steady error in mm per reference; the identified
errors of b, F_f, d_f, A_max) and a summary line.
"""

from __future__ import annotations

import argparse
import time

import pneumri
from pneumri import PlantParams, tune

PAPER = {"sine": (2.51, 0.96), "smooth-square": (2.68, 1.05), "periodic-4s": (1.81, 1.39)}
HELD_OUT = ("multisine-0", "ramp-hold-1")
FACTOR = 2.0
MAX_SATURATION = 0.25
MAX_VARIATION = 100.0


def rigs() -> list[tuple[str, dict]]:
    out = [(f"corner {i}", dict(c)) for i, c in enumerate(tune.DEFAULT_CORNERS)]
    return out + [("line 6 m", {"L_l": 6.0}), ("line 14 m", {"L_l": 14.0})]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", default="lumped,high-fidelity")
    ap.add_argument("--rigs", type=int, default=None)
    args = ap.parse_args(argv)
    held = {r.name: r for r in pneumri.benchmark.references("held-out")}
    refs = [(n, n, PAPER[n]) for n in PAPER] + [
        (n, held[n].reference, tuple(1e3 * t for t in pneumri.benchmark.targets("lumped")))
        for n in HELD_OUT
    ]
    total = passed = 0
    for plant in args.plants.split(","):
        print(f"\n### {plant} plant\n")
        print(
            "| rig | b % | F_f % | p_b A_b + d_f N | A_max % | "
            + " | ".join(f"{n} max/steady mm" for n, _, _ in refs)
            + " | worst sat % | worst du V/s | pass |"
        )
        print("|---" * (7 + len(refs)) + "|")
        for name, fields in rigs()[: args.rigs]:
            truth = PlantParams().replace(**fields)
            known = PlantParams().replace(L_l=truth.L_l)
            rig = pneumri.Plant(truth, plant=plant)
            t0 = time.perf_counter()
            try:
                com = pneumri.commission(rig, model=known, plant=plant)
            except (pneumri.CommissionError, ValueError) as exc:
                print(f"| {name} | commissioning failed: {exc} |")
                total += len(refs)
                continue
            el = time.perf_counter() - t0
            est = com.params
            e = {f: 100 * (getattr(est, f) / getattr(truth, f) - 1) for f in ("b", "F_f", "A_max")}
            # d_f and p_b are one constant force on the piston (p_b A_b + d_f: all a log
            # sees of either); the commissioning fits d_f with the model's p_b, so the
            # column is the error of that force, N.
            e["d_f"] = (est.d_f + est.p_b * est.A_b) - (truth.d_f + truth.p_b * truth.A_b)
            cells, sat, du, ok_all = [], 0.0, 0.0, True
            runs = pneumri.simulate_many(
                [
                    {
                        "reference": ref,
                        "plant": plant,
                        "params": truth,
                        "model": est,
                        "gains": com.gains,
                    }
                    for _, ref, _ in refs
                ]
            )
            for (n, _, (tmax, tss)), r in zip(refs, runs):
                m = r.metrics
                mx, ss = 1e3 * m["max_abs_error"], 1e3 * m["steady_error"]
                ok = (
                    mx <= FACTOR * tmax
                    and ss <= FACTOR * tss
                    and m["valve_saturation"] <= MAX_SATURATION
                    and m["command_variation"] <= MAX_VARIATION
                )
                ok_all &= ok
                total += 1
                passed += ok
                sat = max(sat, m["valve_saturation"])
                du = max(du, m["command_variation"])
                cells.append(f"{mx:.2f} / {ss:.2f}" + ("" if ok else " x"))
            print(
                f"| {name} | {e['b']:+.1f} | {e['F_f']:+.1f} | {e['d_f']:+.2f} | "
                f"{e['A_max']:+.1f} | "
                + " | ".join(cells)
                + f" | {100 * sat:.1f} | {du:.0f} | {'yes' if ok_all else 'no'} |",
                flush=True,
            )
            _ = el
    print(
        f"\n{passed} of {total} runs pass (within {FACTOR:g}x the paper, saturation <= "
        f"{100 * MAX_SATURATION:g} %, command variation <= {MAX_VARIATION:g} V/s)"
    )
    return 0 if passed == total else 1


if __name__ == "__main__":
    raise SystemExit(main())
