"""Reliability: faults a rig sees, strict mode, checkpoints, determinism, soak, and random
inputs (hypothesis)."""

from __future__ import annotations

import math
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
    MeasurementError,
    MonteCarlo,
    ParameterError,
    Plant,
    PlantParams,
    Reference,
    simulate,
    simulate_many,
)

DT = 1e-3


def window_max(res, t0, t1):
    sel = (res.t >= t0) & (res.t < t1)
    return float(np.max(np.abs(res.x[sel] - res.x_d[sel])))


@pytest.fixture(scope="module")
def clean():
    return pneumri.simulate("sine", duration=12.0)


# --- faults as scenario options -------------------------------------------------------


def _recovers(res, clean, t_end, factor=1.5):
    """Two seconds after the fault ends the error is back to the clean run's."""
    after = window_max(res, t_end + 2.0, 12.0)
    ref = window_max(clean, t_end + 2.0, 12.0)
    assert after <= factor * ref + 3e-4, (after, ref)


@pytest.mark.parametrize("start", [5.5, 6.0])
def test_position_dropout_is_bounded_and_recovers(clean, start):
    # The reading freezes for 0.2 s, at full speed mid-stroke (5.5 s) or at the bottom
    # reversal (6.0 s). The controller flags the frozen sensor after stale_time and holds
    # the valve neutral until the reading moves again.
    end = start + 0.2
    res = pneumri.simulate("sine", duration=12.0, faults={"dropout": (start, end)})
    assert np.all(np.isfinite(res.trace))
    stale_steps = round(pneumri.DscGains().stale_time / DT)
    expected = round(0.2 / DT) - stale_steps
    # (At the reversal the count starts once the reference moves faster than 5 mm/s.)
    assert expected - 20 <= res.metrics["fault_steps"] <= expected + 1, res.metrics["fault_steps"]
    # Once flagged, the valve stays neutral until the reading moves again.
    neutral = np.flatnonzero(res.u[(res.t >= start) & (res.t < end)] == 5.0)
    assert neutral.size == res.metrics["fault_steps"]
    assert np.all(np.diff(neutral) == 1), "one contiguous neutral stretch"
    # Bounded: no worse than the reference's own travel during the dropout (max speed
    # 0.196 m/s) plus the clean error; with the valve neutral the piston coasts to rest.
    travel = np.max(np.abs(np.diff(res.x_d[(res.t >= start) & (res.t < end)]))) / DT * 0.2
    assert window_max(res, start, end + 1.0) < travel + 0.2 * 0.2 + 5e-3
    assert np.all(np.abs(res.x) < 0.075)
    _recovers(res, clean, end)


def test_supply_sag_is_bounded_and_recovers(clean):
    res = pneumri.simulate("sine", duration=12.0, faults={"supply_sag": (5.0, 7.0, 4e5)})
    assert np.all(np.isfinite(res.trace))
    # With 4 bar the chamber can still reach the pressures the sine needs (< 3.5 bar):
    # the controller is not told, but the feedback absorbs it.
    assert window_max(res, 5.0, 7.0) < 3 * window_max(clean, 5.0, 7.0)
    assert res.p_l[(res.t >= 5.1) & (res.t < 7.0)].max() < 4e5 + 1e3
    _recovers(res, clean, 7.0)


@pytest.mark.parametrize("start", [5.5, 6.0])
def test_stuck_valve_is_bounded_and_recovers(clean, start):
    res = pneumri.simulate("sine", duration=12.0, faults={"valve_stuck": (start, start + 0.1)})
    sel = (res.t >= start) & (res.t < start + 0.1)
    assert np.all(res.u[sel] == res.u[sel][0]), "the valve must hold its voltage"
    # 0.1 s of a stuck spool: the error stays within centimetres, the piston off the stops.
    assert window_max(res, start, start + 1.1) < 30e-3
    assert np.all(np.abs(res.x) < 0.075)
    _recovers(res, clean, start + 0.1)


def test_sensor_step_disturbance_edges_only(clean):
    # Paper Fig. 9, shortened: +10 mm on the sensor over [4, 7) s. The true piston follows
    # the shifted reading (10 mm low), so the error seen through the sensor is what
    # recovers; after the step the true error is back to the clean run's.
    res = pneumri.simulate("sine", duration=12.0, faults={"sensor_step": (4.0, 7.0, 0.010)})
    sel = (res.t >= 5.0) & (res.t < 7.0)
    offset = np.mean(res.x[sel] - res.x_d[sel])
    assert abs(offset + 0.010) < 2e-3
    _recovers(res, clean, 7.0)


@pytest.mark.parametrize(
    "faults",
    [
        {"dropout": (1.0,)},
        {"supply_sag": (1.0, 2.0, -5.0)},
        {"valve_stuck": (2.0, 1.0)},
        {"sensor_step": (1.0, 2.0, float("nan"))},
        {"stuck": (1.0, 2.0)},
        "dropout",
    ],
)
def test_bad_fault_specs_are_refused(faults):
    with pytest.raises(ParameterError):
        pneumri.simulate("sine", duration=1.0, faults=faults)


# --- step API: fault flags, strict mode -----------------------------------------------


def test_faulty_measurement_commands_neutral_holds_and_recovers():
    c = Controller(controller="dsc")
    c.step(-0.0625, 2.8e5, -0.0625, 0.0)
    before = c.state
    for bad in [(math.nan, 2.8e5), (0.3, 2.8e5), (-0.06, -1.0), (-0.06, math.inf)]:
        assert c.step(*bad, -0.0625, 0.0) == 5.0
        assert c.fault != 0
        now = c.state
        for key in ("p_a_hat", "p_l_hat", "b_hat", "F_f_hat", "d_f_hat", "x2d", "sd", "zd"):
            assert now[key] == before[key], key
    assert c.step(-0.0625, 2.8e5, -0.0625, 0.0) != 5.0 or c.fault == 0
    assert c.fault == 0
    assert c.state["fault_count"] == 4
    flags = pneumri.FAULT_FLAGS
    c.step(math.nan, 2.8e5, 0.0, 0.0)
    assert c.fault & flags["X_NON_FINITE"]
    c.step(0.0, 2.8e5, math.nan, 0.0)
    assert c.fault & flags["REF_NON_FINITE"]


def test_strict_mode_raises():
    c = Controller(strict=True, controller="dsc")
    c.step(0.0, 2.8e5, 0.0, 0.0)
    with pytest.raises(MeasurementError) as exc:
        c.step(math.nan, 2.8e5, 0.0, 0.0)
    assert isinstance(exc.value, ValueError)
    assert exc.value.fault & pneumri.FAULT_FLAGS["X_NON_FINITE"]
    # Still usable afterwards.
    assert 0.0 <= c.step(0.0, 2.8e5, 0.0, 0.0) <= 10.0


# --- checkpoints ----------------------------------------------------------------------


def _loop(ctrl, plant, k0, k1, log):
    x, p_v = plant.measure()
    w = math.pi
    for k in range(k0, k1):
        t = k * DT
        u = ctrl.step(x, p_v, -0.0625 * math.cos(w * t), 0.0625 * w * math.sin(w * t),
                      0.0625 * w * w * math.cos(w * t))  # fmt: skip
        x, p_v = plant.step(u)
        log.append((u, x, p_v))


def _fresh():
    p_eq = PlantParams().rest_pressure()
    return Controller(controller="dsc"), Plant(state0=(-0.0625, 0.0, p_eq, p_eq))


@pytest.mark.parametrize("how", ["pickle", "bytes"])
def test_checkpoint_resume_is_bit_identical(how):
    whole = []
    c, p = _fresh()
    _loop(c, p, 0, 2500, whole)

    split = []
    c, p = _fresh()
    _loop(c, p, 0, 1111, split)
    if how == "pickle":
        c2, p2 = pickle.loads(pickle.dumps((c, p)))
    else:
        c2, p2 = _fresh()
        c2.restore(c.state_bytes())
        p2.restore(p.state_bytes())
    assert c2.state == c.state and p2.state == p.state and p2.t == p.t
    _loop(c2, p2, 1111, 2500, split)
    assert np.array_equal(np.array(whole), np.array(split))


def test_bad_checkpoint_bytes_are_refused():
    c, p = _fresh()
    with pytest.raises(ParameterError):
        c.restore(p.state_bytes())
    with pytest.raises(ParameterError):
        p.restore(b"garbage")


# --- determinism and soak -------------------------------------------------------------


def test_reruns_are_bit_identical():
    a = pneumri.simulate("periodic-4s", duration=3.0, faults={"dropout": (1.0, 1.1)})
    b = pneumri.simulate("periodic-4s", duration=3.0, faults={"dropout": (1.0, 1.1)})
    assert np.array_equal(a.trace, b.trace) and a.metrics == b.metrics


def test_short_soak():
    """Two simulated minutes of the sine (the hour-long soak is `python benches/soak.py`):
    errors stay bounded, estimates in bounds, the pressure estimate does not drift: the
    DSC's observer and the default controller's reconstruction."""
    res = pneumri.simulate("sine", duration=120.0, controller="dsc")
    g = pneumri.DscGains()
    assert np.all(np.isfinite(res.trace))
    per_period = [window_max(res, t, t + 10.0) for t in range(10, 120, 10)]
    assert max(per_period) <= 1.2 * min(per_period) + 2e-4, per_period
    assert g.b_min <= res.b_hat.min() and res.b_hat.max() <= g.b_max
    assert g.F_f_min <= res.F_f_hat.min() and res.F_f_hat.max() <= g.F_f_max
    assert g.d_f_min <= res.d_f_hat.min() and res.d_f_hat.max() <= g.d_f_max
    obs = [np.max(np.abs(res.p_a[(res.t >= t) & (res.t < t + 10)] - res.p_a_hat[(res.t >= t) & (res.t < t + 10)])) for t in (60, 110)]  # fmt: skip
    assert obs[1] <= obs[0] * 1.05 + 50.0, obs
    lp = pneumri.simulate("sine", duration=120.0)
    per_period = [window_max(lp, t, t + 10.0) for t in range(10, 120, 10)]
    assert max(per_period) <= 1.2 * min(per_period) + 2e-4, per_period
    d = round(pneumri.LinePreviewGains().est_delay / 1e-3)
    rec = np.abs(lp.p_a[:-d] - lp.p_a_rec[d:])  # p_a_rec stands for p_a est_delay ago
    t = lp.t[d:]
    obs = [np.max(rec[(t >= s) & (t < s + 10)]) for s in (60, 110)]
    assert obs[1] <= obs[0] * 1.05 + 50.0, obs


# --- random inputs --------------------------------------------------------------------

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings
from hypothesis import strategies as st

floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(min_value=-1e6, max_value=1e6),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300]),
)
junk = st.one_of(floats, st.integers(-10, 10), st.text(max_size=3), st.none(), st.booleans())


@settings(max_examples=60, deadline=None)
@given(field=st.sampled_from(list(PlantParams.fields) + ["bogus"]), value=junk)
def test_plant_params_result_or_value_error(field, value):
    try:
        p = PlantParams(**{field: value})
    except ValueError:
        return
    assert math.isfinite(getattr(p, field))


@settings(max_examples=40, deadline=None)
@given(
    field=st.sampled_from(list(pneumri.DscGains.fields)),
    value=floats,
    duration=st.one_of(st.floats(min_value=-1, max_value=0.3), st.just(float("nan"))),
    init=floats,
)
def test_simulate_result_or_value_error(field, value, duration, init):
    try:
        res = pneumri.simulate(
            "sine", gains={field: value}, duration=duration, observer_init=init, record=True
        )
    except ValueError:
        return
    except pneumri.SimulationError:
        return  # a run that went non-finite stops with a clear error: also allowed
    assert np.all(np.isfinite(res.trace))


@settings(max_examples=60, deadline=None)
@given(x=floats, p=floats, x_d=floats, dx_d=floats)
def test_controller_step_never_raises_in_default_mode(x, p, x_d, dx_d):
    c = Controller(controller="dsc")
    u = c.step(x, p, x_d, dx_d)
    assert 0.0 <= u <= 10.0


@settings(max_examples=40, deadline=None)
@given(u=st.lists(floats, min_size=1, max_size=20))
def test_open_loop_result_or_value_error(u):
    try:
        out = pneumri.open_loop(u)
    except ValueError:
        return
    except pneumri.SimulationError:
        return
    assert np.all(np.isfinite(out.x)) and len(out.x) == len(u) + 1


# --- crashes, hangs, restores and errors of the wrong kind ----------------------------


def _field(exc_info) -> str:
    return exc_info.value.field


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


# The child restores Python's SIGINT handler first: a test runner started in the background
# (`pytest &` in a script) ignores SIGINT and its children inherit that.
_SIGINT_SCRIPT = """
import signal, sys, time, pneumri
signal.signal(signal.SIGINT, signal.default_int_handler)
print("ready", flush=True)
t0 = time.perf_counter()
try:
    pneumri.{call}
except KeyboardInterrupt:
    print("interrupted", time.perf_counter() - t0, flush=True)
    sys.exit(0)
print("finished", flush=True)
"""


def _interrupt(call: str) -> tuple[str, str, float]:
    """Runs `pneumri.<call>` in a child, sends it SIGINT 1 s after it is ready: its output,
    its errors and the seconds from the signal to its exit."""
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
    return out, err, time.perf_counter() - sent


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
    out, err, waited = _interrupt(call)
    assert waited < 10, (out, err)
    assert out.startswith("interrupted"), (out, err)


# One 10 ms period of a 3000-segment line at 100000 fixed substeps: about 30 s of computing
# in a single plant period (36003 states, ~0.3 ms per substep).
_LONG_PERIOD = (
    'simulate("sine", plant="high-fidelity", hifi={"n_segments": 3000}, '
    'integrator=("rk4-fixed", 100000), dt=0.01, duration=0.02, record=False)'
)


@pytest.mark.parametrize("call", [_LONG_PERIOD, "open_loop_" + "hifi"])
def test_ctrl_c_lands_inside_one_long_high_fidelity_period(call):
    """Issue 28/25: the loops look at the flag between periods, and the high-fidelity plant
    also inside a period (every 2e7 state-value updates, about 20-40 ms here), so a SIGINT
    during a period of about 30 s ends the call within seconds, not at the period's end.
    (Measured: exited 0.23-0.25 s after the signal; the bound is generous for a loaded machine but far below the
    period, which a poll between periods only would have to wait for.)"""
    if call == "open_loop_hifi":
        call = (
            "open_loop([5.0, 5.0], plant='high-fidelity', hifi={'n_segments': 3000}, "
            "integrator=('rk4-fixed', 100000), dt=0.01)"
        )
    out, err, waited = _interrupt(call)
    assert out.startswith("interrupted"), (out, err)
    assert waited < 5, (waited, out, err)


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
    with pytest.raises(ParameterError, match="checksum mismatch") as e:
        c.restore(bytes(nan))
    assert _field(e) == "checkpoint"
    # the checksum recomputed, the value check behind it names the field
    from test_arguments28 import _crc32c

    nan[-4:] = _crc32c(bytes(nan[:-4])).to_bytes(4, "little")
    with pytest.raises(ParameterError) as e:
        c.restore(bytes(nan))
    assert _field(e) == "checkpoint.b_hat"
    c.restore(good)  # unchanged and still usable
    assert math.isfinite(c.step(-0.0625, 2.8e5, -0.0625, 0.0))
    with pytest.raises(ParameterError):
        c.restore("not bytes")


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
