"""``pneumri identify LOG``: the sub-command's options (:func:`register`) and its body
(:func:`run_command`): ``PlantParams`` fields fitted to a rig's log, written as JSON."""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from .. import identification as ident
from .._core import ParameterError, SimulationError
from ..validation import error

#: What ``pneumri --help`` says of the sub-command.
HELP = "fit PlantParams fields to a rig's log (pneumri identify --help)"

#: ``pneumri identify --help``'s description.
DESCRIPTION = """``pneumri identify LOG.csv --fields b,F_f,A_max --out rig.json``: fits PlantParams
    fields to a log (columns t, u, x, p_v and optionally p_a, SI units; CSV or Parquet) by
    multiple shooting (pneumri.identify) and writes the fitted plant as JSON, for
    ``pneumri simulate --params rig.json`` and ``pneumri tune --params rig.json``."""

#: An unrecognised argument is reported as ``pneumri identify: error: ...``.
OWN_PROG_ERRORS = True


def register(sub) -> argparse.ArgumentParser:
    """Adds ``pneumri identify`` and its options to the sub-commands ``sub`` of ``pneumri``."""
    ap = sub.add_parser("identify", help=HELP, description=DESCRIPTION)
    ap.add_argument("log", metavar="LOG.csv|LOG.parquet", help="the log (t, u, x, p_v[, p_a])")
    ap.add_argument("--fields", default=",".join(ident.DEFAULT_FIELDS),
                    help="comma-separated PlantParams fields to fit (default "
                    f"{','.join(ident.DEFAULT_FIELDS)})")  # fmt: skip
    ap.add_argument("--params", default=None, metavar="FILE.json",
                    help="the starting plant (what is known of the rig), JSON")  # fmt: skip
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a PlantParams field of the starting plant (repeatable)")  # fmt: skip
    ap.add_argument("--window", type=float, default=0.25, help="window length, s")
    ap.add_argument("--max-rel-se", type=float, default=0.1,
                    help="refuse a field whose relative standard error exceeds this")  # fmt: skip
    ap.add_argument("--no-check", action="store_true", help="fit without the refusals")
    ap.add_argument("--workers", type=int, default=None, help="threads (default: the cores)")
    ap.add_argument("--plot", default=None, metavar="FIT.png", help="also save the fit plot")
    ap.add_argument("--out", default="rig.json", help="the fitted plant, JSON")
    ap.set_defaults(run=run_command)
    return ap


def run_command(args: argparse.Namespace) -> int:
    """The body of ``pneumri identify``: the exit status (2 after a one-line error)."""
    from ..cli import one_line, plant_params

    try:
        out_dir = os.path.dirname(os.path.abspath(args.out))
        if os.path.isdir(args.out) or not os.path.isdir(out_dir) or not os.access(out_dir, os.W_OK):
            raise error("--out", args.out, "a file path in an existing, writable directory")
        start = plant_params(args.params, args.param)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ident.ModelInadequacyWarning)
            res = ident.identify(
                args.log,
                fields=args.fields,
                params=start,
                window=args.window,
                max_rel_se=args.max_rel_se,
                check=not args.no_check,
                workers=args.workers,
            )
        for w in caught:
            print(f"pneumri identify: warning: {w.message}", file=sys.stderr)
        res.save(args.out)
        print(res.summary())
        print(f"fitted plant written to {args.out}")
        if args.plot is not None:
            fig = res.plot()
            fig.savefig(args.plot, dpi=120)
            print(f"fit plot written to {args.plot}")
        return 0
    except (ParameterError, SimulationError, OSError, ImportError) as exc:
        print(f"pneumri identify: error: {one_line(exc)}", file=sys.stderr)
        return 2
