"""Identification through the line: how each window start recovers a high-fidelity rig.

For each rig (the truth), a 30 s closed-loop log is recorded on the high-fidelity plant
through the step API (``pneumri.simulate_log`` of the ``closed-loop`` excitation, the
default controller with the default model, the plant's own sensor noise), then
``pneumri.identify(log, plant="high-fidelity", start=...)`` fits b, F_f, d_f, A_max from
the default model with each window start:

- ``measured``: each window from a uniform line at the measured ``p_v`` (fitted offsets
  take the noise of that start); what ``identify`` did before;
- ``0.3``: a kinematic burn-in of 0.3 s (2 of the line's first-mode time constants) before
  each window, from a uniform line;
- ``replay``: one kinematic replay of the whole log (the model's line and chamber driven
  by the logged u, the piston moved along the logged x, the pressures corrected toward the
  logged p_v with a 50 ms time constant), each window from its state.

Prints one row per rig and start: the errors (%; d_f in N), the RMS residuals and the time.

    python benches/identify_through_line.py [--starts measured,0.3,replay] [--rigs N]
"""

from __future__ import annotations

import argparse
import time
import warnings

import pneumri
from pneumri import PlantParams

#: The rigs: the nominal one and corners of the envelope (b 0.5-15 N s/m, F_f 0.05-4.5 N,
#: d_f -5..5 N, line 5-15 m), with the valve's area off by up to 20 %.
RIGS = [
    ("nominal", {}),
    ("low damping", {"b": 1.0, "F_f": 0.4, "d_f": 1.0}),
    ("high friction", {"b": 12.0, "F_f": 4.5, "d_f": -4.0, "A_max": 0.8 * PlantParams().A_max}),
    ("long line", {"L_l": 14.0, "b": 3.0, "F_f": 1.5, "d_f": 2.0}),
    ("short line", {"L_l": 6.0, "b": 8.0, "F_f": 3.0, "A_max": 1.2 * PlantParams().A_max}),
]

FIELDS = ("b", "F_f", "d_f", "A_max")


def errors(est: PlantParams, truth: PlantParams) -> dict[str, float]:
    out = {}
    for f in FIELDS:
        a, b = getattr(est, f), getattr(truth, f)
        out[f] = a - b if f == "d_f" else 100.0 * (a / b - 1.0)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", default="measured,replay")
    ap.add_argument("--rigs", type=int, default=len(RIGS))
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args(argv)
    starts = [s if s in ("measured", "replay") else float(s) for s in args.starts.split(",")]
    ex = pneumri.excitation("closed-loop", duration=args.duration, seed=1)
    print("| rig | start | b % | F_f % | d_f N | A_max % | rms x um | rms p_v Pa | time s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, fields in RIGS[: args.rigs]:
        truth = PlantParams().replace(**fields)
        log = pneumri.simulate_log(
            ex, plant="high-fidelity", params=truth, controller="line-preview"
        )
        # What a user knows of the rig without identification: its bore, line and supply.
        known = PlantParams().replace(L_l=truth.L_l)
        for st in starts:
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    r = pneumri.identify(
                        log,
                        fields=FIELDS,
                        params=known,
                        plant="high-fidelity",
                        start=st,
                        check=False,
                    )
                except Exception as exc:  # noqa: BLE001 - a row says what failed
                    print(f"| {name} | {st} | failed: {type(exc).__name__}: {exc} |")
                    continue
            el = time.perf_counter() - t0
            e = errors(r.params, truth)
            rms = r.prediction.rms
            print(
                f"| {name} | {st} | {e['b']:+.1f} | {e['F_f']:+.1f} | {e['d_f']:+.2f} | "
                f"{e['A_max']:+.1f} | {rms['x'] * 1e6:.0f} | {rms['p_v']:.0f} | {el:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
