"""Command line: ``pneumri simulate | reproduce | sweep | tune`` (``pneumri CMD --help``)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from . import _core
from ._api import Reference, _error, simulate
from ._core import DscGains, ParameterError, SimulationError
from .scenarios import OBSERVER_INIT


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (``prog: error: ...``) and
    exit status 2, without the usage block."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message} (see --help)", file=sys.stderr)
        sys.exit(2)


def _simulate(args: argparse.Namespace) -> int:
    gains = DscGains.preset(args.gains)
    t0 = time.perf_counter()
    res = simulate(
        args.reference,
        controller=args.controller,
        gains=gains,
        duration=args.duration,
        observer_init=args.observer_init,
        record=False,
    )
    elapsed = time.perf_counter() - t0
    m = res.metrics
    if args.json:
        print(json.dumps({"reference": args.reference, "controller": args.controller, **m}))
        return 0
    mm = lambda v: "n/a" if v is None else f"{v * 1e3:8.3f} mm"
    kpa = lambda v: "n/a" if v is None else f"{v / 1e3:8.2f} kPa"
    print(f"pneumri simulate {args.reference}  controller={args.controller}  gains={args.gains}")
    print(f"  steps               {m['steps']:>11d}   ({elapsed * 1e3:.1f} ms wall)")
    print(f"  max_abs_error       {mm(m['max_abs_error'])}")
    print(f"  steady_error (t>=5) {mm(m['steady_error'])}")
    if "steady_error_excl_edges" in m:
        print(f"  steady excl. edges  {mm(m['steady_error_excl_edges'])}")
    print(f"  rms_error           {mm(m['rms_error'])}")
    print(f"  valve_saturation    {m['valve_saturation'] * 100:8.2f} %")
    print(f"  observer_error p_a  {kpa(m['observer_error'])}")
    print(f"  observer_error p_l  {kpa(m['observer_error_p_l'])}")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import SweepInterrupted, load_config, sweep

    space, kwargs, options = load_config(args.config)
    out = args.out if args.out is not None else options.get("out")
    csv = args.csv if args.csv is not None else options.get("csv")
    if csv is not None:
        parent = os.path.dirname(os.path.abspath(csv))
        if os.path.isdir(csv) or not os.path.isdir(parent) or not os.access(parent, os.W_OK):
            raise _error("--csv", csv, "a file path in an existing, writable directory")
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
    shown = df.drop(columns=["spec_hash", "error"] if not failed else ["spec_hash"])
    if len(shown) <= 60:
        print(shown.to_string(index=False))
    else:
        print(shown.head(20).to_string(index=False))
        print(f"... ({len(shown) - 20} more rows)")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["tune"]:
        from . import tune

        return tune.main(argv[1:])
    parser = OneLineParser(prog="pneumri", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="run one closed loop and print its metrics")
    sim.add_argument("reference", choices=Reference.NAMES)
    sim.add_argument("--controller", default="dsc", choices=_core.CONTROLLER_NAMES)
    sim.add_argument("--gains", default="default", choices=DscGains.presets, help="gain preset")
    sim.add_argument("--duration", type=float, default=None, help="run length, s")
    sim.add_argument(
        "--observer-init", type=float, default=OBSERVER_INIT, help="observer start, Pa"
    )
    sim.add_argument("--json", action="store_true", help="print the metrics as JSON")
    rep = sub.add_parser("reproduce", help="reproduce the paper's Fig. 4-9 and write a report")
    from .reproduce import add_arguments as reproduce_arguments

    reproduce_arguments(rep)
    swp = sub.add_parser(
        "sweep",
        help="run a grid or Monte Carlo sweep described by a TOML file",
        description="Runs the sweep a TOML config describes ([simulate], [grid] and/or "
        "[monte_carlo], [sweep] tables; see pneumri.sweep's documentation and "
        "examples/sweep_line_length.toml) and prints one row per run.",
    )
    swp.add_argument("config", help="TOML config file")
    swp.add_argument("--out", default=None, help="results directory (streamed, resumable)")
    swp.add_argument("--workers", type=int, default=None, help="Rust threads (default: all)")
    swp.add_argument("--csv", default=None, help="also write the table as CSV")
    swp.add_argument("--no-progress", action="store_true", help="no progress bar")
    sub.add_parser("tune", help="tune DSC gains for a plant (pneumri tune --help)", add_help=False)
    args = parser.parse_args(argv)
    # Bad input, a failed run or a file that cannot be read or written: one line, status 2.
    try:
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "reproduce":
            from . import reproduce

            return reproduce.execute(args.out, args.quick)
        return _simulate(args)
    except (ParameterError, SimulationError, OSError) as exc:
        print(f"pneumri: error: {_one_line(exc)}", file=sys.stderr)
        return 2


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, (ParameterError, SimulationError)) else f"{exc}"


if __name__ == "__main__":
    sys.exit(main())
