"""Bit-level fingerprints of a fixed set of closed-loop runs, to show that a restructure
changed no result.

    python benches/fingerprint.py --out before.json      # with the old build
    python benches/fingerprint.py --check before.json    # with the new build: exit 1 on a change

The set: the four references x the three controllers on the lumped plant (12 runs), the
paper's DSC under each gain preset on ``sine`` (4), the four references under the default
controller and the DSC on the high-fidelity plant (8), a faulted run per controller (3) and
the DSC with every stateful extension on (1). Each run's every recorded signal is hashed
(SHA-256 of its float64 bytes) beside its metrics' bits, so that a renamed signal shows as
one moved hash, not as a changed result.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys

import numpy as np

import pneumri


def _runs():
    refs = list(pneumri.REFERENCE_NAMES)
    for ref in refs:
        for ctrl in pneumri.CONTROLLER_NAMES:
            yield f"lumped/{ref}/{ctrl}", {"reference": ref, "controller": ctrl}
    for preset in ("default", "paper-table1", "tuned-paper-law", "two-plant"):
        yield (
            f"lumped/sine/dsc/{preset}",
            {"reference": "sine", "controller": "dsc", "gains": pneumri.DscGains.preset(preset)},
        )
    for ref in refs:
        for ctrl in ("line-preview", "dsc"):
            yield (
                f"high-fidelity/{ref}/{ctrl}",
                {"reference": ref, "controller": ctrl, "plant": "high-fidelity"},
            )
    faults = {"dropout": (2.0, 2.3), "sensor_step": (4.0, 4.5, 0.002), "valve_stuck": (6.0, 6.1)}
    for ctrl in pneumri.CONTROLLER_NAMES:
        yield (
            f"lumped/sine/{ctrl}/faults",
            {"reference": "sine", "controller": ctrl, "faults": faults},
        )
    ext = {"notch_freq": 8.0, "ref_lead": 0.03, "obs_injection": 100.0}
    yield "lumped/sine/dsc/extensions", {"reference": "sine", "controller": "dsc", "gains": ext}


def _digest(a) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float64).tobytes()).hexdigest()[:16]


def fingerprints() -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    for name, kw in _runs():
        try:
            res = pneumri.simulate(**kw)
        except (pneumri.ParameterError, pneumri.SimulationError) as e:  # part of the print
            out[name] = {"error": f"{type(e).__name__}: {e}"}
            continue
        row = {f"signal:{s}": _digest(res.trace[i]) for i, s in enumerate(res.signals)}
        row.update(
            {
                f"metric:{k}": float(v).hex()
                for k, v in sorted(res.metrics.items())
                if isinstance(v, (int, float))
            }
        )
        out[name] = row
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the fingerprints as JSON")
    ap.add_argument("--check", help="compare with a JSON written by --out")
    args = ap.parse_args(argv)
    fp = fingerprints()
    if args.out:
        with open(args.out, "w") as f:
            json.dump(fp, f, indent=1, sort_keys=True)
    if not args.check:
        print(f"{len(fp)} runs fingerprinted")
        return 0
    with open(args.check) as f:
        old = json.load(f)
    changed = 0
    for run in sorted(set(old) | set(fp)):
        a, b = old.get(run, {}), fp.get(run, {})
        moved = {v: k for k, v in a.items()}
        for key in sorted(set(a) | set(b)):
            if a.get(key) == b.get(key):
                continue
            if key not in a and b[key] in moved and moved[b[key]] not in b:
                print(f"{run}: {moved[b[key]]} -> {key} (renamed, same bits)")
                continue
            if key in a and key not in b and a[key] in b.values():
                continue
            changed += 1
            print(f"{run}: {key} changed: {a.get(key)} -> {b.get(key)}")
    total = sum(len(v) for v in old.values())
    print(f"{len(fp)} runs, {total} fingerprints compared, {changed} changed")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
