"""``pneumri tune``: the sub-command's options (:func:`register`) and its body
(:func:`run_command`); :func:`main` runs it from an argument list."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .._core import DscGains, LinePreviewGains, ParameterError, PlantParams
from ..validation import error
from .scoring import PlantCase
from .search import METHODS, tune
from .spaces import (
    DSC_LINE_EXTENSIONS_SPACE,
    DSC_SPACE,
    LINE_PREVIEW_SPACE,
    PAPER_LAW_SPACE,
    training_plants,
)

#: What ``pneumri --help`` says of the sub-command.
HELP = "tune DSC gains for a plant (pneumri tune --help)"

#: ``pneumri tune --help``'s description.
DESCRIPTION = """``pneumri tune``: tunes gains for a plant (default, ``--params rig.json`` from
    ``pneumri identify`` and/or ``--param NAME=VALUE``) on its robustness corners and
    writes them as JSON (load with ``DscGains(**json.load(f))``)."""

#: An unrecognised argument is reported as ``pneumri tune: error: ...`` (not ``pneumri:``).
OWN_PROG_ERRORS = True


def register(sub) -> argparse.ArgumentParser:
    """Adds ``pneumri tune`` and its options to the sub-commands ``sub`` of ``pneumri``."""
    ap = sub.add_parser("tune", help=HELP, description=DESCRIPTION)
    ap.add_argument("--budget", type=int, default=1000, help="gain sets to evaluate")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--method", choices=METHODS, default="cma",
                    help="search: cma (CMA-ES, the cma package; default) or es (the earlier "
                    "(mu, lambda) evolution strategy)")  # fmt: skip
    ap.add_argument("--population", type=int, default=16, help="gain sets per generation")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="PlantParams override of the nominal plant (repeatable)")  # fmt: skip
    ap.add_argument("--params", default=None, metavar="FILE.json",
                    help="the nominal plant from a JSON file of PlantParams fields, e.g. "
                    "pneumri identify --out rig.json (--param overrides it)")  # fmt: skip
    ap.add_argument("--start", default="default", help="gain preset to start from")
    ap.add_argument("--robust-factor", type=float, default=10.0)
    ap.add_argument("--nominal-only", action="store_true", help="no robustness corners")
    ap.add_argument("--paper-law", action="store_true", help="search without the extension")
    ap.add_argument("--hifi-factor", type=float, default=None, metavar="F",
                    help="also tune on the high-fidelity plant, allowed F times the targets "
                    "(the two-plant preset: 2)")  # fmt: skip
    ap.add_argument(
        "--line-extensions",
        action="store_true",
        help="also search ref_lead and obs_injection (the line extensions)",
    )
    ap.add_argument("--controller", choices=("dsc", "line-preview"), default="dsc",
                    help="whose gains: the DSC's (default; run them with --controller dsc) or "
                    "the line-preview controller's (LinePreviewGains, LINE_PREVIEW_SPACE)")  # fmt: skip
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default="gains.json")
    ap.set_defaults(run=run_command)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """``pneumri tune ARGS`` from an argument list (``sys.argv[1:]`` when None)."""
    from ..cli import main as cli_main

    return cli_main(["tune", *(sys.argv[1:] if argv is None else argv)])


def run_command(args: argparse.Namespace) -> int:
    """The body of ``pneumri tune``: the exit status (2 after a one-line error)."""
    try:
        return _main(args)
    except (ParameterError, OSError, ImportError) as exc:
        print(f"pneumri tune: error: {exc}", file=sys.stderr)
        return 2


def _main(args) -> int:
    import json
    import os

    from ..cli import plant_params

    params = plant_params(args.params, args.param) or PlantParams()
    # Refuse an unwritable --out before the budget is spent, not after.
    out_dir = os.path.dirname(os.path.abspath(args.out))
    if os.path.isdir(args.out) or not os.path.isdir(out_dir) or not os.access(out_dir, os.W_OK):
        raise error("--out", args.out, "a file path in an existing, writable directory")
    plants: list = [params] if args.nominal_only else training_plants(params)
    if args.hifi_factor is not None:
        hifi = PlantCase(params, {"plant": "high-fidelity"}, args.hifi_factor, "high-fidelity")
        plants.insert(1, hifi)
    space = dict(PAPER_LAW_SPACE if args.paper_law else DSC_SPACE)
    if args.line_extensions:
        space.update(DSC_LINE_EXTENSIONS_SPACE)
    if args.controller == "line-preview":
        if args.paper_law or args.line_extensions or args.start != "default":
            raise error(
                "--controller", args.controller,
                "dsc with --paper-law, --line-extensions or --start (DSC options)",
            )  # fmt: skip
        space = dict(LINE_PREVIEW_SPACE)
    base = DscGains.preset(args.start) if args.controller == "dsc" else LinePreviewGains()
    if args.paper_law:
        base = base.replace(friction_ref=0.0, friction_lead=0.0)
    result = tune(
        base=base,
        space=space,
        plants=plants,
        budget=args.budget,
        seed=args.seed,
        method=args.method,
        population=args.population,
        robust_factor=args.robust_factor,
        workers=args.workers,
        controller=args.controller,
    )
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(result.gains.to_dict(), f, indent=2)
    print(f"score {result.score:.3f} after {result.evaluations} gain sets ({result.seconds:.0f} s)")
    for c in result.cases:
        if c["plant"] == 1 and args.hifi_factor is not None:
            steady = "n/a" if c["steady_error"] is None else f"{c['steady_error'] * 1e3:.3f}"
            print(
                f"  hi-fi   {c['reference']:14} max {c['max_abs_error'] * 1e3:.3f} mm"
                f"  steady {steady} mm  saturation {c['valve_saturation'] * 100:.1f} %"
            )
        if c["plant"] == 0:
            steady = "n/a" if c["steady_error"] is None else f"{c['steady_error'] * 1e3:.3f}"
            print(
                f"  nominal {c['reference']:14} max {c['max_abs_error'] * 1e3:.3f} mm"
                f"  steady {steady} mm  saturation {c['valve_saturation'] * 100:.1f} %"
            )
    print(f"gains written to {args.out}")
    return 0
