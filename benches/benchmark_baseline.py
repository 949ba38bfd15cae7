"""The benchmark of rigs and references (pneumri.benchmark) for the three controllers on
both plants: the distribution of the ratio to the targets per controller and plant, and the
worst cases. The figures of docs/benchmark.md come from

    python benches/benchmark_baseline.py --split held-out --rigs 16 --references 4

(model equal to the truth; about a minute on two cores)."""

from __future__ import annotations

import argparse
import time

import pneumri
from pneumri import benchmark as B


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="held-out", choices=B.SPLITS)
    ap.add_argument("--rigs", type=int, default=16)
    ap.add_argument("--references", type=int, default=4)
    ap.add_argument("--plants", default="lumped,high-fidelity")
    ap.add_argument("--controllers", default=",".join(pneumri.CONTROLLER_NAMES))
    ap.add_argument("--lp-gain", action="append", default=[], metavar="NAME=VALUE",
                    help="a LinePreviewGains field for the line-preview runs, e.g. "
                    "model_scaling=0 (repeatable)")  # fmt: skip
    args = ap.parse_args(argv)
    lp = {k: float(v) for k, v in (item.split("=", 1) for item in args.lp_gain)}
    tables = []
    for plant in args.plants.split(","):
        for ctrl in args.controllers.split(","):
            t0 = time.perf_counter()
            gains = pneumri.LinePreviewGains(**lp) if ctrl == "line-preview" else None
            df = B.benchmark(
                ctrl,
                plant=plant,
                split=args.split,
                n_rigs=args.rigs,
                n_references=args.references,
                gains=gains,
            )
            tables.append(df)
            print(f"# {plant} {ctrl}: {len(df)} cases in {time.perf_counter() - t0:.1f} s")
    print("| plant | controller | cases | median | 90th pct | worst | meet every target | "
          "worst saturation | worst command variation (V/s) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for s in B.summary(tables):
        print(
            f"| {s['plant']} | {s['controller']} | {s['cases']} | {s['median']:.2f} | "
            f"{s['p90']:.2f} | {s['worst']:.2f} | {100 * s['meets']:.0f} % | "
            f"{100 * s['worst_saturation']:.0f} % | {s['worst_command_variation']:.0f} |"
        )
    for df in tables:
        worst = df.sort_values("ratio", ascending=False).head(3)
        for _, r in worst.iterrows():
            print(
                f"# worst {df.attrs['plant']} {df.attrs['controller']}: rig {r['rig']} "
                f"(b {r['b']:.2f}, F_f {r['F_f']:.2f}, d_f {r['d_f']:.1f}, L_l {r['L_l']:.1f}) "
                f"{r['reference']}: max {1e3 * r['max_abs_error']:.2f} mm, steady "
                f"{1e3 * r['steady_error']:.2f} mm, ratio {r['ratio']:.2f}"
            )
        print(f"# {df.attrs['plant']} {df.attrs['controller']} median ratio by kind: "
              + ", ".join(f"{k} {v:.2f}" for k, v in df.groupby("kind")["ratio"].median().items()))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
