"""The reversal bound beside the measured errors: which benchmark cases no controller can
bring within the targets (``pneumri.feasibility.reversal_bound``).

For each case of the benchmark's split (rig x reference), the least max error the
reference's reversals cost on the rig with a perfect preview (and when reacting), beside
the default controller's measured max error on each plant (model = truth). Prints the
cases whose bound exceeds the target, and the ratio measured / bound.

    python benches/reversal_bound.py [--split held-out] [--plants lumped,high-fidelity]
"""

from __future__ import annotations

import argparse

import numpy as np

import pneumri
from pneumri import PlantParams
from pneumri.feasibility import reversal_bound


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="held-out")
    ap.add_argument("--plants", default="lumped,high-fidelity")
    args = ap.parse_args(argv)
    rigs = pneumri.benchmark.rigs(args.split)
    refs = pneumri.benchmark.references(args.split)
    bounds = {}
    for i, rig in enumerate(rigs):
        p = PlantParams().replace(**rig)
        for ref in refs:
            b, revs = reversal_bound(p, ref.t, ref.x, ref.dx, ref.ddx)
            react = max((r.reactive for r in revs), default=0.0)
            bounds[(i, ref.name)] = (b, react)
    for plant in args.plants.split(","):
        df = pneumri.benchmark(plant=plant, split=args.split)
        target = pneumri.benchmark.targets(plant)[0]
        rows = []
        for _, r in df.iterrows():
            key = (int(r["rig"]), r["reference"])
            b, react = bounds[key]
            rows.append((key, r["max_abs_error"], b, react))
        over = [row for row in rows if row[2] > target]
        print(
            f"\n### {plant} plant, {args.split} ({len(rows)} cases, target {target * 1e3:.2f} mm)\n"
        )
        print(f"cases whose bound exceeds the target: {len(over)}")
        print(
            "| rig | reference | measured max mm | bound (preview) mm | bound (reacting) mm | measured / bound |"
        )
        print("|---|---|---|---|---|---|")
        rows.sort(key=lambda row: -row[1])
        for (i, name), e, b, react in rows[:10]:
            ratio = e / b if b > 0 else float("inf")
            print(
                f"| {i} | {name} | {e * 1e3:.2f} | {b * 1e3:.2f} | {react * 1e3:.2f} | {ratio:.1f} |"
            )
        e = np.array([row[1] for row in rows])
        bb = np.array([row[2] for row in rows])
        print(
            f"\nmedian measured / bound (cases with reversals): {np.median(e[bb > 0] / bb[bb > 0]):.1f}"
        )


if __name__ == "__main__":
    main()
