"""Reading logs and parameter files: :func:`load_log` (a rig log from a DataFrame, a dict
of arrays or a CSV/Parquet path, checked column by column) and :func:`load_params` (the
``PlantParams`` of a JSON file such as ``IdentificationResult.save`` writes)."""

from __future__ import annotations

import json
import math
import os
import re
import stat
from collections.abc import Mapping
from typing import Any

import numpy as np

from .._core import ParameterError, PlantParams
from ..validation import (
    error,
    real,
)

#: Columns a log must have (``p_a`` is optional).
LOG_COLUMNS = ("t", "u", "x", "p_v")


#: A number as a CSV cell may write it (no underscores, no hex, no "nan"/"inf").
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def _reader_error(path: str, where: str, value: Any, allowed: str) -> ParameterError:
    """A refusal naming the file and the place in it (``line 12, column x``)."""
    return error(f"log {path}, {where}" if where else f"log {path}", value, allowed)


#: Largest log file read, bytes (a 10-minute log at 1 kHz is about 40 MB of CSV).
MAX_LOG_BYTES = 2**30

#: Largest parameter file read, bytes.
MAX_PARAMS_BYTES = 2**20


def _regular_file(field: str, path: str, limit: int, what: str) -> int:
    """The size of ``path`` after checking it is a regular file of at most ``limit``
    bytes (a symlink to /dev/zero, a FIFO or a directory is refused before reading)."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise error(field, path, f"an existing {what} ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = (
            "a directory"
            if stat.S_ISDIR(st.st_mode)
            else "a FIFO"
            if stat.S_ISFIFO(st.st_mode)
            else "a device or special file"
        )
        raise error(field, path, f"a regular {what} (this is {kind})")
    if st.st_size > limit:
        raise error(field, path, f"a {what} of at most {limit} bytes (it has {st.st_size})")
    return st.st_size


def _read_bounded(field: str, path: str, limit: int, what: str) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes (a byte-order mark is
    dropped); other encodings are refused with the offset of the first bad byte."""
    _regular_file(field, path, limit, what)
    try:
        with open(path, "rb") as f:
            raw = f.read(limit + 1)
    except OSError as exc:
        raise error(field, path, f"a readable {what} ({exc.strerror or exc})") from None
    if len(raw) > limit:
        raise error(field, path, f"a {what} of at most {limit} bytes")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise error(
            field,
            path,
            f"a UTF-8 text {what}: byte {exc.start} (line {line}) is {raw[exc.start]:#04x}, "
            "not UTF-8 (save it as UTF-8"
            + ("; a binary file is not a CSV log)" if what.startswith("CSV") else ")"),
        ) from None


def _read_csv(path: str) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The columns of a CSV log and the file line of each row (see :func:`load_log`)."""
    text = _read_bounded("log", path, MAX_LOG_BYTES, "CSV file")
    header: list[str] | None = None
    header_line = 0
    rows: list[str] = []
    lines: list[int] = []
    for k, raw_line in enumerate(text.splitlines(), start=1):
        s = raw_line.strip()
        if not s or s.startswith("#"):
            continue
        if header is None:
            if ";" in s and "," not in s:
                raise _reader_error(
                    path,
                    f"line {k}",
                    s[:80],
                    "a comma-separated header row t,u,x,p_v[,p_a] (this file is "
                    "semicolon-separated: export it with ',' between fields and '.' as "
                    "the decimal point)",
                )
            header = [c.strip().strip('"').strip("'").strip() for c in s.split(",")]
            header_line = k
            for j, name in enumerate(header):
                if not name:
                    raise _reader_error(
                        path, f"line {k}, column {j + 1}", name, "a column name (header row)"
                    )
                if name in header[:j]:
                    raise _reader_error(
                        path, f"line {k}, column {j + 1}", name, "each column name once"
                    )
            continue
        rows.append(s)
        lines.append(k)
    if header is None:
        raise _reader_error(
            path, "", "empty", "a CSV file with a header row t,u,x,p_v[,p_a] and data rows"
        )
    if not rows:
        raise _reader_error(
            path, f"line {header_line}", "a header and no data rows", "data rows after the header"
        )
    ncol = len(header)
    used = [name in (*LOG_COLUMNS, "p_a") for name in header]
    values = np.empty((len(rows), ncol))
    for i, s in enumerate(rows):
        cells = s.split(",")
        k = lines[i]
        if len(cells) != ncol:
            raise _reader_error(
                path,
                f"line {k}",
                f"{len(cells)} fields",
                f"{ncol} comma-separated fields, as in the header ({', '.join(header)})"
                + (" (semicolons in the row?)" if ";" in s else ""),
            )
        for j, c in enumerate(cells):
            c = c.strip()
            try:
                v = float(c) if _NUMBER.fullmatch(c) else math.nan
            except (OverflowError, ValueError):  # pragma: no cover - the regex excludes them
                v = math.nan
            if not math.isfinite(v) and used[j]:
                if [x.strip().strip('"') for x in cells] == header:
                    allowed = "a number (a duplicated header row: one header per file)"
                else:
                    allowed = "a finite number in '.' decimal notation"
                raise _reader_error(path, f"line {k}, column {header[j]}", c, allowed)
            values[i, j] = v
    return {name: values[:, j].copy() for j, name in enumerate(header)}, np.asarray(lines)


def _read_parquet(path: str) -> dict[str, np.ndarray]:
    _regular_file("log", path, MAX_LOG_BYTES, "Parquet file")
    import pandas as pd

    try:
        from pyarrow import ArrowException
    except ImportError:  # pragma: no cover - pandas then names the missing engine
        ArrowException = OSError
    try:
        df = pd.read_parquet(path)
    except (ArrowException, OSError, ValueError, TypeError, KeyError, IndexError) as exc:
        text = " ".join(str(exc).split())[:200]
        raise _reader_error(
            path, "", "unreadable", f"a Parquet file ({type(exc).__name__}: {text})"
        ) from None
    if "t" not in df.columns and getattr(df.index, "name", None) == "t":
        df = df.reset_index()
    names = [str(c) for c in df.columns]
    for j, name in enumerate(names):
        if name in names[:j]:
            raise _reader_error(path, f"column {name}", name, "each column name once")
    out = {}
    for c in df.columns:
        try:
            out[str(c)] = np.asarray(df[c].to_numpy(), dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise _reader_error(
                path, f"column {c}", str(df[c].dtype), "a column of numbers"
            ) from None
    return out


_ROW = re.compile(r"log\.(\w+)\[(\d+)\]")


def load_log(log: Any) -> dict[str, np.ndarray]:
    """A log as a dict of float arrays ``t, u, x, p_v`` (and ``p_a`` if present): from a
    pandas DataFrame, a dict of arrays, or a CSV/Parquet file path (CSV with a header row;
    Parquet needs pandas and pyarrow). ``t`` must be increasing and evenly spaced (s),
    ``u`` in [0, 10] V, ``x`` in m, pressures absolute in Pa. A problem is a
    :class:`ParameterError` naming the column (and for a file, the file and the line).

    **CSV files**: UTF-8 (a byte-order mark is allowed; another encoding is refused with
    the offset of the first byte that is not UTF-8), comma-separated with ``.`` as the
    decimal point (a semicolon-separated file is refused with that hint), one header row
    of distinct names, then rows of as many finite numbers. Blank lines and lines starting
    with ``#`` (comments) are skipped anywhere. A row with another number of fields, a
    cell of ``t, u, x, p_v, p_a`` that is not a finite number (``nan`` and empty cells
    included) and a repeated header row are refused naming the line and the column
    (other columns are not read: their cells may be anything). Files must be regular files of at most 1 GiB.
    **Parquet files**: a file pyarrow cannot read is a :class:`ParameterError` naming
    it."""
    lines = None
    if isinstance(log, (str, os.PathLike)):
        path = os.fspath(log)
        if path.lower().endswith(".parquet"):
            log = _read_parquet(path)
        elif path.lower().endswith(".csv"):
            log, lines = _read_csv(path)
        else:
            raise error("log", path, "a file name ending in .csv or .parquet")
        try:
            return _check_log(log)
        except ParameterError as exc:
            m = _ROW.fullmatch(str(getattr(exc, "field", "")))
            where = ""
            if m and lines is not None and int(m.group(2)) < lines.size:
                where = f"line {int(lines[int(m.group(2))])}, column {m.group(1)}"
            elif m:
                where = f"row {int(m.group(2))}, column {m.group(1)}"
            field = str(getattr(exc, "field", "log"))
            prefix = f"log {path}, {where}" if where else f"log {path}: {field}"
            err = error(prefix, _value_of(exc), str(getattr(exc, "allowed", exc)))
            raise err from None
    return _check_log(log)


def _value_of(exc: ParameterError) -> Any:
    v = getattr(exc, "value", None)
    try:
        return float(v) if v is not None else None
    except (TypeError, ValueError):
        return _Raw(v)


class _Raw(str):
    """A value shown as is (already a ``repr``)."""

    def __repr__(self) -> str:
        return str(self)


def _check_log(log: Any) -> dict[str, np.ndarray]:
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
        except (TypeError, ValueError, OverflowError):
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
        raise error("log.t[1]", float(out["t"][1]), "increasing, evenly spaced times")
    steps = np.diff(out["t"])
    back = np.flatnonzero(steps <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise error(
            f"log.t[{i}]",
            float(out["t"][i]),
            f"increasing times (after {float(out['t'][i - 1])} s; rows out of order, or "
            "a log restarted?)",
        )
    uneven = np.flatnonzero(np.abs(steps - dt) > 1e-6 * dt + 1e-12)
    if uneven.size:
        worst = int(uneven[0])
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
    text = _read_bounded("--params", p, MAX_PARAMS_BYTES, "JSON file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise error("--params", p, f"a JSON file ({exc})") from None
    except RecursionError:
        raise error("--params", p, "a JSON file nested at most a few levels deep") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise error("--params", p, f"a JSON file of plain numbers ({exc})") from None
    if isinstance(data, Mapping) and isinstance(data.get("params"), Mapping):
        data = data["params"]
    if not isinstance(data, Mapping):
        raise error("--params", p, "a JSON object of PlantParams fields")
    known = PlantParams().to_dict()
    fields: dict[str, float] = {}
    for k, v in data.items():
        if k not in known:
            raise error(f"params.{k}", _short(v), f"a PlantParams field: {', '.join(known)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise error(f"params.{k}", _short(v), f"a number (in {p})")
        fields[k] = real(f"params.{k}", _short(v), f"a finite number that fits a float (in {p})")
    base = base or PlantParams()
    return base.replace(**fields)


def _short(v: Any) -> Any:
    """A value for a message: containers and long texts abbreviated."""
    if isinstance(v, (dict, list)):
        return _Raw(f"<a JSON {'object' if isinstance(v, dict) else 'array'}>")
    if isinstance(v, str) and len(v) > 60:
        return v[:57] + "..."
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**309:
        return _Raw(f"<an integer of {len(str(abs(v)))} digits>")
    return v
