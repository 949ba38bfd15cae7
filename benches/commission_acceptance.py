"""Commissioning acceptance: commission each rig from the default model, then track with the
default controller and the commissioned model (``pneumri.commissioning.acceptance``).

Rigs (the truth): every corner of ``pneumri.tune.DEFAULT_CORNERS`` and the nominal rig with
lines of 6 and 14 m; on each plant (the rig is a ``pneumri.Plant`` of that kind, its own
sensor noise on the high-fidelity one), ``pneumri.commission(rig, plant=...)`` from
``PlantParams()`` (the line's length given as what a user knows of the rig), then
``simulate`` on ``sine``, ``smooth-square``, ``periodic-4s`` and two held-out references of
the benchmark (``multisine-0``, ``ramp-hold-1``) with the commissioned model. A run passes
when its max and steady errors are within 2x the paper's figures (the benchmark's lumped
targets for the held-out references), the valve saturates at most 25 % of the time and the
command varies at most 100 V/s. ``pneumri reproduce --commissioning`` writes the same table
into its report.

    python benches/commission_acceptance.py [--plants lumped,high-fidelity] [--rigs N]
        [--csv table.csv]

Prints a markdown table per plant (max / steady error in mm per reference; the identified
errors of b, F_f, the constant force p_b A_b + d_f and A_max) and a summary line.
"""

from __future__ import annotations

import argparse
import sys

from pneumri.commissioning import acceptance, acceptance_markdown, acceptance_rigs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", default="lumped,high-fidelity")
    ap.add_argument("--rigs", type=int, default=None, help="the first N rigs only")
    ap.add_argument("--csv", default=None, help="also write the table (one row per run)")
    args = ap.parse_args(argv)
    rigs = list(acceptance_rigs())[: args.rigs]
    df = acceptance(
        plants=args.plants.split(","),
        rigs=rigs,
        progress=lambda m: print(m, file=sys.stderr, flush=True),
    )
    print("\n".join(acceptance_markdown(df)))
    if args.csv:
        df.to_csv(args.csv, index=False)
    return 0 if bool(df["passed"].all()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
