"""Reliability: faults a rig sees, strict mode, checkpoints, determinism, soak, and random
inputs (hypothesis)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import pneumri
from pneumri import Controller, MeasurementError, ParameterError, Plant, PlantParams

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
    errors stay bounded, estimates in bounds, the observer does not drift."""
    res = pneumri.simulate("sine", duration=120.0)
    g = pneumri.DscGains()
    assert np.all(np.isfinite(res.trace))
    per_period = [window_max(res, t, t + 10.0) for t in range(10, 120, 10)]
    assert max(per_period) <= 1.2 * min(per_period) + 2e-4, per_period
    assert g.b_min <= res.b_hat.min() and res.b_hat.max() <= g.b_max
    assert g.F_f_min <= res.F_hat.min() and res.F_hat.max() <= g.F_f_max
    assert g.d_f_min <= res.d_hat.min() and res.d_hat.max() <= g.d_f_max
    obs = [np.max(np.abs(res.p_a[(res.t >= t) & (res.t < t + 10)] - res.p_a_hat[(res.t >= t) & (res.t < t + 10)])) for t in (60, 110)]  # fmt: skip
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
