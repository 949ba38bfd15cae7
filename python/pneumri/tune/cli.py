"""``pneumri tune``: the sub-command's options (:func:`register`) and its body
(:func:`run_command`); :func:`main` runs it from an argument list."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from .. import _core
from .._core import DscGains, LinePreviewGains, ParameterError, PlantParams, SimulationError
from ..validation import error, real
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
HELP = "tune a controller's gains for a plant (pneumri tune --help)"

#: ``pneumri tune --help``'s description.
DESCRIPTION = """``pneumri tune``: tunes the gains of a controller (default: the default
    controller, line-preview) for a plant (default, ``--params rig.json`` from ``pneumri
    identify`` and/or ``--param NAME=VALUE``) on the plant and its robustness corners, and
    writes them as a gains file (JSON naming its law: ``{"controller": ..., "gains":
    {...}}``) for ``pneumri simulate --gains FILE``, ``pneumri.load_gains`` and the C
    host's ``pneu_config_load_gains``. The start is the first gain set scored, so the
    result never scores worse than the start; both scores are printed on the same cases,
    with the case that sets each (drop a dominating corner with ``--drop-corner`` or
    allow it more with ``--corner-factor``)."""

#: An unrecognised argument is reported as ``pneumri tune: error: ...`` (not ``pneumri:``).
OWN_PROG_ERRORS = True

#: A corner dominates when its weighted score exceeds the others' by this factor.
DOMINATES = 2.0


def register(sub) -> argparse.ArgumentParser:
    """Adds ``pneumri tune`` and its options to the sub-commands ``sub`` of ``pneumri``."""
    ap = sub.add_parser("tune", help=HELP, description=DESCRIPTION,
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)  # fmt: skip
    ap.add_argument("--controller", choices=_core.CONTROLLER_NAMES,
                    default=_core.DEFAULT_CONTROLLER,
                    help="whose gains: line-preview (LinePreviewGains, LINE_PREVIEW_SPACE), "
                    "dsc or no-line-compensation (DscGains, DSC_SPACE)")  # fmt: skip
    ap.add_argument("--budget", type=int, default=1000,
                    help="gain sets to evaluate, the start included")  # fmt: skip
    ap.add_argument("--seed", type=int, default=0, help="seed of the search's random draws")
    ap.add_argument("--method", choices=METHODS, default="cma",
                    help="search: cma (CMA-ES, the cma package) or es (the earlier "
                    "(mu, lambda) evolution strategy)")  # fmt: skip
    ap.add_argument("--population", type=int, default=16, help="gain sets per generation")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="PlantParams override of the nominal plant (repeatable)")  # fmt: skip
    ap.add_argument("--params", default=None, metavar="FILE.json",
                    help="the nominal plant from a JSON file of PlantParams fields, e.g. "
                    "pneumri identify --out rig.json (--param overrides it)")  # fmt: skip
    ap.add_argument("--start", default=None, metavar="PRESET|GAINS.json",
                    help="the gains to start from: a gains file (pneumri tune --out) for "
                    "the controller, or a DscGains preset name (dsc laws); default: the "
                    "controller's default gains")  # fmt: skip
    ap.add_argument("--robust-factor", type=float, default=10.0,
                    help="how far the robustness corners may miss the targets")  # fmt: skip
    ap.add_argument("--nominal-only", action="store_true",
                    help="tune on the nominal plant only (no robustness corners)")  # fmt: skip
    ap.add_argument("--drop-corner", action="append", type=int, default=[], metavar="N",
                    help="leave robustness corner N (1..9, as printed) out (repeatable)")  # fmt: skip
    ap.add_argument("--corner-factor", action="append", default=[], metavar="N=F",
                    help="let corner N miss the targets by F instead of --robust-factor "
                    "(repeatable)")  # fmt: skip
    ap.add_argument("--paper-law", action="store_true",
                    help="dsc laws: search the paper's twelve gains, without the "
                    "desired-compensation extension")  # fmt: skip
    ap.add_argument("--hifi-factor", type=float, default=None, metavar="F",
                    help="also tune on the high-fidelity plant, allowed F times the targets "
                    "(the two-plant preset: 2)")  # fmt: skip
    ap.add_argument("--line-extensions", action="store_true",
                    help="dsc laws: also search ref_lead and obs_injection (the DSC's line "
                    "extensions)")  # fmt: skip
    ap.add_argument("--workers", type=int, default=None,
                    help="threads for the runs (default: the cores)")  # fmt: skip
    ap.add_argument("--out", default="gains.json", help="the gains file to write")
    ap.set_defaults(run=run_command)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """``pneumri tune ARGS`` from an argument list (``sys.argv[1:]`` when None)."""
    from ..cli import main as cli_main

    return cli_main(["tune", *(sys.argv[1:] if argv is None else argv)])


def run_command(args: argparse.Namespace) -> int:
    """The body of ``pneumri tune``: the exit status (2 after a one-line error)."""
    from ..cli import one_line

    try:
        return _main(args)
    except (ParameterError, SimulationError, OSError, ImportError) as exc:
        print(f"pneumri tune: error: {one_line(exc)}", file=sys.stderr)
        return 2


def _start(args) -> DscGains | LinePreviewGains:
    """The start of ``--start`` for ``--controller``."""
    dsc = args.controller != "line-preview"
    start = args.start
    if start is not None and (start.lower().endswith(".json") or os.path.isfile(start)):
        from ..gains_file import load_gains

        return load_gains(start, args.controller).gains
    if start is None:
        return _core.gains_for(args.controller)
    if not dsc:
        raise error("--start", start, "a gains file for line-preview (its gains have no presets)")
    if start not in DscGains.presets:
        raise error("--start", start, "a gains file or a preset: " + ", ".join(DscGains.presets))
    return DscGains.preset(start)


def _plants(args, params: PlantParams) -> list:
    """The training plants: the nominal one, its corners less ``--drop-corner``, with the
    factors of ``--corner-factor``, and the high-fidelity case of ``--hifi-factor``."""
    from ..cli import _pairs

    corners = training_plants(params)[1:]
    n = len(corners)
    factors = _pairs("--corner-factor", args.corner_factor, f"a corner number 1..{n}")
    for name in [*factors, *map(str, args.drop_corner)]:
        if not name.isdigit() or not 1 <= int(name) <= n:
            raise error("--corner", name, f"a corner number 1..{n} (as pneumri tune prints)")
    if args.nominal_only and (args.drop_corner or factors):
        raise error("--nominal-only", True, "no --drop-corner or --corner-factor with it")
    plants: list = [PlantCase(params, {}, 1.0, "nominal")]
    if not args.nominal_only:
        for i, c in enumerate(corners, start=1):
            if i in args.drop_corner:
                continue
            label = f"corner {i} (b {c.b:.3g}, F_f {c.F_f:.3g}, d_f {c.d_f:.3g}, p_b {c.p_b:.4g})"
            plants.append(PlantCase(c, {}, factors.get(str(i)), label))
    if args.hifi_factor is not None:
        if not real("--hifi-factor", args.hifi_factor, "a finite factor > 0") > 0:
            raise error("--hifi-factor", args.hifi_factor, "a finite factor > 0")
        plants.insert(1, PlantCase(params, {"plant": "high-fidelity"}, args.hifi_factor, "hi-fi"))
    return plants


def _main(args) -> int:
    from ..cli import plant_params
    from ..gains_file import save_gains

    params = plant_params(args.params, args.param) or PlantParams()
    # Refuse an unwritable --out before the budget is spent, not after.
    out_dir = os.path.dirname(os.path.abspath(args.out))
    if os.path.isdir(args.out) or not os.path.isdir(out_dir) or not os.access(out_dir, os.W_OK):
        raise error("--out", args.out, "a file path in an existing, writable directory")
    line_preview = args.controller == "line-preview"
    if line_preview and (args.paper_law or args.line_extensions):
        raise error(
            "--controller", args.controller,
            "dsc or no-line-compensation with --paper-law or --line-extensions (DSC options)",
        )  # fmt: skip
    plants = _plants(args, params)
    if line_preview:
        space = dict(LINE_PREVIEW_SPACE)
    else:
        space = dict(PAPER_LAW_SPACE if args.paper_law else DSC_SPACE)
        if args.line_extensions:
            space.update(DSC_LINE_EXTENSIONS_SPACE)
    base = _start(args)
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
    best, first = result.dominant(), result.dominant(start=True)
    save_gains(
        args.out,
        args.controller,
        result.gains,
        score=result.score,
        start_score=result.start_score,
        set_by=best["label"] + " " + best["reference"],
        evaluations=result.evaluations,
    )
    print(
        f"{args.controller}: score {result.score:.3f} after {result.evaluations} gain sets "
        f"({result.seconds:.0f} s); the start scores {result.start_score:.3f} on the same "
        f"{len(result.cases)} cases"
    )
    for name, d in (("result", best), ("start", first)):
        print(f"  {name:6} score set by {d['label']} on {d['reference']}: {d['weighted']:.3f}")
    if not result.improved:
        print("  no gain set scored better than the start: the start's gains are written")
    if best["plant"] != 0 and best["rest"] > 0 and best["weighted"] > DOMINATES * best["rest"]:
        n = best["label"].split(" ")[1] if best["label"].startswith("corner") else None
        hint = (
            f" (--drop-corner {n} leaves it out, --corner-factor {n}=F allows it F times "
            "the targets)"
            if n
            else ""
        )
        print(
            f"  note: {best['label']} dominates: {best['weighted']:.3f} against at most "
            f"{best['rest']:.3f} on every other plant{hint}"
        )
    for c in result.cases:
        label = result.plant_labels[c["plant"]]
        if label not in ("nominal", "hi-fi"):
            continue
        steady = "n/a" if c["steady_error"] is None else f"{c['steady_error'] * 1e3:.3f}"
        start = next(
            s for s in result.start_cases
            if s["plant"] == c["plant"] and s["reference"] == c["reference"]
        )  # fmt: skip
        print(
            f"  {label:7} {c['reference']:14} max {c['max_abs_error'] * 1e3:.3f} mm"
            f" (start {start['max_abs_error'] * 1e3:.3f})  steady {steady} mm"
            f"  saturation {c['valve_saturation'] * 100:.1f} %"
        )
    print(f"gains written to {args.out} (pneumri simulate REFERENCE --gains {args.out})")
    return 0
