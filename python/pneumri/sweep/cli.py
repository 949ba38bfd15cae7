"""``pneumri sweep CONFIG.toml``: the sub-command's options (:func:`register`) and its
body (:func:`run_command`): the sweep a TOML config describes, one row per run."""

from __future__ import annotations

import argparse
import os
import sys
import time

from ..results import METRIC_UNITS
from ..validation import error
from .config import load_config
from .core import SweepInterrupted, sweep

#: What ``pneumri --help`` says of the sub-command.
HELP = "run a grid or Monte Carlo sweep described by a TOML file"


def register(sub) -> argparse.ArgumentParser:
    """Adds ``pneumri sweep`` and its options to the sub-commands ``sub`` of ``pneumri``."""
    swp = sub.add_parser(
        "sweep",
        help=HELP,
        description="Runs the sweep a TOML config describes ([simulate], [grid] and/or "
        "[monte_carlo], [sweep] tables; see pneumri.sweep's documentation and "
        "examples/sweep_line_length.toml) and prints one row per run.",
    )
    swp.add_argument("config", help="TOML config file")
    swp.add_argument("--out", default=None, help="results directory (streamed, resumable)")
    swp.add_argument("--workers", type=int, default=None, help="Rust threads (default: all)")
    swp.add_argument("--csv", default=None, help="also write the table as CSV")
    swp.add_argument("--no-progress", action="store_true", help="no progress bar")
    swp.set_defaults(run=run_command)
    return swp


def run_command(args: argparse.Namespace) -> int:
    """The body of ``pneumri sweep``: the exit status (2 after a one-line error, 130 when
    interrupted)."""
    from ..cli import report_errors

    return report_errors("pneumri", _sweep, args)


def _sweep(args: argparse.Namespace) -> int:
    space, kwargs, options = load_config(args.config)
    out = args.out if args.out is not None else options.get("out")
    csv = args.csv if args.csv is not None else options.get("csv")
    if csv is not None:
        parent = os.path.dirname(os.path.abspath(csv))
        if os.path.isdir(csv) or not os.path.isdir(parent) or not os.access(parent, os.W_OK):
            raise error("--csv", csv, "a file path in an existing, writable directory")
    workers = args.workers if args.workers is not None else options.get("workers")
    t0 = time.perf_counter()
    try:
        df = sweep(
            space,
            out=out,
            workers=workers,
            chunk_size=options.get("chunk_size"),
            progress=options.get("progress", True) and not args.no_progress,
            **kwargs,
        )
    except SweepInterrupted as exc:
        print(f"pneumri: {exc}", file=sys.stderr)
        return 130
    elapsed = time.perf_counter() - t0
    if csv is not None:
        df.to_csv(csv, index=False)
    failed = int(df["error"].notna().sum())
    print(
        f"pneumri sweep {args.config}: {len(df)} runs in {elapsed:.1f} s"
        + (f", {failed} failed" if failed else "")
        + (f"; chunks in {out}" if out is not None else "")
        + (f"; table in {csv}" if csv is not None else "")
    )
    shown = _labelled(df.drop(columns=["spec_hash", "error"] if not failed else ["spec_hash"]))
    print("  metrics in mm, kPa, % and V/s; swept values as given (SI); --csv is in SI units")
    if len(shown) <= 60:
        print(shown.to_string(index=False, float_format=_g))
    else:
        print(shown.head(20).to_string(index=False, float_format=_g))
        print(f"... ({len(shown) - 20} more rows)")
    return 0


#: How ``pneumri sweep`` prints a metric column: SI unit -> (printed unit, factor).
_PRINTED = {"m": ("mm", 1e3), "Pa": ("kPa", 1e-3), "fraction": ("%", 100.0), "V/s": ("V/s", 1.0)}


def _labelled(df):
    """The sweep table as printed: metric columns in mm, kPa, % and V/s, the unit in each
    header (``max_abs_error[mm]``); the swept columns as they are."""
    df = df.copy()
    names = {}
    for col in df.columns:
        unit = METRIC_UNITS.get(col)
        if unit in _PRINTED and col != "steps":
            label, factor = _PRINTED[unit]
            # A metric the controller does not have (None: e.g. observer_error of
            # line-preview) prints as nan.
            df[col] = df[col].astype("float64") * factor
            names[col] = f"{col}[{label}]"
    return df.rename(columns=names)


def _g(v: float) -> str:
    return f"{v:.4g}"
