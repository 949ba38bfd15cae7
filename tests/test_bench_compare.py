"""Tests of ``benches/compare.py`` and of the model replica it times, ``benches/replica.py``.

The replica is written from the equations, not in pneumri's operation order, so it is held
to integrator tolerance, not to bit identity: its plant (RK4, 20 substeps per period) must
follow pneumri's (default integrator) as closely as two integrators that both meet the
project's open-loop accuracy target can, its controller must follow ``pneumri.Controller``
fed the same measurements to round-off, and its closed loop must meet the closed-loop
target against pneumri's. ``test_bounds_catch_a_wrong_replica`` checks that these bounds
fail for a replica with a 1 % wrong parameter or a wrong sign. The numba rows skip without
numba; timings are never checked here.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pneumri

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benches" / "compare.py"

#: The closed-loop target: metrics within 1 % of the reference run (benches/README.md).
CL_REL = 0.01
#: Controller fed the same measurements: max |u - u_pneumri|, V. Without a plant in the
#: loop nothing amplifies the round-off of a reordered computation (1e-16 relative per
#: operation, adding up at most linearly over 10^4 steps of stable filters and
#: integrators); a real error of the control law moves u by far more than a microvolt.
U_TOL = 1e-6
IMPLS = ["python", "numba"]


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_compare", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def olr(bench):
    """tests/test_open_loop_reference.py: its voltage sequences and accuracy targets."""
    path = ROOT / "tests" / "test_open_loop_reference.py"
    return bench._import_file("test_open_loop_reference", path)


@pytest.fixture(scope="module", params=IMPLS)
def impl(request, bench):
    """``(name, model)``: model None for plain Python, the numba build otherwise."""
    if request.param == "numba":
        pytest.importorskip("numba")
        return "numba", bench.replica.compiled()
    return "python", None


def _open_loop_bounds(olr, kind):
    """Bounds on the replica's open loop against pneumri's: the default integrator is held to
    ``X_TIGHT``/``P_TIGHT`` (1 um / 10 Pa) against the Radau reference on the main sequence
    and to ``X_TOL``/``P_TOL`` on the end-stop sequences (tests/test_open_loop_reference.py).
    RK4 with 20 substeps (h = 50 us, h lambda <= 0.9 at the stiffest point, where the
    default rule allows 2) meets them too, so two correct plants differ by at most twice."""
    if kind == "main":
        return 2.0 * olr.X_TIGHT, 2.0 * olr.P_TIGHT
    return 2.0 * olr.X_TOL, 2.0 * olr.P_TOL


def _deviation(mine, res):
    """Max |dx| (m) and max |dp| over p_a and p_l (Pa) of ``(x, p_a, p_l)`` to ``res``."""
    x, p_a, p_l = (np.asarray(a) for a in mine)
    assert x.shape == res.x.shape
    dp = max(np.max(np.abs(p_a - res.p_a)), np.max(np.abs(p_l - res.p_l)))
    return float(np.max(np.abs(x - res.x))), float(dp)


def _sequence(olr, kind):
    """``(u, state0)`` of a sequence of tests/test_open_loop_reference.py."""
    if kind == "main":
        return olr.voltage_sequence(olr.MAIN_SEGMENTS), None
    if kind == "lower-stop":
        return olr.voltage_sequence(olr.LOWER_STOP_SEGMENTS), None
    return olr.voltage_sequence(olr.UPPER_STOP_SEGMENTS), olr.UPPER_STOP_STATE0


@pytest.mark.parametrize("kind", ["main", "lower-stop", "upper-stop"])
def test_replica_plant_follows_pneumri_open_loop(bench, olr, impl, kind):
    u, state0 = _sequence(olr, kind)
    res = pneumri.open_loop(u) if state0 is None else pneumri.open_loop(u, state0=state0)
    half = 0.5 * pneumri.PlantParams().L_c
    # The sequences visit what they are for: near -L_c/2 (the stiffest chamber), or resting
    # on a stop.
    if kind == "main":
        assert res.x.min() < -half + 0.002 and res.x.max() > half - 0.015
    else:
        stop = -half if kind == "lower-stop" else half
        assert np.count_nonzero(res.x == stop) > 100
    mine = bench.open_loop_plain(u, bench.N_SUB, model=impl[1], state0=state0)
    if kind != "main":
        assert np.count_nonzero(mine[0] == stop) > 100
    dx, dp = _deviation(mine, res)
    x_tol, p_tol = _open_loop_bounds(olr, kind)
    print(f"\n{impl[0]} {kind}: max |dx| {dx:.2e} m, max |dp| {dp:.2e} Pa")
    assert dx <= x_tol and dp <= p_tol, (dx, dp)


def _controller_voltages(rep, P, G, res):
    """The replica controller fed the measurements ``x``, ``p_v = p_l`` of run ``res``."""
    s = rep.controller_init(G, 2.0e5)
    us = np.empty(res.x.size)
    for k in range(res.x.size):
        ref = rep.sine_reference(k * 1e-3, 0.0625, 0.5)
        s, us[k], _ = rep.controller_step(s, k == 0, float(res.x[k]), float(res.p_l[k]), *ref, P, G)
    return us


EXTENSION_GAINS = {
    "obs_injection": 50.0,
    "friction_ref": 0.5,
    "friction_lead": 0.02,
    "ref_lead": 0.03,
    "omega_v": 3000.0,
}


def _pneumri_controller_case(bench, name):
    """``(gains, closed-loop run, pneumri.Controller's voltages on its measurements)``."""
    gains = pneumri.DscGains()
    if name == "extensions":
        gains = gains.replace(**EXTENSION_GAINS)
    res = pneumri.simulate("sine", controller="dsc", gains=gains)
    ctrl = pneumri.Controller(gains=gains, controller="dsc")
    u = np.empty(res.x.size)
    for k in range(res.x.size):
        ref = bench.replica.sine_reference(k * 1e-3, 0.0625, 0.5)
        u[k] = ctrl.step(float(res.x[k]), float(res.p_l[k]), *ref)
    return gains, res, u


@pytest.fixture(scope="module", params=["default", "extensions"])
def controller_case(request, bench):
    return _pneumri_controller_case(bench, request.param)


@pytest.fixture(scope="module")
def default_controller_case(bench):
    return _pneumri_controller_case(bench, "default")


def test_replica_controller_follows_pneumri_controller(bench, controller_case):
    gains, res, u_pn = controller_case
    P, G, _ = bench.model_constants(gains=gains)
    # The run exercises the law: the valve works and saturates at times.
    assert np.ptp(u_pn) > 5.0 and 0.0 < res.metrics["valve_saturation"] < 0.5
    du = float(np.max(np.abs(_controller_voltages(bench.replica, P, G, res) - u_pn)))
    print(f"\nmax |du| {du:.2e} V")
    assert du <= U_TOL


@pytest.mark.parametrize("gains", ["default", "extensions"])
def test_replica_closed_loop_meets_the_target_against_pneumri(bench, impl, gains):
    """10 s ``sine``: the metrics within 1 % of pneumri's, and the position everywhere
    within 1 % of pneumri's max error (which bounds every metric's difference by it)."""
    g = pneumri.DscGains()
    if gains == "extensions":
        g = g.replace(**EXTENSION_GAINS)
    res = pneumri.simulate("sine", controller="dsc", gains=g)
    mine = bench.run_plain(bench.DURATION, bench.N_SUB, model=impl[1], gains=g)
    scale = res.metrics["max_abs_error"]
    dx = float(np.max(np.abs(mine["x"] - res.x)))
    print(f"\n{impl[0]} {gains}: max |dx| {dx:.2e} m ({dx / scale:.1e} of max_abs_error)")
    assert dx <= CL_REL * scale
    for name in bench.METRIC_NAMES:
        assert mine["metrics"][name] == pytest.approx(res.metrics[name], rel=CL_REL)


@pytest.mark.parametrize(
    "where, field, factor",
    [("plant", f, 1.01) for f in ("m", "A_a", "V_a0", "V_l", "c_a", "C_q", "F_f", "d_f")]
    + [("plant", "b", -1.0)]
    + [("gains", f, 1.01) for f in ("k1", "k2", "k3", "k4", "tau2", "gamma3", "friction_lead")]
    + [("gains", "k2", -1.0)],
)
def test_bounds_catch_a_wrong_replica(bench, olr, request, where, field, factor):
    """A parameter 1 % off, or a sign flipped, breaks the bounds above: a plant parameter
    the open-loop bound within the first second of the main sequence, a gain the
    controller's bound."""
    rep = bench.replica
    P, G, _ = bench.model_constants()
    if where == "plant":
        u, _ = _sequence(olr, "main")
        u = u[:1000]
        rest = rep.rest_pressure(P)  # from the true parameters: the same start
        wrong = P._replace(**{field: factor * getattr(P, field)})
        mine = rep.open_loop(
            [float(v) for v in u], bench.N_SUB, bench.DT, (0, 0, rest, rest), wrong
        )
        dx, dp = _deviation(mine, pneumri.open_loop(u))
        x_tol, p_tol = _open_loop_bounds(olr, "main")
        assert dx > x_tol or dp > p_tol, (dx, dp)
    else:
        _, res, u_pn = request.getfixturevalue("default_controller_case")
        wrong = G._replace(**{field: factor * getattr(G, field)})
        du = float(np.max(np.abs(_controller_voltages(rep, P, wrong, res) - u_pn)))
        assert du > U_TOL, du


@pytest.mark.parametrize("kind", ["scipy", "control"])
def test_ivp_plants_meet_the_target_against_pneumri(bench, kind):
    """The solve_ivp based plants (rtol 1e-6) with the replica's controller, over 0.2 s."""
    if kind == "scipy":
        pytest.importorskip("scipy")
        advance = bench.ivp_advance("RK45")
    else:
        pytest.importorskip("control")
        advance = bench.control_advance()
    res = pneumri.simulate("sine", controller="dsc", duration=0.2)
    mine = bench.closed_loop_stepper(bench.steps_of(0.2), advance)
    scale = res.metrics["max_abs_error"]
    assert float(np.max(np.abs(mine["x"] - res.x))) <= CL_REL * scale
    for name in ("max_abs_error", "rms_error"):
        assert mine["metrics"][name] == pytest.approx(res.metrics[name], rel=CL_REL)


def test_replica_refuses_what_it_lacks(bench):
    with pytest.raises(ValueError, match="notch"):
        bench.model_constants(gains=pneumri.DscGains(notch_freq=8.0))


def test_benchmark_script_runs(tmp_path):
    """``compare.py --quick`` as a script: every row it can run is reported (no timing is
    judged)."""
    out = tmp_path / "compare.json"
    proc = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--json", str(out)],
        cwd=ROOT,
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "targets:" in proc.stdout and "plain Python RK4-20" in proc.stdout
    table = json.loads(out.read_text())
    names = [row["name"] for row in table["rows"]]
    assert names[0] == "pneumri (default integrator)" and "plain Python RK4-20" in names
    assert all(row["wall_10s"] > 0.0 for row in table["rows"])
    assert table["targets"]["ol_met"] and table["targets"]["cl_met"]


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
