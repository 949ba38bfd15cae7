"""Independent reference of the lumped open-loop plant (docs/model.md sections 2-3).

Written from the specification alone, with numpy/scipy only (no ``pneumri`` import),
so that ``tests/test_open_loop_reference.py`` can check the project's plant against an
independently computed solution. SI units throughout (m, s, kg, Pa, K).

State vector ``y = (x, v, p_a, p_l)``:

- ``x`` piston position in [-L_c/2, +L_c/2] (m), ``v = dx/dt`` (m/s),
- ``p_a`` chamber A pressure (Pa), ``p_l`` mean transmission line pressure (Pa).

The plant (Eq. 1-6 with errata E1-E3, E6) is integrated with
``scipy.integrate.solve_ivp`` (Radau, tight tolerances, analytic Jacobian), restarted at
every valve period because the right-hand side jumps there. End stops are handled with
terminal events: the piston is clamped at the stop with its velocity removed and rests
there (``x`` fixed, ``v = 0``) until the net force pulls it away again, while the
pressure equations keep running.

Run ``python tests/reference_model.py`` for the self-checks (mass conservation with the
valve closed, the rest state staying at rest, end-stop clamping, agreement with an
explicit integrator, the analytic Jacobian against finite differences).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_ivp

#: Default plant parameters, docs/model.md section 9 (Table 1 with errata E1, E6).
#: ``C_d0`` and ``C_d1`` encode the printed discharge coefficient
#: ``C_d = C_d0 - C_d1 * p_u / p_d`` (= 1.099 - 0.1075 p_u/p_d).
DEFAULT_PARAMS: dict[str, float] = {
    "m": 0.32,  # piston + load mass, kg
    "A_a": 7.854e-5,  # chamber A piston area, m^2
    "A_b": 6.597e-5,  # chamber B annulus area, m^2 (E1)
    "A_r": 1.257e-5,  # rod area, m^2
    "R": 287.0,  # gas constant of air, J/(kg K)
    "T_s": 300.0,  # supply (and upstream) temperature, K
    "p_s": 6e5,  # supply pressure, Pa
    "p_0": 1e5,  # ambient pressure, Pa
    "p_b": 3e5,  # chamber B (tank) pressure, Pa
    "V_a0": 6e-7,  # chamber A dead volume, m^3
    "L_c": 0.150,  # stroke, m (E6)
    "V_l": 1.257e-4,  # line volume, m^3
    "A_l": 1.257e-5,  # line cross-section, m^2
    "D_l": 0.004,  # line inner diameter, m
    "L_l": 10.0,  # line length, m
    "mu": 1.79e-5,  # dynamic viscosity of air, Pa s
    "C_1": 0.0404,  # flow constant, sqrt(K) s/m
    "p_r": 0.29,  # critical pressure ratio (ISO 6358 b)
    "A_max": 2.0e-6,  # maximum effective valve orifice area, m^2
    "b": 10.0,  # viscous friction, N s/m
    "F_f": 2.0,  # Coulomb friction amplitude, N
    "d_f": 1.0,  # constant disturbance force, N
    "C_d0": 1.099,  # discharge coefficient offset, -
    "C_d1": 0.1075,  # discharge coefficient slope in p_u/p_d, -
}

#: Slope of the smooth friction sign S_f(v) = (2/pi) atan(900 v), s/m.
FRICTION_SLOPE = 900.0

#: Default absolute tolerances of (x, v, p_a, p_l), in m, m/s, Pa, Pa.
DEFAULT_ATOL = (1e-13, 1e-10, 1e-4, 1e-4)

# Contact modes of the piston.
FREE = 0
LOWER_STOP = -1
UPPER_STOP = 1

# A mode switch more often than this within one valve period means chattering.
_MAX_SWITCHES_PER_PERIOD = 100

# Penetration (m) a free piston may make into a stop before the impact event fires.
# Without it a piston just released (x exactly at the stop, force ~0 within the event
# root tolerance) would re-trigger the impact event at the start of the next solve.
_STOP_TOL = 1e-12


class OpenLoopResult(NamedTuple):
    """Samples at the valve period boundaries; index 0 is the initial state."""

    t: np.ndarray  # s
    x: np.ndarray  # m
    v: np.ndarray  # m/s
    p_a: np.ndarray  # Pa
    p_l: np.ndarray  # Pa


def make_params(params: dict[str, float] | None = None) -> dict[str, float]:
    """Return the defaults updated with ``params``; unknown names raise KeyError."""
    merged = dict(DEFAULT_PARAMS)
    if params:
        unknown = set(params) - set(merged)
        if unknown:
            raise KeyError(f"unknown plant parameter(s): {sorted(unknown)}")
        merged.update({k: float(v) for k, v in params.items()})
    return merged


def valve_area(u: float, par: dict[str, float]) -> float:
    """Signed orifice area A_u (m^2) for valve voltage ``u`` (V), section 4."""
    return par["A_max"] * min(1.0, max(-1.0, (u - 5.0) / 5.0))


def flow_coefficient(p_u: float, p_d: float, par: dict[str, float]) -> tuple[float, float, float]:
    """ISO 6358 mass flux K_q(p_u, p_d) with erratum E3, for p_u >= p_d (section 4).

    Returns ``(K_q, dK_q/dp_u, dK_q/dp_d)`` in kg/(s m^2) and kg/(s m^2 Pa); the
    discharge coefficient is ``C_d = C_d0 - C_d1 p_u/p_d`` as printed.
    """
    p_r = par["p_r"]
    c = par["C_1"] / math.sqrt(par["T_s"])
    c_d = par["C_d0"] - par["C_d1"] * p_u / p_d
    dcd_dpu = -par["C_d1"] / p_d
    dcd_dpd = par["C_d1"] * p_u / (p_d * p_d)
    r = p_d / p_u
    if r <= p_r:
        phi, dphi_dr = 1.0, 0.0
    else:
        z = (r - p_r) / (1.0 - p_r)
        phi = math.sqrt(max(0.0, 1.0 - z * z))
        # The slope is infinite at p_d = p_u; cap it, it only feeds Newton's method.
        dphi_dr = -z / ((1.0 - p_r) * max(phi, 1e-6))
    k = c * c_d * p_u * phi
    dk_dpu = c * (dcd_dpu * p_u * phi + c_d * phi - c_d * p_u * dphi_dr * p_d / (p_u * p_u))
    dk_dpd = c * (dcd_dpd * p_u * phi + c_d * dphi_dr)
    return k, dk_dpu, dk_dpd


def valve_mass_flow(a_u: float, p_v: float, par: dict[str, float]) -> tuple[float, float]:
    """Valve mass flow into the line mdot_v (kg/s) and d mdot_v / d p_v (section 4).

    ``a_u > 0`` connects supply to the port, ``a_u < 0`` the port to ambient. When the
    pressure difference is reversed the flow reverses, with the same formula and swapped
    arguments.
    """
    if a_u == 0.0:
        return 0.0, 0.0
    area = abs(a_u)
    # The reservoir on the other side of the open orifice.
    p_ext = par["p_s"] if a_u > 0.0 else par["p_0"]
    if p_ext >= p_v:
        k, _, dk_dpd = flow_coefficient(p_ext, p_v, par)
        return area * k, area * dk_dpd
    k, dk_dpu, _ = flow_coefficient(p_v, p_ext, par)
    return -area * k, -area * dk_dpu


def line_conductance_slope(par: dict[str, float]) -> float:
    """Return c, kg/(s Pa^2), in a(p_v) = c p_v (Eq. 3 with E2).

    ``c = A_l D_l^2 / (32 R T_s L_l mu)``: laminar (Hagen-Poiseuille) line conductance.
    """
    return par["A_l"] * par["D_l"] ** 2 / (32.0 * par["R"] * par["T_s"] * par["L_l"] * par["mu"])


def chamber_volume(x: float, par: dict[str, float]) -> float:
    """Chamber A volume V_a(x) = V_a0 + A_a (L_c/2 + x), m^3."""
    return par["V_a0"] + par["A_a"] * (0.5 * par["L_c"] + x)


def net_force(v: float, p_a: float, par: dict[str, float]) -> float:
    """Net force on the piston (right-hand side of Eq. 1), N."""
    friction = par["F_f"] * (2.0 / math.pi) * math.atan(FRICTION_SLOPE * v)
    return (
        p_a * par["A_a"]
        - par["p_b"] * par["A_b"]
        - par["p_0"] * par["A_r"]
        - par["b"] * v
        - friction
        - par["d_f"]
    )


def rest_pressure(par: dict[str, float]) -> float:
    """Return the rest pressure (p_b A_b + p_0 A_r + d_f) / A_a, Pa (section 3)."""
    return (par["p_b"] * par["A_b"] + par["p_0"] * par["A_r"] + par["d_f"]) / par["A_a"]


def plant_rhs(y, a_u: float, par: dict[str, float], mode: int = FREE) -> list[float]:
    """Time derivative of ``(x, v, p_a, p_l)`` (Eq. 1-6, lumped: p_v = p_l).

    In a stop mode the piston is held (``dx/dt = dv/dt = 0`` with ``v`` taken as 0).
    """
    x, v, p_a, p_l = float(y[0]), float(y[1]), float(y[2]), float(y[3])
    if mode != FREE:
        v = 0.0
    rt = par["R"] * par["T_s"]
    v_a = chamber_volume(x, par)
    mdot_a = line_conductance_slope(par) * p_l * (p_l - p_a)
    mdot_v, _ = valve_mass_flow(a_u, p_l, par)
    dp_a = rt / v_a * mdot_a - par["A_a"] * p_a * v / v_a
    dp_l = rt / par["V_l"] * (mdot_v - mdot_a)
    if mode != FREE:
        return [0.0, 0.0, dp_a, dp_l]
    return [v, net_force(v, p_a, par) / par["m"], dp_a, dp_l]


def plant_jacobian(y, a_u: float, par: dict[str, float], mode: int = FREE) -> np.ndarray:
    """Analytic Jacobian of :func:`plant_rhs` with respect to ``(x, v, p_a, p_l)``."""
    x, v, p_a, p_l = float(y[0]), float(y[1]), float(y[2]), float(y[3])
    if mode != FREE:
        v = 0.0
    a_area, m = par["A_a"], par["m"]
    rt = par["R"] * par["T_s"]
    v_a = chamber_volume(x, par)
    c = line_conductance_slope(par)
    a = c * p_l
    mdot_a = a * (p_l - p_a)
    dmdot_a_dpl = c * (2.0 * p_l - p_a)
    _, dmdot_v_dpl = valve_mass_flow(a_u, p_l, par)
    dp_a = rt / v_a * mdot_a - a_area * p_a * v / v_a

    jac = np.zeros((4, 4))
    if mode == FREE:
        jac[0, 1] = 1.0
        dsf = (2.0 / math.pi) * FRICTION_SLOPE / (1.0 + (FRICTION_SLOPE * v) ** 2)
        jac[1, 1] = (-par["b"] - par["F_f"] * dsf) / m
        jac[1, 2] = a_area / m
        jac[2, 1] = -a_area * p_a / v_a
    jac[2, 0] = -a_area / v_a * dp_a
    jac[2, 2] = -rt / v_a * a - a_area * v / v_a
    jac[2, 3] = rt / v_a * dmdot_a_dpl
    jac[3, 2] = rt / par["V_l"] * a
    jac[3, 3] = rt / par["V_l"] * (dmdot_v_dpl - dmdot_a_dpl)
    return jac


def _events(mode: int, par: dict[str, float]) -> list:
    """Terminal events of a contact mode: stop reached, or force reversal at a stop."""
    half = 0.5 * par["L_c"]
    if mode == FREE:

        def hit_lower(t, y):
            return y[0] + half + _STOP_TOL

        def hit_upper(t, y):
            return y[0] - half - _STOP_TOL

        hit_lower.terminal, hit_lower.direction = True, -1.0
        hit_upper.terminal, hit_upper.direction = True, 1.0
        return [hit_lower, hit_upper]

    def release(t, y):
        return net_force(0.0, y[2], par)

    release.terminal = True
    # Released from the lower stop when the force turns positive, from the upper one
    # when it turns negative.
    release.direction = 1.0 if mode == LOWER_STOP else -1.0
    return [release]


def _settle_mode(y: np.ndarray, mode: int, par: dict[str, float]) -> tuple[np.ndarray, int]:
    """Decide the contact mode at a mode boundary and project the state onto it.

    A free piston at a stop with its velocity into (or zero at) the stop is clamped
    there; it rests if the net force holds it against the stop, else it is released.
    """
    half = 0.5 * par["L_c"]
    y = np.array(y, dtype=float)
    if mode == FREE:
        if y[0] <= -half and y[1] <= 0.0:
            y[0], y[1], mode = -half, 0.0, LOWER_STOP
        elif y[0] >= half and y[1] >= 0.0:
            y[0], y[1], mode = half, 0.0, UPPER_STOP
        else:
            return y, FREE
    force = net_force(0.0, y[2], par)
    if (mode == LOWER_STOP and force > 0.0) or (mode == UPPER_STOP and force < 0.0):
        return y, FREE
    return y, mode


def _solve_segment(t_span, y0, a_u, mode, par, rtol, atol, method):
    """Integrate one contact mode with the valve area held, up to a terminal event."""
    extra = {}
    if method in ("Radau", "BDF", "LSODA"):
        extra["jac"] = lambda _t, y: plant_jacobian(y, a_u, par, mode)
    return solve_ivp(
        lambda _t, y: plant_rhs(y, a_u, par, mode),
        t_span,
        y0,
        method=method,
        events=_events(mode, par),
        rtol=rtol,
        atol=atol,
        **extra,
    )


def solve_open_loop(
    u,
    dt: float = 1e-3,
    state0=None,
    params: dict[str, float] | None = None,
    rtol: float = 1e-11,
    atol=DEFAULT_ATOL,
    method: str = "Radau",
) -> OpenLoopResult:
    """Drive the lumped plant with valve voltages ``u`` (V), each held for ``dt`` (s).

    ``state0 = (x, v, p_a, p_l)`` defaults to rest at mid-stroke in static force
    balance; ``params`` overrides entries of :data:`DEFAULT_PARAMS`. The solver restarts
    at every period boundary and at every contact event. ``method`` is any ``solve_ivp``
    method (the analytic Jacobian goes to the implicit ones); an explicit one serves as
    an independent cross-check. Returns samples at ``t = k dt``, ``k = 0..len(u)``.
    """
    par = make_params(params)
    u = np.asarray(u, dtype=float).ravel()
    n = u.size
    if state0 is None:
        p_eq = rest_pressure(par)
        state0 = (0.0, 0.0, p_eq, p_eq)
    y = np.array(state0, dtype=float)
    if y.shape != (4,):
        raise ValueError("state0 must be (x, v, p_a, p_l)")
    half = 0.5 * par["L_c"]
    if abs(y[0]) > half:
        raise ValueError(f"state0 x={y[0]} outside the stroke [-{half}, {half}]")
    atol = np.broadcast_to(np.asarray(atol, dtype=float), (4,))

    out = np.empty((n + 1, 4))
    out[0] = y
    y, mode = _settle_mode(y, FREE, par)
    for k in range(n):
        a_u = valve_area(u[k], par)
        t, t_end = k * dt, (k + 1) * dt
        switches = 0
        while t < t_end:
            sol = _solve_segment((t, t_end), y, a_u, mode, par, rtol, atol, method)
            if sol.status < 0:
                raise RuntimeError(f"solve_ivp failed at t={t}: {sol.message}")
            t, y = float(sol.t[-1]), np.array(sol.y[:, -1])
            if sol.status == 1:
                switches += 1
                if switches > _MAX_SWITCHES_PER_PERIOD:
                    raise RuntimeError(f"contact mode chattering near t={t}")
                if mode == FREE:
                    # Stop reached: clamp the position, remove the velocity into the
                    # stop, rest there unless the net force already pulls it away.
                    hit_lower = sol.t_events[0].size > 0
                    y[0], y[1] = (-half if hit_lower else half), 0.0
                    y, mode = _settle_mode(y, LOWER_STOP if hit_lower else UPPER_STOP, par)
                else:
                    # The force reversal event is the release; F is ~0 here (within
                    # the event root tolerance), so its sign is not judged again.
                    mode = FREE
        out[k + 1] = y
    t_out = dt * np.arange(n + 1)
    return OpenLoopResult(t_out, out[:, 0], out[:, 1], out[:, 2], out[:, 3])


def check_mass_conservation(duration: float = 0.3, dt: float = 1e-3) -> float:
    """Return the largest relative drift of p_a V_a + p_l V_l with the valve closed.

    Starts far from equilibrium (pressure imbalance, moving piston) so that gas flows
    through the line and the piston moves; with A_u = 0 the gas mass is conserved.
    """
    par = make_params()
    res = solve_open_loop(np.full(round(duration / dt), 5.0), dt, (0.02, 0.3, 3.3e5, 2.7e5))
    mass = res.p_a * chamber_volume(res.x, par) + res.p_l * par["V_l"]
    return float(np.max(np.abs(mass / mass[0] - 1.0)))


def check_rest(duration: float = 0.5, dt: float = 1e-3) -> tuple[float, float]:
    """Return max |x| (m) and max |p - p_eq| (Pa) from rest with the valve shut."""
    res = solve_open_loop(np.full(round(duration / dt), 5.0), dt)
    p_eq = rest_pressure(make_params())
    dp = max(np.max(np.abs(res.p_a - p_eq)), np.max(np.abs(res.p_l - p_eq)))
    return float(np.max(np.abs(res.x))), float(dp)


def check_end_stop(dt: float = 1e-3) -> tuple[int, float]:
    """Drive into the lower stop, exhaust while held, release by charging.

    Returns the number of samples spent clamped at -L_c/2 and the final position (m).
    """
    u = np.repeat([5.0, 3.0, 5.0, 4.0, 5.0, 7.0, 5.0], [50, 200, 550, 200, 300, 250, 200])
    res = solve_open_loop(u, dt)
    half = 0.5 * DEFAULT_PARAMS["L_c"]
    if np.min(res.x) < -half:
        raise AssertionError("piston went through the lower stop")
    return int(np.count_nonzero(res.x == -half)), float(res.x[-1])


def check_explicit_agreement(dt: float = 1e-3) -> tuple[float, float]:
    """Max |dx| (m) and |dp| (Pa) between Radau and the explicit DOP853.

    The stroke runs into the lower stop, rests there and is released again.
    """
    u = np.repeat([5.0, 3.0, 5.0, 7.0], [50, 200, 700, 250])
    a = solve_open_loop(u, dt)
    b = solve_open_loop(u, dt, rtol=1e-12, atol=(1e-14, 1e-11, 1e-5, 1e-5), method="DOP853")
    dp = max(np.max(np.abs(a.p_a - b.p_a)), np.max(np.abs(a.p_l - b.p_l)))
    return float(np.max(np.abs(a.x - b.x))), float(dp)


def check_jacobian() -> float:
    """Largest relative deviation of the analytic Jacobian from central differences."""
    par = make_params()
    worst = 0.0
    for mode in (FREE, LOWER_STOP):
        for u in (0.0, 3.0, 5.0, 7.5, 10.0):
            for y in ((0.01, 0.05, 2.9e5, 3.1e5), (-0.07, -0.02, 3.6e5, 2.4e5)):
                y = np.array(y)
                jac = plant_jacobian(y, valve_area(u, par), par, mode)
                num = np.empty((4, 4))
                for j, h in enumerate((1e-7, 1e-6, 1.0, 1.0)):
                    e = np.zeros(4)
                    e[j] = h
                    hi = np.array(plant_rhs(y + e, valve_area(u, par), par, mode))
                    lo = np.array(plant_rhs(y - e, valve_area(u, par), par, mode))
                    num[:, j] = (hi - lo) / (2.0 * h)
                scale = np.abs(num).max(axis=1, keepdims=True) + 1e-30
                worst = max(worst, float(np.max(np.abs(jac - num) / scale)))
    return worst


if __name__ == "__main__":
    start = time.perf_counter()
    drift = check_mass_conservation()
    print(f"mass conservation (A_u = 0): max relative drift {drift:.3e}")
    assert drift < 1e-9
    x_rest, p_rest = check_rest()
    print(f"rest state: max |x| {x_rest:.3e} m, max |p - p_eq| {p_rest:.3e} Pa")
    assert x_rest < 1e-12 and p_rest < 1e-6
    held, x_end = check_end_stop()
    print(f"end stop: {held} samples clamped at -L_c/2, x at the end {x_end:.6f} m")
    assert held > 100 and x_end > -0.5 * DEFAULT_PARAMS["L_c"]
    dx, dp = check_explicit_agreement()
    print(f"Radau vs DOP853: max |dx| {dx:.3e} m, max |dp| {dp:.3e} Pa")
    assert dx < 1e-9 and dp < 1e-2
    jac_err = check_jacobian()
    print(f"analytic Jacobian vs central differences: max relative error {jac_err:.3e}")
    assert jac_err < 1e-5
    print(f"self-checks passed in {time.perf_counter() - start:.1f} s")
