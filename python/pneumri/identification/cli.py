"""``pneumri identify LOG``: the sub-command's options (:func:`register`) and its body
(:func:`run_command`): ``PlantParams`` fields fitted to a rig's log, written as JSON."""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from .. import identification as ident
from .._core import PLANT_NAMES, ParameterError, SimulationError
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
    ap.add_argument("--plant", default="lumped", choices=list(PLANT_NAMES),
                    help="the model fitted: lumped (default) or high-fidelity (the line with "
                    "its waves; for a rig with a long line)")  # fmt: skip
    ap.add_argument("--start", default=None,
                    help="where the windows start: measured, replay, or a burn-in in s "
                    "(default: replay on high-fidelity, measured on lumped)")  # fmt: skip
    ap.add_argument("--window", type=float, default=0.25, help="window length, s")
    ap.add_argument("--max-rel-se", type=float, default=0.1,
                    help="refuse a field whose relative standard error exceeds this")  # fmt: skip
    ap.add_argument("--no-check", action="store_true", help="fit without the refusals")
    ap.add_argument("--workers", type=int, default=None, help="threads (default: the cores)")
    ap.add_argument("--plot", default=None, metavar="FIT.png", help="also save the fit plot")
    ap.add_argument("--out", default="rig.json", help="the fitted plant, JSON")
    ap.set_defaults(run=run_command)
    return ap


def _start_arg(text: str | None):
    """``--start``: a mode name or a burn-in in s (checked by ``identify``)."""
    if text is None or text in ident.START_MODES:
        return text
    try:
        return float(text)
    except ValueError:
        raise error(
            "--start", text, f"one of {', '.join(ident.START_MODES)}, or a burn-in in s"
        ) from None


def _check_plot(path: str) -> None:
    """Refuses, before the fit, a ``--plot`` matplotlib cannot write: a format it does not
    know (``x.xyz`` was a traceback after the fit) or a directory that is not writable."""
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError as exc:
        raise error("--plot", path, f"a plot needs matplotlib ({exc})") from None
    formats = sorted(FigureCanvasBase.get_supported_filetypes())
    suffix = os.path.splitext(path)[1].lower().lstrip(".")
    if suffix not in formats:
        raise error("--plot", path, f"a file name ending in one of .{', .'.join(formats)}")
    parent = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path) or not os.path.isdir(parent) or not os.access(parent, os.W_OK):
        raise error("--plot", path, "a file path in an existing, writable directory")


def run_command(args: argparse.Namespace) -> int:
    """The body of ``pneumri identify``: the exit status (2 after a one-line error)."""
    from ..cli import one_line, plant_params

    try:
        out_dir = os.path.dirname(os.path.abspath(args.out))
        if os.path.isdir(args.out) or not os.path.isdir(out_dir) or not os.access(out_dir, os.W_OK):
            raise error("--out", args.out, "a file path in an existing, writable directory")
        if args.plot is not None:
            _check_plot(args.plot)
        start = plant_params(args.params, args.param)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ident.ModelInadequacyWarning)
            res = ident.identify(
                args.log,
                fields=args.fields,
                params=start,
                window=args.window,
                plant=args.plant,
                start=_start_arg(args.start),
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


# --------------------------------------------------------------------------- excitation

#: ``pneumri excitation --help``'s description.
EXCITATION_DESCRIPTION = """``pneumri excitation KIND --duration S --out ex.csv``: writes an
    excitation signal (pneumri.excitation) as CSV: ``t`` and ``u`` (valve voltages, V; the
    open-loop kinds) or ``x_d, dx_d, ddx_d, dither`` (a reference, m, m/s, m/s^2, and a
    dither in V; the closed-loop kinds). Run it on the rig, or rehearse it on a simulated
    plant with ``pneumri rehearse ex.csv --out log.csv``; both logs are for ``pneumri
    identify``."""


def register_excitation(sub) -> argparse.ArgumentParser:
    """Adds ``pneumri excitation`` to the sub-commands ``sub`` of ``pneumri``."""
    ap = sub.add_parser("excitation", help="write an excitation signal for a rig or rehearse",
                        description=EXCITATION_DESCRIPTION,
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)  # fmt: skip
    ap.add_argument("kind", choices=tuple(ident.EXCITATION_KINDS), metavar="KIND",
                    help="one of: " + "; ".join(f"{k}: {v}" for k, v in
                                               ident.EXCITATION_KINDS.items()))  # fmt: skip
    ap.add_argument("--duration", type=float, required=True, help="length, s")
    ap.add_argument("--dt", type=float, default=0.001, help="sample period, s")
    ap.add_argument("--seed", type=int, default=0, help="seed of the phases and the dither")
    ap.add_argument("--amplitude", type=float, default=None,
                    help="peak, V (open loop) or m (closed-loop multisine); default: the "
                    "kind's")  # fmt: skip
    ap.add_argument("--dither", type=float, default=0.0,
                    help="closed-loop kinds: peak of the dither added to u, V")  # fmt: skip
    ap.add_argument("--out", required=True, metavar="EX.csv", help="the CSV file to write")
    ap.set_defaults(run=_run_excitation)
    return ap


def _writable(path: str, suffixes: tuple[str, ...] = (".csv",)) -> None:
    if not path.lower().endswith(suffixes):
        raise error("--out", path, "a file name ending in " + " or ".join(suffixes))
    out_dir = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path) or not os.path.isdir(out_dir) or not os.access(out_dir, os.W_OK):
        raise error("--out", path, "a file path in an existing, writable directory")


def write_csv(path: str, columns: dict) -> None:
    """Writes equal-length float columns as CSV with a header row (full precision)."""
    import numpy as np

    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")


def _excitation_body(args: argparse.Namespace) -> int:
    _writable(args.out)
    ex = ident.excitation(
        args.kind,
        duration=args.duration,
        dt=args.dt,
        seed=args.seed,
        amplitude=args.amplitude,
        dither=args.dither,
    )
    write_csv(args.out, ex.to_dict())
    what = "a reference x_d, dx_d, ddx_d, dither" if ex.closed_loop else "valve voltages u"
    print(f"{args.kind}: {ex.t.size} samples every {ex.dt:g} s ({what}) written to {args.out}")
    print(ex.guarantees)
    return 0


def _run_excitation(args: argparse.Namespace) -> int:
    from ..cli import report_errors

    return report_errors("pneumri excitation", _excitation_body, args)


def load_excitation(path: str) -> ident.Excitation:
    """An :class:`Excitation` from the CSV ``pneumri excitation`` writes (``t`` and ``u``,
    or ``t``, ``x_d``, ``dx_d``, ``ddx_d`` and optionally ``dither``)."""
    import numpy as np

    if not os.path.isfile(path):
        raise error("excitation", path, "an existing CSV file of pneumri excitation")
    data = np.genfromtxt(path, delimiter=",", names=True, dtype=float, encoding="utf-8")
    found = tuple(data.dtype.names or ())
    cols = {n: np.atleast_1d(data[n]) for n in found}
    open_loop = "u" in cols
    need = ("t", "u") if open_loop else ("t", "x_d", "dx_d", "ddx_d")
    missing = [n for n in need if n not in cols]
    if missing or len(cols.get("t", ())) < 2:
        raise error(
            "excitation",
            path,
            "a CSV with columns t,u (open loop) or t,x_d,dx_d,ddx_d[,dither] (closed loop); "
            f"found: {', '.join(found) or 'no header'}",
        )
    for n, arr in cols.items():
        if not np.all(np.isfinite(arr)):
            i = int(np.flatnonzero(~np.isfinite(arr))[0])
            raise error(f"excitation.{n}[{i}]", float(arr[i]), "finite values")
    t = cols["t"]
    dt = float(t[1] - t[0])
    if not dt > 0 or np.max(np.abs(np.diff(t) - dt)) > 1e-6 * dt + 1e-12:
        raise error("excitation.t", path, "increasing, evenly spaced times")
    kind = "file" if open_loop else "file (closed loop)"
    if open_loop:
        return ident.Excitation(kind, t, dt, u=cols["u"])
    return ident.Excitation(
        kind, t, dt, x_d=cols["x_d"], dx_d=cols["dx_d"], ddx_d=cols["ddx_d"],
        dither=cols.get("dither"),
    )  # fmt: skip


# --------------------------------------------------------------------------- rehearse

#: ``pneumri rehearse --help``'s description.
REHEARSE_DESCRIPTION = """``pneumri rehearse ex.csv --out log.csv``: runs an excitation of
    ``pneumri excitation`` on a simulated plant (pneumri.simulate_log: a reference under a
    controller with the dither added, or valve voltages open loop) and writes the log a
    rig's data logger would (``t, u, x, p_v``, and ``p_a`` with ``--p-a``; the sensors
    with the high-fidelity plant's noise model), for ``pneumri identify log.csv``."""


def register_rehearse(sub) -> argparse.ArgumentParser:
    """Adds ``pneumri rehearse`` to the sub-commands ``sub`` of ``pneumri``."""
    from .. import _core

    ap = sub.add_parser("rehearse", help="record a simulated rig log of an excitation",
                        description=REHEARSE_DESCRIPTION,
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)  # fmt: skip
    ap.add_argument("excitation", metavar="EX.csv", help="the CSV of pneumri excitation")
    ap.add_argument("--params", default=None, metavar="FILE.json",
                    help="the simulated plant, JSON of PlantParams fields (default: the "
                    "model documentation's plant)")  # fmt: skip
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a PlantParams field of the simulated plant (repeatable)")  # fmt: skip
    ap.add_argument("--plant", choices=_core.PLANT_NAMES, default="lumped",
                    help="the simulated plant")  # fmt: skip
    ap.add_argument("--controller", choices=_core.CONTROLLER_NAMES, default=None,
                    help="closed-loop excitations: the controller (default: the gains file's "
                    "law, else the default controller)")  # fmt: skip
    ap.add_argument("--gains", default=None, metavar="GAINS.json",
                    help="closed-loop excitations: a gains file (pneumri tune --out)")  # fmt: skip
    ap.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    ap.add_argument("--no-noise", action="store_true", help="noise-free sensors (lumped)")
    ap.add_argument("--p-a", action="store_true", help="also log the chamber pressure p_a")
    ap.add_argument("--out", required=True, metavar="LOG.csv", help="the log to write")
    ap.set_defaults(run=_run_rehearse)
    return ap


def _rehearse_body(args: argparse.Namespace) -> int:
    from .. import _core
    from ..cli import plant_params
    from ..gains_file import load_gains

    _writable(args.out)
    params = plant_params(args.params, args.param)
    ex = load_excitation(args.excitation)
    controller, gains = args.controller, None
    if args.gains is not None:
        controller, gains = load_gains(args.gains, controller)
    controller = controller or _core.DEFAULT_CONTROLLER
    if not ex.closed_loop and (args.gains is not None or args.controller is not None):
        raise error("--controller", controller, "no controller for an open-loop excitation")
    log = ident.simulate_log(
        ex,
        params=params,
        plant=args.plant,
        gains=gains,
        controller=controller,
        noise=not args.no_noise,
        seed=args.seed,
        p_a=args.p_a,
    )
    write_csv(args.out, log)
    how = f"under {controller}" if ex.closed_loop else "open loop"
    print(
        f"log of {ex.t.size} samples ({how}, {args.plant} plant) written to {args.out}: "
        f"{', '.join(log)} (SI units); pneumri identify {args.out}"
    )
    return 0


def _run_rehearse(args: argparse.Namespace) -> int:
    from ..cli import report_errors

    return report_errors("pneumri rehearse", _rehearse_body, args)
