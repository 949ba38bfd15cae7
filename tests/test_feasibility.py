"""The reversal bound (``pneumri.feasibility``) against independent references: the swing
time by SciPy quadrature of the independent valve model (tests/reference_model.py), the
core's own lumped plant exhausting and charging against an end stop, and the closed form
of the bound for a sine."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pneumri
from pneumri import PlantParams
from pneumri.feasibility import GAMMA, reversal_bound, swing_time

integrate = pytest.importorskip("scipy.integrate")


# tests/ is on sys.path (pytest's default import mode, pyproject.toml): the independent
# model of docs/model.md, written apart from the core.
import reference_model as ref


@pytest.mark.parametrize(("p_from", "p_to"), [(2.4e5, 1.24e5), (2.85e5, 4.0e5), (1.3e5, 5.5e5)])
def test_swing_time_equals_a_quadrature_of_the_independent_valve_model(p_from, p_to):
    p = PlantParams()
    par = ref.make_params()
    volume = p.V_l + p.V_a0
    a_u = par["A_max"] if p_to > p_from else -par["A_max"]

    def dt_dp(q):
        mdot, _ = ref.valve_mass_flow(a_u, q, par)
        return volume / (GAMMA * par["R"] * par["T_s"] * abs(mdot))

    expected, _ = integrate.quad(dt_dp, min(p_from, p_to), max(p_from, p_to), limit=200)
    assert swing_time(p_from, p_to, volume, p) == pytest.approx(expected, rel=2e-3)


@pytest.mark.parametrize("direction", ["exhaust", "charge"])
def test_the_swing_is_no_faster_on_the_plant_than_the_bound_says(direction):
    """The core's lumped plant (isothermal) with the valve fully open, the piston held by
    an end stop: the chamber's pressure takes at least the bound's swing time (the bound
    counts the mass adiabatically, gamma = 1.4 times less), and about gamma times it."""
    p = PlantParams()
    half = p.L_c / 2
    if direction == "exhaust":
        x, u, p0, p1 = -half, 0.0, 2.4e5, 1.3e5
    else:
        x, u, p0, p1 = half, 10.0, 2.9e5, 4.0e5
    plant = pneumri.Plant(p, state0=(x, 0.0, p0, p0))
    t = 0.0
    while True:
        plant.step(u)
        t += 1e-3
        pa = plant.state[2]
        if (pa - p1) * (p0 - p1) <= 0 or t > 2.0:
            break
    bound = swing_time(p0, p1, p.V_l + p.V_a0 + p.A_a * (x + half), p)
    assert t >= bound
    assert t == pytest.approx(GAMMA * bound, rel=0.1)


def test_the_bound_of_a_sine():
    """x_d = A sin(w t): reversals where the speed changes sign, each at |a| = A w^2, the
    pressures differing by 2 F_f / A_a, the bound |a| T^2 / 8 and the reactive cost four
    times it."""
    p = PlantParams().replace(F_f=3.0)
    A, w = 0.03, 2 * math.pi * 0.5
    t = np.arange(0, 10.0, 1e-3)
    b, revs = reversal_bound(
        p, t, A * np.sin(w * t), A * w * np.cos(w * t), -A * w * w * np.sin(w * t)
    )
    assert len(revs) == 10
    for r in revs:
        assert abs(abs(r.a) - A * w * w) < 1e-3
        assert abs(abs(r.p_before - r.p_after) - 2 * p.F_f / p.A_a) < 1e-6
        assert r.bound == pytest.approx(abs(r.a) * r.T**2 / 8)
        assert r.reactive == pytest.approx(4 * r.bound)
    assert b == max(r.bound for r in revs) > 0
    # Friction the supply cannot overcome: an infinite bound.
    huge = PlantParams().replace(F_f=40.0)
    b_huge, _ = reversal_bound(
        huge, t, A * np.sin(w * t), A * w * np.cos(w * t), -A * w * w * np.sin(w * t)
    )
    assert b_huge == math.inf
    # No reversal, no cost.
    assert reversal_bound(p, t, 0.01 * t, np.full_like(t, 0.01), np.zeros_like(t))[0] == 0.0
    with pytest.raises(ValueError, match="arrays"):
        reversal_bound(p, t, t[:-1], t, t)
