"""The benchmark's replica of pneumri's model: lumped plant and DSC controller in plain Python.

``benches/compare.py`` times pneumri against this module run as plain Python and compiled
by numba. It is written once, from the model's equations (docs/model.md: the lumped plant of
Eq. 1-6 with errata E1-E3 and E6, the valve of Eq. 5 in the ISO 6358 form E3, the end
stops, the pressure observer of Eq. 7, the adaptive DSC of Eq. 11-26 with E4 and E5 and the
velocity estimator), in the paper's form and NOT in pneumri's operation order: it agrees
with pneumri to integrator tolerance, not bit for bit (``tests/test_bench_compare.py``).

Only what the benchmark runs is here: the healthy controller step (no fault handling, no
stale-sensor check, no position notch; ``controller_constants`` refuses a notch), the
``sine`` reference and the plant integrated by classical RK4 with ``n_sub`` equal substeps
per control period.

Every model function uses floats, tuples, namedtuples and ``math`` only, so the same source
runs as plain Python and compiles with numba: ``compiled()`` imports this file a second
time, as a separate module, and passes each function of ``KERNELS`` through
``numba.njit`` there (numba resolves the globals a function calls when it first compiles
it, so compiled functions call compiled functions; this module stays plain Python).
numba is optional: ``compiled()`` returns None without it.

Units SI (m, s, kg, Pa). State of the plant: ``(x, v, p_a, p_l)``, piston position in
``[-L_c/2, L_c/2]`` and velocity, chamber A pressure, mean line pressure (the line is an
intermediate chamber; lumped, the valve port pressure is ``p_v = p_l``).
"""

from __future__ import annotations

import importlib.util
import math
from collections import namedtuple

from pneumri.scenarios import STEADY_START  # start of the steady_error window, s

#: Plant and valve parameters (docs/model.md section 9) with three derived constants:
#: ``RT = R T_s``, ``c_a`` of the line conductance ``a(p_v) = c_a p_v`` (Eq. 3 with E2,
#: laminar: ``c_a = A_l D_l^2 / (32 R T_s L_l mu)``) and ``C_q = C_1 / sqrt(T_s)``.
Plant = namedtuple(
    "Plant",
    "m A_a A_b A_r p_b p_0 p_s V_a0 L_c V_l b F_f d_f RT c_a C_q C_d0 C_d1 p_r A_max",
)

#: DSC gains (docs/model.md section 5), the extensions the defaults use, and per-period
#: constants: ``robust = h1^2/(4 eta1)`` (Eq. 15), the filter factors
#: ``phi_i = 1 - exp(-T/tau_i)``, the alpha-beta estimator gains (both poles at
#: ``rho = exp(-omega_v T)``: ``alpha = 1 - rho^2``, ``beta = (1 - rho)^2``) and ``T``.
Gains = namedtuple(
    "Gains",
    "k1 tau1 k2 robust tau2 k3 tau3 k4 gamma1 gamma2 gamma3 "
    "b_min b_max F_min F_max d_min d_max b_hat0 F_hat0 d_hat0 "
    "friction_ref friction_lead obs_injection ref_lead "
    "phi1 phi2 phi3 alpha beta T",
)

#: Controller state between steps: velocity estimator, last samples, observer, the three
#: DSC filters, the adaptive estimates and the command held over the next period.
CtrlState = namedtuple(
    "CtrlState", "x_prev p_prev x_hat v_hat p_a_hat p_l_hat x2d sd zd b_hat F_hat d_hat a_u"
)


# ---------------------------------------------------------------------------------------
# Plant (Eq. 1-6) and valve (Eq. 5).
# ---------------------------------------------------------------------------------------


def friction_shape(v):
    """Smooth Coulomb sign ``S_f(v) = (2/pi) atan(900 v)`` (Eq. 1)."""
    return 2.0 / math.pi * math.atan(900.0 * v)


def chamber_volume(x, P):
    """``V_a(x) = V_a0 + A_a (L_c/2 + x)``, m^3."""
    return P.V_a0 + P.A_a * (0.5 * P.L_c + x)


def mass_flux(p_u, p_d, P):
    """ISO 6358 mass flux ``K_q(p_u, p_d) = C_q C_d p_u phi(p_d/p_u)`` for ``p_u >= p_d``,
    kg/(s m^2), with ``C_d = C_d0 - C_d1 p_u/p_d`` (E3, at least 0) and ``phi = 1`` while
    choked (``p_d/p_u <= p_r``), else ``sqrt(1 - ((r - p_r)/(1 - p_r))^2)``."""
    r = p_d / p_u
    c_d = max(P.C_d0 - P.C_d1 / r, 0.0)
    if r <= P.p_r:
        return P.C_q * c_d * p_u
    y = (r - P.p_r) * (1.0 / (1.0 - P.p_r))
    return P.C_q * c_d * p_u * math.sqrt(max(1.0 - y * y, 0.0))


def mass_flux_slopes(p_u, p_d, P):
    """``(dK_q/dp_u, dK_q/dp_d)`` of ``mass_flux``; with ``g(r) = C_d(r) phi(r)``,
    ``K_q = C_q p_u g(p_d/p_u)``. The slope of ``phi`` is infinite at ``r = 1``; it is
    capped there (``phi >= 1e-6``), as it only feeds the observer's linearisation."""
    r = p_d / p_u
    c_d = P.C_d0 - P.C_d1 / r
    dc_d = P.C_d1 / (r * r)
    if c_d <= 0.0:
        c_d, dc_d = 0.0, 0.0
    if r <= P.p_r:
        phi, dphi = 1.0, 0.0
    else:
        y = min((r - P.p_r) / (1.0 - P.p_r), 1.0)
        phi = math.sqrt(1.0 - y * y)
        dphi = -y / ((1.0 - P.p_r) * max(phi, 1e-6))
    g = c_d * phi
    dg = dc_d * phi + c_d * dphi
    return P.C_q * (g - r * dg), P.C_q * dg


def valve_flow(a_u, p_v, P):
    """Valve mass flow into the line, kg/s (Eq. 5): ``|A_u| K_q`` from the supply
    (``A_u > 0``) or to the ambient (``A_u < 0``); against a reversed pressure difference
    the flow reverses, ``K_q`` with swapped arguments."""
    p_ext = P.p_s if a_u >= 0.0 else P.p_0
    if p_ext >= p_v:
        return abs(a_u) * mass_flux(p_ext, p_v, P)
    return -abs(a_u) * mass_flux(p_v, p_ext, P)


def valve_flow_slope(a_u, p_v, P):
    """``d valve_flow / d p_v``, kg/(s Pa)."""
    p_ext = P.p_s if a_u >= 0.0 else P.p_0
    if p_ext >= p_v:
        return abs(a_u) * mass_flux_slopes(p_ext, p_v, P)[1]
    return -abs(a_u) * mass_flux_slopes(p_v, p_ext, P)[0]


def valve_area(u, P):
    """Signed orifice area ``A_u = A_max clamp((u - 5)/5, -1, 1)`` for ``u`` volts, m^2."""
    return P.A_max * min(max((u - 5.0) / 5.0, -1.0), 1.0)


def valve_voltage(a_u, P):
    """Inverse of ``valve_area`` on ``[-A_max, A_max]``: ``u = 5 + 5 A_u/A_max`` in [0, 10]."""
    return min(max(5.0 + 5.0 * a_u / P.A_max, 0.0), 10.0)


def plant_rhs(x, v, p_a, p_l, a_u, P):
    """Time derivative of ``(x, v, p_a, p_l)`` with the orifice area ``a_u`` held.

    Eq. 1: ``m dv/dt = p_a A_a - p_b A_b - p_0 A_r - b v - F_f S_f(v) - d_f``; a piston on
    an end stop and pushed into it stays there. Eq. 2-4 (isothermal chamber and line, the
    line flow ``mdot_a = a(p_l) (p_l - p_a)``):
    ``dp_a/dt = (RT mdot_a - A_a p_a v) / V_a(x)``, ``dp_l/dt = RT/V_l (mdot_v - mdot_a)``.
    (Divisions by constants are written as products with their reciprocal, which the
    compiler hoists out of the loop; the constant forces come before the velocity terms,
    off the substep's latency chain through ``atan``.)
    """
    force = (
        p_a * P.A_a - P.p_b * P.A_b - P.p_0 * P.A_r - P.d_f - P.b * v - P.F_f * friction_shape(v)
    )
    half = 0.5 * P.L_c
    if (x <= -half and v <= 0.0 and force < 0.0) or (x >= half and v >= 0.0 and force > 0.0):
        force = 0.0
    mdot_a = P.c_a * p_l * (p_l - p_a)
    dp_a = (P.RT * mdot_a - P.A_a * p_a * v) / chamber_volume(x, P)
    dp_l = P.RT / P.V_l * (valve_flow(a_u, p_l, P) - mdot_a)
    return v, force * (1.0 / P.m), dp_a, dp_l


def end_stop(x, v, p_a, P):
    """A position past a stop goes back onto it, without the velocity into the stop; the
    chamber keeps its gas mass (``p_a V_a`` at the clamped position as before)."""
    half = 0.5 * P.L_c
    if x < -half:
        stop, v = -half, max(v, 0.0)
    elif x > half:
        stop, v = half, min(v, 0.0)
    else:
        return x, v, p_a
    return stop, v, p_a * chamber_volume(x, P) / chamber_volume(stop, P)


def plant_period(x, v, p_a, p_l, u, n_sub, dt, P):
    """One control period of ``dt`` with the voltage ``u`` held: classical RK4 in ``n_sub``
    equal substeps, the end stops applied after each."""
    a_u = valve_area(u, P)
    h = dt / n_sub
    for _ in range(n_sub):
        k1 = plant_rhs(x, v, p_a, p_l, a_u, P)
        k2 = plant_rhs(
            x + 0.5 * h * k1[0],
            v + 0.5 * h * k1[1],
            p_a + 0.5 * h * k1[2],
            p_l + 0.5 * h * k1[3],
            a_u,
            P,
        )
        k3 = plant_rhs(
            x + 0.5 * h * k2[0],
            v + 0.5 * h * k2[1],
            p_a + 0.5 * h * k2[2],
            p_l + 0.5 * h * k2[3],
            a_u,
            P,
        )
        k4 = plant_rhs(x + h * k3[0], v + h * k3[1], p_a + h * k3[2], p_l + h * k3[3], a_u, P)
        x = x + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        v = v + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        p_a = p_a + h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        p_l = p_l + h / 6.0 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
        x, v, p_a = end_stop(x, v, p_a, P)
    return x, v, p_a, p_l


# ---------------------------------------------------------------------------------------
# Observer (Eq. 7) and controller (section 6).
# ---------------------------------------------------------------------------------------


def phi1(z):
    """``phi_1(z) = (e^z - 1)/z`` (1 at 0)."""
    if abs(z) < 1e-8:
        return 1.0 + 0.5 * z
    return math.expm1(z) / z


def phi1_slope(z):
    """``phi_1'(z) = (e^z (z - 1) + 1)/z^2`` (1/2 at 0)."""
    if abs(z) < 1e-3:
        return 0.5 + z / 3.0 + z * z / 8.0
    return (math.exp(z) * (z - 1.0) + 1.0) / (z * z)


def observer_step(p_a, p_l, V_a, v, p_v, a_u, dt, P, G):
    """Eq. 7 over one period with ``V_a``, ``v``, ``p_v`` and ``a_u`` held:
    ``dp_a/dt = RT a (p_l - p_a)/V_a - A_a v p_a/V_a``,
    ``dp_l/dt = RT/V_l (mdot_v(p_l) - a (p_l - p_a)) + L (p_v - p_l)``, ``a = c_a p_v``
    (``L`` the ``obs_injection`` extension). Exponential Rosenbrock-Euler step: the valve
    flow linearised at the start, the linear 2x2 system solved exactly,
    ``y_1 = y_0 + T phi_1(T J) f(y_0)``."""
    a = P.c_a * p_v
    f_a = P.RT * a * (p_l - p_a) / V_a - P.A_a * v * p_a / V_a
    f_l = P.RT / P.V_l * (valve_flow(a_u, p_l, P) - a * (p_l - p_a)) + G.obs_injection * (p_v - p_l)
    # M = T J; its eigenvalues are real (m12 m21 >= 0).
    m11 = dt * (-P.RT * a / V_a - P.A_a * v / V_a)
    m12 = dt * P.RT * a / V_a
    m21 = dt * P.RT * a / P.V_l
    m22 = dt * (P.RT / P.V_l * (valve_flow_slope(a_u, p_l, P) - a) - G.obs_injection)
    # phi_1(M) = c0 I + c1 M, interpolating phi_1 on the eigenvalues l1, l2 of M.
    mean = 0.5 * (m11 + m22)
    root = math.sqrt(max(0.25 * (m11 - m22) ** 2 + m12 * m21, 0.0))
    l1, l2 = mean + root, mean - root
    if root > 1e-7 * (1.0 + abs(mean)):
        c1 = (phi1(l1) - phi1(l2)) / (l1 - l2)
    else:
        c1 = phi1_slope(mean)  # coincident eigenvalues: the divided difference's limit
    c0 = phi1(l2) - c1 * l2
    d_a = c0 * f_a + c1 * (m11 * f_a + m12 * f_l)
    d_l = c0 * f_l + c1 * (m21 * f_a + m22 * f_l)
    return p_a + dt * d_a, p_l + dt * d_l


def dsc_filter(y, ybar, factor, tau, first):
    """First-order filter ``tau y' + y = ybar``, exact for ``ybar`` held over the period
    (``factor = 1 - exp(-T/tau)``); starts on its input. Returns the output and its
    derivative ``(ybar - y)/tau`` at this sample, and the filter state of the next one."""
    if first:
        y = ybar
    return y, (ybar - y) / tau, y + factor * (ybar - y)


def controller_init(G, observer_init):
    """Fresh state: a-priori estimates, observer at ``observer_init`` Pa (both pressures),
    valve neutral; the estimator and the filters start on the first step."""
    p = observer_init
    return CtrlState(0.0, 0.0, 0.0, 0.0, p, p, 0.0, 0.0, 0.0, G.b_hat0, G.F_hat0, G.d_hat0, 0.0)


def controller_step(s, first, x_meas, p_v, x_d, dx_d, ddx_d, P, G):
    """One control step at a sampling instant: velocity estimate, observer over the last
    period, DSC steps 1-5 and the adaptation. Returns ``(new state, voltage, saturated)``."""
    T = G.T
    x = min(max(x_meas, -0.5 * P.L_c), 0.5 * P.L_c)
    if first:
        x_hat, v_hat = x, 0.0
        p_a_hat, p_l_hat = s.p_a_hat, s.p_l_hat
    else:
        # Alpha-beta filter on the sampled position.
        x_pred = s.x_hat + T * s.v_hat
        x_hat = x_pred + G.alpha * (x - x_pred)
        v_hat = s.v_hat + G.beta / T * (x - x_pred)
        # Observer over the last period: the chord velocity, the midpoint volume, the mean
        # port pressure and the command that was held.
        p_a_hat, p_l_hat = observer_step(
            s.p_a_hat,
            s.p_l_hat,
            chamber_volume(0.5 * (x + s.x_prev), P),
            (x - s.x_prev) / T,
            0.5 * (p_v + s.p_prev),
            s.a_u,
            T,
            P,
            G,
        )
    v = v_hat

    # Step 1 (Eq. 12-13): virtual velocity (with the ref_lead preview of dx_d).
    e1 = x - x_d
    x2d, dx2d, x2d_next = dsc_filter(
        s.x2d, dx_d + G.ref_lead * ddx_d - G.k1 * e1, G.phi1, G.tau1, first
    )
    # Step 2 (Eq. 14-20): virtual chamber pressure. Friction compensation with S_f of the
    # virtual velocity previewed by friction_lead, blended by friction_ref with S_f(v^)
    # (the extension of the defaults; 0 is the paper's); the adaptation (Eq. 16-18,
    # projection by clamping) keeps the paper's regressor S_f(v^).
    s1 = v - x2d
    s_f = friction_shape(
        (1.0 - G.friction_ref) * v + G.friction_ref * (x2d + G.friction_lead * ddx_d)
    )
    load = P.p_b * P.A_b + P.p_0 * P.A_r + s.b_hat * v + s.F_hat * s_f + s.d_hat
    sbar = P.m / P.A_a * (load / P.m + dx2d - (G.k2 + G.robust) * s1)
    b_hat = min(max(s.b_hat - T * G.gamma1 * v * s1 / P.m, G.b_min), G.b_max)
    F_hat = min(max(s.F_hat - T * G.gamma2 * friction_shape(v) * s1 / P.m, G.F_min), G.F_max)
    d_hat = min(max(s.d_hat - T * G.gamma3 * s1 / P.m, G.d_min), G.d_max)
    sd, dsd, sd_next = dsc_filter(s.sd, sbar, G.phi2, G.tau2, first)
    # Step 3 (Eq. 21-23, E4): virtual line pressure, a = a(p_v) from the measured p_v.
    V_a = chamber_volume(x, P)
    a = P.c_a * p_v
    s2 = p_a_hat - sd
    zbar = p_a_hat + V_a / (P.RT * a) * (P.A_a * v * p_a_hat / V_a + dsd - G.k3 * s2)
    zd, dzd, zd_next = dsc_filter(s.zd, zbar, G.phi3, G.tau3, first)
    # Step 4 (Eq. 24-25, E5): wanted valve mass flow.
    s3 = p_l_hat - zd
    q_d = a * (p_l_hat - p_a_hat) + P.V_l / P.RT * (dzd - G.k4 * s3)
    # Step 5 (Eq. 26): the orifice area for q_d, saturated; no pressure difference in the
    # wanted direction: open fully that way.
    if q_d > 0.0:
        k = mass_flux(P.p_s, min(p_l_hat, P.p_s), P)
    else:
        k = mass_flux(max(p_l_hat, P.p_0), P.p_0, P)
    wanted = q_d / k if k > 0.0 else math.copysign(math.inf, q_d)
    saturated = math.isnan(wanted) or abs(wanted) >= P.A_max
    a_u = 0.0 if math.isnan(wanted) else min(max(wanted, -P.A_max), P.A_max)
    state = CtrlState(
        x, p_v, x_hat, v_hat, p_a_hat, p_l_hat, x2d_next, sd_next, zd_next, b_hat, F_hat, d_hat, a_u
    )
    return state, valve_voltage(a_u, P), saturated


def sine_reference(t, amplitude, freq):
    """``(x_d, dx_d/dt, d^2x_d/dt^2)`` of the ``sine`` reference ``x_d = -A cos(2 pi f t)``."""
    w = 2.0 * math.pi * freq
    return (
        -amplitude * math.cos(w * t),
        amplitude * w * math.sin(w * t),
        amplitude * w * w * math.cos(w * t),
    )


# ---------------------------------------------------------------------------------------
# Runs.
# ---------------------------------------------------------------------------------------


def closed_loop(n, n_sub, dt, amplitude, freq, y0, observer_init, P, G, record):
    """``n`` control steps of the ``sine`` closed loop: at each sample the controller
    measures ``x`` and ``p_v = p_l``, its voltage is held over the period.

    Returns ``(max_abs_error, steady_error (-1 if the run ends before STEADY_START),
    rms_error, x trace, u trace)``; the traces are empty unless ``record``."""
    x, v, p_a, p_l = y0
    s = controller_init(G, observer_init)
    xs = [0.0] * (n if record else 0)
    us = [0.0] * (n if record else 0)
    max_abs, steady, sum_sq = 0.0, -1.0, 0.0
    for k in range(n):
        t = k * dt
        x_d, dx_d, ddx_d = sine_reference(t, amplitude, freq)
        s, u, _ = controller_step(s, k == 0, x, p_l, x_d, dx_d, ddx_d, P, G)
        err = abs(x - x_d)
        max_abs = max(max_abs, err)
        sum_sq += err * err
        if t >= STEADY_START - 1e-9 * dt:
            steady = max(steady, err)
        if record:
            xs[k] = x
            us[k] = u
        x, v, p_a, p_l = plant_period(x, v, p_a, p_l, u, n_sub, dt, P)
    return max_abs, steady, math.sqrt(sum_sq / max(n, 1)), xs, us


def open_loop(us, n_sub, dt, y0, P):
    """Drives the plant from ``y0`` with the voltages ``us``; ``(x, p_a, p_l)`` lists at
    ``len(us) + 1`` samples."""
    x, v, p_a, p_l = y0
    xs, pas, pls = [x], [p_a], [p_l]
    for k in range(len(us)):
        x, v, p_a, p_l = plant_period(x, v, p_a, p_l, us[k], n_sub, dt, P)
        xs.append(x)
        pas.append(p_a)
        pls.append(p_l)
    return xs, pas, pls


#: The functions ``compiled()`` passes through ``numba.njit``.
KERNELS = (
    "friction_shape",
    "chamber_volume",
    "mass_flux",
    "mass_flux_slopes",
    "valve_flow",
    "valve_flow_slope",
    "valve_area",
    "valve_voltage",
    "plant_rhs",
    "end_stop",
    "plant_period",
    "phi1",
    "phi1_slope",
    "observer_step",
    "dsc_filter",
    "controller_init",
    "controller_step",
    "sine_reference",
    "closed_loop",
    "open_loop",
)


# ---------------------------------------------------------------------------------------
# Parameters (from pneumri's ``PlantParams.to_dict()`` / ``DscGains.to_dict()``) and numba.
# ---------------------------------------------------------------------------------------


def plant_constants(p):
    """``Plant`` from a dict of the model's symbols (``pneumri.PlantParams().to_dict()``)."""
    c_a = p["A_l"] * p["D_l"] ** 2 / (32.0 * p["R"] * p["T_s"] * p["L_l"] * p["mu"])
    derived = {"RT": p["R"] * p["T_s"], "c_a": c_a, "C_q": p["C_1"] / math.sqrt(p["T_s"])}
    return Plant(*(float(derived[f] if f in derived else p[f]) for f in Plant._fields))


def controller_constants(g, dt):
    """``Gains`` from a dict of gains (``pneumri.DscGains().to_dict()``) for the period
    ``dt``; an extension the replica lacks (the position notch) raises ValueError."""
    if g["notch_freq"] != 0.0:
        raise ValueError("the replica has no position notch (notch_freq must be 0)")
    rho = math.exp(-g["omega_v"] * dt)
    renamed = {"F_min": "F_f_min", "F_max": "F_f_max", "d_min": "d_f_min", "d_max": "d_f_max"}
    renamed.update({"F_hat0": "F_f_hat0", "d_hat0": "d_f_hat0"})
    derived = {
        "robust": g["h1"] ** 2 / (4.0 * g["eta1"]),
        "phi1": -math.expm1(-dt / g["tau1"]),
        "phi2": -math.expm1(-dt / g["tau2"]),
        "phi3": -math.expm1(-dt / g["tau3"]),
        "alpha": 1.0 - rho * rho,
        "beta": (1.0 - rho) ** 2,
        "T": dt,
    }
    return Gains(
        *(float(derived[f] if f in derived else g[renamed.get(f, f)]) for f in Gains._fields)
    )


def rest_pressure(P):
    """Chamber pressure that holds the piston at rest, ``(p_b A_b + p_0 A_r + d_f)/A_a``."""
    return (P.p_b * P.A_b + P.p_0 * P.A_r + P.d_f) / P.A_a


_COMPILED = []


def compiled():
    """The kernels compiled by numba, as a module (this file imported a second time, each
    function of ``KERNELS`` replaced by its ``numba.njit``), or None without numba.
    Compilation happens on the first call of each function; the module is built once."""
    try:
        import numba
    except ImportError:
        return None
    if not _COMPILED:
        spec = importlib.util.spec_from_file_location("replica_numba", __file__)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        for name in KERNELS:
            setattr(module, name, numba.njit(getattr(module, name)))
        _COMPILED.append(module)
    return _COMPILED[0]
