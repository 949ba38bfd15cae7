"""From a rig's log to gains: excitation, log, identification, check, tuning.

    python examples/identify_rig.py --out out/rig [--budget 200] [--plot]

On a real rig, steps 1-2 are yours: run the excitation's reference under your controller
(the shipped one, ``pneumri.Controller``, or your own) and log ``t, u, x, p_v`` every
control period (SI units, absolute pressures). Here a simulated "rig" whose friction,
valve and dead volume differ from the defaults stands in for it, with the high-fidelity
plant's sensor noise; the script never shows the fit that rig's values (they are printed
at the end, for comparison only).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import pneumri
from pneumri import tune

#: The stand-in rig (unknown to the fit): b, F_f, d_f, A_max, V_a0 moved 25-50 %.
RIG = pneumri.PlantParams(b=14.0, F_f=2.8, d_f=1.5, A_max=2.5e-6, V_a0=9e-7)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/rig", help="output directory")
    ap.add_argument("--budget", type=int, default=48, help="gain sets for the tuner")
    ap.add_argument("--plot", action="store_true", help="save the fit plot (matplotlib)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # 1. The excitation: a closed-loop reference through the stroke at five speeds, then
    #    a multisine; it states what it keeps within bounds.
    ex = pneumri.excitation("closed-loop", duration=30.0, seed=1)
    print("excitation:", ex.guarantees)

    # 2. The log (on a rig: your data logger). Written as a rig's CSV would be.
    log = pneumri.simulate_log(ex, params=RIG, seed=3)
    np.savetxt(
        out / "log.csv",
        np.column_stack([log[c] for c in ("t", "u", "x", "p_v")]),
        delimiter=",",
        header="t,u,x,p_v",
        comments="",
    )
    print(f"log: {log['t'].size} samples written to {out / 'log.csv'}")

    # 3. Identification by multiple shooting (0.25 s windows), from the defaults.
    res = pneumri.identify(out / "log.csv", fields=("b", "F_f", "d_f", "A_max"))
    print(res.summary())
    res.save(out / "rig.json")
    if args.plot:
        res.plot().savefig(out / "fit.png", dpi=120)

    # 4. A held-out check: another log, predicted over 0.5 s windows from its measured
    #    states (no fitting on it).
    held_ex = pneumri.excitation("closed-loop", duration=12.0, seed=7, speeds=(0.015, 0.03))
    held = pneumri.simulate_log(held_ex, params=RIG, seed=11)
    pred = res.predict(held, window=0.5)
    print(
        f"held-out prediction (0.5 s windows): x {pred.rms['x'] * 1e3:.3f} mm, "
        f"p_v {pred.rms['p_v'] / 1e3:.2f} kPa RMS"
    )

    # 5. Gains tuned on the identified model (the CLI equivalent: pneumri tune --params
    #    out/rig/rig.json), then the paper's scenarios on the rig with that model.
    best = tune.tune(plants=[res.params], budget=args.budget, seed=0, progress=False)
    (out / "gains.json").write_text(json.dumps(best.gains.to_dict(), indent=2))
    score, rows = tune.evaluate(best.gains, plants=[RIG], model=res.params)
    for r in rows:
        print(
            f"  on the rig: {r['reference']:14} max {r['max_abs_error'] * 1e3:.2f} mm  "
            f"steady {r['steady_error'] * 1e3:.2f} mm  saturation "
            f"{r['valve_saturation'] * 100:.1f} %"
        )
    print(f"score on the rig {score:.3f} (<= 1 meets the paper's figures)")
    print("the rig's true values:", {f: getattr(RIG, f) for f in res.fields})


if __name__ == "__main__":
    main()
