"""The package's argument-checking library.

Every public function of ``pneumri`` checks its arguments with these helpers before
anything runs, and every refusal is a :class:`pneumri.ParameterError` that names three
things: the field (``err.field``, e.g. ``"duration"``, ``"runs[3].gains"``), the value
given (``err.value``, its ``repr``) and what is allowed (``err.allowed``), in a message of
the form ``"<field> = <value> is not allowed: <allowed>"`` (see :func:`error`).

The checkers take the field's name first and return the value in the form the Rust core
takes (a ``float``, an ``int``, a contiguous ``float64`` array, an integrator tuple,
...), or raise. Memory is checked up front (:func:`check_memory`) for what a run or a
sweep is about to allocate.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from . import _core
from ._core import ParameterError, PlantParams

__all__ = [
    "INTEGRATOR_FORMS",
    "MAX_WORKERS",
    "TRACE_BYTES_PER_STEP",
    "available_memory",
    "boolean",
    "check_memory",
    "controller_model",
    "error",
    "float_array",
    "hifi_options",
    "integer",
    "integrator_key",
    "integrator_spec",
    "plant_params_arg",
    "real",
    "real_where",
    "substep_count",
    "worker_count",
]


def error(field_name: str, value: Any, allowed: str) -> ParameterError:
    """The refusal of ``value`` for ``field_name``: a :class:`ParameterError` (to raise)
    whose message and ``field``, ``value`` (the ``repr``) and ``allowed`` attributes name
    the field, the value and what is allowed."""
    err = ParameterError(f"{field_name} = {value!r} is not allowed: {allowed}")
    err.field, err.value, err.allowed = field_name, repr(value), allowed
    return err


def real(name: str, value: Any, allowed: str = "a finite real number") -> float:
    """``value`` as a finite float: a Python or numpy int or float, not a bool (``1e400``,
    ``10**400``, strings, ``None`` and NaN are a :class:`ParameterError` naming ``name``)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.number)):
        raise error(name, value, allowed)
    try:
        v = float(value)
    except (OverflowError, TypeError, ValueError):
        raise error(name, value, allowed) from None
    if not math.isfinite(v):
        raise error(name, value, allowed)
    return v


def boolean(name: str, value: Any) -> bool:
    """``value`` as a bool: ``True``/``False`` (or a numpy bool) only; ``"no"``, ``0``,
    ``None`` are a :class:`ParameterError` naming ``name`` (a string such as ``"no"`` is
    truthy, and was taken as true)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise error(name, value, "True or False (a bool)")


def finite_samples(name: str, value: Any, n: int | None = None) -> np.ndarray:
    """``value`` as a 1-D float64 array (of length ``n`` if given) of finite samples; the
    first NaN or infinite sample is named (``dither[12]``)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise error(name, type(value).__name__, "an array of numbers") from None
    if arr.ndim != 1:
        raise error(name, f"shape {arr.shape}", "a 1-D array")
    if n is not None and arr.size != n:
        raise error(name, f"length {arr.size}", f"the length of t, {n}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise error(f"{name}[{bad[0]}]", float(arr[bad[0]]), "finite samples")
    return np.ascontiguousarray(arr)


def integer(name: str, value: Any, low: int, high: int | None = None) -> int:
    """``value`` as an int in ``[low, high]`` (Python or numpy int, not a bool)."""
    allowed = f"an int >= {low}" if high is None else f"an int in [{low}, {high}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise error(name, value, allowed)
    v = int(value)
    if v < low or (high is not None and v > high):
        raise error(name, value, allowed)
    return v


def real_where(name: str, value: Any, ok: Callable[[float], bool], allowed: str) -> float:
    """``value`` as a float for which ``ok`` holds, else a ParameterError naming ``name``
    with ``allowed``."""
    v = real(name, value, allowed)
    if not ok(v):
        raise error(name, v, allowed)
    return v


#: Largest ``workers`` accepted (the threads used are also bounded by the runs and cores).
MAX_WORKERS = 2**32


def worker_count(workers: Any) -> int | None:
    """``None`` or a thread count in ``[1, MAX_WORKERS]``."""
    if workers is None:
        return None
    return integer("workers", workers, 1, MAX_WORKERS)


def available_memory() -> int | None:
    """Memory available for a new allocation, bytes: the kernel's ``MemAvailable`` where
    /proc/meminfo has it (Linux), else the physical memory; None where the OS says
    neither. (The physical size alone let a run of 80 % of it through, and the run then
    filled its pages and was killed by the OOM killer.)"""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):  # pragma: no cover - not POSIX
        return None


#: Bytes per recorded control step of a run (one float64 per signal).
TRACE_BYTES_PER_STEP = 8 * len(_core.SIGNALS)


def check_memory(field_name: str, value: Any, nbytes: float, what: str) -> None:
    """Refuses up front an allocation of ``nbytes`` larger than half the memory available
    now (the core's allocation is fallible too, for what this check cannot know)."""
    total = available_memory()
    if total is not None and nbytes > 0.5 * total:
        raise error(
            field_name,
            value,
            f"{what} that fits in memory: it needs {nbytes / 1e9:.3g} GB, half of the "
            f"{total / 1e9:.3g} GB available now is the limit",
        )


def float_array(name: str, a: Any) -> np.ndarray:
    """``a`` as a non-empty contiguous 1-D ``float64`` array of finite values (a
    non-finite sample is refused naming its index, ``name[i]``)."""
    try:
        arr = np.asarray(a)
    except Exception as exc:  # anything numpy refuses is a bad input
        raise error(name, type(a).__name__, "a 1-D array of real numbers") from exc
    if arr.dtype.kind not in "fiu":
        raise error(name, f"dtype {arr.dtype}", "a 1-D array of real numbers")
    if arr.ndim != 1:
        raise error(name, f"shape {arr.shape}", "a 1-D array")
    if arr.size == 0:
        raise error(name, "an empty array", "at least one sample")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise error(f"{name}[{bad[0]}]", float(arr[bad[0]]), "finite values")
    return arr


def hifi_options(hifi) -> dict[str, float] | None:
    """Options of the high-fidelity plant (``pneumri.HIFI_DEFAULTS`` lists them)."""
    if hifi is None:
        return None
    if not isinstance(hifi, Mapping):
        raise error(
            "hifi", hifi, "a dict of high-fidelity options: " + ", ".join(_core.HIFI_FIELDS)
        )
    return dict(hifi)


#: The integrator arguments accepted (the ``allowed`` of a refused ``integrator``).
INTEGRATOR_FORMS = (
    "None (the plant's default: RK4 with the substep rule h lambda <= 2, at most 200 "
    "substeps per period on the lumped plant and 100000 on the high-fidelity one), "
    "('rk4-fixed', n), ('ros2', n), ('rk4-adaptive', h_lambda, n_min, n_max) or "
    "('etd4-adaptive', h_lambda, n_min, n_max); trailing adaptive values may be left out "
    "(the plant's defaults)"
)


def substep_count(integrator, value) -> int:
    """A substep count: an integral number >= 1 (2.7 is refused, not truncated)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise error("integrator", integrator, INTEGRATOR_FORMS)
    try:
        ok = math.isfinite(value) and float(value).is_integer() and 1 <= value <= 100_000
    except OverflowError:
        ok = False
    if not ok:
        raise error("integrator", integrator, "substep counts that are integers in [1, 100000]")
    return int(value)


def integrator_spec(integrator):
    """The integrator argument as the core takes it: ``(kind, h_lambda, n_min, n_max)`` with
    ``None`` for every value left to the plant's default (see ``INTEGRATOR_FORMS``)."""
    if integrator is None:
        return None
    if isinstance(integrator, str):
        integrator = (integrator,)
    try:
        kind, *rest = integrator
    except (TypeError, ValueError):
        raise error("integrator", integrator, INTEGRATOR_FORMS) from None
    if not isinstance(kind, str):
        raise error("integrator", integrator, INTEGRATOR_FORMS)
    if kind in ("rk4-fixed", "ros2") and len(rest) == 1:
        return (kind, None, substep_count(integrator, rest[0]), None)
    if kind in ("rk4-adaptive", "etd4-adaptive") and len(rest) <= 3:
        h, n_min, n_max = (list(rest) + [None, None, None])[:3]
        if h is not None:
            if isinstance(h, bool) or not isinstance(h, (int, float, np.integer, np.floating)):
                raise error("integrator", integrator, INTEGRATOR_FORMS)
            try:
                h = float(h)
            except OverflowError:
                raise error("integrator", integrator, "an h_lambda in (0, 2.5]") from None
        n_min = None if n_min is None else substep_count(integrator, n_min)
        n_max = None if n_max is None else substep_count(integrator, n_max)
        return (kind, h, n_min, n_max)
    raise error("integrator", integrator, INTEGRATOR_FORMS)


def integrator_key(integrator, plant: Any = "lumped"):
    """The integrator as a sweep hashes it: ``None`` when it is the plant's default (spelled
    out or left out), else the full ``(kind, h_lambda, n_min, n_max)`` with the plant's
    defaults filled in, so that equal runs hash equal."""
    core = integrator_spec(integrator)
    if core is None:
        return None
    default = _core.DEFAULT_INTEGRATORS.get(plant)
    kind, h, n_min, n_max = core
    if kind in ("rk4-adaptive", "etd4-adaptive") and default is not None:
        h = default[1] if h is None else h
        n_min = default[2] if n_min is None else n_min
        n_max = default[3] if n_max is None else n_max
        if (kind, float(h), n_min, n_max) == tuple(default):
            return None
    return (kind, None if h is None else float(h), n_min, n_max)


def plant_params_arg(name: str, value) -> PlantParams | None:
    """``PlantParams``, a dict of overrides of the defaults, or None."""
    if isinstance(value, Mapping):
        for k in value:
            if not isinstance(k, str):
                raise error(f"{name} key", k, "field names (str) of PlantParams")
        return PlantParams(**value)
    if value is not None and not isinstance(value, PlantParams):
        raise error(name, type(value).__name__, "a pneumri.PlantParams, a dict of fields, or None")
    return value


def controller_model(model, params: PlantParams | None) -> PlantParams | None:
    """The controller's model: ``None`` (the truth), a ``PlantParams``, or a dict of fields
    that differ from the truth (overrides applied to ``params``)."""
    if isinstance(model, Mapping):
        base = params if params is not None else PlantParams()
        try:
            return base.replace(**model)
        except ParameterError as exc:
            exc.field = f"model.{exc.field}"
            exc.args = (f"model.{exc.args[0]}" if exc.args else str(exc),)
            raise
    if model is not None and not isinstance(model, PlantParams):
        raise error(
            "model",
            type(model).__name__,
            "a pneumri.PlantParams, a dict of fields that differ from params, or None",
        )
    return model
