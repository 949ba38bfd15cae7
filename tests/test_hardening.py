"""Reliability, round two (issue 15): one test per class of failure. No input kills, hangs
or silently misleads; a corrupted or foreign file is never taken for data."""

from __future__ import annotations

import json
import math
import os
import pickle
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import pneumri
from pneumri import (
    Controller,
    MonteCarlo,
    ParameterError,
    Plant,
    PlantParams,
    Reference,
    SimulationError,
    simulate,
    simulate_many,
)

pd = pytest.importorskip("pandas")


def _field(exc_info) -> str:
    return exc_info.value.field


# ------------------------------------------------------------------ crashes and hangs


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: simulate("sine", duration=1e6), "duration"),
        (lambda: simulate("sine", dt=1e-9, duration=1e3), "duration"),
        (lambda: simulate("sine", dt=5e-324, duration=1.0), "duration"),
        (lambda: simulate("sine", dt=5e-324, duration=1.0, record=False), "duration"),
        (lambda: Reference("sine").sample(duration=1e6, dt=1e-9), "duration"),
        (lambda: Reference("sine").sample(dt=0), "dt"),
        (
            lambda: simulate_many(
                [{"reference": "sine", "duration": 0.01}, {"reference": "sine", "duration": 1e6}]
            ),
            "duration",
        ),
        (
            lambda: pneumri.sweep(
                {"b": [1.0, 2.0]}, reference="sine", duration=1e6, keep_traces=True, progress=False
            ),
            "keep_traces",
        ),
    ],
)
def test_sizes_are_checked_before_allocating(call, field):
    """Too many steps or a trace larger than the memory: a ParameterError naming the
    field, before anything is allocated (the process survives: this test runs)."""
    with pytest.raises(ParameterError) as e:
        call()
    assert field in _field(e)


def test_workers_are_bounded_by_the_work():
    runs = [{"reference": "sine", "duration": 0.05}] * 3
    t0 = time.perf_counter()
    many = simulate_many(runs, workers=10**6)
    assert time.perf_counter() - t0 < 30
    one = simulate("sine", duration=0.05)
    assert all(np.array_equal(r.trace, one.trace) for r in many)
    for bad in (2**64, 0, -1, True, 2.0, "2"):
        with pytest.raises(ParameterError) as e:
            simulate_many(runs, workers=bad)
        assert _field(e) == "workers"


_SIGINT_SCRIPT = """
import sys, time, pneumri
print("ready", flush=True)
t0 = time.perf_counter()
try:
    pneumri.{call}
except KeyboardInterrupt:
    print("interrupted", time.perf_counter() - t0, flush=True)
    sys.exit(0)
print("finished", flush=True)
"""


@pytest.mark.parametrize(
    "call",
    [
        'simulate("sine", duration=1e5, record=False)',
        'simulate_many([dict(reference="sine", duration=1e5, record=False)] * 4, workers=2)',
    ],
)
def test_ctrl_c_stops_a_long_run(call):
    """SIGINT during a long Rust call raises KeyboardInterrupt within half a second (the
    bound checked here is generous: 10 s for a run of minutes)."""
    p = subprocess.Popen(
        [sys.executable, "-c", _SIGINT_SCRIPT.format(call=call)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stdout.readline().strip() == "ready"
    time.sleep(1.0)
    sent = time.perf_counter()
    p.send_signal(signal.SIGINT)
    try:
        out, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert time.perf_counter() - sent < 10, (out, err)
    assert out.startswith("interrupted"), (out, err)


# ------------------------------------------------------------------ data that is not what it claims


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


def test_controller_restore_checks_kind_dt_format_and_finiteness():
    c = Controller(controller="dsc")
    good = c.state_bytes()
    with pytest.raises(ParameterError, match="no-line-compensation|dsc"):
        Controller(controller="no-line-compensation").restore(good)
    with pytest.raises(ParameterError, match="dt"):
        Controller(controller="dsc", dt=2e-3).restore(good)
    old = b"PNEUCS02" + good[8:]
    with pytest.raises(ParameterError, match="no longer read"):
        c.restore(old)
    nan = bytearray(good)
    at = 8 + 8 * (4 + 13)  # b_hat
    nan[at : at + 8] = np.float64(np.nan).tobytes()
    with pytest.raises(ParameterError) as e:
        c.restore(bytes(nan))
    assert _field(e) == "checkpoint.b_hat"
    c.restore(good)  # unchanged and still usable
    assert math.isfinite(c.step(-0.0625, 2.8e5, -0.0625, 0.0))
    with pytest.raises(ParameterError):
        c.restore("not bytes")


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
    "call, field",
    [
        (lambda: simulate("sine", controller="no-line-compensation", observer_init=3e5),
         "observer_init"),
        (lambda: Controller(controller="no-line-compensation", observer_init=3e5),
         "observer_init"),
        (lambda: simulate("sine", integrator=("rk4-fixed", 2.7)), "integrator"),
        (lambda: simulate("sine", hifi={"n_segments": 10}), "hifi"),
        (lambda: simulate("sine", plant="high-fidelity", integrator=("etd4-adaptive",)),
         "integrator"),
        (lambda: pneumri.open_loop([5.0], hifi={"n_segments": 10}), "hifi"),
        (lambda: pneumri.Plant(hifi={"n_segments": 10}), "hifi"),
    ],
)  # fmt: skip
def test_arguments_that_would_be_ignored_are_refused(call, field):
    with pytest.raises(ParameterError) as e:
        call()
    assert _field(e) == field


def test_the_default_observer_init_with_the_comparison_controller_is_fine():
    r = simulate("sine", controller="no-line-compensation", duration=0.1, observer_init=2e5)
    assert math.isfinite(r.metrics["max_abs_error"])


def test_fault_flags_exports_every_flag():
    flags = pneumri.FAULT_FLAGS
    assert len(flags) == 7
    assert sorted(flags.values()) == [1, 2, 4, 8, 16, 32, 64]


def test_plant_params_line_geometry_is_consistent_and_immutable():
    for kw, field in (({"V_l": 1.0, "L_l": 5.0}, "V_l"), ({"A_l": 1e-6, "D_l": 0.004}, "A_l")):
        with pytest.raises(ParameterError) as e:
            PlantParams(**kw)
        assert _field(e) == field
    p = PlantParams(L_l=5.0)
    assert not hasattr(p, "__setstate__") or _setstate_refused(p)
    q = pickle.loads(pickle.dumps(p))
    assert q == p and q.V_l == p.V_l
    g = pneumri.DscGains(k1=50.0)
    assert pickle.loads(pickle.dumps(g)) == g


def _setstate_refused(p) -> bool:
    before = p.to_dict()
    try:
        p.__setstate__({"b": 3.0, "m": -1.0})
    except (AttributeError, TypeError, ParameterError):
        pass
    return p.to_dict() == before


# ------------------------------------------------------------------ batches and sweeps


def test_simulate_many_can_return_errors_in_place():
    runs = [
        {"reference": "sine", "duration": 0.1},
        {"reference": "sine", "duration": 0.1, "params": {"p_s": 1.1e5}},
        {"reference": "sine", "duration": -1.0},
        {"reference": "sine", "duration": 0.1, "controller": "no-line-compensation"},
    ]
    with pytest.raises(ParameterError):
        simulate_many(runs)
    res = simulate_many(runs, errors="return")
    assert len(res) == 4
    assert isinstance(res[0], pneumri.SimulationResult)
    assert isinstance(res[1], (ParameterError, SimulationError)) and res[1].run == 1
    assert isinstance(res[2], ParameterError) and res[2].run == 2
    assert np.array_equal(res[0].trace, simulate("sine", duration=0.1).trace)
    assert np.array_equal(
        res[3].trace, simulate("sine", duration=0.1, controller="no-line-compensation").trace
    )
    with pytest.raises(ParameterError):
        simulate_many(runs, errors="ignore")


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


# ------------------------------------------------------------------ errors of the wrong kind


class _Reenter:
    def __init__(self, ctrl):
        self.ctrl = ctrl

    def __float__(self):
        self.ctrl.step(-0.0625, 2.8e5, -0.0625, 0.0)
        return -0.0625


WRONG_KIND = [
    ("Controller(dt='1e-3')", lambda: Controller(dt="1e-3"), "dt"),
    ("Controller(dt=None-like)", lambda: Controller(dt=[1e-3]), "dt"),
    ("Controller(controller=1)", lambda: Controller(controller=1), "controller"),
    ("Controller(model={})", lambda: Controller(model={"L_l": 5.0}), "model"),
    ("Controller(gains=1)", lambda: Controller(gains=1), "gains"),
    ("Controller(strict=1)", lambda: Controller(strict=1), "strict"),
    ("Controller(observer_init='x')", lambda: Controller(observer_init="x"), "observer_init"),
    ("step(x=None)", lambda: Controller().step(None, 2e5, 0.0, 0.0), "x"),
    ("step(p='1')", lambda: Controller().step(0.0, "1", 0.0, 0.0), "p"),
    ("step(x_d=10**400)", lambda: Controller().step(0.0, 2e5, 10**400, 0.0), "x_d"),
    ("step(ddx_d=[])", lambda: Controller().step(0.0, 2e5, 0.0, 0.0, []), "ddx_d"),
    ("Plant(state0=array 3)", lambda: Plant(state0=np.array([0.0, 0.0, 3e5])), "state0"),
    ("Plant(state0='abcd')", lambda: Plant(state0="abcd"), "state0.x"),
    ("Plant(dt='x')", lambda: Plant(dt="x"), "dt"),
    ("Plant(params=1)", lambda: Plant(params=1), "params"),
    ("Plant.step(None)", lambda: Plant().step(None), "u"),
    ("Plant.restore(1)", lambda: Plant().restore(1), "checkpoint"),
    ("duration=10**400", lambda: simulate("sine", duration=10**400), "duration"),
    ("duration='1'", lambda: simulate("sine", duration="1"), "duration"),
    ("dt=10**400", lambda: simulate("sine", dt=10**400), "dt"),
    ("observer_init=None", lambda: simulate("sine", observer_init=None), "observer_init"),
    ("record='no'", lambda: simulate("sine", record="no"), "record"),
    ("integrator=()", lambda: simulate("sine", integrator=()), "integrator"),
    ("integrator=[[]]", lambda: simulate("sine", integrator=[[]]), "integrator"),
    ("integrator=('rk4-fixed', 10**400)", lambda: simulate("sine", integrator=("rk4-fixed", 10**400)), "integrator"),
    ("workers=2**64", lambda: simulate_many([{"reference": "sine"}], workers=2**64), "workers"),
    ("runs=None", lambda: simulate_many(None), "runs"),
    ("runs=[1]", lambda: simulate_many([1]), "runs[0]"),
    ("sample(dt=0)", lambda: Reference("sine").sample(dt=0), "dt"),
    ("sample(dt='x')", lambda: Reference("sine").sample(dt="x"), "dt"),
    ("sample(duration=nan)", lambda: Reference("sine").sample(duration=float("nan")), "duration"),
    ("tune(budget=0)", lambda: pneumri.tune.tune(budget=0, progress=False), "budget"),
    ("tune(population=0)", lambda: pneumri.tune.tune(population=0, progress=False), "population"),
    ("tune(parents=0)", lambda: pneumri.tune.tune(parents=0, progress=False), "parents"),
    ("tune(sigma0=nan)", lambda: pneumri.tune.tune(sigma0=float("nan"), progress=False), "sigma0"),
    ("tune(targets=0)", lambda: pneumri.tune.tune(targets={"sine": (0.0, 0.0)}, references=["sine"], progress=False), "targets.sine"),
    ("tune(space=bad)", lambda: pneumri.tune.tune(space={"nosuch": (1, 2)}, progress=False), "space.nosuch"),
    ("evaluate(targets=0)", lambda: pneumri.tune.evaluate(pneumri.DscGains(), targets={"sine": (1e-3, 0)}, references=["sine"]), "targets.sine"),
    ("PlantParams(L_l=10**400)", lambda: PlantParams(L_l=10**400), "L_l"),
    ("DscGains.preset(1)", lambda: pneumri.DscGains.preset(1), "preset"),
    ("open_loop(dt='x')", lambda: pneumri.open_loop([5.0], dt="x"), "dt"),
    ("open_loop(state0=['a'] * 4)", lambda: pneumri.open_loop([5.0], state0=["a"] * 4), "state0"),
    ("MonteCarlo(count=2.0)", lambda: MonteCarlo(count=2.0, seed=0, fields={"b": ("uniform", 0, 1)}), "monte_carlo.count"),
    ("sweep(workers=2**64)", lambda: pneumri.sweep({"b": [1.0]}, reference="sine", workers=2**64), "workers"),
    ("sweep(out=1)", lambda: pneumri.sweep({"b": [1.0]}, reference="sine", out=1, progress=False), "out"),
]  # fmt: skip


@pytest.mark.parametrize("name, call, field", WRONG_KIND, ids=[w[0] for w in WRONG_KIND])
def test_bad_values_raise_parameter_error_naming_the_field(name, call, field):
    with pytest.raises(ParameterError) as e:
        call()
    assert _field(e) == field, str(e.value)


def test_valid_numpy_scalars_are_accepted():
    a = simulate("sine", duration=np.float32(0.25), dt=np.float64(1e-3))
    b = simulate("sine", duration=0.25)
    assert np.array_equal(a.trace, b.trace)
    c = Controller(controller="dsc", dt=np.float32(0.5) * 2e-3 / np.float32(1.0))
    assert math.isfinite(c.step(np.float32(-0.06), np.int64(280000), -0.0625, 0.0))


def test_a_reentrant_step_runs_in_order_not_already_borrowed():
    """An argument whose __float__ steps the same controller: the arguments are converted
    first, so the inner step runs, then the outer one; no 'Already borrowed'."""
    c = Controller(controller="dsc")
    u = c.step(_Reenter(c), 2.8e5, -0.0625, 0.0)
    assert math.isfinite(u) and c.state["steps"] == 2


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "pneumri.cli", *args],
        check=False,
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "{nonutf8}"],
        ["sweep", "{wrongtypes}"],
        ["sweep", "{wrongtable}"],
        ["sweep", "{good}", "--out", "/proc/nonexistent/out"],
        ["sweep", "{good}", "--csv", "/proc/nonexistent/t.csv"],
        ["tune", "--param", "L_l", "--budget", "1"],
        ["tune", "--param", "nosuch=1", "--budget", "1"],
        ["tune", "--budget", "1", "--out", "/proc/nonexistent/g.json"],
        ["tune", "--budget", "x"],
        ["simulate", "sine", "--duration", "1e400"],
    ],
)
def test_cli_prints_one_line_and_exits_2(tmp_path, argv):
    good = '[simulate]\nreference = "sine"\nduration = 0.1\n[grid]\nb = [1.0]\n'
    contents = {
        "nonutf8": b"[grid]\nb = [1.0]\n# \xff\xfe\n",
        "good": good.encode(),
        "wrongtypes": b'[grid]\nb = [1.0]\n[sweep]\nworkers = "2"\nout = 3\n',
        "wrongtable": b"simulate = 3\n[grid]\nb = [1.0]\n",
    }
    files = {}
    for name, data in contents.items():
        files[name] = tmp_path / f"{name}.toml"
        files[name].write_bytes(data)
    argv = [a.format(**{k: str(v) for k, v in files.items()}) for a in argv]
    r = _cli(*argv, cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_a_sampled_reference_whose_differences_overflow_is_refused():
    """Found by the fuzz test: positions near the float range give infinite finite
    differences; the reference is refused naming the derivative, not sampled as inf."""
    with pytest.raises(ParameterError) as e:
        pneumri.Reference.from_arrays(np.array([0.0, 1e-3]), [0.0, 1.797693134862316e305])
    assert e.value.field.startswith("dx_d")
