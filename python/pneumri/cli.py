"""Command line: pneumri simulate | reproduce | sweep | tune | identify (see pneumri CMD
--help)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

from . import _core
from ._api import FAULTS, Reference, simulate
from ._core import DscGains, ParameterError, PlantParams, SimulationError
from .results import METRIC_UNITS
from .scenarios import DT, DURATIONS, OBSERVER_INIT, TITLES
from .validation import error


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (``prog: error: ...``) and
    exit status 2, without the usage block. Its help shows the reST double backticks of
    the docstrings it is given as plain text."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message} (see --help)", file=sys.stderr)
        sys.exit(2)

    def format_help(self) -> str:
        return super().format_help().replace("``", "")


# --------------------------------------------------------------------------- simulate

#: Output formats of ``simulate --out``, by file suffix.
TRACE_FORMATS = (".csv", ".parquet")


def _pairs(flag: str, items: list[str], what: str) -> dict[str, float]:
    """``NAME=VALUE`` items as a dict name -> float (the last of a repeated name wins)."""
    out: dict[str, float] = {}
    for item in items:
        name, eq, value = item.partition("=")
        name = name.strip()
        allowed = f"NAME=VALUE with {what} and a number"
        if not eq or not name:
            raise error(flag, item, allowed)
        try:
            out[name] = float(value)
        except ValueError:
            raise error(flag, item, allowed) from None
    return out


def _gains(args: argparse.Namespace) -> tuple[DscGains, str]:
    """The gains of ``--preset`` and ``--gains`` (overrides on top of the preset; a bare
    preset name given to ``--gains`` is the same as ``--preset``), and their description."""
    presets = [g for g in args.gains if "=" not in g]
    overrides = [g for g in args.gains if "=" in g]
    preset = args.preset
    for name in presets:
        if preset is not None and name != preset:
            raise error("--gains", name, f"the preset of --preset ({preset}) or NAME=VALUE")
        preset = name
    preset = preset or "default"
    gains = DscGains.preset(preset)
    values = _pairs("--gains", overrides, "a DscGains field")
    if values:
        gains = gains.replace(**values)
    label = preset + "".join(f" {k}={v:g}" for k, v in values.items())
    return gains, label


def _faults(items: list[str]) -> dict[str, tuple[float, ...] | None] | None:
    """``--faults NAME=a,b[,c]`` items (``NAME=none`` removes a fault, e.g. the sensor step
    of the disturbance scenario)."""
    if not items:
        return None
    out: dict[str, tuple[float, ...] | None] = {}
    for item in items:
        name, eq, value = item.partition("=")
        name = name.strip()
        if not eq or name not in FAULTS:
            raise error("--faults", item, "NAME=a,b[,c] with NAME one of " + ", ".join(FAULTS))
        if value.strip().lower() == "none":
            out[name] = None
            continue
        try:
            out[name] = tuple(float(v) for v in value.split(","))
        except ValueError:
            raise error("--faults", item, f"{name}=" + FAULTS[name]) from None
    return out


def _integrator(text: str | None):
    """``--integrator KIND[,VALUE...]`` as the tuple :func:`pneumri.simulate` takes."""
    if text is None:
        return None
    kind, *rest = (part.strip() for part in text.split(","))
    try:
        values = [float(v) for v in rest]
    except ValueError:
        raise error(
            "--integrator", text, "KIND[,VALUE...], e.g. rk4-fixed,8 or rk4-adaptive,2,1,200"
        ) from None
    return (kind, *values)


def _check_out(path: str) -> None:
    """Refuses, before the run, an ``--out`` that cannot be written."""
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in TRACE_FORMATS:
        raise error("--out", path, "a file name ending in .csv or .parquet")
    parent = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path) or not os.path.isdir(parent) or not os.access(parent, os.W_OK):
        raise error("--out", path, "a file path in an existing, writable directory")
    try:
        import pandas  # noqa: F401

        if suffix == ".parquet":
            import pyarrow  # noqa: F401
    except ImportError as exc:
        raise error(
            "--out",
            path,
            f"a format whose writer is installed ({exc}; pip install 'pneumri[sweep]')",
        ) from None


def _simulate(args: argparse.Namespace) -> int:
    gains, gains_label = _gains(args)
    if args.hifi and args.plant != "high-fidelity":
        raise error("--hifi", args.hifi[0], "an option of --plant high-fidelity only")
    if args.out is not None:
        _check_out(args.out)
    t0 = time.perf_counter()
    res = simulate(
        args.reference,
        controller=args.controller,
        plant=args.plant,
        params=plant_params(args.params, args.param),
        model=_pairs("--model", args.model, "a PlantParams field") or None,
        hifi=_pairs("--hifi", args.hifi, "a high-fidelity option (pneumri.HIFI_FIELDS)") or None,
        gains=gains,
        duration=args.duration,
        dt=args.dt,
        observer_init=args.observer_init,
        integrator=_integrator(args.integrator),
        faults=_faults(args.faults),
        record=args.out is not None,
    )
    elapsed = time.perf_counter() - t0
    if args.out is not None:
        df = res.to_pandas()
        if args.out.lower().endswith(".parquet"):
            df.to_parquet(args.out)
        else:
            df.to_csv(args.out)
    m = res.metrics
    if args.json:
        units = {k: METRIC_UNITS[k] for k in m if k in METRIC_UNITS}
        print(
            json.dumps(
                {
                    "reference": args.reference,
                    "controller": args.controller,
                    "plant": args.plant,
                    "gains": gains_label,
                    **m,
                    "warnings": res.warnings,
                    "units": units,
                    **({"out": args.out} if args.out is not None else {}),
                }
            )
        )
        return 0
    mm = lambda v: "     n/a" if v is None else f"{v * 1e3:8.3f} mm"
    kpa = lambda v: "     n/a" if v is None else f"{v / 1e3:8.2f} kPa"
    print(
        f"pneumri simulate {args.reference}  plant={args.plant}  controller={args.controller}"
        f"  gains={gains_label}"
    )
    print(f"  steps               {m['steps']:>11d}   ({elapsed * 1e3:.1f} ms wall)")
    print(f"  max_abs_error       {mm(m['max_abs_error'])}")
    print(f"  steady_error (t>=5) {mm(m['steady_error'])}")
    if m.get("steady_error_excl_edges") is not None:
        print(f"  steady excl. edges  {mm(m['steady_error_excl_edges'])}")
    print(f"  rms_error           {mm(m['rms_error'])}")
    print(f"  valve_saturation    {m['valve_saturation'] * 100:8.2f} %")
    cv = m.get("command_variation")
    print(f"  command_variation   {'     n/a' if cv is None else f'{cv:8.1f} V/s'}")
    print(f"  observer_error p_a  {kpa(m['observer_error'])}")
    print(f"  observer_error p_l  {kpa(m['observer_error_p_l'])}")
    if res.warnings.get("substep_cap"):
        print(f"  warning: {res.warnings['substep_cap']} periods hit the substep cap")
    if args.out is not None:
        print(f"  trace               {args.out} ({m['steps']} rows, SI units: s, m, m/s, Pa, V)")
    return 0


def plant_params(path: str | None, items: list[str]):
    """The true plant of ``--params FILE.json`` (``pneumri identify --out``'s file or a
    JSON object of PlantParams fields; an unknown field is refused) with the ``--param
    NAME=VALUE`` overrides on top; None when neither is given (the defaults)."""
    overrides = _pairs("--param", items, "a PlantParams field")
    if path is None:
        return PlantParams(**overrides) if overrides else None
    from .identification import load_params

    base = load_params(path)
    return base.replace(**overrides) if overrides else base


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import SweepInterrupted, load_config, sweep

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
            df[col] = df[col] * factor
            names[col] = f"{col}[{label}]"
    return df.rename(columns=names)


def _g(v: float) -> str:
    return f"{v:.4g}"


def _reference_help() -> str:
    names = ", ".join(f"{n} ({TITLES[n]}, {DURATIONS[n]:g} s)" for n in Reference.NAMES)
    return f"the reference trajectory, one of the paper's experiments: {names}"


SIMULATE_EPILOG = """examples:
  pneumri simulate sine
  pneumri simulate sine --plant high-fidelity --hifi n_segments=40 --json
  pneumri simulate smooth-square --param L_l=5 --param b=6 --model L_l=5.5
  pneumri simulate sine --preset paper-table1 --gains k1=20 --duration 3
  pneumri simulate disturbance --faults sensor_step=none --faults dropout=5.5,5.7
  pneumri simulate sine --integrator rk4-fixed,8 --out run.parquet

NAME=VALUE options take SI units (m, kg, Pa, s). --faults takes
sensor_step=START,END,OFFSET_M  dropout=START,END  supply_sag=START,END,P_S_PA
valve_stuck=START,END  (times in s), or NAME=none to remove one.
--integrator takes rk4-fixed,N  ros2,N  rk4-adaptive[,H_LAMBDA[,N_MIN[,N_MAX]]]
etd4-adaptive[,...]."""


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["tune"]:
        from . import tune

        return tune.main(argv[1:])
    if argv[:1] == ["identify"]:
        return identify_main(argv[1:])
    parser = OneLineParser(
        prog="pneumri",
        description="Simulation and control of pneumatic actuators with long transmission "
        "lines. Commands: simulate (one closed loop), reproduce (the paper's Fig. 4-9 and a "
        "report), sweep (grids and Monte Carlo from a TOML file), tune (DSC gains for a "
        "plant), identify (PlantParams from a rig's log). See pneumri COMMAND --help.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser(
        "simulate",
        help="run one closed loop and print its metrics",
        description="Runs one closed loop (pneumri.simulate) and prints its metrics: errors "
        "in mm, pressures in kPa, saturation in %, command variation in V/s. --json prints "
        "them in SI units (m, Pa, fraction), with a units entry; --out writes the recorded "
        "trace (one column per signal, indexed by t, SI units).",
        epilog=SIMULATE_EPILOG,
        formatter_class=_Formatter,
    )
    sim.add_argument("reference", choices=Reference.NAMES, metavar="REFERENCE",
                     help=_reference_help())  # fmt: skip
    sim.add_argument("--controller", default=_core.DEFAULT_CONTROLLER,
                     choices=_core.CONTROLLER_NAMES,
                     help="line-preview (default; an extension built for a line with waves), "
                     "the paper's DSC, or the comparison controller of Fig. 4")  # fmt: skip
    sim.add_argument("--plant", default="lumped", choices=_core.PLANT_NAMES,
                     help="the paper's lumped plant (default) or the high-fidelity one")  # fmt: skip
    sim.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                     help="a PlantParams field of the true plant, e.g. L_l=5 (repeatable)")  # fmt: skip
    sim.add_argument("--params", default=None, metavar="FILE.json",
                     help="the true plant from a JSON file of PlantParams fields, e.g. "
                     "pneumri identify --out rig.json (--param overrides it)")  # fmt: skip
    sim.add_argument("--model", action="append", default=[], metavar="NAME=VALUE",
                     help="a PlantParams field of the controller's model where it differs "
                     "from the true plant, e.g. L_l=11 (repeatable)")  # fmt: skip
    sim.add_argument("--hifi", action="append", default=[], metavar="NAME=VALUE",
                     help="a high-fidelity plant option, e.g. n_segments=40 (repeatable; "
                     "with --plant high-fidelity)")  # fmt: skip
    sim.add_argument("--preset", default=None, choices=DscGains.presets,
                     help="gain preset (default: default)")  # fmt: skip
    sim.add_argument("--gains", action="append", default=[], metavar="NAME=VALUE",
                     help="a DscGains field on top of the preset, e.g. k1=20 (repeatable; a "
                     "bare preset name is the same as --preset)")  # fmt: skip
    sim.add_argument("--faults", action="append", default=[], metavar="NAME=a,b[,c]",
                     help="a rig fault: " + ", ".join(FAULTS) + " (repeatable; see below)")  # fmt: skip
    sim.add_argument("--integrator", default=None, metavar="KIND[,N...]",
                     help="the plant's integrator, e.g. rk4-fixed,8 (default: the plant's)")  # fmt: skip
    sim.add_argument("--duration", type=float, default=None,
                     help="run length, s (default: the reference's)")  # fmt: skip
    sim.add_argument("--dt", type=float, default=DT, help=f"control period, s (default {DT:g})")
    sim.add_argument("--observer-init", type=float, default=OBSERVER_INIT,
                     help=f"observer start, Pa (default {OBSERVER_INIT:g})")  # fmt: skip
    sim.add_argument("--out", default=None, metavar="RUN.csv|RUN.parquet",
                     help="also write the recorded trace (SI units, indexed by t)")  # fmt: skip
    sim.add_argument("--json", action="store_true", help="print the metrics as JSON (SI)")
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
    sub.add_parser(
        "identify",
        help="fit PlantParams fields to a rig's log (pneumri identify --help)",
        add_help=False,
    )
    args = parser.parse_args(argv)
    # Bad input, a failed run or a file that cannot be read or written: one line, status 2.
    try:
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "reproduce":
            from . import reproduce

            return reproduce.execute(args.out, args.quick)
        return _simulate(args)
    except (ParameterError, SimulationError, OSError, ImportError) as exc:
        print(f"pneumri: error: {_one_line(exc)}", file=sys.stderr)
        return 2


# --------------------------------------------------------------------------- identify


def identify_main(argv: list[str]) -> int:
    """``pneumri identify LOG.csv --fields b,F_f,A_max --out rig.json``: fits PlantParams
    fields to a log (columns t, u, x, p_v and optionally p_a, SI units; CSV or Parquet) by
    multiple shooting (pneumri.identify) and writes the fitted plant as JSON, for
    ``pneumri simulate --params rig.json`` and ``pneumri tune --params rig.json``."""
    from . import identification as ident

    ap = OneLineParser(prog="pneumri identify", description=identify_main.__doc__)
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
    args = ap.parse_args(argv)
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
        print(f"pneumri identify: error: {_one_line(exc)}", file=sys.stderr)
        return 2


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Wraps the description, keeps the epilog's lines (the examples) as written."""

    def _fill_text(self, text, width, indent):
        if text.startswith("examples:"):
            return super()._fill_text(text, width, indent)
        return argparse.HelpFormatter._fill_text(self, text, width, indent)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, (ParameterError, SimulationError)) else f"{exc}"


if __name__ == "__main__":
    sys.exit(main())
