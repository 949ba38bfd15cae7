"""Tests of ``pneumri.sweep``: grids, Monte Carlo, routing, resume, executors, CLI, example.

Runs are short (0.3-1 s, or 6 s where ``steady_error`` matters) so the file stays fast;
every metric is checked against direct ``pneumri.simulate`` calls, never against numbers
copied from the sweep's own output.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import inspect
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import pneumri
from pneumri import (
    MonteCarlo,
    ParameterError,
)

pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")

from pneumri import SweepInterrupted

sweep_mod = importlib.import_module("pneumri.sweep")
ROOT = Path(__file__).resolve().parents[1]
METRICS = sweep_mod.METRICS
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def sweep(space, **kw):
    kw.setdefault("progress", False)
    return pneumri.sweep(space, **kw)


def assert_same(a, b):
    """Equal tables: same columns, dtypes and values, float columns bit for bit."""
    assert list(a.columns) == list(b.columns)
    assert list(a.dtypes) == list(b.dtypes)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    for c in a.columns:
        if a[c].dtype == np.float64:
            assert np.array_equal(a[c].to_numpy().view(np.uint64), b[c].to_numpy().view(np.uint64))


def same_metric(value, expected):
    if expected is None:
        return math.isnan(value)
    return value == expected


SPACE = {"b": [2.0, 10.0, 14.0], "controller": ["dsc", "no-line-compensation"]}
FAST = {"reference": "sine", "duration": 0.3}


# --------------------------------------------------------------------------- grids


def test_grid_expansion_order_and_columns():
    df = sweep({"b": [1, 2, 3], "controller": ["dsc", "no-line-compensation"]}, **FAST)
    assert len(df) == 6
    assert df["run_id"].tolist() == list(range(6))
    assert df.index.tolist() == list(range(6))
    # Cartesian product in the dict's order, the last name fastest.
    assert df["b"].tolist() == [1.0, 1.0, 2.0, 2.0, 3.0, 3.0]
    assert df["controller"].tolist() == ["dsc", "no-line-compensation"] * 3
    assert list(df.columns) == [
        "run_id",
        "b",
        "controller",
        *METRICS,
        "steps",
        "error",
        "spec_hash",
    ]
    assert df["b"].dtype == np.float64
    assert df["steps"].tolist() == [300] * 6
    assert df["error"].isna().all()
    assert df["spec_hash"].nunique() == 6
    # Metrics a 0.3 s run does not define (t >= 5 s, t >= 1 s windows) are NaN.
    assert df["steady_error"].isna().all() and df["observer_error"].isna().all()


def test_grid_metrics_equal_direct_simulate_calls():
    space = {"L_l": [3.0, 15.0], "controller": ["dsc", "no-line-compensation"], "k1": [15.0, 25.0]}
    # (observer_init is left at its default: the comparison controller has no observer.)
    df = sweep(space, reference="smooth-square", duration=6.0)
    assert len(df) == 8
    for row in df.itertuples():
        direct = pneumri.simulate(
            "smooth-square",
            controller=row.controller,
            params=pneumri.PlantParams(L_l=row.L_l),
            gains=pneumri.DscGains(k1=row.k1),
            duration=6.0,
            record=False,
        ).metrics
        for m in METRICS:
            assert same_metric(getattr(row, m), direct.get(m)), (row.run_id, m)
        assert row.steps == direct["steps"]
    assert df["steady_error"].notna().all()


def test_disturbance_metric_and_reference_sweep():
    df = sweep({"reference": ["sine", "disturbance"]}, duration=23.0)
    assert math.isnan(df.loc[0, "steady_error_excl_edges"])
    direct = pneumri.simulate("disturbance", duration=23.0, record=False).metrics
    assert df.loc[1, "steady_error_excl_edges"] == direct["steady_error_excl_edges"]
    assert df.loc[1, "max_abs_error"] == direct["max_abs_error"]


def test_base_params_and_gains_are_overridden():
    base = pneumri.PlantParams(b=6.0, F_f=3.0)
    df = sweep({"F_f": [1.0, 4.0], "tau1": [0.001]}, params=base, gains="paper-table1",
               controller="dsc", **FAST)  # fmt: skip
    for row in df.itertuples():
        direct = pneumri.simulate(
            "sine",
            controller="dsc",
            params=base.replace(F_f=row.F_f),
            gains=pneumri.DscGains.preset("paper-table1", tau1=row.tau1),
            duration=0.3,
            record=False,
        ).metrics
        assert row.max_abs_error == direct["max_abs_error"]
        assert row.rms_error == direct["rms_error"]


def test_line_length_keeps_line_volume_consistent():
    df = sweep({"L_l": [5.0]}, **FAST)
    direct = pneumri.simulate("sine", params={"L_l": 5.0}, duration=0.3, record=False).metrics
    assert df.loc[0, "rms_error"] == direct["rms_error"]
    assert pneumri.PlantParams(L_l=5.0).V_l == pytest.approx(pneumri.PlantParams().A_l * 5.0)


HAS_MODEL = "model" in inspect.signature(pneumri.simulate).parameters


def test_model_canonical_form():
    """A model equal to the truth (None, no overrides) leaves the spec as it was; overrides
    and a full model are told apart."""
    from pneumri.sweep import plan

    run = {"reference": "sine", "params": pneumri.PlantParams(), "gains": pneumri.DscGains()}
    h = plan._spec_hash(run, {})
    assert plan._spec_hash({**run, "model": None}, {}) == h
    assert plan._spec_hash({**run, "model": {}}, {}) == h
    hashes = {
        plan._spec_hash({**run, "model": m}, {})
        for m in ({"L_l": 5.0}, {"L_l": 6.0}, pneumri.PlantParams(L_l=5.0))
    }
    assert len(hashes | {h}) == 4


@pytest.mark.skipif(not HAS_MODEL, reason="this build's simulate() has no model=")
def test_model_fields_go_to_the_controller_model():
    """``model.<field>`` goes to simulate(model=...): on top of a fixed model dict or
    PlantParams, else on top of the run's true parameters; the true plant stays."""
    df = sweep({"model.L_l": [5.0, 20.0], "b": [2.0]}, **FAST)
    assert list(df.columns[:3]) == ["run_id", "model.L_l", "b"]
    assert df["model.L_l"].tolist() == [5.0, 20.0]
    assert df["spec_hash"].nunique() == 2
    for row in df.itertuples():
        direct = pneumri.simulate(
            "sine", params={"b": 2.0}, model={"L_l": row[2]}, duration=0.3, record=False
        ).metrics
        assert row.rms_error == direct["rms_error"]
    truth = pneumri.simulate("sine", params={"b": 2.0}, duration=0.3, record=False).metrics
    assert df.loc[1, "rms_error"] != truth["rms_error"]  # a 20 m line the plant does not have
    for fixed in ({"L_l": 20.0}, pneumri.PlantParams(L_l=20.0)):
        df = sweep({"model.b": [1.0, 3.0]}, model=fixed, **FAST)
        for row in df.itertuples():
            if isinstance(fixed, dict):
                m = {**fixed, "b": row[2]}
            else:
                m = fixed.replace(b=row[2])
            direct = pneumri.simulate("sine", model=m, duration=0.3, record=False).metrics
            assert row.rms_error == direct["rms_error"]
    mc = MonteCarlo(count=3, seed=2, fields={"model.F_f": ("uniform", 0.5, 4.0)})
    df = sweep(mc, **FAST)
    assert df["model.F_f"].between(0.5, 4.0).all()
    with pytest.raises(ParameterError, match="model"):
        sweep({"model.nope": [1.0]}, **FAST)


# --------------------------------------------------------------------------- Monte Carlo

MC_FIELDS = {"b": ("uniform", 0, 15), "F_f": ("log-uniform", 0.5, 5), "p_b": ("normal", 3e5, 1e4)}


def test_monte_carlo_reproducible_and_distributed():
    a = MonteCarlo(count=400, seed=7, fields=MC_FIELDS).samples()
    b = MonteCarlo(count=400, seed=7, fields=MC_FIELDS).samples()
    c = MonteCarlo(count=400, seed=8, fields=MC_FIELDS).samples()
    for name in MC_FIELDS:
        assert np.array_equal(a[name], b[name])
        assert not np.array_equal(a[name], c[name])
    assert ((a["b"] > 0) & (a["b"] < 15)).all()
    assert ((a["F_f"] > 0.5) & (a["F_f"] < 5)).all()
    # log-uniform: log F_f uniform, so its median is the geometric mean of the bounds.
    assert np.median(a["F_f"]) == pytest.approx(math.sqrt(0.5 * 5), rel=0.15)
    assert a["p_b"].mean() == pytest.approx(3e5, abs=3 * 1e4 / math.sqrt(400))
    assert a["p_b"].std() == pytest.approx(1e4, rel=0.15)
    # Streams are per field: dropping a field leaves the others' samples as they were.
    d = MonteCarlo(count=400, seed=7, fields={"b": ("uniform", 0, 15)}).samples()
    assert np.array_equal(d["b"], a["b"])
    # Truncated normal stays in its bounds.
    t = MonteCarlo(count=300, seed=1, fields={"b": ("normal", 1.0, 5.0, 0.0, 3.0)}).samples()
    assert ((t["b"] >= 0) & (t["b"] <= 3)).all()


def test_monte_carlo_sweep_values_and_dict_form():
    mc = MonteCarlo(
        count=5, seed=3, fields=MC_FIELDS, grid={"controller": ["dsc", "no-line-compensation"]}
    )
    df = sweep(mc, **FAST)
    samples = mc.samples()
    assert len(df) == 10
    assert list(df.columns[:6]) == ["run_id", "sample", "controller", "b", "F_f", "p_b"]
    assert df["sample"].tolist() == list(range(5)) * 2
    assert df["controller"].tolist() == ["dsc"] * 5 + ["no-line-compensation"] * 5
    for name in MC_FIELDS:
        assert np.array_equal(df[name].to_numpy(), np.tile(samples[name], 2))
    for row in df.iloc[[0, 7]].itertuples():
        params = pneumri.PlantParams(b=row.b, F_f=row.F_f, p_b=row.p_b)
        direct = pneumri.simulate(
            "sine", controller=row.controller, params=params, duration=0.3, record=False
        ).metrics
        assert row.rms_error == direct["rms_error"]
    as_dict = {
        "monte_carlo": {
            "count": 5,
            "seed": 3,
            "fields": {k: list(v) for k, v in MC_FIELDS.items()},
        },
        "grid": {"controller": ["dsc", "no-line-compensation"]},
    }
    assert_same(sweep(as_dict, **FAST), df)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("space", "kwargs", "match"),
    [
        ({"nope": [1.0]}, FAST, "L_l.*k1.*controller"),
        ({"L_l": 5.0}, FAST, "list of values"),
        ({"L_l": []}, FAST, "non-empty"),
        ({"L_l": ["long"]}, FAST, "real number"),
        ({"controller": ["dsc"]}, {"controller": "dsc", **FAST}, "either swept or fixed"),
        ({"b": [1.0]}, {"record": True, **FAST}, "keep_traces"),
        ({"b": [1.0]}, {"duration": 0.3}, "reference"),
        ({"b": [1.0]}, {"bogus": 1, **FAST}, "keyword"),
        ({"b": [1.0, -1.0]}, FAST, r"run 1 \(b=-1.0\)"),
        ({"controller": ["dsc", "pid"]}, FAST, "run 1"),
        (
            {"monte_carlo": {"count": 3, "seed": 1, "fields": {"b": ["beta", 1, 2]}}},
            FAST,
            "uniform",
        ),
        ({"monte_carlo": {"count": 3, "seed": 1, "fields": {"b": ["uniform", 2, 1]}}}, FAST, "low"),
        ({"monte_carlo": {"count": 3, "fields": {"b": ["uniform", 1, 2]}}}, FAST, "seed"),
        ([1, 2], FAST, "MonteCarlo"),
    ],
)
def test_bad_spaces_and_arguments_raise_parameter_error(space, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        sweep(space, **kwargs)


def test_monte_carlo_refuses_label_fields():
    with pytest.raises(ParameterError, match="grid"):
        MonteCarlo(count=2, seed=0, fields={"controller": ("uniform", 0, 1)})


# --------------------------------------------------------------------------- QMC designs


def _bins(u, count):
    """Which of ``count`` equal bins of [0, 1) each unit number falls in."""
    return np.floor(np.asarray(u) * count).astype(int)


def _unit(dist, x):
    """A distribution's CDF at its samples: uniform on [0, 1) whatever the distribution."""
    kind, *a = dist
    if kind == "uniform":
        return (x - a[0]) / (a[1] - a[0])
    if kind == "log-uniform":
        return (np.log(x) - math.log(a[0])) / (math.log(a[1]) - math.log(a[0]))
    nd = statistics.NormalDist(a[0], a[1])
    return np.array([nd.cdf(v) for v in x])


@pytest.mark.parametrize(("design", "count"), [("sobol", 256), ("latin-hypercube", 300)])
def test_quasi_random_designs_are_reproducible_and_stratified(design, count):
    """Every field of a Sobol' (count a power of two) or Latin-hypercube design has exactly
    one sample in each of ``count`` equal-probability bins, through the field's own
    distribution (uniform, log-uniform, normal); the same seed gives the same samples."""
    a = MonteCarlo(count=count, seed=7, fields=MC_FIELDS, design=design).samples()
    b = MonteCarlo(count=count, seed=7, fields=MC_FIELDS, design=design).samples()
    c = MonteCarlo(count=count, seed=8, fields=MC_FIELDS, design=design).samples()
    rnd = MonteCarlo(count=count, seed=7, fields=MC_FIELDS).samples()
    for name, dist in MC_FIELDS.items():
        assert a[name].dtype == np.float64 and a[name].shape == (count,)
        assert np.array_equal(a[name], b[name])
        assert not np.array_equal(a[name], c[name])
        assert not np.array_equal(a[name], rnd[name])
        u = _unit(dist, a[name])
        assert ((u > 0) & (u < 1)).all()
        assert sorted(_bins(u, count).tolist()) == list(range(count)), name
    # Plain pseudo-random samples do not have that property (a check of the check).
    u = _unit(MC_FIELDS["b"], rnd["b"])
    assert sorted(_bins(u, count).tolist()) != list(range(count))
    # The same distributions: a Sobol' or LHS normal field has the normal's moments.
    assert a["p_b"].mean() == pytest.approx(3e5, abs=0.01 * 1e4)
    assert a["p_b"].std() == pytest.approx(1e4, rel=0.03)
    assert np.median(a["F_f"]) == pytest.approx(math.sqrt(0.5 * 5), rel=0.02)


def test_sobol_pairs_are_balanced_and_truncated_normals_stay_in_bounds():
    """Two fields of a 16-point Sobol' design: one point in each cell of the 4 x 4 grid of
    their unit numbers (the (0, m, 2)-net property that scrambling keeps)."""
    mc = MonteCarlo(
        count=16, seed=3, design="sobol", fields={"b": ("uniform", 0, 1), "d_f": ("uniform", 0, 1)}
    )
    s = mc.samples()
    cells = sorted(zip(_bins(s["b"], 4).tolist(), _bins(s["d_f"], 4).tolist()))
    assert cells == [(i, j) for i in range(4) for j in range(4)]
    t = MonteCarlo(
        count=64, seed=1, design="latin-hypercube", fields={"b": ("normal", 1.0, 5.0, 0.0, 3.0)}
    ).samples()
    assert ((t["b"] >= 0) & (t["b"] <= 3)).all()


def test_designs_are_validated_at_construction():
    f = {"b": ("uniform", 0, 15)}
    for count in (1, 3, 100, 1000):
        with pytest.raises(ParameterError, match="monte_carlo.count.*power of two"):
            MonteCarlo(count=count, seed=0, fields=f, design="sobol")
    MonteCarlo(count=1024, seed=0, fields=f, design="sobol")
    MonteCarlo(count=1, seed=0, fields=f, design="latin-hypercube")
    for bad in ("halton", "Sobol", None, 1):
        with pytest.raises(ParameterError, match="monte_carlo.design.*sobol"):
            MonteCarlo(count=8, seed=0, fields=f, design=bad)
    with pytest.raises(ParameterError, match="monte_carlo.design"):
        sweep({"monte_carlo": {"count": 4, "seed": 1, "fields": f, "design": "grid"}}, **FAST)
    # The dict form carries the design; a random spec's dict has none (its hash, and so
    # the resume of an earlier sweep, is unchanged).
    assert "design" not in MonteCarlo(count=8, seed=0, fields=f).to_dict()
    mc = MonteCarlo(count=8, seed=0, fields=f, design="sobol")
    assert mc.to_dict()["design"] == "sobol"
    assert MonteCarlo.from_dict(mc.to_dict()) == mc
    assert sweep_mod.DESIGNS.keys() == {"random", "sobol", "latin-hypercube"}


@pytest.mark.parametrize("design", ["sobol", "latin-hypercube"])
def test_quasi_random_sweeps_run_end_to_end(design, tmp_path):
    """A sweep over a QMC design: its values are the design's samples at every grid point,
    its metrics those of direct simulate calls; the dict/TOML form gives the same table,
    and it resumes from ``out`` like any sweep."""
    mc = MonteCarlo(
        count=8,
        seed=5,
        fields=MC_FIELDS,
        design=design,
        grid={"controller": ["dsc", "no-line-compensation"]},
    )
    df = sweep(mc, **FAST)
    samples = mc.samples()
    assert len(df) == 16 and df["sample"].tolist() == list(range(8)) * 2
    for name in MC_FIELDS:
        assert np.array_equal(df[name].to_numpy(), np.tile(samples[name], 2))
    for row in df.iloc[[1, 12]].itertuples():
        params = pneumri.PlantParams(b=row.b, F_f=row.F_f, p_b=row.p_b)
        direct = pneumri.simulate(
            "sine", controller=row.controller, params=params, duration=0.3, record=False
        ).metrics
        assert row.rms_error == direct["rms_error"]
    d = mc.to_dict()
    grid = d.pop("grid")
    assert_same(sweep({"monte_carlo": d, "grid": grid}, **FAST), df)
    out = tmp_path / "qmc"
    first = sweep(mc, out=str(out), chunk_size=4, **FAST)
    assert_same(first, df)
    assert_same(sweep(mc, out=str(out), chunk_size=4, **FAST), df)
    other = MonteCarlo(
        count=8, seed=5, fields=MC_FIELDS, grid={"controller": ["dsc", "no-line-compensation"]}
    )
    with pytest.raises(ParameterError):
        sweep(other, out=str(out), chunk_size=4, **FAST)
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(
        f"""
[simulate]
reference = "sine"
duration = 0.3
[monte_carlo]
count = 8
seed = 5
design = "{design}"
[monte_carlo.fields]
b = ["uniform", 0, 15]
F_f = ["log-uniform", 0.5, 5]
p_b = ["normal", 3e5, 1e4]
[grid]
controller = ["dsc", "no-line-compensation"]
"""
    )
    space, kwargs, _ = sweep_mod.load_config(cfg)
    assert_same(sweep(space, **kwargs), df)


def test_failed_run_is_recorded_not_fatal():
    df = sweep({"m": [0.32, 1e-6, 0.5]}, chunk_size=3, **FAST)
    assert df["error"].isna().tolist() == [True, False, True]
    assert "SimulationError" in df.loc[1, "error"] and "non-finite" in df.loc[1, "error"]
    assert all(math.isnan(df.loc[1, m]) for m in METRICS)
    assert df.loc[1, "steps"] < 300
    direct = pneumri.simulate("sine", params={"m": 0.5}, duration=0.3, record=False).metrics
    assert df.loc[2, "rms_error"] == direct["rms_error"]


def test_keep_traces_by_id_and_predicate():
    df = sweep(SPACE, keep_traces=[1, 4], **FAST)
    traces = df.attrs["traces"]
    assert sorted(traces) == [1, 4]
    direct = pneumri.simulate(
        "sine", controller="no-line-compensation", params={"b": 2.0}, duration=0.3
    )
    assert np.array_equal(traces[1].trace, direct.trace)
    assert traces[1].controller == "no-line-compensation"
    assert traces[1].metrics["rms_error"] == df.loc[1, "rms_error"]
    # Kept runs have the same metrics as unrecorded ones; attrs are shared, not copied.
    assert_same(df, sweep(SPACE, **FAST))
    assert df.copy().attrs["traces"] is traces
    df2 = sweep(SPACE, keep_traces=lambda r: r["controller"] == "dsc" and r["b"] > 5, **FAST)
    assert sorted(df2.attrs["traces"]) == [2, 4]


# --------------------------------------------------------------------------- out, resume


def chunk_files(out: Path):
    return sorted(out.glob("chunk-*.parquet"))


class CountingRunChunk:
    def __init__(self, monkeypatch):
        self.runs = 0
        self._real = sweep_mod.executors.run_chunk
        monkeypatch.setattr(sweep_mod.executors, "run_chunk", self)

    def __call__(self, runs, keep=(), workers=None):
        self.runs += len(runs)
        return self._real(runs, keep, workers)


def test_out_streams_chunks_and_resumes_after_deleting_chunks(tmp_path, monkeypatch):
    out = tmp_path / "sweep"
    space = {"b": [1.0, 4.0, 8.0, 12.0, 15.0], "controller": ["dsc", "no-line-compensation"]}
    reference = sweep(space, **FAST)
    first = sweep(space, out=out, chunk_size=3, **FAST)
    assert_same(first, reference)
    files = chunk_files(out)
    assert [f.name for f in files] == [f"chunk-{k:06d}.parquet" for k in range(4)]
    assert (out / "_sweep.json").exists()
    assert not list(out.glob(".*tmp"))
    # The directory reads back as one table.
    on_disk = pd.read_parquet(out).sort_values("run_id").reset_index(drop=True)
    assert on_disk["rms_error"].tolist() == reference["rms_error"].tolist()

    files[1].unlink()
    files[3].unlink()
    counter = CountingRunChunk(monkeypatch)
    resumed = sweep(space, out=out, **FAST)  # the chunk size comes from the manifest
    assert counter.runs == 3 + 1  # chunks 1 (runs 3-5) and 3 (run 9) only
    assert_same(resumed, reference)
    again = sweep(space, out=out, **FAST)
    assert counter.runs == 4  # nothing left to compute
    assert_same(again, reference)


def test_kept_traces_of_finished_chunks_are_rerun_on_resume(tmp_path, monkeypatch):
    out = tmp_path / "sweep"
    sweep(SPACE, out=out, chunk_size=2, **FAST)
    chunk_files(out)[2].unlink()  # runs 4, 5
    counter = CountingRunChunk(monkeypatch)
    df = sweep(SPACE, out=out, keep_traces=[0, 5], **FAST)
    assert counter.runs == 2 + 1  # chunk 2, then run 0 alone for its trace
    assert sorted(df.attrs["traces"]) == [0, 5]
    direct = pneumri.simulate("sine", controller="dsc", params={"b": 2.0}, duration=0.3)
    assert np.array_equal(df.attrs["traces"][0].trace, direct.trace)


class InterruptAfter(cf.Executor):
    """Runs chunks inline; the (n+1)-th submission raises KeyboardInterrupt (Ctrl-C)."""

    _max_workers = 1

    def __init__(self, n):
        self.n, self.calls = n, 0

    def submit(self, fn, /, *args, **kwargs):
        self.calls += 1
        if self.calls > self.n:
            raise KeyboardInterrupt
        fut = cf.Future()
        fut.set_result(fn(*args, **kwargs))
        return fut


def test_resume_after_interruption(tmp_path, monkeypatch):
    out = tmp_path / "sweep"
    space = {"b": [1.0, 4.0, 8.0, 12.0], "controller": ["dsc", "no-line-compensation"]}
    reference = sweep(space, **FAST)
    with pytest.raises(SweepInterrupted) as info:
        sweep(space, out=out, chunk_size=2, executor=InterruptAfter(2), **FAST)
    exc = info.value
    assert isinstance(exc, KeyboardInterrupt)
    assert (exc.done, exc.total) == (4, 8)
    assert "resume" in str(exc) and str(out) in str(exc)
    assert len(chunk_files(out)) == 2
    assert_same(exc.partial, reference.iloc[:4])
    counter = CountingRunChunk(monkeypatch)
    resumed = sweep(space, out=out, **FAST)
    assert counter.runs == 4
    assert_same(resumed, reference)


def test_ctrl_c_on_the_cli_then_resume(tmp_path):
    """A real SIGINT to ``pneumri sweep``: finished chunks stay, the rerun completes. The
    sweep (256 runs in 64 chunks, about a second on one worker) must outlast the signal,
    which is sent as soon as the first chunk is on disk."""
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(
        '[simulate]\nreference = "sine"\nduration = 10.0\n'
        "[grid]\nb = [" + ", ".join(str(0.05 * i) for i in range(256)) + "]\n"
        '[sweep]\nout = "res"\nchunk_size = 4\nworkers = 1\nprogress = false\n'
    )
    out = tmp_path / "res"
    # A foreground CLI's SIGINT: a test runner started in the background (as `cmd &` in a
    # script) ignores SIGINT and its children inherit that; the child undoes it before the
    # CLI starts (Python then raises KeyboardInterrupt on SIGINT, as in a terminal).
    cli = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "from pneumri.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", cli, "sweep", str(cfg)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not chunk_files(out) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "resume" in err
    done = len(chunk_files(out))
    assert 1 <= done < 64
    rerun = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "sweep", str(cfg)],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert rerun.returncode == 0, rerun.stderr
    assert len(chunk_files(out)) == 64
    space, kwargs, _ = sweep_mod.load_config(cfg)
    resumed = sweep(space, out=out, **kwargs)
    assert_same(resumed, sweep(space, **kwargs))


def test_refuses_an_out_holding_another_sweep(tmp_path):
    out = tmp_path / "sweep"
    sweep({"b": [1.0, 2.0]}, out=out, **FAST)
    with pytest.raises(ParameterError, match="different sweep"):
        sweep({"b": [1.0, 3.0]}, out=out, **FAST)
    with pytest.raises(ParameterError, match="different sweep"):
        sweep({"b": [1.0, 2.0]}, out=out, reference="sine", duration=0.4)
    with pytest.raises(ParameterError, match="chunk_size"):
        sweep({"b": [1.0, 2.0]}, out=out, chunk_size=1, **FAST)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ParameterError, match="empty directory"):
        sweep({"b": [1.0]}, out=other, **FAST)
    # Another pneumri build wrote it: refused, its results could differ.
    manifest = out / "_sweep.json"
    text = manifest.read_text()
    manifest.write_text(text.replace(sweep_mod.build_id(), "0123456789abcdef"))
    with pytest.raises(ParameterError, match="another pneumri build"):
        sweep({"b": [1.0, 2.0]}, out=out, **FAST)
    manifest.write_text(text)
    sweep({"b": [1.0, 2.0]}, out=out, **FAST)
    # A chunk that does not belong to the manifest's sweep is refused, not mixed in.
    third = tmp_path / "third"
    sweep({"b": [1.0, 2.0]}, out=third, chunk_size=1, **FAST)
    # A chunk that is not the one the manifest's digest names is recomputed, with a warning.
    want = sweep({"b": [1.0, 2.0]}, out=third, **FAST)
    os.replace(third / "chunk-000001.parquet", third / "chunk-000000.parquet")
    with pytest.warns(UserWarning, match="digest"):
        got = sweep({"b": [1.0, 2.0]}, out=third, **FAST)
    pd.testing.assert_frame_equal(got, want)


# --------------------------------------------------------------------------- executors


def test_thread_pool_executor_equals_local():
    reference = sweep(SPACE, **FAST)
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        df = sweep(SPACE, executor=pool, workers=1, chunk_size=2, **FAST)
    assert_same(df, reference)


class OtherBuildExecutor(cf.Executor):
    """Runs chunks inline and reports them as computed by another pneumri build."""

    def submit(self, fn, /, *args, **kwargs):
        fut = cf.Future()
        fut.set_result(("0123456789abcdef", fn(*args, **kwargs)[1]))
        return fut


def test_refuses_results_of_another_build():
    with pytest.raises(RuntimeError, match="another pneumri build"):
        sweep(SPACE, executor=OtherBuildExecutor(), **FAST)


def test_process_pool_executor_equals_local():
    reference = sweep(SPACE, **FAST)
    with cf.ProcessPoolExecutor(max_workers=2) as pool:
        df = sweep(SPACE, executor=pool, workers=1, chunk_size=3, keep_traces=[5], **FAST)
    assert_same(df, reference)
    assert df.attrs["traces"][5].trace.shape[1] == 300


def test_dask_local_cluster_equals_local(tmp_path):
    distributed = pytest.importorskip("distributed")
    space = {"b": [2.0, 6.0, 10.0, 14.0], "controller": ["dsc", "no-line-compensation"]}
    reference = sweep(space, **FAST)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        df = sweep(space, executor=client.get_executor(), workers=1, chunk_size=3, **FAST)
        assert_same(df, reference)
        streamed = sweep(
            space, out=tmp_path / "d", executor=client.get_executor(), chunk_size=3, **FAST
        )
        assert_same(streamed, reference)


def test_ray_adapter_with_a_stand_in_ray(monkeypatch):
    """RayExecutor against a stand-in ``ray`` module with Ray's API shape
    (``ray.remote(f).remote(...)`` -> ObjectRef, ``ObjectRef.future()``, ``ray.cancel``)."""
    import types

    pool = cf.ThreadPoolExecutor(max_workers=2)
    cancelled = []

    class ObjectRef:
        def __init__(self, fut):
            self._fut = fut

        def future(self):
            return self._fut

    class RemoteFunction:
        def __init__(self, fn):
            self._fn = fn

        def remote(self, *args, **kwargs):
            return ObjectRef(pool.submit(self._fn, *args, **kwargs))

    def remote(*args, **options):
        if args and callable(args[0]):
            return RemoteFunction(args[0])
        return RemoteFunction

    fake = types.SimpleNamespace(remote=remote, cancel=cancelled.append)
    monkeypatch.setitem(sys.modules, "ray", fake)
    reference = sweep(SPACE, **FAST)
    for executor in (sweep_mod.RayExecutor(), sweep_mod.RayExecutor(num_cpus=1)):
        assert_same(sweep(SPACE, executor=executor, chunk_size=2, **FAST), reference)
    pool.shutdown()


# --------------------------------------------------------------------------- CLI, example


def test_cli_sweep_toml(tmp_path):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(
        """
[simulate]
reference = "periodic-4s"
duration = 0.5
[simulate.params]
b = 8.0
[grid]
L_l = [4.0, 12.0]
controller = ["dsc", "no-line-compensation"]
[sweep]
out = "results"
progress = false
"""
    )
    csv = tmp_path / "table.csv"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pneumri.cli",
            "sweep",
            str(cfg),
            "--csv",
            str(csv),
            "--workers",
            "2",
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert "4 runs" in run.stdout and "no-line-compensation" in run.stdout
    assert len(chunk_files(tmp_path / "results")) == 1
    table = pd.read_csv(csv)
    assert len(table) == 4
    for row in table.itertuples():
        direct = pneumri.simulate(
            "periodic-4s",
            controller=row.controller,
            params={"b": 8.0, "L_l": row.L_l},
            duration=0.5,
            record=False,
        ).metrics
        assert row.max_abs_error == pytest.approx(direct["max_abs_error"], rel=1e-15)
    bad = tmp_path / "bad.toml"
    bad.write_text('[grid]\nlength = [1.0]\n[simulate]\nreference = "sine"\n')
    run = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "sweep", str(bad)],
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert "length" in run.stderr and "L_l" in run.stderr


def test_example_toml_loads():
    space, kwargs, options = sweep_mod.load_config(ROOT / "examples" / "sweep_line_length.toml")
    assert len(space["grid"]["L_l"]) == 10 and min(space["grid"]["L_l"]) == 2.0
    assert max(space["grid"]["L_l"]) == 20.0
    assert kwargs == {"reference": "sine", "duration": 10.0}
    assert options == {"progress": False}


def test_line_length_example(tmp_path):
    pytest.importorskip("matplotlib")
    run = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "line_length_sweep.py"),
            "--out",
            str(tmp_path),
            "--duration",
            "6",
            "--no-progress",
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    png = tmp_path / "line_length_steady_error.png"
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 20_000
    table = pd.read_csv(tmp_path / "line_length.csv")
    assert len(table) == 10
    assert table["L_l_m"].tolist() == pytest.approx(np.linspace(2, 20, 10).tolist())
    direct = pneumri.simulate(
        "sine", controller="no-line-compensation", params={"L_l": 20.0}, duration=6.0, record=False
    ).metrics
    assert table["steady_nolc_mm"].iloc[-1] == pytest.approx(direct["steady_error"] * 1e3)
    assert "with line compensation" in run.stdout and "without line compensation" in run.stdout


# --- corrupted chunks, names, validation, resume and hashing --------------------------


def _field(exc_info) -> str:
    return exc_info.value.field


def _small_sweep(out, **kw):
    return pneumri.sweep(
        {"b": [5.0, 8.0, 11.0, 14.0]},
        reference="sine",
        duration=0.3,
        out=out,
        chunk_size=2,
        progress=False,
        **kw,
    )


def test_a_corrupted_chunk_is_recomputed_with_a_warning(tmp_path):
    out = tmp_path / "s"
    want = _small_sweep(out)
    chunk = out / "chunk-000000.parquet"
    data = bytearray(chunk.read_bytes())
    rng = np.random.default_rng(0)
    for at in rng.integers(0, len(data), 20).tolist():
        bad = bytearray(data)
        bad[at] ^= 0xFF
        chunk.write_bytes(bytes(bad))
        with pytest.warns(UserWarning, match="digest"):
            got = _small_sweep(out)
        pd.testing.assert_frame_equal(got, want)
        assert chunk.read_bytes() == bytes(data)  # recomputed and rewritten
    manifest = json.loads((out / "_sweep.json").read_text())
    assert set(manifest["chunks"]) == {"0", "1"}


def test_an_out_with_a_non_utf8_name_is_refused(tmp_path):
    out = os.fsdecode(bytes(tmp_path) + b"/bad\xff")
    with pytest.raises(ParameterError) as e:
        _small_sweep(out)
    assert _field(e) == "out"


def test_sweep_validation_sees_every_parameter():
    """p_0 swept against a supply_sag fault: refused before anything runs."""
    with pytest.raises(ParameterError, match="supply_sag"):
        pneumri.sweep(
            {"p_0": [1.0e5, 1.2e5]},
            reference="sine",
            duration=0.2,
            faults={"supply_sag": (0.05, 0.1, 1.1e5)},
            progress=False,
        )


@pytest.mark.parametrize(
    "kw",
    [
        {"count": 0},
        {"count": -3},
        {"fields": {"b": ("cauchy", 0, 1)}},
        {"fields": {"b": ("uniform", 2.0, 2.0)}},
        {"fields": {"b": ("normal", 0.0, 1.0, 50.0, 60.0)}},
        {"fields": {"b": ("uniform", -1e308, 1e308)}},
        {"fields": {"b": ("normal", 0.0, 1e308)}},
    ],
)
def test_monte_carlo_refuses_what_it_cannot_sample(kw):
    args = {"count": 4, "seed": 1, "fields": {"b": ("uniform", 0, 1)}, **kw}
    with pytest.raises(ParameterError):
        MonteCarlo(**args)


def test_resume_cleans_leftovers_of_killed_runs(tmp_path):
    out = tmp_path / "s"
    out.mkdir()
    dead = 2**22 + 12345  # above the default pid_max: no such process
    (out / f"._sweep.json.{dead}.0123abcd.tmp").write_bytes(b"{")
    want = _small_sweep(out)  # a killed first manifest write does not block the sweep
    (out / f".chunk-000001.parquet.{dead}.89abcdef.tmp").write_bytes(b"PAR1")
    mine = out / f".chunk-000001.parquet.{os.getpid()}.89abcdef.tmp"
    mine.write_bytes(b"PAR1")  # a live process's temp file is not touched
    got = _small_sweep(out)
    pd.testing.assert_frame_equal(got, want)
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["_sweep.json", "chunk-000000.parquet", "chunk-000001.parquet",
                            mine.name])  # fmt: skip


def test_the_default_integrator_spelled_out_hashes_as_none(tmp_path):
    out = tmp_path / "s"
    want = _small_sweep(out)
    for spelled in (("rk4-adaptive",), ("rk4-adaptive", 2.0, 1, 200), "rk4-adaptive"):
        got = _small_sweep(out, integrator=spelled)
        pd.testing.assert_frame_equal(got, want)
    with pytest.raises(ParameterError):
        _small_sweep(out, integrator=("rk4-fixed", 4))
