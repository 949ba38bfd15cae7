"""Benchmark: the 10 s closed-loop ``sine`` run in pneumri and in four Python baselines.

Run from the repository root::

    python benches/compare.py            # full benchmark (under a minute on 2 cores)
    python benches/compare.py --quick    # fewer repeats, short slow runs, no python-control
    python benches/compare.py --json out.json

Every implementation runs the same model and the same controller (MODEL.md sections 2-6 as
coded in ``crates/pneu_core/src``): the lumped plant with end stops, the valve, the pressure
observer (Eq. 7, exponential Rosenbrock-Euler step) and the adaptive DSC of section 6 with
the alpha-beta velocity estimator; default ``PlantParams``; gains from
``pneumri.DscGains().to_dict()`` read at run time; observer started at 2.0e5 Pa; piston at
rest at ``x_d(0)`` in force balance. Only the plant integrator and the language differ:

1. pneumri (Rust), default integrator (RK4, substeps from the stiffness rule), with and
   without recorded traces; also with RK4 at a fixed 20 substeps for a like-for-like row;
2. plain Python (floats and ``math`` only), plant by RK4 with 20 substeps per 1 ms;
3. numba ``@njit`` of the very same Python functions (compiled, not rewritten);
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
import types
from pathlib import Path

import numpy as np

import pneumri

ROOT = Path(__file__).resolve().parents[1]

#: Control period, s.
DT = 1e-3
#: Length of the benchmarked run, s.
DURATION = 10.0
#: RK4 substeps per period of the Python baselines.
N_SUB = 20
#: Substeps of the fine pneumri run the closed-loop metrics are compared with.
FINE_SUB = 10 * N_SUB
#: The ``sine`` reference of SCENARIOS.md: ``x_d = -A cos(2 pi f t)``.
SINE_AMPLITUDE = 0.0625
SINE_FREQ = 0.5
#: Observer start for both pressures, Pa.
OBSERVER_INIT = 2.0e5
#: Start of the steady-state window of ``steady_error``, s.
STEADY_START = 5.0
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
#: Extension gains set off their defaults for one agreement check.
EXTENSION_GAINS = {
    "obs_injection": 50.0,
    "friction_ref": 0.5,
    "friction_lead": 0.02,
    "ref_lead": 0.03,
    "notch_freq": 8.0,
}

#: Rust's ``std::f64::consts::FRAC_2_PI``.
FRAC_2_PI = 0.636619772367581343075535053490057448

# ---------------------------------------------------------------------------------------
# The model, in plain Python. Every function below uses floats, tuples and ``math`` only,
# so that numba can compile the same source (see ``numba_model``). The arithmetic follows
# crates/pneu_core/src operation by operation (same order, same association), so that the
# results agree with pneumri to round-off. Parameters travel as flat tuples:
#   P = (m, A_a, A_b, A_r, p_b, p_0, V_a0, L_c, V_l, b, F_f, d_f, rt, k_a)    plant
#   V = (p_s, p_0, C_1, C_d0, C_d1, p_r, sqrt(T_s), A_max)                    valve
#   G = gains and controller constants, see ``model_tuples``
# ---------------------------------------------------------------------------------------


def clamp(v, lo, hi):
    """Rust's ``f64::clamp``."""
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


def coulomb_shape(v):
    """Smooth Coulomb shape ``S_f(v) = (2/pi) atan(900 v)`` (Eq. 1)."""
    return FRAC_2_PI * math.atan(900.0 * v)


def _phi(r, p_r, inv_span):
    """Flow function ``phi(r)`` (1 while choked)."""
    if r <= p_r:
        return 1.0
    y = min((r - p_r) * inv_span, 1.0)
    return math.sqrt(1.0 - y * y)


def k_q(p_u, p_d, V):
    """Mass flux ``K_q(p_u, p_d)``, kg/(s m^2), ISO 6358 with E3 (valve.rs ``Valve::k_q``)."""
    C_1, C_d0, C_d1, p_r, sqrt_t = V[2], V[3], V[4], V[5], V[6]
    inv_span = 1.0 / (1.0 - p_r)
    r = p_d / p_u
    cd = max(C_d0 - C_d1 / r, 0.0)
    return cd * (C_1 / sqrt_t) * p_u * _phi(r, p_r, inv_span)


def k_q_with_slopes(p_u, p_d, V):
    """``(K_q, dK_q/dp_u, dK_q/dp_d)`` (valve.rs ``Valve::k_q_with_slopes``)."""
    C_1, C_d0, C_d1, p_r, sqrt_t = V[2], V[3], V[4], V[5], V[6]
    c = C_1 / sqrt_t
    inv_span = 1.0 / (1.0 - p_r)
    inv_u = 1.0 / p_u
    r = p_d * inv_u
    if r <= p_r:
        phi = 1.0
        dphi = 0.0
    else:
        y = min((r - p_r) * inv_span, 1.0)
        w = 1.0 - y * y
        phi = math.sqrt(w)
        dphi = -y * inv_span / math.sqrt(max(w, 1e-12))
    inv_r = 1.0 / r
    cd = C_d0 - C_d1 * inv_r
    if cd > 0.0:
        dcd = C_d1 * inv_r * inv_r
    else:
        cd = 0.0
        dcd = 0.0
    g = cd * phi
    dg = dcd * phi + cd * dphi
    return c * p_u * g, c * (g - r * dg), c * dg


def valve_flow(a_u, p_v, V):
    """Valve mass flow into the line, kg/s (Eq. 5), in valve.rs ``Valve::flow``'s
    operation order (the supply-side ratio as a multiplication, factors folded; against
    the valve's direction ``k_q`` with swapped arguments)."""
    p_s, p_0 = V[0], V[1]
    C_1, C_d0, C_d1, p_r, sqrt_t = V[2], V[3], V[4], V[5], V[6]
    c = C_1 / sqrt_t
    inv_span = 1.0 / (1.0 - p_r)
    if a_u >= 0.0:
        if p_v <= p_s:
            phi = _phi(p_v * (1.0 / p_s), p_r, inv_span)
            cd = max(C_d0 - (C_d1 * p_s) / p_v, 0.0)
            return a_u * c * p_s * cd * phi
        return -a_u * k_q(p_v, p_s, V)
    if p_v >= p_0:
        phi = _phi(p_0 / p_v, p_r, inv_span)
        cd = max(C_d0 - (C_d1 / p_0) * p_v, 0.0)
        return a_u * c * p_v * cd * phi
    return -a_u * k_q(p_0, p_v, V)


def valve_flow_with_slope(a_u, p_v, V):
    """``(mdot_v, d mdot_v / d p_v)`` (valve.rs ``valve_flow_with_slope``)."""
    p_s, p_0 = V[0], V[1]
    if a_u >= 0.0:
        if p_s >= p_v:
            k, _, dk_dd = k_q_with_slopes(p_s, p_v, V)
            return a_u * k, a_u * dk_dd
        k, dk_du, _ = k_q_with_slopes(p_v, p_s, V)
        return -a_u * k, -a_u * dk_du
    area = -a_u
    if p_v >= p_0:
        k, dk_du, _ = k_q_with_slopes(p_v, p_0, V)
        return -area * k, -area * dk_du
    k, _, dk_dd = k_q_with_slopes(p_0, p_v, V)
    return area * k, area * dk_dd


def area_from_voltage(u, a_max):
    """``A_u(u) = A_max clamp((u - 5)/5, -1, 1)``, m^2."""
    return a_max * clamp((u - 5.0) / (10.0 - 5.0), -1.0, 1.0)


def plant_derivative(x, v, p_a, p_l, a_u, P, V, z):
    """Time derivative of ``(x, v, p_a, p_l)`` with ``A_u`` held and ``z = 900 v`` the
    friction argument (plant.rs ``derivative_scalar``)."""
    m, A_a, A_b, A_r, p_b, p_0, V_a0, L_c, V_l, b, F_f, d_f, rt, k_a = P
    half = 0.5 * L_c
    load = p_b * A_b + p_0 * A_r + d_f
    # (2/pi) F_f atan(900 v) / m with the constant factors folded (same equation).
    acc = (p_a * A_a - load - b * v) * (1.0 / m) - (F_f * FRAC_2_PI / m) * math.atan(z)
    # End stops: a piston resting on a stop and pushed into it stays there.
    if (x <= -half and v <= 0.0 and acc < 0.0) or (x >= half and v >= 0.0 and acc > 0.0):
        acc = 0.0
    v_a = (V_a0 + 0.5 * A_a * L_c) + A_a * x
    mdot_a = k_a * p_l * (p_l - p_a)
    dp_a = (rt * mdot_a - A_a * p_a * v) / v_a
    dp_l = (rt / V_l) * (valve_flow(a_u, p_l, V) - mdot_a)
    return v, acc, dp_a, dp_l


def project(x, v, p_a, P):
    """End-stop clamp; rescales ``p_a`` with the volume to keep its mass (plant.rs)."""
    A_a, V_a0, L_c = P[1], P[6], P[7]
    half = 0.5 * L_c
    if x < -half:
        v = max(v, 0.0)
        stop = -half
    elif x > half:
        v = min(v, 0.0)
        stop = half
    else:
        return x, v, p_a
    p_a = p_a * ((V_a0 + A_a * (0.5 * L_c + x)) / (V_a0 + A_a * (0.5 * L_c + stop)))
    return stop, v, p_a


def plant_period(x, v, p_a, p_l, u, n_sub, dt, P, V):
    """One control period of the plant: classical RK4, ``n_sub`` substeps, then project."""
    a_u = area_from_voltage(u, V[7])
    h = dt / n_sub
    hh = 0.5 * h
    h6 = h / 6.0
    # The stage's friction argument 900 (v + c k_v) as 900 v + (900 c) k_v (plant.rs
    # ``Stages``).
    zh, z1 = 900.0 * hh, 900.0 * h
    for _ in range(n_sub):
        z0 = 900.0 * v
        k1x, k1v, k1a, k1l = plant_derivative(x, v, p_a, p_l, a_u, P, V, z0)
        k2x, k2v, k2a, k2l = plant_derivative(
            x + k1x * hh, v + k1v * hh, p_a + k1a * hh, p_l + k1l * hh, a_u, P, V, z0 + k1v * zh
        )
        k3x, k3v, k3a, k3l = plant_derivative(
            x + k2x * hh, v + k2v * hh, p_a + k2a * hh, p_l + k2l * hh, a_u, P, V, z0 + k2v * zh
        )
        k4x, k4v, k4a, k4l = plant_derivative(
            x + k3x * h, v + k3v * h, p_a + k3a * h, p_l + k3l * h, a_u, P, V, z0 + k3v * z1
        )
        x = x + (k1x + (k2x + k3x) * 2.0 + k4x) * h6
        v = v + (k1v + (k2v + k3v) * 2.0 + k4v) * h6
        p_a = p_a + (k1a + (k2a + k3a) * 2.0 + k4a) * h6
        p_l = p_l + (k1l + (k2l + k3l) * 2.0 + k4l) * h6
        x, v, p_a = project(x, v, p_a, P)
    return x, v, p_a, p_l


def phi1(z):
    """``phi_1(z) = (e^z - 1)/z``."""
    if abs(z) < 1e-8:
        return 1.0 + 0.5 * z
    return math.expm1(z) / z


def phi1_slope(z):
    """``phi_1'(z)``."""
    if abs(z) < 1e-3:
        return 0.5 + z / 3.0 + z * z / 8.0
    return (math.exp(z) * (z - 1.0) + 1.0) / (z * z)


def observer_step(p_a, p_l, v_a, v, p_v, a_u, injection, dt, P, V):
    """Eq. 7 over one period, exponential Rosenbrock-Euler step (observer.rs)."""
    A_a, V_l, rt, k_a = P[1], P[8], P[12], P[13]
    a = k_a * p_v
    alpha = rt * a / v_a
    beta = A_a * v / v_a
    gamma = rt * a / V_l
    delta = rt / V_l
    mdot_v, g = valve_flow_with_slope(a_u, p_l, V)
    f0 = alpha * (p_l - p_a) - beta * p_a
    f1 = delta * mdot_v - gamma * (p_l - p_a) + injection * (p_v - p_l)
    m11 = dt * (-alpha - beta)
    m12 = dt * alpha
    m21 = dt * gamma
    m22 = dt * (delta * g - gamma - injection)
    half_tr = 0.5 * (m11 + m22)
    half_diff = 0.5 * (m11 - m22)
    root = math.sqrt(max(half_diff * half_diff + m12 * m21, 0.0))
    l1 = half_tr + root
    l2 = half_tr - root
    # phi_1(M) = c0 I + c1 M, Lagrange interpolation on the two real eigenvalues.
    if root > 1e-7 * (1.0 + abs(half_tr)):
        c1 = (phi1(l1) - phi1(l2)) / (l1 - l2)
        c0 = phi1(l2) - c1 * l2
    else:
        c1 = phi1_slope(half_tr)
        c0 = phi1(half_tr) - c1 * half_tr
    d0 = c0 * f0 + c1 * (m11 * f0 + m12 * f1)
    d1 = c0 * f1 + c1 * (m21 * f0 + m22 * f1)
    return p_a + dt * d0, p_l + dt * d1


def filter_step(y, ybar, factor, rate, first):
    """DSC filter: ``(output, derivative, new state)``, both before the update;
    ``rate = 1/tau``."""
    if first:
        y = ybar
    out = y
    slope = (ybar - out) * rate
    return out, slope, y + factor * (ybar - out)


def controller_init(G, observer_init):
    """Fresh controller state (controller/mod.rs ``initial_state``) as a tuple:
    ``(started, x_prev, p_prev, x_hat, v_hat, p_a_hat, p_l_hat, x2d, sd, zd, b_hat, F_hat,
    d_hat, a_u, notch0..3)``; the filters start on the first step."""
    z, p = 0.0, observer_init
    return (z, z, z, z, z, p, p, z, z, z, G[19], G[20], G[21], z, z, z, z, z)


def controller_step(cs, x_meas, p_meas, x_d, dx_d, ddx_d, P, V, G):
    """One DSC step (controller/mod.rs ``Controller::step``, controller/dsc.rs; kind ``Dsc``;
    faults omitted):
    velocity estimator, observer over the last period, DSC steps 1-5. Returns the new state,
    the valve voltage and whether the command saturated."""
    (started, x_prev, p_prev, x_hat, v_hat, pa_h, pl_h, x2d_s, sd_s, zd_s, b_h, F_h, d_h, a_u,
     n0, n1, n2, n3) = cs  # fmt: skip
    m, A_a, p_0, V_a0, L_c, V_l, rt, k_a = P[0], P[1], P[5], P[6], P[7], P[8], P[12], P[13]
    p_s, A_max = V[0], V[7]
    k1, tau1, k2, tau2, k3, tau3, k4, gamma1, gamma2, gamma3 = G[0:10]
    b_min, b_max, F_min, F_max, d_min, d_max, fric_ref, fric_lead, injection = G[10:19]
    f1, f2, f3, alpha, beta, load, a_bar, robust, dt = G[22:31]
    x = clamp(x_meas, -0.5 * L_c, 0.5 * L_c)
    # Feedback position: raw, or through the notch extension (restarts on its input).
    nb0, nb1, na2, notch_on = G[32:36]
    if notch_on > 0.5:
        if started < 0.5:
            n0 = n1 = n2 = n3 = x
        x_fb = nb0 * x + nb1 * n0 + nb0 * n1 - nb1 * n2 - na2 * n3
        n0, n1, n2, n3 = x, n0, x_fb, n2
    else:
        x_fb = x

    if started > 0.5:
        # Alpha-beta velocity estimator on the sampled position.
        x_pred = x_hat + dt * v_hat
        r = x_fb - x_pred
        x_hat = x_pred + alpha * r
        v_hat = v_hat + beta / dt * r
        # Observer over the last period: chord velocity, midpoint volume, mean p_v.
        pa_h, pl_h = observer_step(
            pa_h,
            pl_h,
            V_a0 + A_a * (0.5 * L_c + 0.5 * (x + x_prev)),
            (x - x_prev) / dt,
            0.5 * (p_meas + p_prev),
            a_u,
            injection,
            dt,
            P,
            V,
        )
    else:
        x_hat = x_fb
        v_hat = 0.0
    x_prev = x
    p_prev = p_meas
    v = v_hat
    first = started < 0.5

    # Step 1 (Eq. 12-13).
    e1 = x_fb - x_d
    ref_lead = G[31]
    x2bar = (dx_d if ref_lead == 0.0 else dx_d + ref_lead * ddx_d) - k1 * e1
    x2d, dx2d, x2d_s = filter_step(x2d_s, x2bar, f1, 1.0 / tau1, first)
    # Step 2 (Eq. 15-20), friction regressor with the friction_ref/friction_lead extension.
    s1 = v - x2d
    s_f = coulomb_shape((1.0 - fric_ref) * v + fric_ref * (x2d + fric_lead * ddx_d))
    inv_m = 1.0 / m
    sbar = ((load + b_h * v + F_h * s_f + d_h) * inv_m + dx2d - (k2 + robust) * s1) * (m / A_a)
    rate = -s1 * inv_m
    b_h = clamp(b_h + dt * gamma1 * v * rate, b_min, b_max)
    F_h = clamp(F_h + dt * gamma2 * coulomb_shape(v) * rate, F_min, F_max)
    d_h = clamp(d_h + dt * gamma3 * rate, d_min, d_max)
    sd, dsd, sd_s = filter_step(sd_s, sbar, f2, 1.0 / tau2, first)
    # Step 3 (Eq. 21-23, E4).
    v_a = V_a0 + A_a * (0.5 * L_c + x)
    rta = rt * k_a * p_meas
    s2 = pa_h - sd
    zbar = ((rta + A_a * v) * pa_h + v_a * (dsd - k3 * s2)) / rta
    zd, dzd, zd_s = filter_step(zd_s, zbar, f3, 1.0 / tau3, first)
    # Step 4 (Eq. 24-25, E5).
    s3 = pl_h - zd
    a = k_a * p_meas
    q_d = a * (pl_h - pa_h) + V_l / rt * (dzd - k4 * s3)
    # Step 5 (Eq. 26): area for q_d, saturated; no pressure difference: open fully.
    if q_d > 0.0:
        k = k_q(p_s, min(pl_h, p_s), V)
    else:
        k = k_q(max(pl_h, p_0), p_0, V)
    if k > 0.0:
        wanted = q_d / k
    else:
        wanted = math.copysign(math.inf, q_d)
    nan = math.isnan(wanted)
    saturated = nan or abs(wanted) >= A_max
    a_u = 0.0 if nan else clamp(wanted, -A_max, A_max)
    u = clamp(5.0 + (10.0 - 5.0) * a_u / A_max, 0.0, 10.0)
    cs = (1.0, x_prev, p_prev, x_hat, v_hat, pa_h, pl_h, x2d_s, sd_s, zd_s, b_h, F_h, d_h, a_u,
          n0, n1, n2, n3)  # fmt: skip
    return cs, u, saturated


def sine_reference(k, dt, amplitude, freq):
    """``(x_d, dx_d, ddx_d)`` of ``-A cos(2 pi f t)`` at ``t = k dt`` (reference.rs)."""
    t = k * dt
    w = 2.0 * math.pi * freq
    s = math.sin(w * t)
    c = math.cos(w * t)
    return -amplitude * c, amplitude * w * s, amplitude * w * w * c


def closed_loop_rk4(n, n_sub, dt, amplitude, freq, y0, observer_init, P, V, G, record):
    """``n`` control steps of the closed loop with the RK4 plant (sim.rs ``simulate``).

    Returns ``(max_abs_error, steady_error (-1 if the run is shorter than 5 s), rms_error,
    x trace, u trace)``; the traces are empty unless ``record``."""
    x, v, p_a, p_l = y0
    cs = controller_init(G, observer_init)
    nrec = n if record else 0
    xs = [0.0] * nrec
    us = [0.0] * nrec
    max_abs = 0.0
    steady = -1.0
    sum_sq = 0.0
    t_steady = STEADY_START - 1e-9 * dt
    for k in range(n):
        x_d, dx_d, ddx_d = sine_reference(k, dt, amplitude, freq)
        cs, u, _ = controller_step(cs, x, p_l, x_d, dx_d, ddx_d, P, V, G)
        e = x - x_d
        err = abs(e)
        max_abs = max(max_abs, err)
        sum_sq += e * e
        if k * dt >= t_steady:
            steady = max(steady, err)
        if record:
            xs[k] = x
            us[k] = u
        x, v, p_a, p_l = plant_period(x, v, p_a, p_l, u, n_sub, dt, P, V)
    return max_abs, steady, math.sqrt(sum_sq / max(n, 1)), xs, us


def open_loop_rk4(us, n_sub, dt, y0, P, V):
    """Drives the RK4 plant with voltages ``us``; ``(x, p_a, p_l)`` at ``len(us) + 1``
    samples."""
    n = len(us)
    x, v, p_a, p_l = y0
    xs = [0.0] * (n + 1)
    pas = [0.0] * (n + 1)
    pls = [0.0] * (n + 1)
    xs[0] = x
    pas[0] = p_a
    pls[0] = p_l
    for k in range(n):
        x, v, p_a, p_l = plant_period(x, v, p_a, p_l, us[k], n_sub, dt, P, V)
        xs[k + 1] = x
        pas[k + 1] = p_a
        pls[k + 1] = p_l
    return xs, pas, pls


#: The model functions that ``numba_model`` compiles (any order: globals resolve at first call).
MODEL_FUNCTIONS = (
    clamp,
    coulomb_shape,
    k_q,
    k_q_with_slopes,
    _phi,
    valve_flow,
    valve_flow_with_slope,
    area_from_voltage,
    plant_derivative,
    project,
    plant_period,
    phi1,
    phi1_slope,
    observer_step,
    filter_step,
    controller_init,
    controller_step,
    sine_reference,
    closed_loop_rk4,
    open_loop_rk4,
)

# ---------------------------------------------------------------------------------------
# Parameters, from pneumri at run time.
# ---------------------------------------------------------------------------------------


def _notch(freq, q, dt):
    """``[b0, b1, a2, on]`` of the position notch (controller/estimator.rs ``Notch::new``)."""
    if not (freq > 0.0 and freq * dt < 0.45):
        return [0.0, 0.0, 0.0, 0.0]
    k = math.tan(math.pi * freq * dt)
    norm = 1.0 / (1.0 + k / q + k * k)
    return [(1.0 + k * k) * norm, 2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm, 1.0]


def model_tuples(params=None, gains=None, dt=DT):
    """``(P, V, G, y0)`` from ``pneumri.PlantParams``/``DscGains`` (defaults: the shipped
    ones, read now) and the ``sine`` start: at rest at ``x_d(0)`` in force balance."""
    p = (pneumri.PlantParams() if params is None else params).to_dict()
    g = (pneumri.DscGains() if gains is None else gains).to_dict()
    rt = p["R"] * p["T_s"]
    k_a = p["A_l"] * p["D_l"] * p["D_l"] / (32.0 * p["R"] * p["T_s"] * p["L_l"] * p["mu"])
    plant = (
        p["m"],
        p["A_a"],
        p["A_b"],
        p["A_r"],
        p["p_b"],
        p["p_0"],
        p["V_a0"],
        p["L_c"],
        p["V_l"],
        p["b"],
        p["F_f"],
        p["d_f"],
        rt,
        k_a,
    )
    valve = (
        p["p_s"],
        p["p_0"],
        p["C_1"],
        p["C_d0"],
        p["C_d1"],
        p["p_r"],
        math.sqrt(p["T_s"]),
        p["A_max"],
    )
    rho = math.exp(-g["omega_v"] * dt)
    # Older builds of pneumri lack the extension gains; their absence means 0 (the paper).
    ext = [float(g.get(name, 0.0)) for name in ("friction_ref", "friction_lead", "obs_injection")]
    ref_lead = float(g.get("ref_lead", 0.0))
    gain = (
        [g[name] for name in ("k1", "tau1", "k2", "tau2", "k3", "tau3", "k4")]
        + [g[name] for name in ("gamma1", "gamma2", "gamma3")]
        + [g[name] for name in ("b_min", "b_max", "F_f_min", "F_f_max", "d_f_min", "d_f_max")]
        + ext
        + [g["b_hat0"], g["F_f_hat0"], g["d_f_hat0"]]
        + [-math.expm1(-dt / g[name]) for name in ("tau1", "tau2", "tau3")]
        + [
            1.0 - rho * rho,
            (1.0 - rho) * (1.0 - rho),
            p["p_b"] * p["A_b"] + p["p_0"] * p["A_r"],
            p["A_a"] / p["m"],
            g["h1"] * g["h1"] / (4.0 * g["eta1"]),
            dt,
            ref_lead,
        ]
        + _notch(float(g.get("notch_freq", 0.0)), float(g.get("notch_q", 0.7)), dt)
    )
    rest = (p["p_b"] * p["A_b"] + p["p_0"] * p["A_r"] + p["d_f"]) / p["A_a"]
    x0 = sine_reference(0, dt, SINE_AMPLITUDE, SINE_FREQ)[0]
    return plant, valve, tuple(float(v) for v in gain), (x0, 0.0, rest, rest)


def steps_of(duration, dt=DT):
    """Control steps of a run, ``round(duration/dt)`` as Rust rounds."""
    return math.floor(duration / dt + 0.5)


# ---------------------------------------------------------------------------------------
# Implementations: closed loop and open loop.
# ---------------------------------------------------------------------------------------


def _metrics(max_abs, steady, rms):
    return {
        "max_abs_error": max_abs,
        "steady_error": steady if steady >= 0.0 else None,
        "rms_error": rms,
    }


def run_plain(duration=DURATION, n_sub=N_SUB, record=True, model=None, gains=None):
    """Closed loop in plain Python (or, with ``model`` = ``numba_model()``, in numba);
    ``gains`` a ``pneumri.DscGains`` (default: the shipped ones)."""
    P, V, G, y0 = model_tuples(gains=gains)
    loop = closed_loop_rk4 if model is None else model["closed_loop_rk4"]
    out = loop(
        steps_of(duration), n_sub, DT, SINE_AMPLITUDE, SINE_FREQ, y0, OBSERVER_INIT, P, V, G, record
    )
    return {"metrics": _metrics(*out[:3]), "x": np.asarray(out[3]), "u": np.asarray(out[4])}


def open_loop_plain(u, n_sub=N_SUB, model=None):
    """Open loop from rest at mid-stroke, plain Python or numba."""
    P, V, _, _ = model_tuples()
    rest = (P[4] * P[2] + P[5] * P[3] + P[11]) / P[1]
    if model is None:
        out = open_loop_rk4([float(v) for v in u], n_sub, DT, (0.0, 0.0, rest, rest), P, V)
    else:
        out = model["open_loop_rk4"](np.asarray(u, float), n_sub, DT, (0.0, 0.0, rest, rest), P, V)
    return tuple(np.asarray(a) for a in out)


def numba_model():
    """The model functions compiled by numba from the same source, or None without numba.

    Each function is re-created with its globals in a fresh namespace whose names are bound
    to the compiled versions, so the compiled ``closed_loop_rk4`` calls compiled helpers."""
    try:
        import numba
    except ImportError:
        return None
    ns = {"math": math, "FRAC_2_PI": FRAC_2_PI, "STEADY_START": STEADY_START}
    for fn in MODEL_FUNCTIONS:
        clone = types.FunctionType(fn.__code__, ns, fn.__name__, fn.__defaults__)
        ns[fn.__name__] = numba.njit(clone)
    return ns


def closed_loop_stepper(n, advance, record=True):
    """Closed loop with the controller above and the plant advanced over period ``k`` by
    ``advance(k, y, u)`` (solve_ivp or python-control)."""
    P, V, G, y0 = model_tuples()
    y = y0
    cs = controller_init(G, OBSERVER_INIT)
    xs, us = [], []
    max_abs, steady, sum_sq = 0.0, -1.0, 0.0
    t_steady = STEADY_START - 1e-9 * DT
    for k in range(n):
        x_d, dx_d, ddx_d = sine_reference(k, DT, SINE_AMPLITUDE, SINE_FREQ)
        cs, u, _ = controller_step(cs, y[0], y[3], x_d, dx_d, ddx_d, P, V, G)
        e = y[0] - x_d
        max_abs = max(max_abs, abs(e))
        sum_sq += e * e
        if k * DT >= t_steady:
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


def _projected(y, P):
    x, v, p_a = project(y[0], y[1], y[2], P)
    return x, v, p_a, y[3]


def ivp_advance(method):
    """Period advance by ``scipy.integrate.solve_ivp``."""
    from scipy.integrate import solve_ivp

    P, V, _, _ = model_tuples()

    def rhs(_t, y, a_u):
        x, v, p_a, p_l = y.tolist()
        return plant_derivative(x, v, p_a, p_l, a_u, P, V, 900.0 * v)

    def advance(k, y, u):
        sol = solve_ivp(
            rhs,
            (k * DT, (k + 1) * DT),
            y,
            method=method,
            rtol=IVP_RTOL,
            atol=IVP_ATOL,
            args=(area_from_voltage(u, V[7]),),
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

    P, V, _, _ = model_tuples()

    def updfcn(_t, y, u, _params):
        x, v, p_a, p_l = y.tolist()
        a_u = area_from_voltage(float(u[0]), V[7])
        return np.array(plant_derivative(x, v, p_a, p_l, a_u, P, V, 900.0 * v))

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
    P, _, _, _ = model_tuples()
    rest = (P[4] * P[2] + P[5] * P[3] + P[11]) / P[1]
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
    """SCENARIOS.md metrics of the first ``n`` samples."""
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
    against ``pneumri.simulate("sine", integrator=("rk4-fixed", n_sub))``."""
    mine = run_plain(duration, n_sub, record=True, model=model, gains=gains)
    ref = pneumri.simulate("sine", duration=duration, integrator=("rk4-fixed", n_sub), gains=gains)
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
    fine = pneumri.simulate("sine", integrator=("rk4-fixed", FINE_SUB))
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
    times, res = timed(lambda: pneumri.simulate("sine", record=False), rep_fast)
    base = add(
        "pneumri (default integrator)",
        times,
        DURATION,
        _pneumri_result(pneumri.simulate("sine")),
        _pneumri_open_loop(u_ol, None),
        "record=False",
    )
    times, res = timed(lambda: pneumri.simulate("sine", record=True), rep_fast)
    add("pneumri, record=True", times, DURATION, _pneumri_result(res), None)
    times, res = timed(
        lambda: pneumri.simulate("sine", integrator=("rk4-fixed", N_SUB), record=False), rep_fast
    )
    add(
        f"pneumri rk4-fixed {N_SUB}",
        times,
        DURATION,
        _pneumri_result(pneumri.simulate("sine", integrator=("rk4-fixed", N_SUB))),
        _pneumri_open_loop(u_ol, ("rk4-fixed", N_SUB)),
        "record=False",
    )

    # 3. numba.
    agreement = {}
    model = numba_model()
    if model is None:
        _log("numba is not installed (pip install numba): row skipped")
    else:
        _log("numba: compiling ...")
        start = time.perf_counter()
        run_plain(0.002, N_SUB, record=True, model=model)
        open_loop_plain(u_ol[:2], N_SUB, model=model)
        compile_s = time.perf_counter() - start
        _, times, ratios, _ = paired(
            lambda: pneumri.simulate("sine", record=False),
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
                lambda: pneumri.simulate("sine", record=False),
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

    print("\nagreement of the Python controller + plant with pneumri (same equations):")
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
