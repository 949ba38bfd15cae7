"""How does steady tracking error grow with transmission-line length, from 2 m to 20 m,
with and without line compensation?

A grid sweep (``pneumri.sweep``) over the line length ``L_l`` (the line volume follows,
``V_l = A_l L_l``) and the two controllers of docs/model.md: the paper's DSC, which models
the line as a second volume and observes its pressure, and the comparison controller of the
paper's Fig. 4, which counts the line as dead volume of chamber A. Same default gains,
lumped plant, the ``sine`` reference of docs/scenarios.md (62.5 mm, 0.5 Hz), observer
started at 2 bar.

Run::

    python examples/line_length_sweep.py --out out/line_length

It streams the runs to ``OUT/sweep/`` (run it again and nothing is recomputed), writes
``OUT/line_length_steady_error.png`` and ``OUT/line_length.csv``, and prints the table.
The same sweep from a shell: ``pneumri sweep examples/sweep_line_length.toml``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import pneumri

CONTROLLERS = {"dsc": "DSC with line compensation", "no-line-compensation": "no line compensation"}


def run(out: Path, *, duration: float, points: int, workers: int | None, progress: bool):
    lengths = np.round(np.linspace(2.0, 20.0, points), 6).tolist()
    df = pneumri.sweep(
        {"L_l": lengths, "controller": list(CONTROLLERS)},
        reference="sine",
        duration=duration,
        out=out / "sweep",
        workers=workers,
        progress=progress,
    )
    return df


def table(df):
    """One row per line length: steady and max errors of both controllers (mm), and the
    share of control steps with the valve command saturated (%)."""
    wide = df.pivot(
        index="L_l",
        columns="controller",
        values=["steady_error", "max_abs_error", "valve_saturation"],
    )
    rows = []
    for L, r in wide.iterrows():
        rows.append(
            {
                "L_l_m": L,
                "steady_dsc_mm": r[("steady_error", "dsc")] * 1e3,
                "steady_nolc_mm": r[("steady_error", "no-line-compensation")] * 1e3,
                "max_dsc_mm": r[("max_abs_error", "dsc")] * 1e3,
                "max_nolc_mm": r[("max_abs_error", "no-line-compensation")] * 1e3,
                "sat_dsc_pct": r[("valve_saturation", "dsc")] * 100,
                "sat_nolc_pct": r[("valve_saturation", "no-line-compensation")] * 100,
            }
        )
    import pandas as pd

    t = pd.DataFrame(rows)
    t["ratio_nolc_dsc"] = t["steady_nolc_mm"] / t["steady_dsc_mm"]
    return t


def plot(t, path: Path, duration: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.4), constrained_layout=True)
    ax.plot(t["L_l_m"], t["steady_dsc_mm"], "o-", color="C0", label=CONTROLLERS["dsc"])
    ax.plot(
        t["L_l_m"],
        t["steady_nolc_mm"],
        "s--",
        color="C3",
        label=CONTROLLERS["no-line-compensation"],
    )
    ax.axhline(0.96, color="0.5", lw=0.8, ls=":")
    ax.annotate(
        "paper's rig, 10 m line: 0.96 mm",
        (20.8, 0.96),
        color="0.35",
        xytext=(0, -4),
        textcoords="offset points",
        ha="right",
        va="top",
        fontsize=8,
    )
    ax.axvline(10.0, color="0.5", lw=0.8, ls=":")
    ax.annotate(
        "default gains tuned\nfor the 10 m line",
        (10.0, 0.05),
        color="0.35",
        xytext=(4, 0),
        textcoords="offset points",
        fontsize=8,
        va="bottom",
    )
    ax.set_xlabel("transmission line length $L_l$ (m)")
    ax.set_ylabel("steady tracking error max$_{t \\geq 5\\,s}|e|$ (mm)")
    ax.set_title(f"Steady error vs line length (sine 62.5 mm, 0.5 Hz, {duration:g} s runs)")
    ax.set_xlim(0, 21)
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def summary(t, tuned: float = 10.0) -> str:
    """The answer in numbers: both ends, the tuned length, the band around it, saturation."""
    L = t["L_l_m"].to_numpy()
    lines = []
    for key, label in (("steady_dsc_mm", "with"), ("steady_nolc_mm", "without")):
        y = t[key].to_numpy()
        i = int(np.argmin(np.abs(L - tuned)))
        lo = hi = i
        while lo > 0 and y[lo - 1] <= 1.25 * y[i]:
            lo -= 1
        while hi < len(y) - 1 and y[hi + 1] <= 1.25 * y[i]:
            hi += 1
        lines.append(
            f"{label} line compensation: {y[0]:.3f} mm at {L[0]:g} m, {y[i]:.3f} mm at "
            f"{L[i]:g} m, {y[-1]:.3f} mm at {L[-1]:g} m (x{y[-1] / y[i]:.1f} of the {L[i]:g} m "
            f"value); within 25 % of it for L_l in [{L[lo]:g}, {L[hi]:g}] m"
        )
    lines.append(
        "valve saturated: with {:.0f}..{:.0f} %, without {:.0f}..{:.0f} % of the steps".format(
            t["sat_dsc_pct"].min(),
            t["sat_dsc_pct"].max(),
            t["sat_nolc_pct"].min(),
            t["sat_nolc_pct"].max(),
        )
    )
    r = t["ratio_nolc_dsc"].to_numpy()
    lines.append(
        f"steady error without / with line compensation: {r.min():.2f}..{r.max():.2f} "
        f"(median {np.median(r):.2f})"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/line_length", help="output directory")
    ap.add_argument("--duration", type=float, default=10.0, help="run length, s (> 5)")
    ap.add_argument("--points", type=int, default=10, help="line lengths in [2, 20] m")
    ap.add_argument("--workers", type=int, default=None, help="Rust threads (default all)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    if args.duration <= 5.0:
        ap.error("--duration must exceed 5 s (steady_error is measured over t >= 5 s)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    df = run(
        out,
        duration=args.duration,
        points=args.points,
        workers=args.workers,
        progress=not args.no_progress,
    )
    failed = df[df["error"].notna()]
    if len(failed):
        print(failed[["L_l", "controller", "error"]].to_string(index=False), file=sys.stderr)
    t = table(df)
    t.to_csv(out / "line_length.csv", index=False)
    png = out / "line_length_steady_error.png"
    plot(t, png, args.duration)
    with np.printoptions(precision=3):
        print(t.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(summary(t))
    print(f"figure: {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
