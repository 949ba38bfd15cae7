"""Command line: ``pneumri simulate | reproduce | sweep | tune | identify | excitation |
rehearse | fmu`` (see ``pneumri
COMMAND --help``). The one entry (:func:`main`, the ``pneumri`` console script and
``python -m pneumri.cli``): it builds the parser of every sub-command from the registry
:data:`COMMANDS` (each package registers its own: ``pneumri.reproduce.cli``,
``pneumri.sweep.cli``, ``pneumri.tune.cli``, ``pneumri.identification.cli``) and runs the
one given. Also the shared pieces of the sub-commands: :class:`OneLineParser`,
:func:`plant_params`, :func:`report_errors`."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from typing import Any

from . import _core
from ._api import FAULTS, Reference, simulate
from ._core import DscGains, LinePreviewGains, ParameterError, PlantParams, SimulationError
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


def _is_gains_file(item: str) -> bool:
    return "=" not in item and (item.lower().endswith(".json") or os.path.isfile(item))


def _gains(args: argparse.Namespace) -> tuple[DscGains | LinePreviewGains, str]:
    """The gains of ``--preset`` and ``--gains`` for ``--controller`` (overrides on top of
    the preset or of a gains file; a bare preset name given to ``--gains`` is the same as
    ``--preset``; the presets are the DSC's), and their description. A gains file
    (``pneumri tune --out``) sets ``--controller`` to its law when it is not given, and is
    refused for another law. Sets ``args.controller``."""
    files = [g for g in args.gains if _is_gains_file(g)]
    presets = [g for g in args.gains if "=" not in g and g not in files]
    overrides = [g for g in args.gains if "=" in g]
    if len(files) > 1:
        raise error("--gains", files[1], f"one gains file (given: {files[0]})")
    base = None
    if files:
        from .gains_file import load_gains

        if args.preset is not None or presets:
            raise error("--gains", files[0], "a gains file or a preset, not both")
        loaded = load_gains(files[0], args.controller)
        args.controller, base = loaded.controller, loaded.gains
    if args.controller is None:
        args.controller = _core.DEFAULT_CONTROLLER
    preset = args.preset
    for name in presets:
        if preset is not None and name != preset:
            raise error("--gains", name, f"the preset of --preset ({preset}) or NAME=VALUE")
        preset = name
    line_preview = args.controller == "line-preview"
    if preset is not None and line_preview:
        raise error(
            "--preset",
            preset,
            "a preset with --controller dsc or no-line-compensation (the presets are the DSC's)",
        )
    values = _pairs("--gains", overrides, f"a gain of controller {args.controller}")
    # The names are checked against the law by the core (another law's gain is named).
    _core.gains_for(args.controller, values)
    if base is not None:
        gains, preset = base.replace(**values), files[0]
    elif line_preview:
        gains, preset = LinePreviewGains(**values), "line-preview defaults"
    else:
        preset = preset or "default"
        gains = DscGains.preset(preset, **values)
    label = preset + "".join(f" {k}={v:g}" for k, v in values.items())
    return gains, label


#: ``simulate --out``'s columns first (a log's, the sensor readings the controller was
#: given, as ``pneumri identify`` reads them), and the trace's signals written under
#: another name (the true states); the other signals keep their names.
LOG_FIRST = ("u", "x", "p_v")
TRUE_STATE_COLUMNS = {"x": "x_true", "v": "v_true", "p_a": "p_a_true", "p_l": "p_l_true"}


def trace_frame(res):
    """The trace of ``res`` as ``simulate --out`` writes it: indexed by ``t``, columns
    ``u, x, p_v`` (the command and the sensor readings the controller was given, a log
    ``pneumri identify`` reads), then the true states ``x_true, v_true, p_a_true,
    p_l_true``, the reference ``x_d`` and the controller's signals (SI units)."""
    df = res.to_pandas()
    df = df.rename(columns=TRUE_STATE_COLUMNS)
    df = df.rename(columns={"x_meas": "x"})
    rest = [c for c in df.columns if c not in LOG_FIRST]
    units = df.attrs.get("units", {})
    out = df[[*LOG_FIRST, *rest]].copy()
    out.attrs = dict(df.attrs)
    out.attrs["units"] = {
        **{TRUE_STATE_COLUMNS.get(k, k): v for k, v in units.items() if k != "x_meas"},
        "x": "m",
    }
    return out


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
        df = trace_frame(res)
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
    if args.controller == "line-preview":
        # line-preview has no observer: the error of its p_a reconstruction, est_delay late
        print(f"  reconstruction p_a  {kpa(m['reconstruction_error'])}")
    else:
        print(f"  observer_error p_a  {kpa(m['observer_error'])}")
        print(f"  observer_error p_l  {kpa(m['observer_error_p_l'])}")
    if res.warnings.get("substep_cap"):
        print(f"  warning: {res.warnings['substep_cap']} periods hit the substep cap")
    if args.out is not None:
        print(
            f"  trace               {args.out} ({m['steps']} rows, SI units: s, m, m/s, Pa, V;"
            " t, u, x, p_v as a rig logs them, true states in x_true, v_true, p_a_true, "
            "p_l_true)"
        )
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


#: The sub-commands, in the order ``pneumri --help`` lists them: name -> the
#: ``module:function`` that adds the sub-command's parser to ``pneumri``'s sub-parsers
#: (its options, and ``run``: its body, ``args -> exit status``, as a parser default).
#: Each package registers its own command; ``simulate`` is this module's.
COMMANDS: dict[str, str] = {
    "simulate": "pneumri.cli:register_simulate",
    "reproduce": "pneumri.reproduce.cli:register",
    "sweep": "pneumri.sweep.cli:register",
    "tune": "pneumri.tune.cli:register",
    "identify": "pneumri.identification.cli:register",
    "excitation": "pneumri.identification.cli:register_excitation",
    "rehearse": "pneumri.identification.cli:register_rehearse",
    "fmu": "pneumri.fmu:register",
    "commission": "pneumri.commissioning:register",
}

DESCRIPTION = (
    "Simulation and control of pneumatic actuators with long transmission "
    "lines. Commands: simulate (one closed loop), reproduce (the paper's Fig. 4-9 and a "
    "report), sweep (grids and Monte Carlo from a TOML file), tune (DSC gains for a "
    "plant), identify (PlantParams from a rig's log), excitation (a signal for a rig), "
    "rehearse (a simulated rig log of it), fmu (an FMI 2.0 co-simulation unit), "
    "commission (a simulated rig commissioned: excitation, fit, model file). See "
    "pneumri COMMAND --help."
)


def register_simulate(sub) -> argparse.ArgumentParser:
    """Adds ``pneumri simulate`` and its options to the sub-commands ``sub``."""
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
    sim.add_argument("--controller", default=None,
                     choices=_core.CONTROLLER_NAMES,
                     help="line-preview (default; an extension built for a line with waves), "
                     "the paper's DSC, or the comparison controller of Fig. 4 (default with "
                     "--gains FILE.json: the file's law)")  # fmt: skip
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
                     help="a preset of the DSC's gains (with --controller dsc or "
                     "no-line-compensation; default: default)")  # fmt: skip
    sim.add_argument("--gains", action="append", default=[], metavar="NAME=VALUE",
                     help="a gain of the chosen controller on top of the preset, e.g. k1=20 "
                     "for the DSC or kp=150 for line-preview (repeatable; a bare preset name "
                     "is the same as --preset), or a gains file of pneumri tune --out "
                     "(FILE.json, its law's gains; NAME=VALUE on top)")  # fmt: skip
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
                     help="also write the recorded trace (SI units, indexed by t): u, x, p_v "
                     "as a rig logs them (pneumri identify reads it), then the true states "
                     "x_true, v_true, p_a_true, p_l_true and the other signals")  # fmt: skip
    sim.add_argument("--json", action="store_true", help="print the metrics as JSON (SI)")
    sim.set_defaults(run=run_simulate)
    return sim


def run_simulate(args: argparse.Namespace) -> int:
    """The body of ``pneumri simulate``: the exit status (2 after a one-line error)."""
    return report_errors("pneumri", _simulate, args)


def report_errors(prog: str, body, args: argparse.Namespace) -> int:
    """``body(args)``, with bad input, a failed run or a file that cannot be read or
    written reported as one line, ``PROG: error: ...``, and exit status 2."""
    try:
        return body(args)
    except (ParameterError, SimulationError, OSError, ImportError) as exc:
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
        return 2


def build_parser() -> tuple[OneLineParser, dict[str, tuple[argparse.ArgumentParser, Any]]]:
    """``pneumri``'s parser, with every sub-command of :data:`COMMANDS` registered; and per
    sub-command, its parser and its module."""
    from . import __version__

    parser = OneLineParser(prog="pneumri", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"pneumri {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    commands = {}
    for name, target in COMMANDS.items():
        module_name, _, function = target.partition(":")
        module = importlib.import_module(module_name)
        commands[name] = (getattr(module, function)(sub), module)
    return parser, commands


def main(argv: list[str] | None = None) -> int:
    """``pneumri COMMAND ARGS`` (``sys.argv[1:]`` when ``argv`` is None): the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser, commands = build_parser()
    args, unrecognized = parser.parse_known_args(argv)
    if unrecognized:
        command_parser, module = commands[args.command]
        # tune and identify name themselves in this error (``pneumri tune: error: ...``).
        owner = command_parser if getattr(module, "OWN_PROG_ERRORS", False) else parser
        owner.error(f"unrecognized arguments: {' '.join(unrecognized)}")
    return args.run(args)


def identify_main(argv: list[str]) -> int:
    """``pneumri identify ARGS`` from an argument list."""
    return main(["identify", *argv])


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Wraps the description, keeps the epilog's lines (the examples) as written."""

    def _fill_text(self, text, width, indent):
        if text.startswith("examples:"):
            return super()._fill_text(text, width, indent)
        return argparse.HelpFormatter._fill_text(self, text, width, indent)


def one_line(exc: BaseException) -> str:
    """An exception's message on one line."""
    text = " ".join(str(exc).split())
    return text if isinstance(exc, (ParameterError, SimulationError)) else f"{exc}"


if __name__ == "__main__":
    sys.exit(main())
