"""The result tables and the on-disk store: the Arrow schema of a sweep, one table per
chunk, the Parquet chunk files with their manifest (``_sweep.json``), and the DataFrame."""

from __future__ import annotations

import hashlib
import json
import os
import re
import uuid
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..validation import error
from .plan import _FORMAT
from .space import _describe, _Plan

#: Runs per chunk when ``chunk_size`` is not given.
DEFAULT_CHUNK_SIZE = 256
#: The metrics of docs/scenarios.md, one float column each (m, m, m, fraction, Pa, Pa, Pa,
#: m, V/s).
METRICS = (
    "max_abs_error",
    "steady_error",
    "rms_error",
    "valve_saturation",
    "observer_error",
    "observer_error_p_l",
    "reconstruction_error",
    "steady_error_excl_edges",
    "command_variation",
)
_MANIFEST = "_sweep.json"
#: Names of the temp files :meth:`_Store._atomic_write` creates: ``.<target>.<pid>.<hex>.tmp``.
_TEMP = re.compile(r"^\.(_sweep\.json|chunk-\d{6}\.parquet)\.(\d+)\.[0-9a-f]{8}\.tmp$")


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this machine (a pid we may not signal counts)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError, OverflowError, ValueError):
        return True
    return True


def _check_out(out: Any) -> Path:
    """``out`` as a Path: a str or path-like whose name is valid UTF-8 (pyarrow and
    ``pandas.read_parquet`` need that)."""
    if not isinstance(out, (str, os.PathLike)):
        raise error("out", out, "a directory path (str or os.PathLike)")
    try:
        raw = os.fsencode(out)
    except (TypeError, ValueError):
        raise error("out", out, "a directory path (str or os.PathLike)") from None
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError:
        raise error(
            "out", repr(raw), "a path whose name is valid UTF-8 (Parquet readers need it)"
        ) from None
    if b"\0" in raw or not raw:
        raise error("out", out, "a non-empty path without NUL bytes")
    return Path(os.fsdecode(raw))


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
        self.path = _check_out(path)
        self.manifest = manifest
        #: Chunk index -> SHA-256 of its file, as recorded in the manifest.
        self.digests: dict[str, str] = {}

    def chunk_path(self, k: int) -> Path:
        return self.path / f"chunk-{k:06d}.parquet"

    def open(self, chunk_size: int | None) -> int:
        """Creates or checks the directory; returns the chunk size to use. Temp files left
        by a killed sweep (our naming, from a process that no longer runs) are removed."""
        try:
            return self._open(chunk_size)
        except OSError as exc:
            raise error("out", str(self.path), f"a writable directory ({exc})") from exc

    def _clean_leftovers(self) -> None:
        if not self.path.is_dir():
            return
        for entry in self.path.iterdir():
            m = _TEMP.match(entry.name)
            if m and entry.is_file() and not _pid_alive(int(m.group(2))):
                entry.unlink(missing_ok=True)

    def _open(self, chunk_size: int | None) -> int:
        m = self.manifest
        mpath = self.path / _MANIFEST
        if self.path.exists() and not self.path.is_dir():
            raise error("out", str(self.path), "a directory (this is a file)")
        self._clean_leftovers()
        if mpath.exists():
            try:
                stored = json.loads(mpath.read_text())
            except (OSError, ValueError) as exc:
                raise error("out", str(self.path), f"a readable sweep directory ({exc})") from exc
            if (
                stored.get("format") != _FORMAT
                or stored.get("sweep_hash") != m["sweep_hash"]
                or stored.get("build") != m["build"]
            ):
                raise error(
                    "out",
                    str(self.path),
                    "a directory holding this same sweep, or a new one: it holds a different "
                    f"sweep ({_differences(stored, m)}). Use another out, or delete it",
                )
            if chunk_size is not None and chunk_size != stored["chunk_size"]:
                raise error(
                    "chunk_size",
                    chunk_size,
                    f"{stored['chunk_size']} (the chunk size {self.path} was written with) or None",
                )
            digests = stored.get("chunks")
            self.digests = dict(digests) if isinstance(digests, dict) else {}
            self.manifest = dict(m, chunk_size=int(stored["chunk_size"]), chunks=self.digests)
            return int(stored["chunk_size"])
        if self.path.exists() and any(self.path.iterdir()):
            raise error(
                "out", str(self.path), "a new or empty directory, or one holding this sweep"
            )
        self.path.mkdir(parents=True, exist_ok=True)
        self.manifest = dict(m, chunk_size=chunk_size or DEFAULT_CHUNK_SIZE, chunks={})
        self.digests = self.manifest["chunks"]
        self._write_manifest()
        return self.manifest["chunk_size"]

    def _write_manifest(self) -> None:
        data = json.dumps(self.manifest, indent=1, sort_keys=True).encode()
        self._atomic_write(self.path / _MANIFEST, data)

    def load(self, k: int, ids: range, hashes: Sequence[str], schema):
        """Chunk ``k`` as written, or None if it is not (readably) there."""
        _, pa, pq = _deps()
        p = self.chunk_path(k)
        if not p.exists():
            return None
        try:
            data = p.read_bytes()
        except OSError as exc:
            warnings.warn(f"{p}: unreadable ({exc}); recomputing that chunk", stacklevel=3)
            return None
        digest = hashlib.sha256(data).hexdigest()
        if self.digests.get(str(k)) != digest:
            why = (
                "has no digest in the manifest"
                if str(k) not in self.digests
                else ("does not match its SHA-256 digest in the manifest (corrupted or changed)")
            )
            warnings.warn(f"{p}: {why}; recomputing that chunk", stacklevel=3)
            return None
        try:
            table = pq.read_table(pa.BufferReader(data)).replace_schema_metadata(None)
        except (OSError, ValueError, pa.ArrowException) as exc:  # unreadable: recompute it
            warnings.warn(f"{p}: unreadable ({exc}); recomputing that chunk", stacklevel=3)
            return None
        if table.schema != schema:
            raise error("out", str(p), f"a chunk of this sweep (columns {schema.names})")
        if table.column("run_id").to_pylist() != list(ids) or table.column(
            "spec_hash"
        ).to_pylist() != list(hashes[ids.start : ids.stop]):
            raise error("out", str(p), "a chunk of this sweep (its runs differ)")
        return table

    def write(self, k: int, table) -> None:
        _, pa, pq = _deps()
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink)
        data = sink.getvalue().to_pybytes()
        try:
            self._atomic_write(self.chunk_path(k), data)
            # The digest goes in the manifest after the chunk: a kill in between leaves a
            # chunk without a digest, recomputed on resume.
            self.digests[str(k)] = hashlib.sha256(data).hexdigest()
            self._write_manifest()
        except OSError as exc:
            raise error("out", str(self.path), f"a writable directory ({exc})") from exc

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
