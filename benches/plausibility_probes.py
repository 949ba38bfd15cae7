"""The probes of issue 28 against each controller (docs/plausibility.md): for each, the
flag raised, the time to detect it, the largest error after the probe and the time to
recover (|x - x_d| back under max(the last period's error before it, 2.51 mm) for good).
The harness is the test's (tests/test_plausibility.py), so the table and the test measure
the same thing.

    python benches/plausibility_probes.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import test_plausibility as probes

import pneumri


def main() -> None:
    names = {v: k for k, v in pneumri.FAULT_FLAGS.items()}
    print(
        "| controller | probe | flag | detected after (ms) | max error after (mm) | bound (mm) | recovered after (s) |"
    )
    print("|---|---|---|---|---|---|---|")
    for controller in ("line-preview", "dsc"):
        for probe, (_, _, length, _) in probes.PROBES.items():
            t, err, flags = probes.run(controller, probe)
            hit = np.nonzero(flags)[0]
            first = (t[hit[0]] - probes.T0) * 1e3 if hit.size else float("nan")
            raised = "+".join(sorted({names[b] for f in np.unique(flags) for b in names if f & b}))
            rec, bound = probes.recovery_time(t, err, probes.T0, length)
            after = np.max(np.abs(err[t >= probes.T0 + length]))
            print(
                f"| {controller} | {probe} | {raised} | {first:.0f} | {after * 1e3:.1f} | "
                f"{bound * 1e3:.2f} | {rec:.2f} |"
            )


if __name__ == "__main__":
    main()
