"""Running chunks: :func:`run_chunk` (the task an executor runs), the Ray adapter
:class:`RayExecutor`, how many chunks an executor runs at once, and :func:`build_id`."""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import os
from collections.abc import Mapping, Sequence
from typing import Any

from .. import __version__, _core
from .._api import SimulationResult, simulate, simulate_many
from .._core import ParameterError, SimulationError
from ..scenarios import DT


def _run_one(run: Mapping[str, Any]) -> tuple:
    try:
        res = simulate(**run)
    except SimulationError as exc:
        steps = 0 if exc.time is None else round(exc.time / run.get("dt", DT))
        return {"steps": steps}, f"SimulationError: {exc}", None
    except ParameterError as exc:
        return {"steps": 0}, f"ParameterError: {exc}", None
    return res.metrics, None, res if run.get("record") else None


def _chunk_task(runs, keep, workers) -> tuple[str, list]:
    """The task a sweep submits: :func:`run_chunk`, with the worker's :func:`build_id`."""
    return build_id(), run_chunk(runs, keep, workers)


def run_chunk(
    runs: Sequence[Mapping[str, Any]], keep: Sequence[bool] = (), workers: int | None = None
) -> list[tuple[dict, str | None, SimulationResult | None]]:
    """Runs one chunk of a sweep; the task an executor runs (module level, so picklable).

    ``runs`` are :func:`pneumri.simulate_many` run dicts, ``keep[i]`` records run ``i``'s
    traces, ``workers`` is the number of Rust threads. Returns one ``(metrics, error,
    result)`` per run: ``error`` is ``None`` or the message of a run that failed (then
    ``metrics`` holds only ``steps``), ``result`` the :class:`SimulationResult` of a kept
    run. If a run fails, the chunk is run again one run at a time (threads, GIL
    released) so that only that run is lost."""
    keep = list(keep) + [False] * (len(runs) - len(keep))
    runs = [{**run, "record": bool(k)} for run, k in zip(runs, keep)]
    try:
        results = simulate_many(runs, workers=workers)
    except (SimulationError, ParameterError):
        threads = workers or os.cpu_count() or 1
        with cf.ThreadPoolExecutor(max_workers=threads) as pool:
            return list(pool.map(_run_one, runs))
    return [(r.metrics, None, r if k else None) for r, k in zip(results, keep)]


class RayExecutor(cf.Executor):
    """A minimal :class:`concurrent.futures.Executor` over Ray tasks, for
    ``sweep(..., executor=RayExecutor())``. ``options`` go to ``ray.remote`` (e.g.
    ``num_cpus=2`` with ``workers=2``). Call ``ray.init(...)`` first to join a cluster;
    Ray is not a dependency of pneumri."""

    def __init__(self, **options):
        import ray

        wrap = ray.remote(**options) if options else ray.remote
        self._ray = ray
        self._task = wrap(_call)
        self._refs: dict[cf.Future, Any] = {}

    def submit(self, fn, /, *args, **kwargs):
        ref = self._task.remote(fn, *args, **kwargs)
        fut = ref.future()
        self._refs[fut] = ref
        fut.add_done_callback(self._done)
        return fut

    def _done(self, fut: cf.Future):
        ref = self._refs.pop(fut, None)
        if fut.cancelled() and ref is not None:
            self._ray.cancel(ref)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False):
        if cancel_futures:
            for ref in list(self._refs.values()):
                self._ray.cancel(ref)


def _call(fn, *args, **kwargs):
    return fn(*args, **kwargs)


def _parallelism(executor: cf.Executor) -> int | None:
    """How many chunks the executor runs at once, if it says (stdlib pools, Dask)."""
    n = getattr(executor, "_max_workers", None)
    if isinstance(n, int) and n > 0:
        return n
    client = getattr(executor, "_client", None)
    if client is not None and hasattr(client, "nthreads"):
        try:
            return max(1, sum(client.nthreads().values()))
        except Exception:  # noqa: BLE001 - no reachable scheduler: submit without a window
            return None
    return None


_BUILD: list[str] = []


def build_id() -> str:
    """A fingerprint of the pneumri build in this process: a hash of the version and of the
    compiled core's bytes. Stored in a sweep's manifest (a resume with another build is
    refused: its results could differ) and checked for every chunk an executor returns."""
    if not _BUILD:
        h = hashlib.sha256(_package_version().encode())
        with open(_core.__file__, "rb") as f:
            h.update(f.read())
        _BUILD.append(h.hexdigest()[:16])
    return _BUILD[0]


def _package_version() -> str:
    return __version__
