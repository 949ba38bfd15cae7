"""Reading logs and parameter files: :func:`load_log` (a rig log from a DataFrame, a dict
of arrays or a CSV/Parquet path, checked column by column) and :func:`load_params` (the
``PlantParams`` of a JSON file such as ``IdentificationResult.save`` writes)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from .._core import PlantParams
from ..validation import (
    error,
)

#: Columns a log must have (``p_a`` is optional).
LOG_COLUMNS = ("t", "u", "x", "p_v")


def load_log(log: Any) -> dict[str, np.ndarray]:
    """A log as a dict of float arrays ``t, u, x, p_v`` (and ``p_a`` if present): from a
    pandas DataFrame, a dict of arrays, or a CSV/Parquet file path (CSV with a header row;
    Parquet needs pandas and pyarrow). ``t`` must be evenly spaced (s), ``u`` in [0, 10]
    V, ``x`` in m, pressures absolute in Pa. A problem is a :class:`ParameterError`
    naming the column."""
    if isinstance(log, (str, os.PathLike)):
        path = os.fspath(log)
        if not os.path.isfile(path):
            raise error("log", path, "an existing CSV or Parquet file")
        if path.lower().endswith(".parquet"):
            import pandas as pd

            log = pd.read_parquet(path)
        elif path.lower().endswith(".csv"):
            data = np.genfromtxt(path, delimiter=",", names=True, dtype=float, encoding="utf-8")
            if data.dtype.names is None:
                raise error("log", path, "a CSV file with a header row t,u,x,p_v[,p_a]")
            log = {name: np.atleast_1d(data[name]) for name in data.dtype.names}
        else:
            raise error("log", path, "a file name ending in .csv or .parquet")
    if hasattr(log, "columns") and hasattr(log, "reset_index"):
        df = log
        if "t" not in df.columns and getattr(df.index, "name", None) == "t":
            df = df.reset_index()
        log = {str(c): df[c].to_numpy() for c in df.columns}
    if not isinstance(log, Mapping):
        raise error(
            "log", type(log).__name__, "a DataFrame, a dict of arrays or a CSV/Parquet path"
        )
    out: dict[str, np.ndarray] = {}
    found = ", ".join(str(k) for k in log) or "none"
    for c in (*LOG_COLUMNS, "p_a"):
        if c not in log:
            if c == "p_a":
                continue
            raise error(
                f"log.{c}",
                None,
                f"a column {c} (the log needs {', '.join(LOG_COLUMNS)}; found: {found})",
            )
        try:
            arr = np.asarray(log[c], dtype=float)
        except (TypeError, ValueError):
            raise error(f"log.{c}", type(log[c]).__name__, "a column of numbers") from None
        if arr.ndim != 1:
            raise error(f"log.{c}", f"shape {arr.shape}", "a 1-D column")
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise error(f"log.{c}[{bad[0]}]", float(arr[bad[0]]), "finite values")
        out[c] = arr
    n = out["t"].size
    for c, arr in out.items():
        if arr.size != n:
            raise error(f"log.{c}", f"length {arr.size}", f"the length of t, {n}")
    if n < 50:
        raise error("log.t", f"length {n}", "at least 50 samples")
    dt = float(out["t"][1] - out["t"][0])
    if not dt > 0:
        raise error("log.t", f"step {dt}", "increasing, evenly spaced times")
    steps = np.diff(out["t"])
    worst = int(np.argmax(np.abs(steps - dt)))
    if abs(steps[worst] - dt) > 1e-6 * dt + 1e-12:
        raise error(
            f"log.t[{worst + 1}]", float(out["t"][worst + 1]), f"evenly spaced samples ({dt} s)"
        )
    if not 0 < dt <= 0.01:
        hint = " (times in ms? divide them by 1000)" if 0.1 <= dt <= 10 else ""
        raise error("log.t", f"step {dt}", f"a sample period in (0, 0.01] s{hint}")
    bad = np.flatnonzero((out["u"] < 0) | (out["u"] > 10))
    if bad.size:
        top = float(np.max(np.abs(out["u"])))
        hint = " (in mV? divide by 1000)" if 100 < top <= 10_000 else ""
        raise error(
            f"log.u[{bad[0]}]", float(out["u"][bad[0]]), f"valve voltages in [0, 10] V{hint}"
        )
    _check_units(out)
    return out


#: Plausible ranges of a log's columns in SI units (what :func:`load_log` accepts): the
#: position within +-MAX_X m (a stroke of a metre or two), absolute pressures between
#: MIN_P and MAX_P Pa (an exhausting chamber does not fall far below the atmosphere; a
#: rig's supply is a few bar).
MAX_X = 2.0
MIN_P = 5.0e4
MAX_P = 5.0e6


def _check_units(out: Mapping[str, np.ndarray]) -> None:
    """Refuses columns outside their plausible SI ranges, naming the likely unit mistake:
    a position in mm, pressures in bar or kPa, gauge instead of absolute pressures."""
    x = out["x"]
    top = float(np.max(np.abs(x)))
    if top > MAX_X:
        i = int(np.argmax(np.abs(x)))
        hint = " (a position in mm? divide it by 1000)" if top <= 2000 else ""
        raise error(f"log.x[{i}]", float(x[i]), f"positions in m, |x| <= {MAX_X:g}{hint}")
    for c in ("p_v", "p_a"):
        if c not in out:
            continue
        p = out[c]
        lo, hi = float(np.min(p)), float(np.max(p))
        i_lo, i_hi = int(np.argmin(p)), int(np.argmax(p))
        allowed = f"absolute pressures in Pa, {MIN_P:g} to {MAX_P:g}"
        if hi < 100:
            hint = " (pressures in bar? multiply by 1e5; absolute, not gauge)"
            raise error(f"log.{c}[{i_hi}]", hi, allowed + hint)
        if hi < 1e4:
            hint = " (pressures in kPa? multiply by 1000; absolute, not gauge)"
            raise error(f"log.{c}[{i_hi}]", hi, allowed + hint)
        if lo < MIN_P:
            hint = (
                " (gauge pressures? add the atmospheric pressure, 101325 Pa)" if lo > -1.2e5 else ""
            )
            raise error(f"log.{c}[{i_lo}]", lo, allowed + hint)
        if hi > MAX_P:
            raise error(f"log.{c}[{i_hi}]", hi, allowed)


def load_params(path: str | os.PathLike, base: PlantParams | None = None) -> PlantParams:
    """``PlantParams`` from a JSON file: the output of ``pneumri identify --out`` (its
    ``"params"`` object) or a plain object of fields; fields not in the file keep
    ``base``'s values (default ``PlantParams()``). An unknown field is a
    :class:`ParameterError` naming it."""
    p = os.fspath(path)
    try:
        with open(p, encoding="utf-8") as f:
            data = json.load(f)
    except json.JSONDecodeError as exc:
        raise error("--params", p, f"a JSON file ({exc})") from None
    if isinstance(data, Mapping) and isinstance(data.get("params"), Mapping):
        data = data["params"]
    if not isinstance(data, Mapping):
        raise error("--params", p, "a JSON object of PlantParams fields")
    known = PlantParams().to_dict()
    for k, v in data.items():
        if k not in known:
            raise error(f"params.{k}", v, f"a PlantParams field: {', '.join(known)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise error(f"params.{k}", v, "a number")
    base = base or PlantParams()
    return base.replace(**{k: float(v) for k, v in data.items()})
