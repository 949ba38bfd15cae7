"""The :func:`sweep` function: plans the runs, reads finished chunks back from ``out``,
submits the rest chunk by chunk, streams them to disk and builds the table."""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import os
import warnings
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from ..validation import TRACE_BYTES_PER_STEP, check_memory, error, worker_count
from . import executors
from .executors import _chunk_task, _package_version, _parallelism, build_id
from .plan import _FORMAT, _base, _keep_mask, _runs
from .space import MonteCarlo, _describe, _expand
from .store import (
    DEFAULT_CHUNK_SIZE,
    METRICS,
    _chunk_table,
    _deps,
    _frame,
    _schema,
    _Store,
    _Traces,
)

_RESERVED = ("run_id", "sample", *METRICS, "steps", "error", "spec_hash")


class SweepInterrupted(KeyboardInterrupt):
    """Raised by :func:`sweep` on Ctrl-C: ``done`` of ``total`` runs finished, kept in
    ``partial`` (a DataFrame) and, if ``out`` was given, on disk there for a resume."""

    def __init__(self, message: str, done: int, total: int, out: str | None, partial):
        super().__init__(message)
        self.done, self.total, self.out, self.partial = done, total, out, partial


def _progress(enabled: bool, total: int, initial: int):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        warnings.warn("progress=True needs tqdm (pip install tqdm); no bar shown", stacklevel=3)
        return None
    return tqdm(total=total, initial=initial, unit="run", desc="sweep", smoothing=0.1)


def _steps(run: Mapping[str, Any]) -> int:
    """Control steps of a (validated) run dict."""
    from .._api import Reference
    from ..scenarios import DT

    duration = run.get("duration")
    if duration is None:
        ref = run["reference"]
        duration = (ref if isinstance(ref, Reference) else Reference(ref)).default_duration
    return round(float(duration) / float(run.get("dt", DT)))


# --------------------------------------------------------------------------- sweep


def sweep(
    space: Mapping[str, Any] | MonteCarlo,
    *,
    out: str | os.PathLike | None = None,
    executor: cf.Executor | None = None,
    workers: int | None = None,
    progress: bool = True,
    chunk_size: int | None = None,
    keep_traces: Iterable[int] | Callable[[dict], bool] | bool | None = None,
    **simulate_kwargs: Any,
):
    """Runs every point of ``space`` (a grid dict or a :class:`MonteCarlo`) through
    :func:`pneumri.simulate` and returns a pandas DataFrame, one row per run: ``run_id``,
    the swept values and every metric of docs/scenarios.md (see the module documentation).

    ``simulate_kwargs`` (``reference``, ``controller``, ``params``, ``gains``,
    ``duration``, ...) hold for every run; ``out`` streams chunks to a directory and
    resumes from it; ``executor`` runs chunks on any ``concurrent.futures`` executor (e.g.
    Dask's ``Client.get_executor()``); ``workers`` is the number of Rust threads per chunk
    (default all cores); ``chunk_size`` the runs per chunk (default 256, or the size
    ``out`` was written with); ``keep_traces`` run ids, a predicate or ``True``: their
    :class:`SimulationResult` goes to ``df.attrs["traces"]``.

    Raises :class:`pneumri.ParameterError` for a bad space, argument or ``out``, and
    :class:`SweepInterrupted` (a ``KeyboardInterrupt``) on Ctrl-C."""
    _deps()
    workers = worker_count(workers)
    if chunk_size is not None and (
        isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1
    ):
        raise error("chunk_size", chunk_size, "None or an int >= 1")
    if executor is not None and not isinstance(executor, cf.Executor):
        raise error("executor", type(executor).__name__, "a concurrent.futures.Executor")
    plan = _expand(space)
    clash = sorted(set(plan.columns) & set(_RESERVED))
    if clash:  # pragma: no cover - no parameter is named like a result column
        raise error(clash[0], clash[0], "a name that is not a result column")
    base = _base(simulate_kwargs, plan)
    runs, hashes = _runs(plan, base)
    schema = _schema(plan)
    sweep_hash = hashlib.sha256(
        json.dumps([_FORMAT, schema.names, plan.n]).encode() + "".join(hashes).encode()
    ).hexdigest()
    keep = _keep_mask(keep_traces, plan)
    kept = [i for i in range(plan.n) if keep[i]]
    if kept:
        steps = sum(_steps(runs[i]) for i in kept)
        check_memory(
            "keep_traces",
            f"{len(kept)} runs",
            TRACE_BYTES_PER_STEP * steps,
            "kept traces (all held in memory)",
        )
    build = build_id()

    store = None
    if out is not None:
        manifest = {
            "format": _FORMAT,
            "sweep_hash": sweep_hash,
            "n_runs": plan.n,
            "columns": schema.names,
            "space": plan.description,
            "simulate": json.loads(
                json.dumps(
                    {
                        k: _describe(v)
                        for k, v in base.items()
                        if k not in ("params", "gains", "_gains_by_controller")
                    },
                    default=repr,
                )
            ),
            "params": base["params"].to_dict(),
            "gains": {c: g.to_dict() for c, g in base["_gains_by_controller"].items()},
            "pneumri_version": _package_version(),
            "build": build,
        }
        store = _Store(out, manifest)
        chunk_size = store.open(chunk_size)
    chunk_size = chunk_size or DEFAULT_CHUNK_SIZE
    chunks = [range(s, min(s + chunk_size, plan.n)) for s in range(0, plan.n, chunk_size)]

    tables: dict[int, Any] = {}
    if store is not None:
        for k, ids in enumerate(chunks):
            t = store.load(k, ids, hashes, schema)
            if t is not None:
                tables[k] = t
    traces = _Traces()
    todo = [k for k in range(len(chunks)) if k not in tables]
    todo_set = set(todo)
    done_runs = sum(len(chunks[k]) for k in tables)
    bar = _progress(progress, plan.n, done_runs)

    own = executor is None
    # Locally, two chunks overlap when every core is asked for: one builds its run specs in
    # Python (GIL held) while the other computes in Rust, and no core idles at the tail of
    # a chunk. Both share rayon's global pool, so they use the cores once, not twice. With
    # a set ``workers`` (each call its own pool), one chunk at a time keeps that count.
    threads = 2 if workers is None else 1
    pool = (
        cf.ThreadPoolExecutor(max_workers=threads, thread_name_prefix="pneumri-sweep")
        if own
        else executor
    )
    par = threads if own else _parallelism(pool)
    window = len(todo) if par is None else 2 * par
    pending: dict[cf.Future, int] = {}
    queue = iter(todo)

    def submit_more():
        while len(pending) < max(window, 1):
            k = next(queue, None)
            if k is None:
                return
            ids = chunks[k]
            fut = pool.submit(
                _chunk_task,
                runs[ids.start : ids.stop],
                keep[ids.start : ids.stop].tolist(),
                workers,
            )
            pending[fut] = k

    try:
        submit_more()
        while pending:
            finished, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
            for fut in sorted(finished, key=pending.__getitem__):
                k = pending.pop(fut)
                ids = chunks[k]
                worker_build, results = fut.result()
                if worker_build != build:
                    raise RuntimeError(
                        f"a worker runs another pneumri build ({worker_build}) than this "
                        f"process ({build}): its results would differ; install the same "
                        "pneumri on every worker"
                    )
                table = _chunk_table(plan, schema, ids, results, hashes)
                if store is not None:
                    store.write(k, table)
                tables[k] = table
                for i, r in zip(ids, results):
                    if r[2] is not None:
                        traces[i] = r[2]
                if bar is not None:
                    bar.update(len(ids))
            submit_more()
    except KeyboardInterrupt:
        for fut in pending:
            fut.cancel()
        done = sum(len(chunks[k]) for k in tables)
        where = (
            f"; {len(tables)} of {len(chunks)} chunks are in {store.path}: call sweep() again "
            "with the same arguments and out to resume"
            if store is not None
            else "; pass out=DIR to keep finished chunks on disk and resume"
        )
        partial = _frame(tables, traces, sweep_hash, schema)
        raise SweepInterrupted(
            f"sweep interrupted: {done} of {plan.n} runs done{where}",
            done,
            plan.n,
            None if store is None else str(store.path),
            partial,
        ) from None
    except BaseException:
        for fut in pending:
            fut.cancel()
        raise
    finally:
        if bar is not None:
            bar.close()
        if own:
            pool.shutdown(wait=False, cancel_futures=True)

    # Traces of chosen runs in chunks read back from disk: re-run just those runs.
    loaded = [chunks[k] for k in range(len(chunks)) if k not in todo_set]
    missing = [i for ids in loaded for i in ids if keep[i]]
    if missing:
        again = executors.run_chunk([runs[i] for i in missing], [True] * len(missing), workers)
        for i, r in zip(missing, again):
            if r[2] is not None:
                traces[i] = r[2]
    return _frame(tables, traces, sweep_hash, schema)
