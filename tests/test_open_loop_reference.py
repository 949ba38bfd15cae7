"""Compare ``pneumri.open_loop`` (lumped plant) with an independent SciPy reference.

The reference (``tests/reference_model.py``) is written from docs/model.md sections 2-3 alone
and integrated with Radau at rtol 1e-11, so its own error (about 1e-12 m and 1e-4 Pa) is
far below the tolerances asserted here. The valve voltage sequences below were designed
on the reference so that they cover the regimes that matter; each test asserts that the
reference trajectory really visits them, so no test can pass on a trivial trajectory.

Run with ``pytest -s`` to see the achieved errors.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("scipy")


def _load_reference():
    """Import ``tests/reference_model.py`` whatever pytest's import mode puts on sys.path."""
    if "reference_model" in sys.modules:
        return sys.modules["reference_model"]
    spec = importlib.util.spec_from_file_location(
        "reference_model", Path(__file__).with_name("reference_model.py")
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


ref = _load_reference()

#: Valve period (s).
DT = 1e-3

#: Half stroke L_c/2 (m).
HALF = 0.5 * ref.DEFAULT_PARAMS["L_c"]

#: Tolerances against the reference over every sample: position (m), pressures (Pa).
X_TOL = 10e-6
P_TOL = 200.0
#: The tighter accuracy the default integrator is held to on the sequences that drive the
#: piston near x = -L_c/2 (the speed comparison of benches/compare.py is made at it).
X_TIGHT = 1e-6
P_TIGHT = 10.0

#: Main sequence: full stroke without touching either stop. Charge step up to about
#: +63 mm, brake by exhausting, then a slow 0.5 Hz sine (biased towards exhaust) takes
#: the piston down to about -73.4 mm, 1.6 mm from the lower stop where chamber A is
#: smallest and stiffest, and back; then a charge ramp and an exhaust ramp.
MAIN_SEGMENTS = (
    ("hold", 5.0, 0.10),  # rest at mid-stroke
    ("hold", 7.0, 0.08),  # charge step, 40 % open
    ("hold", 5.0, 0.42),  # coast up
    ("hold", 3.0, 0.12),  # exhaust brake, 40 % open: parks near +63 mm
    ("hold", 5.0, 0.30),
    ("sine", -0.177, -0.6, 0.5, 2.0),  # u = 4.823 - 0.6 sin(pi t): down and back
    ("ramp", 5.0, 6.0, 0.15),  # charge ramp
    ("hold", 5.0, 0.30),  # travel up
    ("ramp", 5.0, 3.0, 0.15),  # exhaust ramp brake
    ("hold", 5.0, 0.30),
)

#: Non-default plant: lower tank pressure, other friction and disturbance, half line.
ALT_PARAMS = {
    "p_b": 2.5e5,
    "b": 5.0,
    "F_f": 4.0,
    "d_f": -2.0,
    "L_l": 5.0,
    "V_l": ref.DEFAULT_PARAMS["A_l"] * 5.0,
}

#: Sequence for ALT_PARAMS: up to about +39 mm, then a sine down to about -40 mm; the
#: line falls to about 1.36 bar, so charging runs choked (p_l/p_s < p_r).
ALT_SEGMENTS = (
    ("hold", 5.0, 0.10),
    ("hold", 6.5, 0.08),
    ("hold", 5.0, 0.20),
    ("hold", 3.5, 0.10),
    ("hold", 5.0, 0.20),
    ("sine", -0.15, -0.7, 0.5, 1.6),
    ("hold", 5.0, 0.30),
)

#: Lower stop: exhaust, coast into -L_c/2 (about 0.71 s), exhaust further while held,
#: then charge until the piston is released (about 1.46 s), travel up and brake.
LOWER_STOP_SEGMENTS = (
    ("hold", 5.0, 0.05),
    ("hold", 3.0, 0.20),
    ("hold", 5.0, 0.55),
    ("hold", 4.0, 0.20),  # exhaust while clamped
    ("hold", 5.0, 0.30),
    ("ramp", 5.0, 7.0, 0.10),
    ("hold", 7.0, 0.12),  # charge until released
    ("hold", 5.0, 0.15),
    ("hold", 3.5, 0.10),
    ("hold", 5.0, 0.20),
)

#: Upper stop, from a non-default initial state: charge into +L_c/2, charge further to
#: about 4.4 bar while held, then exhaust hard (80 % open, choked above p_0/p_r) until
#: released, travel down and brake.
UPPER_STOP_STATE0 = (0.02, 0.0, 2.85e5, 2.95e5)
UPPER_STOP_SEGMENTS = (
    ("hold", 5.0, 0.05),
    ("hold", 7.0, 0.10),
    ("hold", 5.0, 0.50),
    ("hold", 7.0, 0.20),  # charge while clamped
    ("hold", 5.0, 0.20),
    ("hold", 1.0, 0.40),  # hard exhaust until released
    ("hold", 5.0, 0.30),
    ("hold", 7.0, 0.10),
    ("hold", 5.0, 0.20),
)


def voltage_sequence(segments, dt: float = DT) -> np.ndarray:
    """Build valve voltages (V), one per period, from (kind, ...) segments.

    ``("hold", u, T)`` holds ``u``; ``("ramp", u0, u1, T)`` ends exactly at ``u1``;
    ``("sine", offset, amp, f, T)`` is ``5 + offset + amp sin(2 pi f k dt)``, with ``k``
    counted from the start of the segment. Durations ``T`` are in s, ``f`` in Hz.
    """
    parts = []
    for kind, *args in segments:
        n = round(args[-1] / dt)
        k = np.arange(n, dtype=float)
        if kind == "hold":
            parts.append(np.full(n, args[0]))
        elif kind == "ramp":
            u0, u1 = args[0], args[1]
            parts.append(u0 + (u1 - u0) * (k + 1.0) / n)
        elif kind == "sine":
            offset, amp, freq = args[0], args[1], args[2]
            parts.append(5.0 + offset + amp * np.sin(2.0 * np.pi * freq * dt * k))
        else:
            raise ValueError(f"unknown segment kind {kind!r}")
    return np.concatenate(parts)


@pytest.fixture(scope="module")
def pneumri():
    """The package under test; an import failure is an error here, not a skip."""
    return importlib.import_module("pneumri")


@pytest.fixture(scope="module")
def main_case():
    u = voltage_sequence(MAIN_SEGMENTS)
    return u, ref.solve_open_loop(u, DT)


@pytest.fixture(scope="module")
def alt_case():
    u = voltage_sequence(ALT_SEGMENTS)
    return u, ref.solve_open_loop(u, DT, params=ALT_PARAMS)


@pytest.fixture(scope="module")
def lower_stop_case():
    u = voltage_sequence(LOWER_STOP_SEGMENTS)
    return u, ref.solve_open_loop(u, DT)


@pytest.fixture(scope="module")
def upper_stop_case():
    u = voltage_sequence(UPPER_STOP_SEGMENTS)
    return u, ref.solve_open_loop(u, DT, state0=UPPER_STOP_STATE0)


def _compare(
    label: str, res, expected: ref.OpenLoopResult, n: int, x_tol=X_TOL, p_tol=P_TOL
) -> dict:
    """Check shapes and the stroke bounds, print and assert the errors against the reference."""
    arrays = {}
    for name in ("t", "x", "v", "p_a", "p_l"):
        arr = np.asarray(getattr(res, name))
        assert arr.dtype == np.float64, f"{name}: dtype {arr.dtype}"
        assert arr.shape == (n + 1,), f"{name}: shape {arr.shape}, want {(n + 1,)}"
        arrays[name] = arr
    np.testing.assert_allclose(arrays["t"], expected.t, rtol=0.0, atol=1e-9)

    err = {
        name: float(np.max(np.abs(arrays[name] - getattr(expected, name))))
        for name in ("x", "v", "p_a", "p_l")
    }
    print(
        f"\n[{label}] max |x - x_ref| = {err['x']:.3e} m, "
        f"max |p_a - p_a_ref| = {err['p_a']:.3e} Pa, "
        f"max |p_l - p_l_ref| = {err['p_l']:.3e} Pa, "
        f"max |v - v_ref| = {err['v']:.3e} m/s (not asserted)"
    )
    assert np.min(arrays["x"]) >= -HALF - 1e-12, "piston went through the lower stop"
    assert np.max(arrays["x"]) <= HALF + 1e-12, "piston went through the upper stop"
    assert err["x"] <= x_tol, f"x error {err['x']:.3e} m > {x_tol} m"
    assert err["p_a"] <= p_tol, f"p_a error {err['p_a']:.3e} Pa > {p_tol} Pa"
    assert err["p_l"] <= p_tol, f"p_l error {err['p_l']:.3e} Pa > {p_tol} Pa"
    return arrays


def _clamped_interior(x_ref: np.ndarray, x_stop: float, margin: int = 3) -> np.ndarray:
    """Sample indices where the reference rests at ``x_stop``, minus ``margin`` per edge."""
    held = x_ref == x_stop
    # Erode the contact windows so that impact/release timing does not matter.
    inner = held.copy()
    for shift in range(1, margin + 1):
        inner[shift:] &= held[:-shift]
        inner[:-shift] &= held[shift:]
    return np.flatnonzero(inner)


def test_reference_self_checks():
    """The reference conserves gas with the valve shut and stays at rest from rest."""
    assert ref.check_mass_conservation() < 1e-9
    x_rest, p_rest = ref.check_rest()
    assert x_rest < 1e-12 and p_rest < 1e-6
    assert ref.check_jacobian() < 1e-5


def _assert_main_coverage(expected: ref.OpenLoopResult) -> None:
    """The main sequence crosses the stroke, close to both stops without touching them."""
    assert expected.x.min() < -HALF + 5e-3, "main sequence does not approach -L_c/2"
    assert expected.x.min() > -HALF + 0.5e-3, "main sequence should not touch -L_c/2"
    assert expected.x.max() > HALF - 20e-3, "main sequence does not approach +L_c/2"
    assert expected.x.max() < HALF, "main sequence should not touch +L_c/2"


def _assert_alt_coverage(expected: ref.OpenLoopResult) -> None:
    """The non-default sequence moves the piston far and runs the charging flow choked."""
    assert expected.x.max() - expected.x.min() > 60e-3, "alt sequence hardly moves"
    p_choke = ref.DEFAULT_PARAMS["p_r"] * ref.DEFAULT_PARAMS["p_s"]
    assert expected.p_l.min() < p_choke, "alt sequence never charges choked"


def test_sequences_cover_the_stroke(main_case, alt_case):
    """The designed sequences visit the regimes the comparison is meant to cover."""
    _assert_main_coverage(main_case[1])
    _assert_alt_coverage(alt_case[1])


def test_open_loop_matches_reference_full_stroke(pneumri, main_case):
    u, expected = main_case
    _assert_main_coverage(expected)
    res = pneumri.open_loop(u, dt=DT)
    _compare("full stroke, default params", res, expected, u.size, X_TIGHT, P_TIGHT)


def test_open_loop_matches_reference_other_params(pneumri, alt_case):
    u, expected = alt_case
    _assert_alt_coverage(expected)
    params = pneumri.PlantParams(**ALT_PARAMS)
    res = pneumri.open_loop(u, params=params, dt=DT)
    _compare("non-default params", res, expected, u.size, X_TIGHT, P_TIGHT)


def test_open_loop_lower_end_stop_hold(pneumri, lower_stop_case):
    u, expected = lower_stop_case
    held = _clamped_interior(expected.x, -HALF)
    assert held.size > 500, "reference does not rest against -L_c/2"
    assert np.ptp(expected.p_a[held]) > 0.2e5, "pressure should change while held"

    res = pneumri.open_loop(u, dt=DT)
    arrays = _compare("lower end stop", res, expected, u.size)
    assert np.max(np.abs(arrays["x"][held] + HALF)) <= 1e-9, "x not clamped at -L_c/2"
    assert np.max(np.abs(arrays["v"][held])) <= 1e-9, "v not zero at -L_c/2"
    assert arrays["x"][-1] > -HALF + 10e-3, "piston not released from -L_c/2"


def test_open_loop_upper_end_stop_choked_exhaust(pneumri, upper_stop_case):
    u, expected = upper_stop_case
    held = _clamped_interior(expected.x, HALF)
    assert held.size > 500, "reference does not rest against +L_c/2"
    p_choke = ref.DEFAULT_PARAMS["p_0"] / ref.DEFAULT_PARAMS["p_r"]
    exhausting = u < 5.0
    assert np.any(expected.p_l[:-1][exhausting] > p_choke), "no choked exhaust"

    res = pneumri.open_loop(u, state0=UPPER_STOP_STATE0, dt=DT)
    arrays = _compare("upper end stop", res, expected, u.size)
    assert np.max(np.abs(arrays["x"][held] - HALF)) <= 1e-9, "x not clamped at +L_c/2"
    assert np.max(np.abs(arrays["v"][held])) <= 1e-9, "v not zero at +L_c/2"
    assert arrays["x"][-1] < HALF - 10e-3, "piston not released from +L_c/2"


@pytest.mark.parametrize(
    "kind, coarse, fine",
    [
        ("etd4-adaptive", ("etd4-adaptive", 2.0, 2, 200), ("etd4-adaptive", 2.0, 16, 200)),
        ("ros2", ("ros2", 2), ("ros2", 16)),
    ],
)
def test_alternative_schemes_converge_to_the_reference(pneumri, main_case, kind, coarse, fine):
    """The non-default schemes of the integrator comparison (benches/integrators.py) solve
    the same equations: refining them 8x shrinks the pressure error at least 8x (ETDRK4 is
    fourth order, with order reduction at stiff rates; ROS2 is second order) and the fine
    run meets the loose tolerances."""
    u, expected = main_case
    err = []
    for integrator in (coarse, fine):
        res = pneumri.open_loop(u, dt=DT, integrator=integrator)
        err.append(float(np.max(np.abs(np.asarray(res.p_a) - expected.p_a))))
    assert err[1] * 8.0 <= err[0], f"{kind}: p_a error {err[0]:.3g} -> {err[1]:.3g} Pa"
    _compare(f"{kind} fine", res, expected, u.size)


def test_unknown_integrator_names_the_choices(pneumri):
    with pytest.raises(pneumri.ParameterError) as info:
        pneumri.open_loop(np.full(3, 5.0), integrator=("euler", 1))
    assert info.value.field == "integrator"
    assert "etd4-adaptive" in str(info.value)
