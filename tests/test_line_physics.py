"""The high-fidelity plant's line against the exact dissipative line model (Nichols 1962;
Stecki & Davis 1986; Bergh & Tijdeman 1965), computed here independently of the plant with
scipy's Bessel functions of complex argument.

Per unit length, for mass flow and pressure: series impedance ``Z = (s/A) I0(k)/I2(k)``,
``k = r sqrt(s/nu)`` (unsteady laminar wall shear), shunt admittance ``Y = (s A/(gamma R
T)) (1 + (gamma - 1) 2 I1(k_t)/(k_t I0(k_t)))``, ``k_t = r sqrt(Pr s/nu)`` (heat exchange
with the wall), ``nu = mu R T/p`` at the mean pressure; closed by chamber A of compliance
``C_a = V_a/(n R T)``: ``p_a/p_v = 1/(cosh G + Z_c s C_a sinh G)``, ``G = L sqrt(Z Y)``,
``Z_c = sqrt(Z/Y)``. The plant's piston is held still (a 10^4 kg mass) because the exact
model closes the line with a fixed volume, and its chamber is adiabatic (all polytropic
coefficients 1.4 = n) like the exact model's.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import special

import pneumri

GAMMA, PRANDTL, N_POLY = 1.4, 0.71, 1.4
HIFI = {
    "alpha_in": N_POLY,
    "alpha_out": N_POLY,
    "alpha_work": N_POLY,
    "x_noise": 0.0,
    "p_noise": 0.0,
    "x_quantum": 0.0,
    "spool_tau": 0.0,
}


def held_at(p_rest: float, **fields) -> pneumri.PlantParams:
    """Default plant at rest at mid-stroke at ``p_rest`` (tank pressure ``p_b`` set for the
    force balance), the piston held still by a very large mass."""
    p = pneumri.PlantParams(**fields)
    p_b = (p_rest * p.A_a - p.p_0 * p.A_r - p.d_f) / p.A_b
    return p.replace(p_b=p_b, m=1e4)


def exact(f: np.ndarray, p_mean: float, p: pneumri.PlantParams) -> np.ndarray:
    """``p_a/p_v`` of the exact dissipative line at ``f`` Hz (complex)."""
    s = 2j * np.pi * np.asarray(f, dtype=float)
    r = p.D_l / 2
    nu = p.mu * p.R * p.T_s / p_mean
    k = r * np.sqrt(s / nu)
    kt = r * np.sqrt(PRANDTL * s / nu)
    z = (s / p.A_l) * special.iv(0, k) / special.iv(2, k)
    y = (s * p.A_l / (GAMMA * p.R * p.T_s)) * (
        1 + (GAMMA - 1) * 2 * special.iv(1, kt) / (kt * special.iv(0, kt))
    )
    g = p.L_l * np.sqrt(z * y)
    zc = np.sqrt(z / y)
    c_a = (p.V_a0 + p.A_a * p.L_c / 2) / (N_POLY * p.R * p.T_s)
    return 1.0 / (np.cosh(g) + zc * s * c_a * np.sinh(g))


def refined_peak(f: np.ndarray, gain: np.ndarray) -> tuple[float, float]:
    """Peak of a sampled response: the parabola through the largest sample and its
    neighbours (in log gain)."""
    i = int(np.argmax(gain))
    assert 0 < i < len(f) - 1, "the peak must lie inside the sampled band"
    y0, y1, y2 = np.log(gain[i - 1 : i + 2])
    d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    df = f[i + 1] - f[i]
    return float(f[i] + d * df), float(np.exp(y1 - 0.25 * (y0 - y2) * d))


def exact_peaks(p_mean: float, p: pneumri.PlantParams) -> list[tuple[float, float]]:
    f = np.linspace(2.0, 32.0, 30001)
    h = np.abs(exact(f, p_mean, p))
    idx = [i for i in range(1, len(f) - 1) if h[i - 1] < h[i] > h[i + 1]][:2]
    return [refined_peak(f[i - 1 : i + 2], h[i - 1 : i + 2]) for i in idx]


@pytest.mark.parametrize("p_mean", [3e5, 5e5])
def test_resonances_match_the_exact_dissipative_model(p_mean):
    p = held_at(p_mean)
    for k, (f_exact, g_exact) in enumerate(exact_peaks(p_mean, p)):
        band = f_exact * np.linspace(0.9, 1.1, 21)
        fr = pneumri.frequency_response(
            band, plant="high-fidelity", params=p, hifi=HIFI, amplitude_u=0.05
        )
        f_plant, g_plant = refined_peak(band, fr.gain)
        assert abs(f_plant / f_exact - 1) < 0.03, f"peak {k + 1}: {f_plant} vs {f_exact} Hz"
        assert abs(g_plant / g_exact - 1) < 0.15, f"peak {k + 1}: gain {g_plant} vs {g_exact}"


def test_the_exact_model_reproduces_its_published_figures():
    """The reference itself: at 5 bar and mid-stroke the exact model has peaks of about 4.7
    at 7.25 Hz and 2.7 at 23.0 Hz (the figures of the project's model documentation)."""
    (f1, g1), (f2, g2) = exact_peaks(5e5, held_at(5e5))
    assert abs(f1 - 7.25) < 0.05 and abs(g1 - 4.7) < 0.1
    assert abs(f2 - 23.0) < 0.1 and abs(g2 - 2.7) < 0.1


def t50(t: np.ndarray, y: np.ndarray) -> float:
    """First time ``y`` crosses halfway between its first and last value (linear
    interpolation between samples)."""
    half = y[0] + 0.5 * (y[-1] - y[0])
    i = int(np.argmax(y >= half))
    return float(t[i - 1] + (half - y[i - 1]) / (y[i] - y[i - 1]) * (t[i] - t[i - 1]))


def step_t50(p_mean: float, amplitude: float, hifi: dict) -> tuple[float, float]:
    """``(plant, exact)`` times to half the chamber's change after a port step from
    ``p_mean - amplitude`` to ``p_mean + amplitude`` (Pa): a valve with 100 times the
    orifice, opened fully, against a supply at the top of the step. The exact model answers
    the plant's own port pressure (differentiated, through the model's transfer function in
    the frequency domain, integrated back)."""
    p = held_at(p_mean - amplitude, A_max=100 * pneumri.PlantParams().A_max, p_s=p_mean + amplitude)
    dt, n = 1e-4, 8192
    ol = pneumri.open_loop(np.full(n - 1, 10.0), params=p, plant="high-fidelity", hifi=hifi, dt=dt)
    assert ol.warnings["substep_cap"] == 0
    # The port is at the supply within a millisecond: a pressure step at the valve end.
    assert ol.p_v[10] > p.p_s - 0.05 * amplitude
    dpv = np.diff(ol.p_v, prepend=ol.p_v[0])
    f = np.fft.rfftfreq(n, dt)
    h = np.ones(f.size, dtype=complex)
    h[1:] = exact(f[1:], p_mean, p)
    pa_exact = ol.p_a[0] + np.cumsum(np.fft.irfft(np.fft.rfft(dpv) * h, n))
    return t50(ol.t, ol.p_a), t50(ol.t, pa_exact)


@pytest.mark.parametrize("p_mean", [3e5, 5e5])
def test_a_small_step_reaches_the_cylinder_as_the_exact_model_says(p_mean):
    """The default plant (turbulent friction on) on a 0.02 bar step, whose flows stay
    laminar: half the chamber's change within 1.5 ms of the exact model's time (about
    31 ms)."""
    t_plant, t_exact = step_t50(p_mean, 1e3, HIFI)
    assert 0.025 < t_exact < 0.04
    assert abs(t_plant - t_exact) < 1.5e-3, f"plant {t_plant * 1e3} ms, exact {t_exact * 1e3} ms"


@pytest.mark.parametrize("p_mean", [3e5, 5e5])
def test_a_one_bar_step_is_laminar_only_without_turbulence(p_mean):
    """A 1 bar step drives line flows far into the turbulent range (Reynolds numbers of some
    10^4). With laminar friction the plant follows the exact (laminar) model within 1.5 ms;
    with the turbulent friction the chamber's rise is slower than the laminar model says."""
    t_lam, t_exact = step_t50(p_mean, 0.5e5, {**HIFI, "turbulence": 0})
    assert abs(t_lam - t_exact) < 1.5e-3, f"plant {t_lam * 1e3} ms, exact {t_exact * 1e3} ms"
    t_turb, _ = step_t50(p_mean, 0.5e5, HIFI)
    assert t_turb > t_lam + 1e-3
