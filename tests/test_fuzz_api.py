"""A fuzz of the public Python API (hypothesis, derandomized so that CI is reproducible).

The only oracle is the promise every public function and class makes: given any value for
any argument, it returns a finite result or raises one of the documented exceptions
(:class:`pneumri.ParameterError`, :class:`pneumri.SimulationError`,
:class:`pneumri.MeasurementError`); it never crashes the process, never hangs, never
raises anything else and never returns NaN. Run lengths are drawn short (or absurd, to be
refused) so that the whole file takes about a minute."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pneumri
from pneumri import (
    Controller,
    DscGains,
    MeasurementError,
    MonteCarlo,
    ParameterError,
    Plant,
    PlantParams,
    Reference,
    SimulationError,
)

DOCUMENTED = (ParameterError, SimulationError, MeasurementError)


def _fuzz(n: int):
    return settings(
        max_examples=n,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    )


# Values no argument should choke on: the wrong type, the wrong shape, out of range.
WILD = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.just(10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 5e-324, 1e-300, 1e300, float("nan"), float("inf")]),
    st.text(max_size=8),
    st.binary(max_size=8),
    st.lists(st.floats(allow_nan=True), max_size=5),
    st.tuples(st.integers(-3, 3), st.floats(allow_nan=True)),
    st.dictionaries(st.text(max_size=4), st.floats(), max_size=3),
    st.builds(np.float32, st.floats(width=32, allow_nan=True, allow_infinity=True)),
    st.builds(np.int64, st.integers(-(2**63), 2**63 - 1)),
    st.builds(np.zeros, st.integers(0, 5)),
)


def maybe(valid: st.SearchStrategy) -> st.SearchStrategy:
    """Mostly valid values, sometimes wild ones."""
    return st.one_of(valid, valid, WILD)


SHORT = st.floats(min_value=0.0, max_value=0.25)
DT = st.one_of(st.sampled_from([1e-3, 2e-3, 5e-4, 0.01]), st.floats(1e-4, 0.01))
REFS = st.sampled_from([*Reference.NAMES, "nosuch"])
CONTROLLERS = st.sampled_from([*pneumri.CONTROLLER_NAMES, "pid"])
PLANTS = st.sampled_from([*pneumri.PLANT_NAMES, "rig"])
PARAM_OVERRIDES = st.dictionaries(
    st.sampled_from([*PlantParams.fields, "nosuch"]),
    maybe(st.floats(-1e6, 1e6)),
    max_size=3,
)
GAIN_OVERRIDES = st.dictionaries(
    st.sampled_from([*DscGains.fields, "nosuch"]),
    maybe(st.floats(-1e4, 1e4)),
    max_size=3,
)
INTEGRATORS = st.one_of(
    st.none(),
    st.tuples(st.sampled_from(["rk4-fixed", "ros2"]), maybe(st.integers(1, 20))),
    st.tuples(
        st.sampled_from(["rk4-adaptive", "etd4-adaptive"]),
        maybe(st.floats(0.1, 3.0)),
        maybe(st.integers(1, 5)),
        maybe(st.integers(5, 300)),
    ),
    WILD,
)
FAULTS = st.one_of(
    st.none(),
    st.dictionaries(
        st.sampled_from([*pneumri.FAULTS, "nosuch"]),
        maybe(st.tuples(SHORT, SHORT, st.floats(1e4, 8e5))),
        max_size=2,
    ),
    WILD,
)


def _finite(x: Any, where: str = "result") -> None:
    """Every number in ``x`` is finite (None allowed: a metric that is not defined)."""
    if x is None or isinstance(x, (str, bool)):
        return
    if isinstance(x, (int, np.integer)):
        return
    if isinstance(x, (float, np.floating)):
        assert math.isfinite(x), f"{where} = {x}"
        return
    if isinstance(x, np.ndarray):
        if x.dtype.kind == "f":
            assert np.isfinite(x).all(), f"{where} has non-finite values"
        return
    if isinstance(x, dict):
        for k, v in x.items():
            _finite(v, f"{where}.{k}")
        return
    if isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            _finite(v, f"{where}[{i}]")
        return
    if isinstance(x, pneumri.SimulationResult):
        _finite(x.metrics, "metrics")
        _finite(x.trace, "trace")
        _finite(x.warnings, "warnings")
        return
    if isinstance(x, pneumri.OpenLoopResult):
        for name in ("t", "x", "v", "p_a", "p_l"):
            _finite(getattr(x, name), name)
        return
    if isinstance(x, (PlantParams, DscGains)):
        _finite(x.to_dict(), type(x).__name__)
        return
    if isinstance(x, BaseException):  # simulate_many(errors="return") puts them in place
        assert isinstance(x, DOCUMENTED), repr(x)
        return


def _promise(call, *args, **kwargs):
    """Calls; a documented exception is fine, a finite result is checked; anything else
    fails the test (hypothesis then shrinks the input)."""
    try:
        out = call(*args, **kwargs)
    except DOCUMENTED as exc:
        assert isinstance(getattr(exc, "field", ""), (str, type(None))) or isinstance(
            exc, SimulationError
        )
        return None
    _finite(out)
    return out


@_fuzz(6000)
@given(
    reference=maybe(REFS),
    controller=maybe(CONTROLLERS),
    plant=st.one_of(st.just("lumped"), st.just("lumped"), PLANTS),
    params=st.one_of(st.none(), PARAM_OVERRIDES),
    model=st.one_of(st.none(), PARAM_OVERRIDES),
    gains=st.one_of(st.none(), GAIN_OVERRIDES),
    duration=maybe(SHORT),
    dt=maybe(DT),
    observer_init=maybe(st.floats(1e4, 1e6)),
    record=maybe(st.booleans()),
    integrator=INTEGRATORS,
    faults=FAULTS,
)
def test_simulate_keeps_its_promise(**kw):
    if kw["plant"] == "high-fidelity" and not (
        isinstance(kw["duration"], float) and kw["duration"] <= 0.05
    ):
        kw["duration"] = 0.05  # keep the slow plant short
    kw = {k: v for k, v in kw.items() if not (k == "observer_init" and v is None)}
    _promise(pneumri.simulate, kw.pop("reference"), **kw)


@_fuzz(1600)
@given(
    runs=st.one_of(
        st.lists(
            st.fixed_dictionaries(
                {"reference": maybe(REFS), "duration": maybe(SHORT)},
                optional={"controller": maybe(CONTROLLERS), "params": PARAM_OVERRIDES},
            ),
            max_size=4,
        ),
        WILD,
    ),
    workers=maybe(st.sampled_from([None, 1, 2, 10**6])),
    errors=maybe(st.sampled_from(["raise", "return"])),
)
def test_simulate_many_keeps_its_promise(runs, workers, errors):
    out = _promise(pneumri.simulate_many, runs, workers=workers, errors=errors)
    if out is not None:
        assert len(out) == len(runs)


@_fuzz(2400)
@given(
    u=maybe(st.lists(st.floats(-1.0, 11.0), min_size=1, max_size=50)),
    params=st.one_of(st.none(), PARAM_OVERRIDES),
    state0=maybe(st.tuples(st.floats(-0.2, 0.2), st.floats(-1, 1), SHORT, SHORT)),
    plant=maybe(PLANTS),
    dt=maybe(DT),
    integrator=INTEGRATORS,
)
def test_open_loop_keeps_its_promise(**kw):
    _promise(pneumri.open_loop, kw.pop("u"), **kw)


@_fuzz(3200)
@given(
    name=maybe(REFS),
    duration=st.one_of(st.none(), SHORT, WILD),
    dt=maybe(DT),
    arrays=maybe(st.lists(st.floats(-0.1, 0.1), min_size=0, max_size=30)),
    step=maybe(st.sampled_from([1e-3, 2e-3, 0.0, -1e-3])),
)
def test_reference_keeps_its_promise(name, duration, dt, arrays, step):
    ref = _promise(Reference, name)
    if ref is not None:
        _promise(ref.sample, duration, dt)
    if isinstance(arrays, list) and isinstance(step, float):
        t = np.arange(len(arrays)) * step
        ref = _promise(Reference.from_arrays, t, arrays)
        if ref is not None:
            _promise(ref.sample, duration, dt)
    else:
        _promise(Reference.from_arrays, arrays, arrays)


@_fuzz(4800)
@given(
    params=PARAM_OVERRIDES, gains=GAIN_OVERRIDES, preset=maybe(st.sampled_from(DscGains.presets))
)
def test_params_and_gains_keep_their_promise(params, gains, preset):
    p = _promise(PlantParams, **params)
    if p is not None:
        _promise(p.replace, **params)
        _promise(p.rest_pressure)
    g = _promise(DscGains, **gains)
    if g is not None:
        _promise(g.replace, **gains)
    _promise(DscGains.preset, preset, **gains)


@_fuzz(4000)
@given(
    controller=maybe(CONTROLLERS),
    dt=maybe(DT),
    observer_init=maybe(st.floats(1e4, 1e6)),
    strict=maybe(st.booleans()),
    model=st.one_of(st.none(), st.builds(PlantParams), WILD),
    inputs=st.lists(
        st.tuples(
            maybe(st.floats(-0.2, 0.2)),
            maybe(st.floats(5e4, 8e5)),
            maybe(st.floats(-0.1, 0.1)),
            maybe(st.floats(-1, 1)),
        ),
        max_size=6,
    ),
    restore=maybe(st.binary(min_size=0, max_size=300)),
)
def test_controller_keeps_its_promise(
    controller, dt, observer_init, strict, model, inputs, restore
):
    c = _promise(
        Controller,
        model,
        controller=controller,
        dt=dt,
        observer_init=observer_init,
        strict=strict,
    )
    if c is None:
        return
    for x, p, x_d, dx_d in inputs:
        _promise(c.step, x, p, x_d, dx_d)
    _finite(c.state, "state")
    saved = c.state_bytes()
    _promise(c.restore, restore)
    c.restore(saved)
    _finite(c.state, "state")


@_fuzz(3600)
@given(
    params=st.one_of(st.none(), st.builds(PlantParams), WILD),
    state0=maybe(
        st.tuples(st.floats(-0.2, 0.2), st.floats(-1, 1), st.floats(5e4, 8e5), st.floats(5e4, 8e5))
    ),
    dt=maybe(DT),
    us=st.lists(maybe(st.floats(-1.0, 11.0)), max_size=6),
    restore=maybe(st.binary(max_size=80)),
)
def test_plant_keeps_its_promise(params, state0, dt, us, restore):
    p = _promise(Plant, params, state0, dt=dt)
    if p is None:
        return
    for u in us:
        _promise(p.step, u)
    _finite(p.state, "state")
    _promise(p.restore, restore)
    _finite(p.state, "state")


DISTS = st.one_of(
    st.tuples(st.sampled_from(["uniform", "log-uniform"]), maybe(st.floats(-10, 10)),
              maybe(st.floats(-10, 10))),
    st.tuples(st.just("normal"), maybe(st.floats(-1e3, 1e3)), maybe(st.floats(-1, 1e3))),
    st.tuples(st.just("normal"), maybe(st.floats(-1e3, 1e3)), maybe(st.floats(0, 1e3)),
              maybe(st.floats(-1e3, 1e3)), maybe(st.floats(-1e3, 1e3))),
    WILD,
)  # fmt: skip


@_fuzz(4000)
@given(
    count=maybe(st.integers(-2, 50)),
    seed=maybe(st.integers(-2, 2**40)),
    fields=st.one_of(
        st.dictionaries(st.sampled_from(["b", "F_f", "k1", "controller", "nosuch"]), DISTS,
                        max_size=3),
        WILD,
    ),
)  # fmt: skip
def test_monte_carlo_keeps_its_promise(count, seed, fields):
    mc = _promise(MonteCarlo, count, seed, fields)
    if mc is not None:
        _promise(mc.samples)


@_fuzz(240)
@given(
    space=st.one_of(
        st.dictionaries(
            st.sampled_from(["b", "L_l", "controller", "k1", "nosuch"]),
            st.lists(maybe(st.floats(0.5, 20.0)), min_size=0, max_size=2),
            max_size=2,
        ),
        WILD,
    ),
    duration=maybe(st.floats(0.01, 0.1)),
    workers=maybe(st.sampled_from([None, 1, 2])),
    chunk_size=maybe(st.sampled_from([None, 1, 3])),
    keep=st.one_of(st.none(), st.booleans(), st.lists(st.integers(-1, 3), max_size=2), WILD),
)
def test_sweep_keeps_its_promise(space, duration, workers, chunk_size, keep):
    pytest.importorskip("pandas")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        df = _promise(
            pneumri.sweep,
            space,
            reference="sine",
            duration=duration,
            workers=workers,
            chunk_size=chunk_size,
            keep_traces=keep,
            progress=False,
        )
    if df is not None:
        ok = df["error"].isna()
        for m in ("max_abs_error", "rms_error"):
            assert np.isfinite(df.loc[ok, m]).all()


@_fuzz(160)
@given(
    budget=maybe(st.integers(-1, 3)),
    population=maybe(st.integers(-1, 3)),
    targets=st.one_of(
        st.none(),
        st.fixed_dictionaries({"sine": st.tuples(maybe(st.floats(0, 0.01)), maybe(st.floats(0, 0.01)))}),
        WILD,
    ),
)  # fmt: skip
def test_tune_keeps_its_promise(budget, population, targets):
    kw = {"references": ["sine"], "targets": targets} if targets is not None else {}
    res = _promise(
        pneumri.tune.tune,
        budget=budget,
        population=population,
        progress=False,
        duration=0.2,
        plants=[PlantParams()],
        **kw,
    )
    if res is not None:
        _finite(res.score, "score")
        _finite(res.gains, "gains")


@_fuzz(1200)
@given(text=st.one_of(st.binary(max_size=200), st.text(max_size=200)))
def test_load_config_keeps_its_promise(tmp_path_factory, text):
    p = tmp_path_factory.mktemp("cfg") / "c.toml"
    p.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    _promise(pneumri.sweep.load_config, p)
