"""FMI 2.0 co-simulation units (docs/fmu.md): :func:`export_fmu` writes an FMU of the
plant, a controller, or the closed loop, whose binary is the Rust core behind the FMI 2.0
C functions (the crate ``crates/pneu_fmu``).

The binary is not part of the wheel maturin builds (that holds the Python extension
only): it is built with ``cargo build --release -p pneu_fmu`` and found by
:func:`find_binary`. The modelDescription.xml is written by the binary itself
(``pneu_fmu_model_description``), from the core's field lists, so the FMU's variables,
their value references and units are those its functions serve."""

from __future__ import annotations

import ctypes
import json
import os
import re
import sys
import zipfile
from collections.abc import Mapping
from pathlib import Path

from . import _core
from ._core import DscGains, LinePreviewGains, ParameterError, PlantParams
from .scenarios import DT
from .validation import controller_model, error, plant_params_arg, real

#: The kinds of unit :func:`export_fmu` writes.
KINDS = ("plant", "controller", "closed-loop")
#: The environment variable naming the FMU binary (``libpneu_fmu.so``).
ENV_VAR = "PNEUMRI_FMU_BINARY"
#: How to get the binary, for the refusal that cannot find it.
BUILD_HINT = (
    "build it with `cargo build --release -p pneu_fmu` in the pneumri repository "
    "(target/release/libpneu_fmu.so), then pass binary=PATH or set PNEUMRI_FMU_BINARY"
)
#: The FMI 2.0 platform folder of a binary, by its file suffix.
PLATFORMS = {".so": "linux64", ".dylib": "darwin64", ".dll": "win64"}
_LIB_NAMES = {".so": "libpneu_fmu.so", ".dylib": "libpneu_fmu.dylib", ".dll": "pneu_fmu.dll"}


def _host_suffix() -> str:
    if sys.platform == "win32":
        return ".dll"
    return ".dylib" if sys.platform == "darwin" else ".so"


def find_binary(binary: str | os.PathLike | None = None) -> Path:
    """The FMU binary: ``binary`` if given, else ``$PNEUMRI_FMU_BINARY``, else a copy
    inside the package (``pneumri/_fmu/``), else the repository's ``target/release``
    (a source checkout). Refused (``ParameterError``) naming how to build it."""
    lib = _LIB_NAMES[_host_suffix()]
    here = Path(__file__).resolve().parent
    if binary is not None:
        candidates = [("binary", Path(binary))]
    elif os.environ.get(ENV_VAR):
        candidates = [(ENV_VAR, Path(os.environ[ENV_VAR]))]
    else:
        candidates = [
            ("the package copy", here / "_fmu" / lib),
            ("the repository build", here.parent.parent / "target" / "release" / lib),
        ]
    for _, path in candidates:
        if path.is_file():
            return path
    where, path = candidates[0] if len(candidates) == 1 else ("binary", None)
    if path is not None:
        raise error(where, str(path), f"an existing FMU binary ({lib}): {BUILD_HINT}")
    tried = ", ".join(str(p) for _, p in candidates)
    raise error("binary", None, f"the FMU binary {lib}, not found at {tried}: {BUILD_HINT}")


def _describe(binary: Path, settings: str) -> str:
    """The modelDescription.xml the binary writes for ``settings`` (its refusal raised as
    a ``ParameterError``)."""
    try:
        lib = ctypes.CDLL(str(binary))
        describe = lib.pneu_fmu_model_description
        free = lib.pneu_fmu_free_string
    except (OSError, AttributeError) as exc:
        raise error("binary", str(binary), f"the pneu_fmu shared library ({exc})") from None
    describe.restype = ctypes.c_void_p
    describe.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]
    free.argtypes = [ctypes.c_void_p]
    ok = ctypes.c_int(0)
    ptr = describe(settings.encode(), ctypes.byref(ok))
    if not ptr:
        raise error("binary", str(binary), "a pneu_fmu library that answers (it returned NULL)")
    try:
        text = ctypes.string_at(ptr).decode()
    finally:
        free(ptr)
    if not ok.value:
        raise ParameterError(text)
    return text


def _plant_values(prefix: str, params: PlantParams | None) -> dict[str, float]:
    return {} if params is None else {prefix + k: v for k, v in params.to_dict().items()}


def _gain_values(controller: str, gains) -> dict[str, float]:
    if gains is None:
        return {}
    if isinstance(gains, Mapping):
        gains = _core.gains_for(controller, dict(gains))
    if not isinstance(gains, (DscGains, LinePreviewGains)):
        raise error(
            "gains",
            type(gains).__name__,
            "a pneumri.DscGains, a pneumri.LinePreviewGains, a dict of fields, or None",
        )
    return gains.to_dict()


def settings_text(
    kind: str,
    *,
    controller: str | None = None,
    plant: str | None = None,
    reference: str | None = None,
    params=None,
    model=None,
    gains=None,
    observer_init: float | None = None,
    hifi: Mapping[str, float] | None = None,
    dt: float = DT,
) -> str:
    """The unit's ``resources/settings.json`` text (see :func:`export_fmu`)."""
    if not isinstance(kind, str) or kind not in KINDS:
        raise error("kind", kind, f"one of {', '.join(KINDS)}")
    settings: dict = {"kind": kind, "dt": real("dt", dt)}
    values: dict[str, float] = {}
    if kind == "controller":
        if params is not None:
            raise error(
                "params", params, "None with kind='controller' (it simulates no plant: "
                "give the controller's model with model=)"
            )  # fmt: skip
        values.update(_plant_values("", plant_params_arg("model", model)))
    else:
        truth = plant_params_arg("params", params)
        values.update(_plant_values("", truth))
        if model is not None:
            if kind == "plant":
                raise error("model", model, "None with kind='plant' (it has no controller)")
            settings["model"] = True
            values.update(_plant_values("model.", controller_model(model, truth)))
    for name, value in (("controller", controller), ("plant", plant), ("reference", reference)):
        if value is not None:
            if not isinstance(value, str):
                raise error(name, value, "a name")
            settings[name] = value
    if gains is not None:
        values.update(_gain_values(controller or _core.DEFAULT_CONTROLLER, gains))
    if observer_init is not None:
        values["observer_init"] = real("observer_init", observer_init)
    if hifi is not None:
        if not isinstance(hifi, Mapping):
            raise error("hifi", hifi, "a dict of high-fidelity options (pneumri.HIFI_FIELDS)")
        if plant != "high-fidelity":
            raise error("hifi", dict(hifi), "None unless plant='high-fidelity'")
        values.update({f"hifi.{k}": real(f"hifi.{k}", v) for k, v in hifi.items()})
    settings["values"] = values
    return json.dumps(settings, allow_nan=False)


def export_fmu(
    path: str | os.PathLike,
    kind: str = "closed-loop",
    *,
    controller: str | None = None,
    plant: str | None = None,
    reference: str | None = None,
    params: PlantParams | Mapping[str, float] | None = None,
    model: PlantParams | Mapping[str, float] | None = None,
    gains: DscGains | LinePreviewGains | Mapping[str, float] | None = None,
    observer_init: float | None = None,
    hifi: Mapping[str, float] | None = None,
    dt: float = DT,
    binary: str | os.PathLike | None = None,
) -> Path:
    """Writes an FMI 2.0 co-simulation FMU to ``path`` and returns its path.

    ``kind``: ``"plant"`` (input ``u``, V; outputs the sensor readings ``x``, ``p_v`` and
    the true ``p_a``, ``p_l``, ``v``), ``"controller"`` (inputs ``x``, the measured
    pressure ``p_v`` (``p_a`` for ``no-line-compensation``), ``x_d``, ``dx_d``, ``ddx_d``;
    outputs ``u`` and the fault flags ``fault``) or ``"closed-loop"`` (both, with the
    built-in ``reference``: an FMU run reproduces :func:`pneumri.simulate`).

    The arguments are :func:`pneumri.simulate`'s, as the FMU's parameters' start values:
    ``controller`` (default line-preview; not for ``"plant"``), ``plant`` (``"lumped"``
    or ``"high-fidelity"`` with its ``hifi`` options; not for ``"controller"``),
    ``reference`` (``"closed-loop"`` only, default ``"sine"``), ``params`` (the simulated
    plant; not for ``"controller"``), ``model`` (the controller's model: for
    ``"controller"`` its plant fields; for ``"closed-loop"`` given, it adds ``model.*``
    parameters, else the controller knows the simulated plant), ``gains`` (the law's),
    ``observer_init`` (the DSC's), ``dt`` (the control period = the FMU's fixed
    communication step). An argument a kind has no use for is refused, naming it.

    ``binary`` is the ``pneu_fmu`` shared library (:func:`find_binary` when None); the
    FMU carries a copy under ``binaries/<platform>/``. Raises ``ParameterError`` for bad
    input (the binary's message names the field, the value and what is allowed)."""
    out = Path(path)
    if out.suffix.lower() != ".fmu":
        raise error("path", str(path), "a file name ending in .fmu")
    text = settings_text(
        kind,
        controller=controller,
        plant=plant,
        reference=reference,
        params=params,
        model=model,
        gains=gains,
        observer_init=observer_init,
        hifi=hifi,
        dt=dt,
    )
    lib = find_binary(binary)
    platform = PLATFORMS.get(lib.suffix)
    if platform is None:
        raise error("binary", str(lib), f"a shared library ({', '.join(PLATFORMS)})")
    xml = _describe(lib, text)
    found = re.search(r'modelIdentifier="([A-Za-z_0-9]+)"', xml)
    if found is None:  # pragma: no cover - the binary always writes one
        raise error("binary", str(lib), "a pneu_fmu library writing a modelIdentifier")
    ident = found.group(1)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", xml)
        zf.write(lib, f"binaries/{platform}/{ident}{lib.suffix}")
        zf.writestr("resources/settings.json", text)
    return out


# --------------------------------------------------------------------------- CLI

FMU_EPILOG = """examples:
  pneumri fmu --kind closed-loop --out loop.fmu
  pneumri fmu --kind closed-loop --reference smooth-square --controller dsc --out dsc.fmu
  pneumri fmu --kind plant --plant high-fidelity --hifi n_segments=40 --out rig.fmu
  pneumri fmu --kind controller --params rig.json --gains tuned.json --out ctrl.fmu

NAME=VALUE options take SI units (m, kg, Pa, s). The FMU's parameters start at these
values; an FMI host may change them before initialization (docs/fmu.md)."""


def register(sub):
    """Adds ``pneumri fmu`` to the sub-commands ``sub`` (:data:`pneumri.cli.COMMANDS`)."""
    from .cli import _Formatter

    p = sub.add_parser(
        "fmu",
        help="write an FMI 2.0 co-simulation unit (plant, controller or closed loop)",
        description="Writes an FMI 2.0 co-simulation FMU (pneumri.export_fmu) of the plant, "
        "a controller or the closed loop, for Simulink, Dymola, OpenModelica, FMPy and the "
        "other FMI hosts. Needs the FMU binary: cargo build --release -p pneu_fmu.",
        epilog=FMU_EPILOG,
        formatter_class=_Formatter,
    )
    p.add_argument("--kind", required=True, choices=KINDS, help="the unit")
    p.add_argument("--out", required=True, metavar="UNIT.fmu", help="the FMU file to write")
    p.add_argument("--controller", default=None, choices=_core.CONTROLLER_NAMES,
                   help="the controller (controller, closed-loop; default line-preview)")  # fmt: skip
    p.add_argument("--plant", default=None, choices=_core.PLANT_NAMES,
                   help="the plant (plant, closed-loop; default lumped)")  # fmt: skip
    p.add_argument("--reference", default=None, choices=_core.REFERENCE_NAMES,
                   help="the closed loop's reference (default sine)")  # fmt: skip
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a PlantParams field (of the simulated plant; of the model for "
                   "--kind controller), repeatable")  # fmt: skip
    p.add_argument("--params", default=None, metavar="FILE.json",
                   help="PlantParams from a JSON file (pneumri identify --out)")  # fmt: skip
    p.add_argument("--model", action="append", default=[], metavar="NAME=VALUE",
                   help="a field of the closed loop's controller model that differs from "
                   "the plant (adds model.* parameters)")  # fmt: skip
    p.add_argument("--hifi", action="append", default=[], metavar="NAME=VALUE",
                   help="a high-fidelity option (with --plant high-fidelity)")  # fmt: skip
    p.add_argument("--preset", default=None, choices=DscGains.presets,
                   help="a preset of the DSC's gains")  # fmt: skip
    p.add_argument("--gains", action="append", default=[], metavar="NAME=VALUE",
                   help="a gain of the controller, or a gains file (pneumri tune --out)")  # fmt: skip
    p.add_argument("--observer-init", type=float, default=None,
                   help="the DSC observer's start, Pa")  # fmt: skip
    p.add_argument("--dt", type=float, default=DT,
                   help=f"control period = communication step, s (default {DT:g})")  # fmt: skip
    p.add_argument("--binary", default=None, metavar="libpneu_fmu.so",
                   help=f"the FMU binary (default: ${ENV_VAR}, the package's, target/release)")  # fmt: skip
    p.set_defaults(run=run_cli)
    return p


def _cli(args) -> int:
    from .cli import _gains, _pairs, plant_params

    params = plant_params(args.params, args.param)
    gains = None
    if args.gains or args.preset is not None:
        if args.kind == "plant":
            raise error("--gains", (args.gains or [args.preset])[0], "none with --kind plant")
        gains, _ = _gains(args)
    out = export_fmu(
        args.out,
        args.kind,
        controller=args.controller,
        plant=args.plant,
        reference=args.reference,
        params=params if args.kind != "controller" else None,
        model=params
        if args.kind == "controller"
        else (_pairs("--model", args.model, "a PlantParams field") or None),
        gains=gains,
        observer_init=args.observer_init,
        hifi=_pairs("--hifi", args.hifi, "a high-fidelity option") or None,
        dt=args.dt,
        binary=args.binary,
    )
    print(f"pneumri fmu: wrote {out} ({args.kind})")
    return 0


def run_cli(args) -> int:
    """The body of ``pneumri fmu``: the exit status (2 after a one-line error)."""
    from .cli import report_errors

    return report_errors("pneumri", _cli, args)
