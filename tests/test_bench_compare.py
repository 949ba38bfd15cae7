"""Smoke test of ``benches/compare.py``: the benchmark compares the same equations.

The benchmark's plain-Python controller and plant (and their numba compilation) follow the
Rust core operation by operation, so against ``pneumri`` with the same fixed RK4 substeps
they must agree to round-off; the solve_ivp based plants (SciPy, python-control) use another
integrator and must agree to its tolerance. Timings are never checked here.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import pneumri

BENCH = Path(__file__).resolve().parents[1] / "benches" / "compare.py"

#: Run length of the closed-loop checks, s, and the RK4 substeps per 1 ms.
DURATION = 0.5
N_SUB = 20
#: Agreement demanded of the same equations: position (m), valve voltage (V).
X_TOL = 1e-9
U_TOL = 1e-6
#: Half stroke L_c/2, m.
HALF = 0.5 * pneumri.PlantParams().L_c
#: Open loop through both end stops: exhaust into -L_c/2, exhaust while held, charge until
#: released, then charge hard into +L_c/2 and rest there.
STOPS_U = np.repeat(
    [5.0, 3.0, 5.0, 4.0, 5.0, 7.0, 5.0, 9.0, 5.0], [50, 200, 550, 200, 300, 120, 150, 250, 200]
)


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_compare", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def pneumri_run():
    res = pneumri.simulate("sine", duration=DURATION, integrator=("rk4-fixed", N_SUB))
    # The run must exercise the loop: the piston travels, the valve works and saturates.
    assert np.ptp(res.x) > 0.03 and np.ptp(res.u) > 1.0
    assert res.metrics["valve_saturation"] > 0.0
    return res


def _assert_same_run(mine, res):
    assert mine["x"].shape == res.x.shape and mine["u"].shape == res.u.shape
    dx = float(np.max(np.abs(mine["x"] - res.x)))
    du = float(np.max(np.abs(mine["u"] - res.u)))
    print(f"\nmax |dx| {dx:.2e} m, max |du| {du:.2e} V")
    assert dx <= X_TOL, f"x differs by {dx:.3e} m"
    assert du <= U_TOL, f"u differs by {du:.3e} V"
    for name in ("max_abs_error", "rms_error"):
        assert mine["metrics"][name] == pytest.approx(res.metrics[name], rel=1e-9, abs=1e-12)


def test_plain_python_reproduces_pneumri(bench, pneumri_run):
    _assert_same_run(bench.run_plain(DURATION, N_SUB), pneumri_run)


def test_plain_python_reproduces_pneumri_with_extension_gains(bench):
    """Every extension off its default: observer injection, the friction regressor and its
    preview, the reference preview (ref_lead) and the position notch."""
    gains = pneumri.DscGains().replace(
        obs_injection=50.0, friction_ref=0.5, friction_lead=0.02, ref_lead=0.03, notch_freq=8.0,
        omega_v=3000.0,
    )
    res = pneumri.simulate("sine", duration=DURATION, integrator=("rk4-fixed", N_SUB), gains=gains)
    _assert_same_run(bench.run_plain(DURATION, N_SUB, gains=gains), res)


def test_plain_python_plant_reproduces_pneumri_through_end_stops(bench):
    res = pneumri.open_loop(STOPS_U, integrator=("rk4-fixed", N_SUB))
    assert np.count_nonzero(res.x == -HALF) > 100 and np.count_nonzero(res.x == HALF) > 100
    x, p_a, p_l = bench.open_loop_plain(STOPS_U, N_SUB)
    assert np.max(np.abs(x - res.x)) <= X_TOL
    assert np.max(np.abs(p_a - res.p_a)) <= 1e-3
    assert np.max(np.abs(p_l - res.p_l)) <= 1e-3


def test_numba_reproduces_pneumri(bench, pneumri_run):
    pytest.importorskip("numba")
    model = bench.numba_model()
    _assert_same_run(bench.run_plain(DURATION, N_SUB, model=model), pneumri_run)
    x, _, _ = bench.open_loop_plain(STOPS_U, N_SUB, model=model)
    res = pneumri.open_loop(STOPS_U, integrator=("rk4-fixed", N_SUB))
    assert np.max(np.abs(x - res.x)) <= X_TOL


@pytest.mark.parametrize("kind", ["scipy", "control"])
def test_ivp_plants_follow_pneumri(bench, kind):
    """solve_ivp at rtol 1e-6 against pneumri with a fine RK4, over 0.1 s."""
    if kind == "scipy":
        pytest.importorskip("scipy")
        advance = bench.ivp_advance("RK45")
    else:
        pytest.importorskip("control")
        advance = bench.control_advance()
    fine = pneumri.simulate("sine", duration=0.1, integrator=("rk4-fixed", 200))
    mine = bench.closed_loop_stepper(bench.steps_of(0.1), advance)
    assert np.max(np.abs(mine["x"] - fine.x)) <= 1e-9
    assert np.max(np.abs(mine["u"] - fine.u)) <= 1e-3


def test_python_api_benchmark_runs_and_checks_identity():
    """``benches/python_api.py`` measures (never asserts) the step round trip and the
    parallel efficiency; here it only has to run, on tiny sizes, and its serial and
    parallel batches must agree (it raises otherwise)."""
    path = BENCH.with_name("python_api.py")
    spec = importlib.util.spec_from_file_location("bench_python_api", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rt = module.step_round_trip(blocks=1, block=2000)
    assert rt["step_ns"] > 0 and rt["block"] == 2000
    pe = module.parallel_efficiency(runs=4, repeats=1)
    assert len(pe["serial_s"]) == len(pe["parallel_s"]) == 1
