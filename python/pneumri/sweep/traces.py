"""Kept traces of a sweep as tables and plots, in one call.

:func:`pneumri.sweep` keeps the full :class:`pneumri.SimulationResult` of the runs chosen
with ``keep_traces`` in ``df.attrs["traces"]`` (run id -> result; the stored Parquet
chunks hold no traces). These helpers read them from there::

    df = pneumri.sweep({"L_l": [2.0, 10.0]}, reference="sine", keep_traces=True)
    pneumri.sweep.trace_frame(df, 1)      # run 1's signals, indexed by t (s), SI units
    pneumri.sweep.trace_frame(df)         # every kept run, indexed by (run_id, t)
    pneumri.sweep.plot_trace(df, 1)       # run 1 plotted, its swept values in the title
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .._api import SimulationResult
from ..validation import error


def _traces(df) -> Mapping[int, SimulationResult]:
    attrs = getattr(df, "attrs", None)
    if not isinstance(attrs, Mapping):
        raise error("df", type(df).__name__, "the DataFrame returned by pneumri.sweep")
    return attrs.get("traces") or {}


def _run_id(df, run_id: Any) -> int:
    import numpy as np

    if isinstance(run_id, (bool, np.bool_)) or not isinstance(run_id, (int, np.integer)):
        raise error("run_id", run_id, "an int: a run id of the sweep")
    traces = _traces(df)
    if int(run_id) not in traces:
        kept = sorted(traces)
        which = (
            f"the kept run ids are {kept[:10]}{' ...' if len(kept) > 10 else ''}"
            if kept
            else "this sweep kept no traces: pass keep_traces=[run ids], a predicate or "
            "True to pneumri.sweep"
        )
        raise error("run_id", run_id, f"a run id whose trace was kept ({which})")
    return int(run_id)


def _row(df, run_id: int) -> dict[str, Any]:
    """The sweep's row of ``run_id`` as a dict (empty if the table has no such row)."""
    if "run_id" not in getattr(df, "columns", ()):
        return {}
    rows = df[df["run_id"] == run_id]
    return {} if rows.empty else rows.iloc[0].to_dict()


def _swept(df, row: Mapping[str, Any]) -> dict[str, Any]:
    """The swept values of a row: the columns that are neither bookkeeping nor metrics."""
    from .store import METRICS

    skip = {"run_id", "sample", "steps", "error", "spec_hash", *METRICS}
    return {k: v for k, v in row.items() if k not in skip}


def trace(df, run_id: int) -> SimulationResult:
    """The kept :class:`pneumri.SimulationResult` of run ``run_id`` of a sweep's table
    ``df`` (raises :class:`pneumri.ParameterError` naming the kept ids if it was not
    kept)."""
    return _traces(df)[_run_id(df, run_id)]


def trace_frame(df, run_id: int | None = None):
    """A kept trace of a sweep as a pandas DataFrame, in one call.

    With ``run_id``: that run's :meth:`pneumri.SimulationResult.to_pandas` (indexed by
    ``t`` in s, one column per signal, SI units in ``attrs["units"]``), with the sweep's
    row of that run in ``attrs["row"]`` (run id, swept values, metrics) and its swept
    values in ``attrs["swept"]``. Without: every kept run stacked, indexed by
    ``(run_id, t)``, in run-id order (``attrs["units"]`` as above, ``attrs["rows"]`` the
    sweep rows of the kept runs). Raises :class:`pneumri.ParameterError` for a run whose
    trace was not kept (the error names the kept ones)."""
    if run_id is not None:
        rid = _run_id(df, run_id)
        frame = _traces(df)[rid].to_pandas()
        row = _row(df, rid)
        frame.attrs["run_id"] = rid
        frame.attrs["row"] = row
        frame.attrs["swept"] = _swept(df, row)
        return frame
    from ..results import _pandas

    pd = _pandas("trace_frame()")
    traces = _traces(df)
    if not traces:
        _run_id(df, -1)  # raises, saying that no trace was kept
    ids = sorted(traces)
    frames = [traces[i].to_pandas() for i in ids]
    out = pd.concat(frames, keys=ids, names=["run_id", "t"])
    out.attrs = {"units": frames[0].attrs["units"], "rows": {i: _row(df, i) for i in ids}}
    return out


def plot_trace(df, run_id: int, **kwargs):
    """Plots the kept trace of run ``run_id`` (:meth:`pneumri.SimulationResult.plot`; its
    keyword arguments pass through) with the run id and its swept values in the title.
    Returns the ``matplotlib.figure.Figure``."""
    rid = _run_id(df, run_id)
    res = _traces(df)[rid]
    fig = res.plot(**kwargs)
    swept = _swept(df, _row(df, rid))
    values = ", ".join(f"{k} = {_short(v)}" for k, v in swept.items())
    fig.suptitle(
        f"run {rid}{': ' + values if values else ''}\n"
        f"{res.plant} plant, {res.controller} controller, reference {res.reference}"
    )
    return fig


def _short(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
