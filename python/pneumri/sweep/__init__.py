"""Parameter sweeps: cartesian grids and Monte Carlo over :func:`pneumri.simulate`, run in
chunks in Rust (GIL released), streamed to Parquet, resumable, local or on a cluster.

Quick start::

    import pneumri
    df = pneumri.sweep(
        {"L_l": [2.0, 5.0, 10.0, 20.0], "controller": ["dsc", "no-line-compensation"]},
        reference="sine",
    )
    df.pivot(index="L_l", columns="controller", values="steady_error")   # m

The space
---------
``space`` is one of

- a **grid**: a dict of name -> list of values, expanded as a cartesian product in the
  dict's order, the last name varying fastest (``{"a": [1, 2], "b": [3, 4]}`` gives the
  runs ``(1, 3), (1, 4), (2, 3), (2, 4)``);
- a :class:`MonteCarlo` spec: ``count`` samples drawn per field from ``uniform``,
  ``log-uniform`` or ``normal`` distributions with a ``seed``; an optional ``grid`` runs
  every sample at every grid point (the same samples at each point); ``design`` chooses
  plain pseudo-random samples (``"random"``, the default) or a quasi-random design from
  ``scipy.stats.qmc``, scrambled and seeded: ``"sobol"`` (``count`` a power of two) or
  ``"latin-hypercube"`` (:data:`DESIGNS`), each mapped through the same distributions;
- the same as plain dicts, the form a TOML file gives: ``{"grid": {...}}`` or
  ``{"monte_carlo": {"count": ..., "seed": ..., "fields": {...}}, "grid": {...}}``.

A name is routed by what it is: a field of :class:`pneumri.PlantParams` (``L_l``, ``b``,
``F_f``, ``p_b``, ...) overrides the plant parameters, the same field with the ``model.``
prefix (``model.L_l``) overrides the controller's model of the plant (the ``model`` argument
of :func:`pneumri.simulate`: the fields go on top of a fixed ``model=`` dict or
``PlantParams``, or, without one, on top of the run's true parameters), a field of
:class:`pneumri.DscGains`
(``k1``, ``tau1``, ...) the gains, and ``reference``, ``controller``, ``plant``,
``observer_init``, ``duration`` are :func:`pneumri.simulate` arguments (references,
controllers and plants only in a grid). Any other name raises
:class:`pneumri.ParameterError` listing the valid ones. ``PlantParams`` keeps
``V_l = A_l L_l`` consistent when ``L_l`` alone is overridden, so a line-length sweep is
just ``{"L_l": [...]}``.

The other keyword arguments of :func:`sweep` are :func:`pneumri.simulate`'s and hold for
every run; ``params=`` / ``gains=`` are the base the swept fields override (``gains`` may
also be a preset name such as ``"paper-table1"``).

The result
----------
A pandas DataFrame, one row per run in run-id order (the index equals ``run_id``): the
run id (the run's index in the expanded space), ``sample`` (Monte Carlo only), the swept
values, then every metric of docs/scenarios.md (``max_abs_error``, ``steady_error``,
``rms_error``, ``valve_saturation``, ``observer_error``, ``observer_error_p_l``,
``reconstruction_error``, ``steady_error_excl_edges``, ``command_variation``; m, m, m,
fraction, Pa, Pa, Pa, m, V/s; NaN where a metric is not defined, e.g. ``steady_error`` of a
run shorter than 5 s, ``steady_error_excl_edges`` outside the ``disturbance`` scenario,
``observer_error`` of a controller without an observer, ``reconstruction_error`` of one
other than line-preview), ``steps``, ``error`` (``None``, or the message of
a run that failed with :class:`pneumri.SimulationError`: one failed run does not stop the
sweep; its metrics are NaN and ``steps`` counts the steps done) and ``spec_hash`` (a
SHA-256 of the run's full spec: reference, controller, plant, every parameter and gain,
duration, observer start, dt, integrator and any other argument such as ``faults``).

Runs record no traces. ``keep_traces`` (a list of run ids, a predicate called with a
dict ``{"run_id": ..., **swept values}``, or ``True`` for all) keeps the full
:class:`pneumri.SimulationResult` of the chosen runs in ``df.attrs["traces"]``, a dict
run id -> result (shared, not copied, when pandas copies ``attrs``). Traces are held in
memory only; on a resume, the chosen runs of chunks already on disk are re-run (results
are deterministic, so they are the same bit for bit).

A kept trace in one call: ``pneumri.sweep.trace_frame(df, run_id)`` is that run's
:meth:`pneumri.SimulationResult.to_pandas` (indexed by ``t``, the sweep row in
``attrs["row"]``), ``trace_frame(df)`` every kept run indexed by ``(run_id, t)``,
``pneumri.sweep.plot_trace(df, run_id)`` its :meth:`~pneumri.SimulationResult.plot` with
the swept values in the title, ``pneumri.sweep.trace(df, run_id)`` the result itself
(:mod:`.traces`).

Execution
---------
Runs are cut into chunks of ``chunk_size`` consecutive run ids (default 256). Without an
``executor`` the chunks run one after another in a background thread of this process,
each through :func:`pneumri.simulate_many` on ``workers`` Rust threads (default: all
cores). With ``executor=`` (any :class:`concurrent.futures.Executor`) each chunk is
submitted as :func:`run_chunk` (module level, picklable) and ``workers`` is the number of
Rust threads per chunk on the worker. A tqdm bar shows runs done, rate and time left
(``progress=False`` hides it).

Dask::

    from distributed import Client
    client = Client("scheduler:8786")                  # or Client(LocalCluster(...))
    df = pneumri.sweep(space, executor=client.get_executor(), reference="sine")

Ray, through the small adapter :class:`RayExecutor` (Ray is not a dependency)::

    import ray
    ray.init()
    from pneumri.sweep import RayExecutor
    df = pneumri.sweep(space, executor=RayExecutor(), reference="sine")

Results do not depend on the executor, the chunk size or ``workers``: every run is
computed exactly as :func:`pneumri.simulate` computes it.

``pneumri.sweep`` is this package, and calling it calls its :func:`sweep` function:
``pneumri.sweep(space, ...)`` and ``pneumri.sweep.sweep(space, ...)`` are the same, and
``pneumri.sweep.RayExecutor``, ``from pneumri.sweep import RayExecutor, sweep`` work.

Streaming to disk and resuming
------------------------------
With ``out=DIR`` each chunk is written as it finishes to ``DIR/chunk-NNNNNN.parquet``
(temp file, fsync, atomic rename), after a manifest ``DIR/_sweep.json`` naming the sweep
(a hash of every run's ``spec_hash`` and of the columns). A sweep killed half way loses
only the chunks in flight; calling the same sweep again with the same ``out`` reads the
finished chunks (checking their run ids and spec hashes), computes only the rest, and
returns a table equal, bit for bit, to an uninterrupted sweep's. A directory holding a
different sweep, or any other non-empty directory, is refused with a
:class:`pneumri.ParameterError`. ``pandas.read_parquet(DIR)`` also reads the finished
chunks directly (the manifest and temp files start with ``_`` / ``.`` and are skipped).
Only one process should write to one ``out`` at a time.

From a shell: ``pneumri sweep CONFIG.toml``
--------------------------------------------
``pneumri sweep CONFIG.toml [--out DIR] [--workers N] [--csv PATH]`` runs the sweep a
TOML file describes (:func:`load_config`) and prints the table. The format::

    [simulate]                  # fixed simulate() arguments for every run
    reference = "sine"          # sine | smooth-square | periodic-4s | disturbance
    duration = 10.0             # s (default: the scenario's)
    controller = "dsc"          # unless swept
    gains = "default"           # a preset name, or a [simulate.gains] table of overrides
    [simulate.params]           # base PlantParams overrides (the swept fields go on top)
    b = 10.0

    [grid]                      # a cartesian grid: name = [values]
    L_l = [2.0, 6.0, 10.0, 20.0]
    controller = ["dsc", "no-line-compensation"]

    [monte_carlo]               # or Monte Carlo ([grid] beside it: every sample at
    count = 200                 # every grid point)
    seed = 1
    design = "random"           # or "sobol" (count a power of two), "latin-hypercube"
    [monte_carlo.fields]
    b = ["uniform", 0.0, 15.0]
    F_f = ["log-uniform", 0.5, 5.0]
    p_b = ["normal", 3e5, 1e4]

    [sweep]                     # how to run; all optional, command-line flags win
    out = "results"             # a directory, relative to this file's directory
    csv = "table.csv"           # also write the table as CSV (same rule)
    workers = 2
    chunk_size = 256
    progress = true

Ctrl-C
------
A ``KeyboardInterrupt`` cancels the chunks not yet started, keeps every finished chunk
(on disk with ``out``), and is re-raised as :class:`SweepInterrupted` (a
``KeyboardInterrupt``) whose ``partial`` attribute is the DataFrame of the finished runs
and whose message says how to resume. A chunk already running in Rust cannot be stopped
mid-way: it finishes in the background and its result is dropped.

Modules: :mod:`.space` (grids, :class:`MonteCarlo`, expansion), :mod:`.plan` (run specs,
spec hashes), :mod:`.executors` (:func:`run_chunk`, :class:`RayExecutor`), :mod:`.store`
(tables, Parquet chunks, manifest), :mod:`.core` (:func:`sweep`), :mod:`.config` (TOML),
:mod:`.traces` (kept traces as tables and plots).
"""

from __future__ import annotations

import inspect
import sys
import types

from . import config, core, executors, plan, space, store, traces
from .config import load_config
from .core import SweepInterrupted, sweep
from .executors import RayExecutor, build_id, run_chunk
from .plan import FIXED_KEYS
from .space import DESIGNS, DISTRIBUTIONS, LABEL_ARGS, MODEL_PREFIX, NUMBER_ARGS, MonteCarlo
from .store import DEFAULT_CHUNK_SIZE, METRICS
from .store import _Traces as _Traces  # pickled DataFrames name pneumri.sweep._Traces
from .traces import plot_trace, trace, trace_frame

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DESIGNS",
    "DISTRIBUTIONS",
    "FIXED_KEYS",
    "LABEL_ARGS",
    "METRICS",
    "MODEL_PREFIX",
    "NUMBER_ARGS",
    "MonteCarlo",
    "RayExecutor",
    "SweepInterrupted",
    "build_id",
    "config",
    "core",
    "executors",
    "load_config",
    "plan",
    "plot_trace",
    "run_chunk",
    "space",
    "store",
    "sweep",
    "trace",
    "trace_frame",
    "traces",
]


class _CallableModule(types.ModuleType):
    """The class of this package: calling ``pneumri.sweep(...)`` calls :func:`sweep`."""

    def __call__(self, *args, **kwargs):
        return sweep(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
# ``inspect.signature(pneumri.sweep)`` and ``help`` show the function's signature.
__signature__ = inspect.signature(sweep)
