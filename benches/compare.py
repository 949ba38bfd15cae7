"""Benchmark: the 10 s closed-loop ``sine`` run in pneumri and in four Python baselines.

Run from the repository root::

    python benches/compare.py            # full benchmark (under a minute on 2 cores)
    python benches/compare.py --quick    # fewer repeats, short slow runs, no python-control
    python benches/compare.py --json out.json

Every implementation runs the same model and the same controller (docs/model.md sections 2-5):
the lumped plant with end stops, the valve, the pressure observer (Eq. 7, exponential
Rosenbrock-Euler step) and the adaptive DSC of section 6 with the alpha-beta velocity
estimator; default ``PlantParams``; gains from ``pneumri.DscGains().to_dict()`` read at run
time; observer started at 2.0e5 Pa; piston at rest at ``x_d(0)`` in force balance. The
Python baselines share one replica of the model, ``benches/replica.py``, written from the
equations (not in pneumri's operation order: it agrees with pneumri to integrator
tolerance). Only the plant integrator and the language differ:

1. pneumri (Rust), default integrator (RK4, substeps from the stiffness rule), with and
   without recorded traces; also with RK4 at a fixed 20 substeps for a like-for-like row;
2. plain Python (``benches/replica.py``: floats, namedtuples and ``math`` only), plant by
   RK4 with 20 substeps per 1 ms;
3. numba ``njit`` of the very same Python functions (``replica.compiled()``: compiled, not
   rewritten);
4. python-control: the plant is a ``control.nlsys``, simulated by
   ``control.input_output_response`` over each 1 ms period with the command held (a
   constant input over ``[t_k, t_k+1]``, so the zero-order hold is exact), the controller
   runs in Python between periods (python-control has no sampled-data simulation of a
   nonlinear plant with a discrete controller);
5. SciPy ``solve_ivp`` (RK45 and LSODA, rtol 1e-6) over each period, controller in Python.

The solve_ivp based plants (4, 5) clamp at the end stops only at period boundaries (the
``sine`` run never reaches them). The script never asserts timings; it only reports.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import pneumri
from pneumri import scenarios

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / "benches") not in sys.path:
    sys.path.insert(0, str(ROOT / "benches"))
import replica  # benches/replica.py, beside this file

#: Control period, s.
DT = scenarios.DT
#: Length of the benchmarked run (the ``sine`` scenario's), s.
DURATION = scenarios.DURATIONS["sine"]
#: RK4 substeps per period of the Python baselines.
N_SUB = 20
#: Substeps of the fine pneumri run the closed-loop metrics are compared with.
FINE_SUB = 10 * N_SUB
#: The ``sine`` reference of docs/scenarios.md: ``x_d = -A cos(2 pi f t)``.
SINE_AMPLITUDE = 0.0625
SINE_FREQ = 0.5
#: Observer start for both pressures, Pa.
OBSERVER_INIT = scenarios.OBSERVER_INIT
#: Start of the steady-state window of ``steady_error``, s.
STEADY_START = replica.STEADY_START
#: Tolerances of the solve_ivp based plants; atol of (x, v, p_a, p_l) in m, m/s, Pa, Pa.
IVP_RTOL = 1e-6
IVP_ATOL = (1e-9, 1e-8, 1e-2, 1e-2)
#: Project targets.
TARGET_VS_NUMBA = 5.0
TARGET_VS_CONTROL = 1000.0
TARGET_OL_X = 1e-6
TARGET_OL_P = 10.0
TARGET_CL_REL = 0.01
METRIC_NAMES = ("max_abs_error", "steady_error", "rms_error")
#: Extension gains set off their defaults for one agreement check (the replica has no
#: position notch, ``notch_freq``).
EXTENSION_GAINS = {
    "obs_injection": 50.0,
    "friction_ref": 0.5,
    "friction_lead": 0.02,
    "ref_lead": 0.03,
}


# ---------------------------------------------------------------------------------------
# The model: benches/replica.py (plain Python; ``replica.compiled()`` is its numba build).
# ---------------------------------------------------------------------------------------


def model_constants(params=None, gains=None, dt=DT):
    """``(P, G, y0)``: the replica's ``Plant`` and ``Gains`` from ``pneumri.PlantParams``/
    ``DscGains`` (defaults: the shipped ones, read now) and the ``sine`` start, at rest at
    ``x_d(0)`` in force balance."""
    p = (pneumri.PlantParams() if params is None else params).to_dict()
    g = (pneumri.DscGains() if gains is None else gains).to_dict()
    P = replica.plant_constants(p)
    rest = replica.rest_pressure(P)
    x0 = replica.sine_reference(0.0, SINE_AMPLITUDE, SINE_FREQ)[0]
    return P, replica.controller_constants(g, dt), (x0, 0.0, rest, rest)


def steps_of(duration, dt=DT):
    """Control steps of a run, ``round(duration/dt)`` as Rust rounds."""
    return math.floor(duration / dt + 0.5)


def _metrics(max_abs, steady, rms):
    return {
        "max_abs_error": max_abs,
        "steady_error": steady if steady >= 0.0 else None,
        "rms_error": rms,
    }


def run_plain(duration=DURATION, n_sub=N_SUB, record=True, model=None, gains=None):
    """Closed loop of the replica in plain Python (or, with ``model`` =
    ``replica.compiled()``, in numba); ``gains`` a ``pneumri.DscGains`` (default: shipped)."""
    P, G, y0 = model_constants(gains=gains)
    run = (replica if model is None else model).closed_loop
    n = steps_of(duration)
    out = run(n, n_sub, DT, SINE_AMPLITUDE, SINE_FREQ, y0, OBSERVER_INIT, P, G, record)
    return {"metrics": _metrics(*out[:3]), "x": np.asarray(out[3]), "u": np.asarray(out[4])}


def open_loop_plain(u, n_sub=N_SUB, model=None, state0=None):
    """Open loop of the replica from ``state0`` (default: rest at mid-stroke), plain Python
    or numba; ``(x, p_a, p_l)`` arrays at ``len(u) + 1`` samples."""
    P, _, _ = model_constants()
    rest = replica.rest_pressure(P)
    y0 = (0.0, 0.0, rest, rest) if state0 is None else tuple(float(s) for s in state0)
    if model is None:
        out = replica.open_loop([float(v) for v in u], n_sub, DT, y0, P)
    else:
        out = model.open_loop(np.asarray(u, float), n_sub, DT, y0, P)
    return tuple(np.asarray(a) for a in out)


def closed_loop_stepper(n, advance, record=True):
    """Closed loop with the replica's controller and the plant advanced over period ``k``
    by ``advance(k, y, u)`` (solve_ivp or python-control)."""
    P, G, y = model_constants()
    s = replica.controller_init(G, OBSERVER_INIT)
    xs, us = [], []
    max_abs, steady, sum_sq = 0.0, -1.0, 0.0
    for k in range(n):
        x_d, dx_d, ddx_d = replica.sine_reference(k * DT, SINE_AMPLITUDE, SINE_FREQ)
        s, u, _ = replica.controller_step(s, k == 0, y[0], y[3], x_d, dx_d, ddx_d, P, G)
        e = y[0] - x_d
        max_abs = max(max_abs, abs(e))
        sum_sq += e * e
        if k * DT >= STEADY_START - 1e-9 * DT:
            steady = max(steady, abs(e))
        if record:
            xs.append(y[0])
            us.append(u)
        y = advance(k, y, u)
    return {
        "metrics": _metrics(max_abs, steady, math.sqrt(sum_sq / max(n, 1))),
        "x": np.asarray(xs),
        "u": np.asarray(us),
    }


def _rhs(P):
    """The replica's ``plant_rhs`` as ``f(y, a_u)`` for the solve_ivp based plants."""

    def rhs(y, a_u):
        x, v, p_a, p_l = y.tolist()
        return replica.plant_rhs(x, v, p_a, p_l, a_u, P)

    return rhs


def _projected(y, P):
    x, v, p_a = replica.end_stop(y[0], y[1], y[2], P)
    return x, v, p_a, y[3]


def ivp_advance(method):
    """Period advance by ``scipy.integrate.solve_ivp``."""
    from scipy.integrate import solve_ivp

    P, _, _ = model_constants()
    rhs = _rhs(P)

    def advance(k, y, u):
        sol = solve_ivp(
            lambda _t, y, a_u: rhs(y, a_u),
            (k * DT, (k + 1) * DT),
            y,
            method=method,
            rtol=IVP_RTOL,
            atol=IVP_ATOL,
            args=(replica.valve_area(u, P),),
        )
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp failed at t = {k * DT} s: {sol.message}")
        return _projected(sol.y[:, -1].tolist(), P)

    return advance


def control_advance():
    """Period advance by python-control: the plant as ``control.nlsys`` (input: valve
    voltage), ``control.input_output_response`` over ``[t_k, t_k+1]`` with the voltage
    constant (exact zero-order hold), RK45 at the same tolerances as the SciPy rows."""
    import control

    P, _, _ = model_constants()
    rhs = _rhs(P)

    def updfcn(_t, y, u, _params):
        return np.array(rhs(y, replica.valve_area(float(u[0]), P)))

    plant = control.nlsys(updfcn, None, inputs=["u"], states=4, name="lumped_plant")
    kwargs = {"rtol": IVP_RTOL, "atol": IVP_ATOL}

    def advance(k, y, u):
        resp = control.input_output_response(
            plant,
            timepts=np.array([k * DT, (k + 1) * DT]),
            inputs=np.array([[u, u]]),
            initial_state=np.array(y),
            solve_ivp_method="RK45",
            solve_ivp_kwargs=kwargs,
            return_states=True,
        )
        return _projected(resp.states[:, -1].tolist(), P)

    return advance


def open_loop_stepper(u, advance):
    """Open loop from rest at mid-stroke with a period ``advance``."""
    P, _, _ = model_constants()
    rest = replica.rest_pressure(P)
    y = (0.0, 0.0, rest, rest)
    out = [y]
    for k, uk in enumerate(u):
        y = advance(k, y, float(uk))
        out.append(y)
    arr = np.asarray(out)
    return arr[:, 0], arr[:, 2], arr[:, 3]


# ---------------------------------------------------------------------------------------
# Accuracy references.
# ---------------------------------------------------------------------------------------


def _import_file(name, path):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def open_loop_reference():
    """``(u, reference)``: the main sequence of tests/test_open_loop_reference.py (full
    stroke, to about 1.6 mm from -L_c/2) and its Radau solution (rtol 1e-11)."""
    ref = _import_file("reference_model", ROOT / "tests" / "reference_model.py")
    seq = _import_file("test_open_loop_reference", ROOT / "tests" / "test_open_loop_reference.py")
    u = seq.voltage_sequence(seq.MAIN_SEGMENTS, DT)
    return u, ref.solve_open_loop(u, DT)


def open_loop_errors(x, p_a, p_l, ref):
    """``(max |x - x_ref| in m, max |p - p_ref| in Pa over p_a and p_l)``."""
    dx = float(np.max(np.abs(np.asarray(x) - ref.x)))
    dp = max(
        float(np.max(np.abs(np.asarray(p_a) - ref.p_a))),
        float(np.max(np.abs(np.asarray(p_l) - ref.p_l))),
    )
    return dx, dp


def window_metrics(x, x_d, n):
    """The metrics (docs/scenarios.md) of the first ``n`` samples."""
    e = np.asarray(x[:n]) - np.asarray(x_d[:n])
    t = np.arange(n) * DT
    steady = e[t >= STEADY_START - 1e-9 * DT]
    return {
        "max_abs_error": float(np.max(np.abs(e))),
        "steady_error": float(np.max(np.abs(steady))) if steady.size else None,
        "rms_error": float(np.sqrt(np.mean(e * e))),
    }


def closed_loop_accuracy(result, fine):
    """Relative metric differences to the fine run, and max |x - x_fine| (m), over the
    samples the run covers."""
    n = len(result["x"]) if result.get("x") is not None and len(result["x"]) else None
    steps = steps_of(DURATION)
    ref = fine.metrics if n in (None, steps) else window_metrics(fine.x, fine.x_d, n)
    rel = {}
    for name in METRIC_NAMES:
        mine, theirs = result["metrics"].get(name), ref.get(name)
        rel[name] = None if mine is None or theirs is None else abs(mine - theirs) / theirs
    dx = None if n is None else float(np.max(np.abs(result["x"] - fine.x[:n])))
    return rel, dx


# ---------------------------------------------------------------------------------------
# Timing and the table.
# ---------------------------------------------------------------------------------------


def timed(fn, repeats):
    """``(wall time of each call, result of the last call)``."""
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return times, out


def paired(base_fn, other_fn, repeats, base_runs=5):
    """Side-by-side timing: each repeat times ``base_runs`` calls of ``base_fn`` (their
    median) right before one call of ``other_fn``, so that both see the same machine load.
    Returns ``(base times, other times, per-pair ratios other/base, last other result)``."""
    base_t, other_t, ratios, out = [], [], [], None
    for _ in range(repeats):
        tb = statistics.median(timed(base_fn, base_runs)[0])
        start = time.perf_counter()
        out = other_fn()
        to = time.perf_counter() - start
        base_t.append(tb)
        other_t.append(to)
        ratios.append(to / tb)
    return base_t, other_t, ratios, out


def _ratio_note(ratios, ran):
    """The paired ratios (scaled to 10 s) as ``median [min, max]``."""
    r = [x * DURATION / ran for x in ratios]
    return f"paired with pneumri: {statistics.median(r):.3g}x [{min(r):.3g}, {max(r):.3g}]"


def _pneumri_result(res):
    x = res.x if res.trace is not None else None
    return {"metrics": {k: res.metrics[k] for k in METRIC_NAMES}, "x": x}


def _fmt(value, spec, width):
    text = "-" if value is None else format(value, spec)
    return text.rjust(width)


def format_table(rows):
    """The results as a text table."""
    head = (
        f"{'implementation':<34}{'ran':>7}{'wall 10 s':>11}{'x pneumri':>11}"
        f"{'OL |dx|':>10}{'OL |dp|':>10}{'d max':>9}{'d steady':>10}{'d rms':>9}"
        f"{'|x-x_fine|':>11}"
    )
    units = (
        f"{'':<34}{'s':>7}{'s':>11}{'':>11}{'um':>10}{'Pa':>10}{'%':>9}{'%':>10}{'%':>9}{'um':>11}"
    )
    lines = [head, units, "-" * len(head)]
    for r in rows:
        rel = r.get("cl_rel") or {}
        pct = {k: None if rel.get(k) is None else 100.0 * rel[k] for k in METRIC_NAMES}
        lines.append(
            f"{r['name']:<34}{_fmt(r.get('ran_s'), 'g', 7)}{_fmt(r.get('wall_10s'), '.4g', 11)}"
            f"{_fmt(r.get('ratio'), '.3g', 11)}"
            f"{_fmt(None if r.get('ol_dx') is None else 1e6 * r['ol_dx'], '.3g', 10)}"
            f"{_fmt(r.get('ol_dp'), '.3g', 10)}"
            f"{_fmt(pct['max_abs_error'], '.2g', 9)}{_fmt(pct['steady_error'], '.2g', 10)}"
            f"{_fmt(pct['rms_error'], '.2g', 9)}"
            f"{_fmt(None if r.get('cl_dx') is None else 1e6 * r['cl_dx'], '.3g', 11)}"
        )
    return "\n".join(lines)


def trace_agreement(duration, n_sub, model=None, gains=None):
    """Max |x - x_pneumri| (m) and |u - u_pneumri| (V) of the Python (or numba) closed loop
    against ``pneumri.simulate("sine", controller="dsc", integrator=("rk4-fixed", n_sub))``."""
    mine = run_plain(duration, n_sub, record=True, model=model, gains=gains)
    ref = pneumri.simulate(
        "sine", controller="dsc", duration=duration, integrator=("rk4-fixed", n_sub), gains=gains
    )
    return {
        "duration_s": duration,
        "substeps": n_sub,
        "max_dx_m": float(np.max(np.abs(mine["x"] - ref.x))),
        "max_du_V": float(np.max(np.abs(mine["u"] - ref.u))),
    }


def _log(msg):
    print(msg, file=sys.stderr, flush=True)


def _pneumri_open_loop(u, integrator):
    ol = pneumri.open_loop(u, integrator=integrator)
    return ol.x, ol.p_a, ol.p_l


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, short slow runs")
    ap.add_argument("--json", metavar="PATH", help="write the table as JSON")
    ap.add_argument(
        "--control-duration",
        type=float,
        default=DURATION,
        help="simulated length of the python-control run, s (a shorter run is scaled to "
        "10 s; default 10)",
    )
    args = ap.parse_args(argv)
    quick = args.quick
    rep_fast, rep_mid, rep_slow = (5, 3, 1) if quick else (21, 11, 3)
    slow_duration = 0.5 if quick else DURATION
    n10 = steps_of(DURATION)

    _log("references: pneumri fine run, Radau open loop ...")
    fine = pneumri.simulate("sine", controller="dsc", integrator=("rk4-fixed", FINE_SUB))
    u_ol, ol_ref = open_loop_reference()
    rows = []

    def add(name, times, ran, result, ol, note=""):
        rel, dx = closed_loop_accuracy(result, fine) if result is not None else (None, None)
        row = {
            "name": name,
            "ran_s": ran,
            "repeats": len(times),
            "times_s": times,
            "wall_10s": statistics.median(times) * DURATION / ran,
            "scaled": ran < DURATION,
            "cl_rel": rel,
            "cl_dx": dx,
            "note": note,
        }
        if ol is not None:
            row["ol_dx"], row["ol_dp"] = open_loop_errors(*ol, ol_ref)
        rows.append(row)
        return row

    # 1. pneumri.
    _log("pneumri ...")
    times, res = timed(lambda: pneumri.simulate("sine", controller="dsc", record=False), rep_fast)
    base = add(
        "pneumri (default integrator)",
        times,
        DURATION,
        _pneumri_result(pneumri.simulate("sine", controller="dsc")),
        _pneumri_open_loop(u_ol, None),
        "record=False",
    )
    times, res = timed(lambda: pneumri.simulate("sine", controller="dsc", record=True), rep_fast)
    add("pneumri, record=True", times, DURATION, _pneumri_result(res), None)
    times, res = timed(
        lambda: pneumri.simulate(
            "sine", controller="dsc", integrator=("rk4-fixed", N_SUB), record=False
        ),
        rep_fast,
    )
    add(
        f"pneumri rk4-fixed {N_SUB}",
        times,
        DURATION,
        _pneumri_result(
            pneumri.simulate("sine", controller="dsc", integrator=("rk4-fixed", N_SUB))
        ),
        _pneumri_open_loop(u_ol, ("rk4-fixed", N_SUB)),
        "record=False",
    )

    # 3. numba.
    agreement = {}
    model = replica.compiled()
    if model is None:
        _log("numba is not installed (pip install numba): row skipped")
    else:
        _log("numba: compiling ...")
        start = time.perf_counter()
        run_plain(0.002, N_SUB, record=True, model=model)
        open_loop_plain(u_ol[:2], N_SUB, model=model)
        compile_s = time.perf_counter() - start
        _, times, ratios, _ = paired(
            lambda: pneumri.simulate("sine", controller="dsc", record=False),
            lambda: run_plain(DURATION, N_SUB, record=False, model=model),
            rep_mid,
        )
        row = add(
            f"numba RK4-{N_SUB}",
            times,
            DURATION,
            run_plain(DURATION, N_SUB, record=True, model=model),
            open_loop_plain(u_ol, N_SUB, model=model),
            f"first call (compile) {compile_s:.1f} s, not timed; " + _ratio_note(ratios, DURATION),
        )
        row["paired_ratios"] = ratios
        agreement["numba_vs_pneumri_rk4_20"] = trace_agreement(DURATION, N_SUB, model=model)

    # 2. plain Python.
    _log("plain Python ...")
    times, res = timed(lambda: run_plain(slow_duration, N_SUB, record=True), rep_slow)
    add(
        f"plain Python RK4-{N_SUB}",
        times,
        slow_duration,
        res,
        open_loop_plain(u_ol, N_SUB),
    )
    check_duration, check_sub = (1.0, 50) if quick else (DURATION, 50)
    _log(f"plain Python vs pneumri rk4-fixed {check_sub}, {check_duration} s ...")
    agreement["plain_vs_pneumri_rk4_50"] = trace_agreement(check_duration, check_sub)
    # The extension gains off their defaults, so that every branch of the controller is
    # compared (the observer injection is 0 by default).
    ext = pneumri.DscGains().replace(**EXTENSION_GAINS)
    agreement["plain_vs_pneumri_rk4_20_extension_gains"] = trace_agreement(1.0, N_SUB, gains=ext)

    # 5. SciPy.
    for method in ("RK45", "LSODA"):
        _log(f"scipy solve_ivp {method} ...")
        advance = ivp_advance(method)
        times, res = timed(
            lambda a=advance: closed_loop_stepper(steps_of(slow_duration), a), 1 if quick else 2
        )
        add(
            f"scipy solve_ivp {method} per period",
            times,
            slow_duration,
            res,
            open_loop_stepper(u_ol, advance),
            f"rtol {IVP_RTOL:g}",
        )

    # 4. python-control.
    if quick:
        _log("python-control: skipped (--quick)")
    else:
        try:
            import control
        except ImportError:
            control = None
            _log("python-control is not installed (pip install control): row skipped")
        if control is not None:
            _log(f"python-control, {args.control_duration} s ...")
            advance = control_advance()
            _, times, ratios, res = paired(
                lambda: pneumri.simulate("sine", controller="dsc", record=False),
                lambda: closed_loop_stepper(steps_of(args.control_duration), advance),
                2,
            )
            row = add(
                "python-control nlsys per period",
                times,
                args.control_duration,
                res,
                open_loop_stepper(u_ol, advance),
                "RK45 via input_output_response; " + _ratio_note(ratios, args.control_duration),
            )
            row["paired_ratios"] = [x * DURATION / args.control_duration for x in ratios]

    for r in rows:
        r["ratio"] = r["wall_10s"] / base["wall_10s"]

    print(
        f"closed-loop 'sine', {DURATION:g} s ({n10} steps of {DT * 1e3:g} ms); "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (timings may be noisy)"
    )
    print(
        "wall 10 s: median wall time for 10 s of simulated time; rows that ran a shorter "
        "'ran' are scaled linearly to 10 s"
    )
    print(
        f"OL: open loop vs Radau (rtol 1e-11), {len(u_ol)} periods, x down to "
        f"{1e3 * ol_ref.x.min():.1f} mm; d ...: closed-loop metric relative to pneumri "
        f"rk4-fixed {FINE_SUB} over the same samples\n"
    )
    print(format_table(rows))
    if any(r["scaled"] for r in rows):
        print(
            "  scaled rows overstate the 10 s time of the adaptive solvers: the start transient "
            "(valve saturating, piston near -L_c/2 where the chamber is stiffest) costs most"
        )
    for r in rows:
        if r["note"]:
            print(f"  {r['name']}: {r['note']}")

    print(
        "\nagreement of the replica (benches/replica.py) with pneumri at the same RK4 substeps "
        "(same equations, own operation order: round-off, amplified by the loop):"
    )
    for name, a in agreement.items():
        print(
            f"  {name}: {a['duration_s']:g} s, rk4 {a['substeps']}: max |dx| "
            f"{a['max_dx_m']:.2e} m, max |du| {a['max_du_V']:.2e} V"
        )

    targets = {}
    by = {r["name"]: r for r in rows}
    nb = by.get(f"numba RK4-{N_SUB}")
    ctl = by.get("python-control nlsys per period")

    # The verdicts use the paired ratios (each timed right after its own pneumri runs);
    # the table's 'x pneumri' column divides medians taken minutes apart.
    def paired_ratio(row):
        return statistics.median(row["paired_ratios"]) if row else None

    targets["speedup_vs_numba"] = paired_ratio(nb)
    targets["speedup_vs_control"] = paired_ratio(ctl)
    targets["ol_x_m"], targets["ol_p_pa"] = base["ol_dx"], base["ol_dp"]
    targets["ol_met"] = base["ol_dx"] <= TARGET_OL_X and base["ol_dp"] <= TARGET_OL_P
    worst = max(v for v in base["cl_rel"].values() if v is not None)
    targets["cl_worst_rel"] = worst
    targets["cl_met"] = worst <= TARGET_CL_REL

    def verdict(ok):
        return "met" if ok else "NOT met"

    print("\ntargets:")
    if nb:
        print(
            f"  pneumri vs numba RK4-{N_SUB}: {targets['speedup_vs_numba']:.2f}x faster, "
            f"median of paired runs (target >= {TARGET_VS_NUMBA:g}x: "
            f"{verdict(targets['speedup_vs_numba'] >= TARGET_VS_NUMBA)})"
        )
    else:
        print("  pneumri vs numba: not measured (numba missing)")
    if ctl:
        print(
            f"  pneumri vs python-control: {targets['speedup_vs_control']:.0f}x faster, paired "
            f"(target >= {TARGET_VS_CONTROL:g}x: "
            f"{verdict(targets['speedup_vs_control'] >= TARGET_VS_CONTROL)}; "
            f"python-control ran {ctl['ran_s']:g} s{', scaled' if ctl['scaled'] else ''})"
        )
    else:
        print("  pneumri vs python-control: not measured")
    print(
        f"  pneumri open loop: max |dx| {1e6 * base['ol_dx']:.3g} um, max |dp| "
        f"{base['ol_dp']:.3g} Pa (target 1 um / 10 Pa: {verdict(targets['ol_met'])})"
    )
    print(
        f"  pneumri closed-loop metrics vs rk4-fixed {FINE_SUB}: worst {100 * worst:.3g} % "
        f"(target 1 %: {verdict(targets['cl_met'])})"
    )

    if args.json:
        payload = {
            "scenario": "sine",
            "duration_s": DURATION,
            "quick": quick,
            "load_average": os.getloadavg()[0],
            "fine_reference": {"integrator": ["rk4-fixed", FINE_SUB], "metrics": fine.metrics},
            "rows": rows,
            "agreement": agreement,
            "targets": targets,
        }
        Path(args.json).write_text(json.dumps(payload, indent=2))
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
