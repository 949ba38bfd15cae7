"""The result tables and the on-disk store: the Arrow schema of a sweep, one table per
chunk, the Parquet chunk files with their manifest (``_sweep.json``), and the DataFrame."""

from __future__ import annotations

import json
import os
import uuid
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .._api import _error
from .plan import _FORMAT
from .space import _describe, _Plan

#: Runs per chunk when ``chunk_size`` is not given.
DEFAULT_CHUNK_SIZE = 256
#: The SCENARIOS.md metrics, one float column each (m, m, m, fraction, Pa, Pa, m).
METRICS = (
    "max_abs_error",
    "steady_error",
    "rms_error",
    "valve_saturation",
    "observer_error",
    "observer_error_p_l",
    "steady_error_excl_edges",
)
_MANIFEST = "_sweep.json"


class _Traces(dict):
    """Run id -> SimulationResult; shared, not copied, when pandas copies ``attrs``."""

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


def _deps():
    try:
        import pandas as pd
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            f"pneumri.sweep needs pandas and pyarrow ({exc}); pip install 'pneumri[sweep]'"
        ) from exc
    return pd, pa, pq


def _schema(plan: _Plan):
    _, pa, _ = _deps()
    fields = [pa.field("run_id", pa.int64())]
    if plan.sample is not None:
        fields.append(pa.field("sample", pa.int64()))
    for name, kind in plan.kinds.items():
        fields.append(pa.field(name, pa.string() if kind == "label" else pa.float64()))
    fields += [pa.field(m, pa.float64()) for m in METRICS]
    fields += [
        pa.field("steps", pa.int64()),
        pa.field("error", pa.string()),
        pa.field("spec_hash", pa.string()),
    ]
    return pa.schema(fields)


def _chunk_table(plan, schema, ids: range, results, hashes):
    _, pa, _ = _deps()
    cols: dict[str, Any] = {"run_id": list(ids)}
    if plan.sample is not None:
        cols["sample"] = plan.sample[ids.start : ids.stop].tolist()
    for name, kind in plan.kinds.items():
        vs = plan.columns[name][ids.start : ids.stop]
        cols[name] = [_describe(v) for v in vs] if kind == "label" else vs
    for m in METRICS:
        cols[m] = [r[0].get(m) for r in results]
    cols["steps"] = [int(r[0].get("steps", 0)) for r in results]
    cols["error"] = [r[1] for r in results]
    cols["spec_hash"] = hashes[ids.start : ids.stop]
    return pa.Table.from_pydict(cols, schema=schema)


def _differences(stored: Mapping[str, Any], m: Mapping[str, Any]) -> str:
    """What differs between a stored manifest and this sweep's, in words."""
    out = []
    if stored.get("build") != m.get("build"):
        out.append(
            f"written by another pneumri build ({stored.get('build')}; this one is "
            f"{m.get('build')}), whose results could differ"
        )
    for key in ("format", "n_runs", "space", "simulate", "pneumri_version"):
        if stored.get(key) != m.get(key):
            a, b = json.dumps(stored.get(key))[:160], json.dumps(m.get(key))[:160]
            out.append(f"{key}: stored {a}, this sweep {b}")
    for key in ("params", "gains"):
        a, b = stored.get(key) or {}, m.get(key) or {}
        diff = [
            f"{f} {a.get(f, 'absent')} -> {b.get(f, 'absent')}"
            for f in {**a, **b}
            if a.get(f) != b.get(f)
        ]
        if diff:
            out.append(f"base {key}: " + ", ".join(diff[:6]))
    if not out:
        out.append("same space and arguments, but the runs' full specs or columns differ")
    return "; ".join(out)


class _Store:
    """A sweep's directory: a manifest and one Parquet file per finished chunk."""

    def __init__(self, path, manifest: dict):
        self.path = Path(path)
        self.manifest = manifest

    def chunk_path(self, k: int) -> Path:
        return self.path / f"chunk-{k:06d}.parquet"

    def open(self, chunk_size: int | None) -> int:
        """Creates or checks the directory; returns the chunk size to use."""
        m = self.manifest
        mpath = self.path / _MANIFEST
        if self.path.exists() and not self.path.is_dir():
            raise _error("out", str(self.path), "a directory (this is a file)")
        if mpath.exists():
            try:
                stored = json.loads(mpath.read_text())
            except (OSError, ValueError) as exc:
                raise _error("out", str(self.path), f"a readable sweep directory ({exc})") from exc
            if (
                stored.get("format") != _FORMAT
                or stored.get("sweep_hash") != m["sweep_hash"]
                or stored.get("build") != m["build"]
            ):
                raise _error(
                    "out",
                    str(self.path),
                    "a directory holding this same sweep, or a new one: it holds a different "
                    f"sweep ({_differences(stored, m)}). Use another out, or delete it",
                )
            if chunk_size is not None and chunk_size != stored["chunk_size"]:
                raise _error(
                    "chunk_size",
                    chunk_size,
                    f"{stored['chunk_size']} (the chunk size {self.path} was written with) or None",
                )
            return int(stored["chunk_size"])
        if self.path.exists() and any(self.path.iterdir()):
            raise _error(
                "out", str(self.path), "a new or empty directory, or one holding this sweep"
            )
        self.path.mkdir(parents=True, exist_ok=True)
        m = dict(m, chunk_size=chunk_size or DEFAULT_CHUNK_SIZE)
        self._atomic_write(mpath, json.dumps(m, indent=1, sort_keys=True).encode())
        return m["chunk_size"]

    def load(self, k: int, ids: range, hashes: Sequence[str], schema):
        """Chunk ``k`` as written, or None if it is not (readably) there."""
        _, pa, pq = _deps()
        p = self.chunk_path(k)
        if not p.exists():
            return None
        try:
            table = pq.read_table(p).replace_schema_metadata(None)
        except (OSError, ValueError, pa.ArrowException) as exc:  # unreadable: recompute it
            warnings.warn(f"{p}: unreadable ({exc}); recomputing that chunk", stacklevel=3)
            return None
        if table.schema != schema:
            raise _error("out", str(p), f"a chunk of this sweep (columns {schema.names})")
        if table.column("run_id").to_pylist() != list(ids) or table.column(
            "spec_hash"
        ).to_pylist() != list(hashes[ids.start : ids.stop]):
            raise _error("out", str(p), "a chunk of this sweep (its runs differ)")
        return table

    def write(self, k: int, table) -> None:
        _, pa, pq = _deps()
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink)
        self._atomic_write(self.chunk_path(k), sink.getvalue().to_pybytes())

    def _atomic_write(self, target: Path, data: bytes) -> None:
        tmp = target.with_name(f".{target.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
        try:
            with open(tmp, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, target)
        finally:
            if tmp.exists():
                tmp.unlink()


def _frame(tables: Mapping[int, Any], traces: dict, sweep_hash: str, schema):
    """The DataFrame of the finished chunks, in run-id order."""
    _, pa, _ = _deps()
    ordered = [tables[k] for k in sorted(tables)] or [schema.empty_table()]
    df = pa.concat_tables(ordered).to_pandas()
    df.attrs["traces"] = traces if isinstance(traces, _Traces) else _Traces(traces)
    df.attrs["sweep_hash"] = sweep_hash
    return df
