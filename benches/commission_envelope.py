"""The commissioning loop on the envelope: how close the piston comes to an end stop.

The loop ``pneumri.commission`` runs (``pneumri.commissioning.run_excitation``: the
approach, then the ``closed-loop`` excitation within ``STROKE_FRACTION`` of the half
stroke under the line-preview law with ``commissioning_gains()`` and the default model,
the seeded dither on the command) on a simulated rig of each of a 3 x 3 x 3 x 3 grid of the
envelope (b 0.5, 3, 15 N s/m; F_f 0.05, 0.5, 4.5 N; d_f -5, 0, 5 N; line 5, 10, 15 m), the
tuner's corners (``pneumri.tune.DEFAULT_CORNERS``) and the nominal rig with lines of 6 and
14 m: 92 rigs per plant. Prints, per plant and gain set, the largest |x| and the largest
tracking error, with the rig that set it; ``--compare`` adds the default gains and two
other fractions (the study that chose the commissioning gains: ``simulate`` of the
excitation's reference, without the approach and the dither).

    python benches/commission_envelope.py [--compare] [--seed 0]
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

import pneumri
from pneumri import LinePreviewGains, PlantParams, tune
from pneumri.commissioning import (
    STOP_MARGIN,
    STROKE_FRACTION,
    CommissionError,
    run_excitation,
)


def rigs() -> list[dict]:
    out = [dict(c) for c in tune.DEFAULT_CORNERS] + [{"L_l": 6.0}, {"L_l": 14.0}]
    grid = itertools.product(
        (0.5, 3.0, 15.0), (0.05, 0.5, 4.5), (-5.0, 0.0, 5.0), (5.0, 10.0, 15.0)
    )
    return out + [{"b": b, "F_f": f, "d_f": d, "L_l": L} for b, f, d, L in grid]


def scaled(kp: float, kd: float, ki: float) -> LinePreviewGains:
    g = LinePreviewGains()
    return g.replace(kp=kp * g.kp, kd=kd * g.kd, ki=ki * g.ki)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    sets: dict = {"commissioning (run_excitation, with the dither)": None}
    if args.compare:
        sets.update(
            {
                "default": LinePreviewGains(),
                "kp, kd x0.5, ki x0.25": scaled(0.5, 0.5, 0.25),
                "kp, kd x0.3, ki x0.1": scaled(0.3, 0.3, 0.1),
            }
        )
    ex = pneumri.excitation(
        "closed-loop", duration=30.0, seed=args.seed, stroke_fraction=STROKE_FRACTION
    )
    half = PlantParams().L_c / 2
    rs = rigs()
    print(
        "| plant | gains | rigs | beyond the guard | max abs x mm | to the stop mm | max error mm | rig |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for plant in ("lumped", "high-fidelity"):
        for name, g in sets.items():
            if g is None:
                xs, es = [], []
                for r in rs:
                    rig = pneumri.Plant(PlantParams().replace(**r), plant=plant)
                    try:
                        log, _ = run_excitation(rig, seed=args.seed, timeout=None)
                    except CommissionError as err:  # the guard: counted, its log kept
                        print(f"# aborted on {r} ({plant}): {err}", flush=True)
                        log = err.log
                    xs.append(float(np.max(np.abs(log["x"]))))
                    es.append(float(np.max(np.abs(log["x"] - log["x_d"]))))
                _row(plant, name, rs, np.array(xs), np.array(es), half)
                continue
            runs = [
                {
                    "reference": ex.reference,
                    "plant": plant,
                    "params": PlantParams().replace(**r),
                    "model": PlantParams(),
                    "controller": "line-preview",
                    "gains": g,
                    "duration": 30.0,
                }
                for r in rs
            ]
            res = pneumri.simulate_many(runs)
            xs = np.array([np.max(np.abs(s.x)) for s in res])
            es = np.array([np.max(np.abs(s.x - s.x_d)) for s in res])
            _row(plant, name, rs, xs, es, half)


def _row(plant, name, rs, xs, es, half) -> None:
    i = int(np.argmax(xs))
    print(
        f"| {plant} | {name} | {len(rs)} | {int(np.sum(xs > half - STOP_MARGIN))} | "
        f"{1e3 * xs[i]:.1f} | {1e3 * (half - xs[i]):.1f} | {1e3 * es.max():.1f} | "
        f"{rs[i]} |",
        flush=True,
    )


if __name__ == "__main__":
    main()
