"""Tests of the public Python API of ``pneumri``.

Expected values come from the documented model and scenarios (``docs/model.md`` and
``docs/scenarios.md``) or are recomputed here from the recorded arrays; none is copied from the
package's own output.
"""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

import pneumri
from pneumri import (
    Controller,
    DscGains,
    ParameterError,
    Plant,
    PlantParams,
    Reference,
    SimulationError,
    open_loop,
    simulate,
    simulate_many,
)

#: docs/model.md section 9, Table 1 with errata (SI units).
SPEC_PARAMS = {
    "m": 0.32,
    "A_a": 7.854e-5,
    "A_b": 6.597e-5,
    "A_r": 1.257e-5,
    "R": 287.0,
    "T_s": 300.0,
    "p_s": 6e5,
    "p_0": 1e5,
    "p_b": 3e5,
    "V_a0": 6e-7,
    "L_c": 0.150,
    "V_l": 1.257e-4,
    "A_l": 1.257e-5,
    "D_l": 0.004,
    "L_l": 10.0,
    "mu": 1.79e-5,
    "C_1": 0.0404,
    "C_d0": 1.099,
    "C_d1": 0.1075,
    "p_r": 0.29,
    "A_max": 2.0e-6,
    "b": 10.0,
    "F_f": 2.0,
    "d_f": 1.0,
}

#: Table 1 of the paper as printed (docs/model.md sections 9 and 8, E7).
PAPER_TABLE1 = {
    "k1": 40.0,
    "tau1": 0.5,
    "k2": 50.0,
    "h1": 40.0,
    "eta1": 0.4,
    "tau2": 0.75,
    "k3": 50.0,
    "tau3": 1.2,
    "k4": 90.0,
    "gamma1": 100.0,
    "gamma2": 10.0,
    "gamma3": 10.0,
    "b_hat0": 9.0,
    "b_min": 0.0,
    "b_max": 15.0,
    "F_f_hat0": 6.0,
    "F_f_min": 0.0,
    "F_f_max": 20.0,
    "d_f_hat0": 0.0,
    "d_f_min": -10.0,
    "d_f_max": 10.0,
}

METRIC_KEYS = {
    "max_abs_error",
    "steady_error",
    "rms_error",
    "valve_saturation",
    "observer_error",
    "observer_error_p_l",
}

#: The sine reference of docs/scenarios.md: -A cos(2 pi f t), A = 62.5 mm, f = 0.5 Hz.
SINE_A = 0.0625
HALF_STROKE = 0.075
DT = 1e-3


def sine_xd(t):
    return -SINE_A * np.cos(np.pi * t)


def sine_dxd(t):
    return SINE_A * np.pi * np.sin(np.pi * t)


def sine_ddxd(t):
    return SINE_A * np.pi * np.pi * np.cos(np.pi * t)


def spec_rest_pressure(p=SPEC_PARAMS):
    """docs/model.md section 2: static force balance (p_b A_b + p_0 A_r + d_f)/A_a."""
    return (p["p_b"] * p["A_b"] + p["p_0"] * p["A_r"] + p["d_f"]) / p["A_a"]


def assert_results_identical(a, b):
    assert a.metrics == b.metrics
    assert (a.reference, a.controller, a.plant) == (b.reference, b.controller, b.plant)
    if a.trace is None or b.trace is None:
        assert a.trace is None and b.trace is None
        return
    assert a.trace.shape == b.trace.shape
    assert a.signals == b.signals
    for name in a.signals:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.fixture(scope="module")
def sine_run():
    # The paper's law: most of this module's simulate tests check the DSC's observer and
    # estimates (tests/test_line_preview.py covers the default line-preview controller).
    return simulate("sine", controller="dsc")


@pytest.fixture(scope="module")
def disturbance_run():
    return simulate("disturbance", controller="dsc")


# --------------------------------------------------------------------------- exceptions


def test_exception_hierarchy():
    assert issubclass(ParameterError, ValueError)
    assert issubclass(SimulationError, RuntimeError)
    assert not issubclass(ParameterError, RuntimeError)


def test_module_name_lists():
    assert tuple(pneumri.REFERENCE_NAMES) == ("sine", "smooth-square", "periodic-4s", "disturbance")
    assert set(pneumri.CONTROLLER_NAMES) == {"dsc", "no-line-compensation", "line-preview"}
    assert pneumri._core.DEFAULT_CONTROLLER == "line-preview"
    assert "lumped" in pneumri.PLANT_NAMES
    assert list(pneumri.SIGNALS) == [
        "t",
        "x",
        "v",
        "x_d",
        "p_a",
        "p_l",
        "p_a_hat",
        "p_l_hat",
        "u",
        "A_u",
        "b_hat",
        "F_f_hat",
        "d_f_hat",
        "x_meas",
        "p_v",
    ]


# --------------------------------------------------------------------------- PlantParams


def test_plant_params_defaults_match_model_table():
    p = PlantParams()
    assert p.A_b == 6.597e-5  # erratum E1
    assert p.L_c == 0.150  # erratum E6
    assert p.p_s == 6e5 and p.p_0 == 1e5 and p.p_b == 3e5
    for name, value in SPEC_PARAMS.items():
        assert getattr(p, name) == value, name


def test_plant_params_defaults_are_self_consistent():
    p = PlantParams()
    assert p.A_b == pytest.approx(p.A_a - p.A_r, rel=1e-9)  # E1: A_b = A_a - A_r
    assert p.V_l == pytest.approx(p.A_l * p.L_l, rel=1e-3)
    assert p.A_l == pytest.approx(math.pi * p.D_l**2 / 4, rel=1e-3)
    k = 1.4
    c1 = math.sqrt(k / p.R * (2 / (k + 1)) ** ((k + 1) / (k - 1)))
    assert p.C_1 == pytest.approx(c1, rel=2e-3)
    assert p.rest_pressure() == pytest.approx(spec_rest_pressure(), rel=1e-12)
    assert p.p_0 < p.rest_pressure() < p.p_s


def test_plant_params_every_field_readable():
    p = PlantParams()
    fields = list(PlantParams.fields)
    assert set(fields) == set(SPEC_PARAMS)
    d = p.to_dict()
    assert list(d) == fields
    for name in fields:
        value = getattr(p, name)
        assert isinstance(value, float)
        assert value == d[name]
    with pytest.raises(AttributeError):
        _ = p.no_such_field


def test_plant_params_unknown_field():
    with pytest.raises(ParameterError) as info:
        PlantParams(A_c=1.0)
    err = info.value
    assert isinstance(err, ValueError)
    assert err.field == "A_c"
    msg = str(err)
    assert "A_c" in msg
    for name in PlantParams.fields:
        assert name in msg, name
    with pytest.raises(ValueError):
        PlantParams(A_c=1.0)


@pytest.mark.parametrize(
    "name, value",
    [
        ("m", 0.0),
        ("p_r", 1.5),
        ("p_s", 0.5e5),  # below p_0
        ("mu", float("nan")),
        ("A_a", -1.0),
        ("b", -0.1),
        ("d_f", float("inf")),
        ("L_c", float("nan")),
    ],
)
def test_plant_params_bad_values(name, value):
    with pytest.raises(ParameterError) as info:
        PlantParams(**{name: value})
    err = info.value
    assert err.field == name
    assert isinstance(err.value, str) and err.value
    parsed = float(err.value)
    assert (math.isnan(parsed) and math.isnan(value)) or parsed == value
    assert isinstance(err.allowed, str) and err.allowed
    assert name in str(err) and err.allowed in str(err)


@pytest.mark.parametrize("value", ["heavy", None, [1.0], {"a": 1}])
def test_plant_params_non_number(value):
    with pytest.raises(ParameterError) as info:
        PlantParams(m=value)
    assert info.value.field == "m"
    assert info.value.allowed


def test_plant_params_line_geometry_follows():
    p = PlantParams(L_l=5.0)
    assert p.A_l == SPEC_PARAMS["A_l"]
    assert p.V_l == pytest.approx(p.A_l * 5.0, rel=1e-14)
    q = PlantParams(D_l=0.006)
    assert q.A_l == pytest.approx(math.pi * 0.006**2 / 4, rel=1e-14)
    assert q.V_l == pytest.approx(q.A_l * 10.0, rel=1e-14)
    # An explicit V_l is kept when it is consistent with A_l L_l, refused when it is not.
    v = SPEC_PARAMS["A_l"] * 5.0 * (1 + 1e-4)
    assert PlantParams(L_l=5.0, V_l=v).V_l == v
    with pytest.raises(ParameterError) as e:
        PlantParams(L_l=5.0, V_l=1e-4)
    assert e.value.field == "V_l"


def test_plant_params_replace():
    p = PlantParams()
    q = p.replace(b=5.0)
    assert q.b == 5.0 and p.b == SPEC_PARAMS["b"]
    for name in PlantParams.fields:
        if name != "b":
            assert getattr(q, name) == getattr(p, name)
    assert p.replace(L_l=5.0) == PlantParams(L_l=5.0)
    assert p.replace(L_l=5.0).V_l == pytest.approx(p.A_l * 5.0, rel=1e-14)
    with pytest.raises(ParameterError) as info:
        p.replace(m=-1.0)
    assert info.value.field == "m"
    with pytest.raises(ParameterError) as info:
        p.replace(zz=1.0)
    assert info.value.field == "zz"


def test_plant_params_to_dict_and_equality():
    p = PlantParams(b=5.0, p_b=2.5e5)
    d = p.to_dict()
    assert d == {**SPEC_PARAMS, "b": 5.0, "p_b": 2.5e5}
    assert PlantParams(**d) == p
    assert PlantParams() == PlantParams()
    assert PlantParams(b=5.0) != PlantParams()
    assert PlantParams() != 3


def test_plant_params_pickle_round_trip():
    p = PlantParams(b=5.0, L_l=5.0)
    q = pickle.loads(pickle.dumps(p))
    assert isinstance(q, PlantParams)
    assert q == p
    assert q.to_dict() == p.to_dict()
    assert copy.deepcopy(p) == p


# --------------------------------------------------------------------------- DscGains


def test_dsc_gains_defaults_valid():
    g = DscGains()
    d = g.to_dict()
    assert list(d) == list(DscGains.fields)
    for name in DscGains.fields:
        assert getattr(g, name) == d[name]
    for name in ("k1", "tau1", "k2", "eta1", "tau2", "k3", "tau3", "k4"):
        assert getattr(g, name) > 0, name
    assert g.b_min <= g.b_hat0 <= g.b_max
    assert g.F_f_min <= g.F_f_hat0 <= g.F_f_max
    assert g.d_f_min <= g.d_f_hat0 <= g.d_f_max
    # A-priori values and bounds of Table 1 are kept in the tuned defaults (docs/model.md 9):
    # they are knowledge of the plant. The adaptation rates are gains and are tuned.
    for name in (
        "b_hat0",
        "b_min",
        "b_max",
        "F_f_hat0",
        "F_f_min",
        "F_f_max",
        "d_f_hat0",
        "d_f_min",
        "d_f_max",
    ):
        assert getattr(g, name) == PAPER_TABLE1[name], name
    assert DscGains.preset("default") == g


def test_dsc_gains_paper_table1_preset():
    assert set(DscGains.presets) >= {"default", "paper-table1"}
    g = DscGains.preset("paper-table1")
    for name, value in PAPER_TABLE1.items():
        assert getattr(g, name) == value, name
    assert g != DscGains()  # E7: the defaults differ (tuned filter constants)
    assert DscGains.preset("paper-table1", k1=30.0).k1 == 30.0


def test_dsc_gains_unknown_preset():
    with pytest.raises(ParameterError) as info:
        DscGains.preset("fast")
    msg = str(info.value)
    assert "fast" in msg
    for name in DscGains.presets:
        assert name in msg


def test_dsc_gains_unknown_field():
    with pytest.raises(ParameterError) as info:
        DscGains(k5=1.0)
    assert info.value.field == "k5"
    for name in DscGains.fields:
        assert name in str(info.value)


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"b_hat0": 20.0}, "b_hat0"),
        ({"b_hat0": -1.0}, "b_hat0"),
        ({"F_f_hat0": 25.0}, "F_f_hat0"),
        ({"d_f_hat0": -11.0}, "d_f_hat0"),
        ({"b_min": 16.0}, "b_min"),  # above b_max
        ({"tau2": 0.0}, "tau2"),
        ({"k1": -1.0}, "k1"),
        ({"gamma1": float("nan")}, "gamma1"),
        ({"k4": "fast"}, "k4"),
    ],
)
def test_dsc_gains_bound_violations(overrides, field):
    with pytest.raises(ParameterError) as info:
        DscGains(**overrides)
    assert info.value.field == field
    assert info.value.allowed


def test_dsc_gains_replace_to_dict_equality():
    g = DscGains()
    h = g.replace(k1=30.0)
    assert h.k1 == 30.0 and g.k1 != 30.0
    assert h == DscGains(k1=30.0)
    assert DscGains(**h.to_dict()) == h
    with pytest.raises(ParameterError) as info:
        g.replace(b_hat0=99.0)
    assert info.value.field == "b_hat0"


def test_dsc_gains_pickle_round_trip():
    g = DscGains.preset("paper-table1", gamma1=50.0)
    h = pickle.loads(pickle.dumps(g))
    assert isinstance(h, DscGains)
    assert h == g
    assert copy.deepcopy(g) == g


# --------------------------------------------------------------------------- Reference


def test_reference_names_and_unknown():
    assert Reference.NAMES == ("sine", "smooth-square", "periodic-4s", "disturbance")
    for name in Reference.NAMES:
        assert Reference(name).name == name
    with pytest.raises(ParameterError) as info:
        Reference("cosine")
    assert info.value.field == "reference"
    for name in Reference.NAMES:
        assert name in str(info.value)


def test_reference_durations_and_sensor_step():
    assert Reference("sine").default_duration == 10.0
    assert Reference("smooth-square").default_duration == 10.0
    assert Reference("periodic-4s").default_duration == 10.0
    assert Reference("disturbance").default_duration == 40.0
    assert Reference("sine").sensor_step is None
    assert Reference("disturbance").sensor_step == (22.0, 32.0, 0.010)


def test_named_references_match_scenarios():
    t, x, dx, ddx = Reference("sine").sample(duration=4.0)
    assert t.shape == (4000,)
    np.testing.assert_allclose(x, sine_xd(t), rtol=0, atol=1e-14)
    np.testing.assert_allclose(dx, sine_dxd(t), rtol=0, atol=1e-13)
    np.testing.assert_allclose(ddx, sine_ddxd(t), rtol=0, atol=1e-12)

    t, x, dx, _ = Reference("smooth-square").sample(duration=4.0)
    assert x[0] == pytest.approx(-0.050, abs=1e-15)
    assert x[500] == pytest.approx(0.0, abs=1e-12)  # half way up the quintic
    assert x[1500] == pytest.approx(0.050, abs=1e-15)
    assert x[3500] == pytest.approx(-0.050, abs=1e-15)
    u = t[:1000]  # rise over [0, 1) s: -A + 2A q(u)
    q = 10 * u**3 - 15 * u**4 + 6 * u**5
    np.testing.assert_allclose(x[:1000], -0.05 + 0.1 * q, rtol=0, atol=1e-14)
    assert dx[0] == 0.0

    t, x, dx, _ = Reference("periodic-4s").sample(duration=4.0)
    expect = -0.040 * np.cos(2 * np.pi * t / 4) - 0.015 * np.cos(2 * np.pi * 3 * t / 4)
    np.testing.assert_allclose(x, expect, rtol=0, atol=1e-14)


def test_reference_from_arrays_computes_derivatives():
    amp, w = 0.05, 2 * np.pi * 0.7
    t = np.arange(4001) * DT
    x = amp * np.sin(w * t)
    ref = Reference.from_arrays(t, x)
    assert ref.default_duration == pytest.approx(4001 * DT)
    ts, xs, dx, ddx = ref.sample()
    assert np.array_equal(ts, t) and np.array_equal(xs, x)
    dx_true = amp * w * np.cos(w * t)
    ddx_true = -amp * w**2 * np.sin(w * t)
    # Second-order differences: O(dt^2) errors (one-sided edges included) for dx_d.
    np.testing.assert_allclose(dx, dx_true, rtol=0, atol=2 * amp * w**3 * DT**2)
    # ddx_d differentiates dx_d again: O(dt^2) inside, the two edge samples worse.
    np.testing.assert_allclose(ddx[2:-2], ddx_true[2:-2], rtol=0, atol=amp * w**4 * DT**2)
    np.testing.assert_allclose(ddx, ddx_true, rtol=0, atol=0.01 * amp * w**2)

    # A given velocity is used as is; the acceleration is then computed from it.
    ref2 = Reference.from_arrays(t, x, dx_true)
    _, _, dx2, ddx2 = ref2.sample()
    assert np.array_equal(dx2, dx_true)
    np.testing.assert_allclose(ddx2, ddx_true, rtol=0, atol=2 * amp * w**4 * DT**2)


def _good_arrays():
    t = np.arange(2000) * DT
    return t, 0.05 * np.sin(np.pi * t)


@pytest.mark.parametrize(
    "case, field",
    [
        ("uneven", "t[100]"),
        ("not_zero", "t[0]"),
        ("nan", "x_d[7]"),
        ("short_x", "x_d"),
        ("short_dx", "dx_d"),
        ("2d_t", "t"),
        ("2d_x", "x_d"),
        ("decreasing", "t"),
    ],
)
def test_reference_from_arrays_refusals(case, field):
    t, x = _good_arrays()
    args = [t, x]
    if case == "uneven":
        t = t.copy()
        t[100] += 0.3 * DT
        args = [t, x]
    elif case == "not_zero":
        args = [t + 0.5, x]
    elif case == "nan":
        x = x.copy()
        x[7] = np.nan
        args = [t, x]
    elif case == "short_x":
        args = [t, x[:-1]]
    elif case == "short_dx":
        args = [t, x, np.zeros(x.size - 1)]
    elif case == "2d_t":
        args = [t.reshape(2, -1), x.reshape(2, -1)]
    elif case == "2d_x":
        args = [t, np.stack([x, x])]
    elif case == "decreasing":
        args = [-t, x]
    with pytest.raises(ParameterError) as info:
        Reference.from_arrays(*args)
    assert info.value.field == field


def test_reference_leaving_stroke_refused_by_simulate():
    t = np.arange(2000) * DT
    inside = Reference.from_arrays(t, 0.074 * np.sin(np.pi * t))
    res = simulate(inside, record=False)
    assert res.metrics["steps"] == 2000
    outside = Reference.from_arrays(t, 0.08 * np.sin(np.pi * t))
    with pytest.raises(ParameterError) as info:
        simulate(outside)
    assert info.value.field == "reference"
    assert "0.075" in str(info.value)
    # A named reference that no longer fits a shorter stroke is refused too.
    with pytest.raises(ParameterError) as info:
        simulate("sine", params={"L_c": 0.12}, duration=1.0)
    assert info.value.field == "reference"


def test_reference_sampled_at_other_dt_refused():
    t = np.arange(2000) * 2e-3
    ref = Reference.from_arrays(t, 0.05 * np.sin(np.pi * t))
    with pytest.raises(ParameterError) as info:
        simulate(ref)  # dt = 1e-3
    assert info.value.field == "reference"
    res = simulate(ref, dt=2e-3, record=False)  # the matching period is accepted
    assert res.metrics["steps"] == 2000


def test_reference_from_arrays_runs_like_named_sine():
    # The sine sampled with its analytic derivatives is the named reference (sampled past
    # the run's end: the default controller reads the reference ahead; a sampled one is
    # held at its last sample there).
    t = np.arange(3200) * DT
    ref = Reference.from_arrays(t, sine_xd(t), sine_dxd(t), sine_ddxd(t))
    a = simulate(ref, duration=3.0)
    b = simulate("sine", duration=3.0)
    assert np.array_equal(a.x, b.x)
    assert np.array_equal(a.u, b.u)
    with pytest.raises(ParameterError) as info:
        simulate(ref, duration=5.0)  # longer than the samples
    # Held past its end: the last 0.2 s of a run as long as the samples preview a held
    # reference and differ from the sine's continuation.
    held = simulate(ref)
    whole = simulate("sine", duration=3.2)
    k = 3200 - round(0.2 / DT)
    assert np.array_equal(held.u[:k], whole.u[:k])
    assert not np.array_equal(held.u, whole.u)
    assert info.value.field == "duration"


# --------------------------------------------------------------------------- simulate


def test_simulate_sine_arrays(sine_run):
    res = sine_run
    assert (res.reference, res.controller, res.plant) == ("sine", "dsc", "lumped")
    assert res.trace.shape == (len(pneumri.SIGNALS), 10000)
    for name in pneumri.SIGNALS:
        a = getattr(res, name)
        assert a.dtype == np.float64, name
        assert a.shape == (10000,), name
        assert np.all(np.isfinite(a)), name
    d = res.to_dict()
    assert list(d) == list(pneumri.SIGNALS)
    assert np.array_equal(d["x"], res.x)


def test_simulate_sine_time_and_reference(sine_run):
    res = sine_run
    assert np.array_equal(res.t, np.arange(10000) * 1e-3)
    np.testing.assert_allclose(res.x_d, sine_xd(res.t), rtol=0, atol=1e-12)


def test_simulate_initial_state_follows_model(sine_run):
    # docs/model.md 2: at rest at x_d(0), p_a = p_l = force balance, observer at 2.0 bar.
    res = sine_run
    assert res.x[0] == -SINE_A
    assert res.v[0] == 0.0
    assert res.p_a[0] == pytest.approx(spec_rest_pressure(), rel=1e-12)
    assert res.p_l[0] == pytest.approx(spec_rest_pressure(), rel=1e-12)
    assert res.p_a_hat[0] == 2.0e5 and res.p_l_hat[0] == 2.0e5
    assert np.all(np.abs(res.x) <= HALF_STROKE)


def test_simulate_valve_command(sine_run):
    res = sine_run
    assert np.all((res.u >= 0.0) & (res.u <= 10.0))
    a_max = SPEC_PARAMS["A_max"]
    expect = a_max * np.clip((res.u - 5.0) / 5.0, -1.0, 1.0)
    np.testing.assert_allclose(res.A_u, expect, rtol=1e-12, atol=1e-22)
    assert np.any(res.A_u > 0) and np.any(res.A_u < 0)  # charges and discharges


def test_simulate_estimates_within_projection_bounds(sine_run):
    res = sine_run
    g = DscGains()
    assert (res.b_hat[0], res.F_f_hat[0], res.d_f_hat[0]) == (g.b_hat0, g.F_f_hat0, g.d_f_hat0)
    assert np.all((res.b_hat >= g.b_min) & (res.b_hat <= g.b_max))
    assert np.all((res.F_f_hat >= g.F_f_min) & (res.F_f_hat <= g.F_f_max))
    assert np.all((res.d_f_hat >= g.d_f_min) & (res.d_f_hat <= g.d_f_max))
    # The adaptation is active (Eq. 16-18).
    assert np.ptp(res.b_hat) > 0 and np.ptp(res.F_f_hat) > 0 and np.ptp(res.d_f_hat) > 0


def test_simulate_metrics_recomputed(sine_run):
    res = sine_run
    m = res.metrics
    assert METRIC_KEYS <= set(m)
    assert "steady_error_excl_edges" not in m
    assert m["steps"] == 10000
    e = res.x - res.x_d
    assert m["max_abs_error"] == pytest.approx(np.max(np.abs(e)), rel=1e-12)
    assert m["steady_error"] == pytest.approx(np.max(np.abs(e[res.t >= 5.0])), rel=1e-12)
    assert m["rms_error"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-12)
    late = res.t >= 1.0
    assert m["observer_error"] == pytest.approx(
        np.max(np.abs(res.p_a - res.p_a_hat)[late]), rel=1e-12
    )
    assert m["observer_error_p_l"] == pytest.approx(
        np.max(np.abs(res.p_l - res.p_l_hat)[late]), rel=1e-12
    )
    saturated = np.abs(res.A_u) >= SPEC_PARAMS["A_max"]
    assert m["valve_saturation"] == pytest.approx(np.mean(saturated), rel=1e-12)
    assert 0.0 <= m["valve_saturation"] < 1.0


def test_simulate_dsc_tracks(sine_run):
    m = sine_run.metrics
    assert m["max_abs_error"] < 5e-3
    assert m["steady_error"] < 5e-3
    assert m["rms_error"] < m["max_abs_error"]


def test_simulate_observer_converges(sine_run):
    res = sine_run
    err_a = np.abs(res.p_a - res.p_a_hat)
    err_l = np.abs(res.p_l - res.p_l_hat)
    # Starts 2.0 bar against the force balance pressure.
    assert err_a[0] == pytest.approx(spec_rest_pressure() - 2.0e5, rel=1e-12)
    assert err_a[-1] < err_a[0]
    assert err_l[-1] < err_l[0]
    assert np.max(err_a[-1000:]) < np.max(err_a[:1000])
    assert np.max(err_l[-1000:]) < np.max(err_l[:1000])


@pytest.mark.parametrize(
    "reference, max_abs, steady",
    [
        ("sine", 2.51e-3, 0.96e-3),
        ("smooth-square", 2.68e-3, 1.05e-3),
        ("periodic-4s", 1.81e-3, 1.39e-3),
    ],
)
def test_default_gains_meet_scenarios_targets(reference, max_abs, steady):
    # docs/scenarios.md "Targets" (lumped plant, default
    # true parameters, observer started at 2.0 bar); gains.rs documents that they are met.
    m = simulate(reference, record=False).metrics
    assert m["max_abs_error"] <= max_abs
    assert m["steady_error"] <= steady
    # ... with an honest valve: well under a quarter of the steps saturated.
    assert m["valve_saturation"] < 0.25


def test_simulate_record_false(sine_run):
    res = simulate("sine", controller="dsc", record=False)
    assert res.trace is None
    assert res.metrics == sine_run.metrics
    assert res.to_dict() == {}
    with pytest.raises(AttributeError):
        _ = res.x


def test_simulate_disturbance(disturbance_run, sine_run):
    res = disturbance_run
    m = res.metrics
    assert m["steps"] == 40000
    assert res.t.shape == (40000,)
    assert res.t[-1] == pytest.approx(40.0 - DT)
    assert METRIC_KEYS | {"steady_error_excl_edges"} <= set(m)
    e = np.abs(res.x - res.x_d)
    t = res.t
    near = ((t >= 22.0) & (t < 22.5)) | ((t >= 32.0) & (t < 32.5))
    assert m["steady_error_excl_edges"] == pytest.approx(np.max(e[(t >= 5.0) & ~near]), rel=1e-12)
    assert m["steady_error"] == pytest.approx(np.max(e[t >= 5.0]), rel=1e-12)
    # Before the sensor step the run is the sine scenario, bit for bit.
    assert np.array_equal(res.trace[:, :10000], sine_run.trace)
    # With the sensor reading 10 mm high, the loop holds the true piston ~10 mm low.
    window = (t >= 23.0) & (t < 32.0)
    assert np.mean((res.x - res.x_d)[window]) == pytest.approx(-0.010, abs=2e-3)


def test_simulate_no_line_compensation(sine_run):
    res = simulate("sine", controller="no-line-compensation")
    assert res.controller == "no-line-compensation"
    for name in pneumri.SIGNALS:
        assert np.all(np.isfinite(getattr(res, name))), name
    # Documented: its single-volume model uses the measured p_a as both estimates.
    assert np.array_equal(res.p_a_hat, res.p_a)
    assert np.array_equal(res.p_l_hat, res.p_a)
    assert res.metrics["observer_error"] == 0.0
    assert not np.array_equal(res.u, sine_run.u)
    assert np.all((res.u >= 0) & (res.u <= 10))


@pytest.mark.parametrize(
    "kwargs, field, listed",
    [
        ({"controller": "pid"}, "controller", ("dsc", "no-line-compensation")),
        ({"plant": "rig"}, "plant", ("lumped",)),
    ],
)
def test_simulate_unknown_controller_or_plant(kwargs, field, listed):
    with pytest.raises(ParameterError) as info:
        simulate("sine", **kwargs)
    assert info.value.field == field
    for name in listed:
        assert name in str(info.value)


def test_simulate_unknown_reference():
    with pytest.raises(ParameterError) as info:
        simulate("cosine")
    assert info.value.field == "reference"
    with pytest.raises(ParameterError) as info:
        simulate(3)
    assert info.value.field == "reference"


def test_simulate_params_and_gains_as_dicts():
    a = simulate("sine", controller="dsc", params={"b": 5.0}, gains={"k1": 30.0}, duration=2.0)
    b = simulate("sine", controller="dsc", params=PlantParams(b=5.0), gains=DscGains(k1=30.0),
                 duration=2.0)  # fmt: skip
    assert_results_identical(a, b)
    c = simulate("sine", controller="dsc", duration=2.0)
    assert not np.array_equal(a.x, c.x)  # the overrides were used
    with pytest.raises(ParameterError) as info:
        simulate("sine", params={"m": 0.0})
    assert info.value.field == "m"
    with pytest.raises(ParameterError) as info:
        simulate("sine", controller="dsc", gains={"b_hat0": 30.0})
    assert info.value.field == "b_hat0"
    # A gain the chosen controller does not use is refused, not ignored.
    with pytest.raises(ParameterError) as info:
        simulate("sine", gains={"k1": 30.0})
    assert info.value.field == "k1" and "line-preview" in info.value.allowed
    with pytest.raises(ParameterError) as info:
        simulate("sine", params=3)
    assert info.value.field == "params"
    with pytest.raises(ParameterError) as info:
        simulate("sine", gains="fast")
    assert info.value.field == "gains"


def test_simulate_short_durations():
    res = simulate("sine", duration=2.0)
    assert res.metrics["steps"] == 2000
    assert res.metrics["steady_error"] is None
    assert res.metrics["reconstruction_error"] is not None  # line-preview, the default
    assert res.x.shape == (2000,)
    res = simulate("sine", duration=0.5, record=False)
    assert res.metrics["steady_error"] is None
    assert res.metrics["observer_error"] is None
    assert res.metrics["observer_error_p_l"] is None


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"duration": 0.0}, "duration"),
        ({"duration": -1.0}, "duration"),
        ({"duration": float("nan")}, "duration"),
        ({"duration": "long"}, "duration"),
        ({"dt": 0.0}, "dt"),
        ({"dt": 0.1}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"observer_init": 0.0}, "observer_init"),
        ({"observer_init": -2e5}, "observer_init"),
        ({"observer_init": float("inf")}, "observer_init"),
        ({"observer_init": "2 bar"}, "observer_init"),
    ],
)
def test_simulate_bad_arguments(kwargs, field):
    with pytest.raises(ParameterError) as info:
        simulate("sine", **kwargs)
    assert info.value.field == field
    assert info.value.allowed


def test_simulate_observer_init_used():
    res = simulate("sine", controller="dsc", duration=0.1, observer_init=2.5e5)
    assert res.p_a_hat[0] == 2.5e5 and res.p_l_hat[0] == 2.5e5


def test_simulate_deterministic(sine_run):
    again = simulate("sine", controller="dsc")
    assert_results_identical(again, sine_run)


# --------------------------------------------------------------------------- simulate_many


def _many_runs():
    t = np.arange(3000) * DT
    custom = Reference.from_arrays(t, 0.03 * np.sin(2 * np.pi * t))
    return [
        {"reference": "sine", "duration": 6.0},
        {"reference": "smooth-square", "params": {"b": 5.0}, "duration": 6.0},
        {"reference": "periodic-4s", "params": PlantParams(p_b=2.5e5), "duration": 6.0},
        {"reference": "sine", "controller": "no-line-compensation", "duration": 4.0},
        {
            "reference": "smooth-square",
            "controller": "dsc",
            "gains": {"k1": 30.0, "gamma1": 50.0},
            "observer_init": 2.5e5,
            "duration": 5.0,
        },
        {"reference": custom, "controller": "dsc", "gains": DscGains(k4=80.0)},
        {"reference": "periodic-4s", "duration": 3.0, "record": False},
    ]


@pytest.fixture(scope="module")
def many_serial():
    return [simulate(**run) for run in _many_runs()]


@pytest.mark.parametrize("workers", [1, 2, None])
def test_simulate_many_equals_serial(workers, many_serial):
    results = simulate_many(_many_runs(), workers=workers)
    assert len(results) == len(many_serial)
    for got, want in zip(results, many_serial):
        assert_results_identical(got, want)


def test_simulate_many_runs_are_distinct(many_serial):
    errors = [r.metrics["rms_error"] for r in many_serial]
    assert len(set(errors)) == len(errors)
    assert many_serial[-1].trace is None
    assert many_serial[3].controller == "no-line-compensation"


def test_simulate_many_errors():
    with pytest.raises(ParameterError) as info:
        simulate_many([{"reference": "sine"}, {"reference": "sine", "durtion": 1.0}])
    assert info.value.field.startswith("runs[1]")
    assert "runs[1]" in str(info.value) and "durtion" in str(info.value)
    with pytest.raises(ParameterError) as info:
        simulate_many([{"reference": "sine"}, {"duration": 1.0}])
    assert info.value.field.startswith("runs[1]")
    with pytest.raises(ParameterError) as info:
        simulate_many([{"reference": "sine"}, 3])
    assert info.value.field == "runs[1]"
    with pytest.raises(ParameterError) as info:
        simulate_many([{"reference": "sine"}, {"reference": "sine", "duration": -1.0}])
    assert "runs[1]" in str(info.value)
    assert info.value.field == "duration"
    with pytest.raises(ParameterError) as info:
        simulate_many([{"reference": "sine", "duration": 1.0}], workers=0)
    assert info.value.field == "workers"


def test_simulate_many_empty():
    assert simulate_many([]) == []
    assert simulate_many([], workers=2) == []


# --------------------------------------------------------------------------- open_loop


def test_open_loop_shapes_and_time():
    u = np.full(400, 5.0)
    res = open_loop(u)
    for name in ("t", "x", "v", "p_a", "p_l"):
        a = getattr(res, name)
        assert a.shape == (401,), name
        assert a.dtype == np.float64
    assert res.t[0] == 0.0
    np.testing.assert_allclose(np.diff(res.t), DT, rtol=1e-9)
    res2 = open_loop([5.0] * 3, dt=2e-3)
    np.testing.assert_allclose(res2.t, [0.0, 2e-3, 4e-3, 6e-3], rtol=1e-12)


def test_open_loop_neutral_valve_stays_at_rest():
    res = open_loop(np.full(1000, 5.0))
    p_eq = spec_rest_pressure()
    assert res.x[0] == 0.0  # mid-stroke by default
    np.testing.assert_allclose(res.x, 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.v, 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.p_a, p_eq, rtol=1e-12)
    np.testing.assert_allclose(res.p_l, p_eq, rtol=1e-12)


def test_open_loop_charging_step():
    u = np.concatenate([np.full(50, 5.0), np.full(300, 6.5)])
    res = open_loop(u)
    p_eq = spec_rest_pressure()
    # The valve fills the line first, the line fills the chamber, then the piston moves.
    assert res.p_l[60] > p_eq + 1e3
    assert res.p_l[60] - res.p_l[50] > res.p_a[60] - res.p_a[50] > 0
    i_p = int(np.argmax(res.p_l > p_eq + 1e3))
    i_x = int(np.argmax(res.x > 1e-3))
    assert 50 < i_p < i_x
    assert res.x[-1] > res.x[50] + 5e-3
    assert np.all(np.diff(res.p_l[50:100]) > 0)


def test_open_loop_discharging_step():
    u = np.concatenate([np.full(50, 5.0), np.full(300, 3.5)])
    res = open_loop(u)
    p_eq = spec_rest_pressure()
    assert res.p_l[60] < p_eq - 1e3
    assert res.x[-1] < res.x[50] - 5e-3


@pytest.mark.parametrize(
    "u, field",
    [
        ([5.0, 11.0], "u[1]"),
        ([5.0, -1.0], "u[1]"),
        ([5.0, float("nan")], "u[1]"),
        (np.full((2, 3), 5.0), "u"),
        ([], "u"),
    ],
)
def test_open_loop_bad_voltages(u, field):
    with pytest.raises(ParameterError) as info:
        open_loop(u)
    assert info.value.field == field


def test_open_loop_state0_and_params():
    s0 = (0.01, 0.02, 3.1e5, 3.2e5)
    res = open_loop([5.0] * 3, state0=s0)
    assert (res.x[0], res.v[0], res.p_a[0], res.p_l[0]) == s0
    assert res.t[0] == 0.0
    with pytest.raises(ParameterError) as info:
        open_loop([5.0], state0=(0.0, 0.0, 3e5))
    assert info.value.field == "state0"
    with pytest.raises(ParameterError):
        open_loop([5.0], state0=(0.2, 0.0, 3e5, 3e5))  # outside the stroke
    with pytest.raises(ParameterError) as info:
        open_loop([5.0], plant="rig")
    assert info.value.field == "plant"
    p = {**SPEC_PARAMS, "p_b": 2.5e5}
    res = open_loop([5.0] * 3, params={"p_b": 2.5e5})
    np.testing.assert_allclose(res.p_a, spec_rest_pressure(p), rtol=1e-12)


def test_open_loop_replays_closed_loop(sine_run):
    # Replaying the voltages of a closed-loop run from its initial state reproduces it.
    res = sine_run
    p_eq = PlantParams().rest_pressure()
    ol = open_loop(res.u, state0=(res.x[0], 0.0, p_eq, p_eq))
    assert np.array_equal(ol.x[:-1], res.x)
    assert np.array_equal(ol.v[:-1], res.v)
    assert np.array_equal(ol.p_a[:-1], res.p_a)
    assert np.array_equal(ol.p_l[:-1], res.p_l)


# --------------------------------------------------------------------------- Controller, Plant


def test_plant_default_state_and_step():
    p_eq = PlantParams().rest_pressure()
    plant = Plant()
    assert plant.state == (0.0, 0.0, p_eq, p_eq)
    assert plant.t == 0.0
    assert plant.measure() == (0.0, p_eq)
    u = [5.0] * 10 + [6.5] * 100
    ol = open_loop(u)
    for k, uk in enumerate(u, start=1):
        x, p_v = plant.step(uk)
        assert plant.state == (ol.x[k], ol.v[k], ol.p_a[k], ol.p_l[k])
        assert (x, p_v) == (ol.x[k], ol.p_l[k])  # lumped plant: p_v = p_l
    assert plant.t == pytest.approx(len(u) * DT)


def test_plant_errors():
    plant = Plant()
    before = plant.state
    with pytest.raises(ParameterError) as info:
        plant.step(12.0)
    assert info.value.field == "u"
    with pytest.raises(ParameterError):
        plant.step(float("nan"))
    assert plant.state == before
    with pytest.raises(ParameterError) as info:
        Plant(dt=0.0)
    assert info.value.field == "dt"
    with pytest.raises(ParameterError):
        Plant(state0=(1.0, 0.0, 3e5, 3e5))


def _closed_loop(steps, controller="dsc"):
    p_eq = PlantParams().rest_pressure()
    plant = Plant(state0=(sine_xd(0.0), 0.0, p_eq, p_eq))
    ctrl = Controller(controller=controller)
    xs, us = [], []
    x, p_v = plant.measure()
    for k in range(steps):
        t = k * DT
        meas_p = p_v if controller == "dsc" else plant.state[2]
        u = ctrl.step(x, meas_p, sine_xd(t), sine_dxd(t), sine_ddxd(t))
        xs.append(plant.state[0])
        us.append(u)
        x, p_v = plant.step(u)
    return np.array(xs), np.array(us), ctrl


def test_controller_plant_loop_matches_simulate():
    xs, us, ctrl = _closed_loop(2000)
    res = simulate("sine", controller="dsc", duration=2.0)
    assert np.array_equal(xs, res.x)
    assert np.array_equal(us, res.u)
    assert ctrl.state["steps"] == 2000
    assert ctrl.p_a_hat == pytest.approx(ctrl.state["p_a_hat"])
    assert ctrl.b_hat == res.b_hat[-1]
    assert ctrl.F_f_hat == res.F_f_hat[-1]
    assert ctrl.d_f_hat == res.d_f_hat[-1]
    assert ctrl.state["u"] == res.u[-1]
    # The trace records A_u of the voltage map; the controller keeps the area it computed.
    assert ctrl.A_u == pytest.approx(res.A_u[-1], rel=1e-12)


def test_controller_plant_loop_no_line_compensation():
    xs, us, _ = _closed_loop(1000, controller="no-line-compensation")
    res = simulate("sine", duration=1.0, controller="no-line-compensation")
    assert np.array_equal(xs, res.x)
    assert np.array_equal(us, res.u)


def test_controller_state_and_reset():
    ctrl = Controller(controller="dsc")
    fresh = ctrl.state
    # The frame's fields (counters, position filters, valve command, faults) and the DSC's
    # (observer, filters, estimates, surface errors): the checkpoint's one field list.
    frame_keys = {
        "steps",
        "started",
        "x_prev",
        "p_prev",
        "x_hat",
        "notch.x1",
        "notch.x2",
        "notch.y1",
        "notch.y2",
        "v_hat",
        "q_d",
        "A_u",
        "u",
        "saturated",
        "fault",
        "fault_count",
        "gap",
        "stale",
        # the plausibility monitoring (docs/plausibility.md)
        "clean",
        "p_stale",
        "contra",
        "contra_side",
        "contra_x",
        "contra_hold",
        "rejoin_offset",
        "rejoin_step",
        "rejoin_len",
        # the law's trusted estimates
        "trusted",
        "candidate",
    }
    dsc_keys = {
        "p_a_hat",
        "p_l_hat",
        "x2d",
        "sd",
        "zd",
        "b_hat",
        "F_f_hat",
        "d_f_hat",
        "e1",
        "s1",
        "s2",
        "s3",
    }
    assert set(fresh) == frame_keys | dsc_keys
    # The line-preview law's state is visible too: its own fields, arrays as lists.
    lp = Controller().state
    assert set(lp) - frame_keys == {
        "b_hat", "F_f_hat", "d_f_hat", "p_a_rec", "e", "history", "head", "info",
        "info_vec", "prior", "lp1", "lp2", "force_i", "a_prev", "p_star", "p_src", "f_fb",
        "p_v_filtered",
    }  # fmt: skip
    assert len(lp["history"]) == 64 and len(lp["info"]) == 6 and lp["head"] == 0
    g = DscGains()
    assert (fresh["b_hat"], fresh["F_f_hat"], fresh["d_f_hat"]) == (
        g.b_hat0,
        g.F_f_hat0,
        g.d_f_hat0,
    )
    assert fresh["p_a_hat"] == 2.0e5 and fresh["p_l_hat"] == 2.0e5
    assert fresh["u"] == 5.0 and fresh["steps"] == 0
    assert ctrl.dt == DT
    _, _, used = _closed_loop(300)
    assert used.state != fresh
    assert used.b_hat != g.b_hat0
    used.reset()
    assert used.state == fresh
    assert (used.b_hat, used.F_f_hat, used.d_f_hat) == (g.b_hat0, g.F_f_hat0, g.d_f_hat0)
    assert used.p_a_hat == 2.0e5 and used.p_l_hat == 2.0e5


def test_controller_custom_construction():
    ctrl = Controller(gains=DscGains(b_hat0=3.0), observer_init=2.5e5, dt=2e-3, controller="dsc")
    assert ctrl.b_hat == 3.0
    assert ctrl.p_a_hat == 2.5e5 and ctrl.p_l_hat == 2.5e5
    assert ctrl.dt == 2e-3
    ctrl.reset()
    assert ctrl.b_hat == 3.0 and ctrl.p_a_hat == 2.5e5
    with pytest.raises(ParameterError) as info:
        Controller(controller="pid")
    assert info.value.field == "controller"
    with pytest.raises(ParameterError) as info:
        Controller(observer_init=-1.0)
    assert info.value.field == "observer_init"
    with pytest.raises(ParameterError) as info:
        Controller(dt=1.0)
    assert info.value.field == "dt"


def test_controller_fault_handling():
    ctrl = Controller(controller="dsc")
    p_eq = PlantParams().rest_pressure()
    u0 = ctrl.step(0.0, p_eq, 0.0, 0.0)
    assert ctrl.fault == 0
    before = ctrl.state
    u = ctrl.step(float("nan"), 3e5, 0.0, 0.0)
    assert u == 5.0
    assert ctrl.fault != 0
    after = ctrl.state
    assert after["fault_count"] == 1
    for key in ("p_a_hat", "p_l_hat", "b_hat", "F_f_hat", "d_f_hat", "x2d", "sd", "zd"):
        assert after[key] == before[key], key
    u1 = ctrl.step(0.0, p_eq, 0.0, 0.0)
    assert ctrl.fault == 0
    assert 0.0 <= u1 <= 10.0
    assert u0 != 5.0  # the healthy step did command the valve
    # Out-of-range pressure and non-finite reference are faults too.
    assert ctrl.step(0.0, -1.0, 0.0, 0.0) == 5.0 and ctrl.fault != 0
    assert ctrl.step(0.0, p_eq, float("inf"), 0.0) == 5.0 and ctrl.fault != 0


@pytest.mark.parametrize(
    "field, value",
    [
        ("ref_lead", 0.5),
        ("ref_lead", -0.01),
        ("notch_freq", -1.0),
        ("notch_freq", 300.0),
        ("notch_q", 0.0),
        ("notch_q", float("nan")),
    ],
)
def test_extension_gains_out_of_range_name_the_field(field, value):
    with pytest.raises(pneumri.ParameterError) as info:
        DscGains(**{field: value})
    assert info.value.field == field
    assert "[" in info.value.allowed


def test_two_plant_preset_uses_the_line_extensions():
    """The two-plant preset (tuned on both plants) uses the reference preview and the
    observer injection; the paper's presets leave every extension off."""
    g = DscGains.preset("two-plant")
    assert "two-plant" in DscGains.presets
    assert g.ref_lead > 0.0 and g.obs_injection > 0.0 and g.notch_freq == 0.0
    for name in ("paper-table1", "tuned-paper-law"):
        p = DscGains.preset(name)
        assert p.ref_lead == p.notch_freq == p.obs_injection == p.friction_ref == 0.0


# --- refused arguments, faults, geometry, errors in place, sampled references ---------


def _field(exc_info) -> str:
    return exc_info.value.field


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
    assert len(flags) == 10
    assert sorted(flags.values()) == [1, 2, 4, 8, 16, 32, 64, 128, 256, 512]
    assert (flags["P_STUCK"], flags["X_CONTRADICTS"]) == (256, 512)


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


def test_a_sampled_reference_whose_differences_overflow_is_refused():
    """Found by the fuzz test: positions near the float range give infinite finite
    differences; the reference is refused naming the derivative, not sampled as inf."""
    with pytest.raises(ParameterError) as e:
        pneumri.Reference.from_arrays(np.array([0.0, 1e-3]), [0.0, 1.797693134862316e305])
    assert e.value.field.startswith("dx_d")


def test_refusals_carry_no_rust_debug_text():
    """A reversed fault window and a scheme the plant cannot run are named in words (no
    ``Window { start: ... }`` or ``Ros2 { n: ... }`` debug text)."""
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.simulate("disturbance", faults={"dropout": (5.7, 5.5)}, duration=0.1)
    text = str(exc.value)
    assert "start 5.7 s, end 5.5 s" in text and "{" not in text
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.simulate("sine", plant="high-fidelity", integrator=("ros2", 4), duration=0.1)
    assert "ros2" in str(exc.value) and "{" not in str(exc.value)
