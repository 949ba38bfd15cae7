"""What no controller can beat: the tracking error a reference's reversals cost on a rig.

At a reversal of the reference the piston stops and Coulomb friction changes sign: the
chamber pressure must swing by ``2 F_f / A_a`` (1.15 bar for 4.5 N on the 10 mm bore)
while the piston stands still, and that swing is paid for with mass through the valve into
(or out of) the line and the chamber together (the line's pressure must follow the
chamber's, or its flow undoes the swing within milliseconds: the lumped model's laminar
link). With the valve fully open the swing takes at least

    T = integral over p of (V_l + V_a(x_r)) dp / (gamma R T_s mdot(p))

(``mdot`` the valve's flow at full opening from the supply, or to the exhaust, at chamber
pressure ``p``; ``gamma`` = 1.4, the adiabatic limit, faster than any real charging, so the
bound holds for either plant's thermodynamics). During those ``T`` seconds the piston
stands while the reference, locally ``x_r + a (t - t_r)^2 / 2``, moves on; the best a
controller can do (with a perfect preview, standing still at the best place) leaves an
error of at least ``|a| T^2 / 8``; a controller that reacts when the reference reverses
leaves ``|a| T^2 / 2``. A swing whose end pressure lies outside ``[p_0, p_s]`` cannot be
made at all (the bound is infinite).

What it neglects, each of which only lowers the cost it states: the line's transport delay
(a preview hides it), the waves (which it ignores: on the distributed line a front
reflected at the cylinder can swing the chamber faster than the lumped line's mass, so on
the high-fidelity plant this is an estimate, not a bound), viscous friction (zero at the
reversal) and the dead time of a real valve. :func:`reversal_bound` gives it per reversal
and the largest over a reference.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ._core import PlantParams
from .validation import error, plant_params_arg

#: The adiabatic exponent the swing's mass is counted with (the fastest charging).
GAMMA = 1.4


@dataclass(frozen=True)
class Reversal:
    """One reversal of a reference: time ``t`` (s), position ``x`` (m), acceleration ``a``
    (m/s^2), the chamber pressures before and after (Pa), the swing's least duration
    ``T`` (s; inf where the after-pressure is outside the supply range) and the error it
    costs at least with a perfect preview (``bound = |a| T^2 / 8``) and when reacting
    (``reactive = |a| T^2 / 2``), m."""

    t: float
    x: float
    a: float
    p_before: float
    p_after: float
    T: float
    bound: float
    reactive: float


def _kq(p_u: float, p_d: float, p: PlantParams) -> float:
    """The valve's mass flow per unit area, kg/(s m^2) (docs/model.md, section 4)."""
    if p_u <= p_d:
        return 0.0
    c_d = 1.099 - 0.1075 * p_u / p_d
    k = c_d * p.C_1 * p_u / math.sqrt(p.T_s)
    r = p_d / p_u
    if r <= p.p_r:
        return k
    return k * math.sqrt(max(0.0, 1.0 - ((r - p.p_r) / (1.0 - p.p_r)) ** 2))


def swing_time(p_from: float, p_to: float, volume: float, params: PlantParams, n: int = 400):
    """The least time (s) the valve, fully open, takes to move the pressure of ``volume``
    (m^3) from ``p_from`` to ``p_to`` (Pa): inf if ``p_to`` is outside ``[p_0, p_s]``."""
    p = params
    if not (p.p_0 < p_to < p.p_s):
        return math.inf
    if p_to == p_from:
        return 0.0
    # The midpoint rule in p (the flow is smooth inside the supply range).
    edges = np.linspace(p_from, p_to, n + 1)
    mids = 0.5 * (edges[1:] + edges[:-1])
    if p_to > p_from:
        flow = np.array([p.A_max * _kq(p.p_s, q, p) for q in mids])
    else:
        flow = np.array([p.A_max * _kq(q, p.p_0, p) for q in mids])
    if np.any(flow <= 0):
        return math.inf
    dp = abs(p_to - p_from) / n
    return float(np.sum(volume * dp / (GAMMA * p.R * p.T_s * flow)))


def reversal_bound(params: PlantParams | None, t, x, dx, ddx) -> tuple[float, list[Reversal]]:
    """The least max error (m) the reversals of the reference ``(t, x, dx, ddx)`` (arrays,
    SI) cost on the rig ``params`` (see the module), and each reversal. A reference
    without reversals costs 0."""
    p = plant_params_arg("params", params) or PlantParams()
    arrays = [np.asarray(v, dtype=float) for v in (t, x, dx, ddx)]
    if len({a.size for a in arrays}) != 1 or arrays[0].size < 2:
        raise error("t, x, dx, ddx", "arrays", "four arrays of one length >= 2")
    t, x, dx, ddx = arrays
    load = p.p_b * p.A_b + p.p_0 * p.A_r + p.d_f
    out: list[Reversal] = []
    s = np.sign(dx)
    moving = np.nonzero(s != 0)[0]
    for i, j in itertools.pairwise(moving):
        if s[i] == s[j]:
            continue
        k = j if abs(dx[j]) < abs(dx[i]) else i
        a = float(ddx[k])
        # Before: friction opposes the old direction; after, the new one.
        before = (p.m * a + load + p.F_f * s[i]) / p.A_a
        after = (p.m * a + load + p.F_f * s[j]) / p.A_a
        volume = p.V_l + p.V_a0 + p.A_a * (float(x[k]) + 0.5 * p.L_c)
        T = swing_time(before, after, volume, p) if p.p_0 < before < p.p_s else math.inf
        out.append(
            Reversal(
                t=float(t[k]), x=float(x[k]), a=a, p_before=float(before),
                p_after=float(after), T=T, bound=abs(a) * T * T / 8.0,
                reactive=abs(a) * T * T / 2.0,
            )
        )  # fmt: skip
    return (max((r.bound for r in out), default=0.0), out)
