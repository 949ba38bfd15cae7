"""The ``closed-loop`` excitation is what its docstring says: ramps and holds within the
first 60 % of the duration, then a band-limited multisine in position whose phases come
from ``seed``, within the stated bounds (issue 24: the ramps used to fill the whole
duration, so there was no multisine and ``seed`` changed nothing in the reference)."""

from __future__ import annotations

import numpy as np
import pytest

import pneumri

SPEEDS = (0.005, 0.01, 0.02, 0.04, 0.08)  # the documented default speeds, m/s
HALF = pneumri.PlantParams().L_c / 2


def _tone_fit(t: np.ndarray, y: np.ndarray, freqs: np.ndarray):
    """Least-squares fit of a constant and a sine and cosine at each of ``freqs``:
    returns the amplitude of each tone and the share of ``y``'s variance left over."""
    cols = [np.ones_like(t)]
    for f in freqs:
        cols += [np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)]
    A = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ coef
    amps = np.hypot(coef[1::2], coef[2::2])
    return amps, float(np.var(resid) / np.var(y))


@pytest.mark.parametrize("duration", [10.0, 30.0, 60.0])
def test_closed_loop_keeps_its_bounds_and_starts_at_rest(duration):
    ex = pneumri.excitation("closed-loop", duration=duration, seed=3, dither=0.2)
    assert ex.t.size == round(duration / 1e-3)
    span = 0.6 * HALF  # the default stroke_fraction
    assert np.max(np.abs(ex.x_d)) <= span + 1e-12
    # The sampled derivatives of the trapezoids exceed the speed by round-off only.
    assert np.max(np.abs(ex.dx_d)) <= max(SPEEDS) * (1 + 1e-3)
    assert np.max(np.abs(ex.ddx_d)) <= 1.0 * (1 + 1e-3)
    assert np.max(np.abs(ex.dither)) <= 0.2 + 1e-12
    # At rest in the middle at t = 0.
    assert ex.x_d[0] == 0.0 and abs(ex.dx_d[0]) < 1e-3
    # The derivatives are those of the position: integrated, they give it back.
    x_int = np.concatenate([[0.0], np.cumsum(0.5 * (ex.dx_d[1:] + ex.dx_d[:-1]) * ex.dt)])
    assert np.max(np.abs(x_int - ex.x_d)) < 1e-5
    v_int = np.concatenate([[0.0], np.cumsum(0.5 * (ex.ddx_d[1:] + ex.ddx_d[:-1]) * ex.dt)])
    assert np.max(np.abs(v_int + ex.dx_d[0] - ex.dx_d)) < 2e-3


@pytest.mark.parametrize("duration", [10.0, 30.0, 60.0])
def test_the_last_40_percent_is_the_multisine_of_the_documented_tones(duration):
    ex = pneumri.excitation("closed-loop", duration=duration, seed=5)
    # The tones as documented: 12 log-spaced in f_min .. min(f_max, 2) Hz = 0.2 .. 2 Hz.
    freqs = np.geomspace(0.2, 2.0, 12)
    # Past the ramps' 60 % and the 1 s fade in, before the 1 s fade out.
    sel = (ex.t > 0.6 * duration + 1.0) & (ex.t < duration - 1.0)
    amps, left = _tone_fit(ex.t[sel], ex.x_d[sel], freqs)
    # The tones explain the position there, to round-off; every tone carries a share.
    assert left < 1e-8, left
    assert np.min(amps) > 0.3 * np.mean(amps), amps
    assert np.ptp(ex.x_d[sel]) > 5e-3  # millimetres of motion, not a hold
    # What the defect left there (ramps to the end, as the ramps kind has) is not such
    # a multisine: the same fit leaves far more of it, so the check above can fail.
    ramps = pneumri.excitation("ramps", duration=duration, seed=5)
    _, left_ramps = _tone_fit(ramps.t[sel], ramps.x_d[sel], freqs)
    assert left_ramps > 1e-6, left_ramps


@pytest.mark.parametrize("duration", [30.0, 60.0])
def test_every_speed_is_visited_both_ways_within_the_ramps_share(duration):
    ex = pneumri.excitation("closed-loop", duration=duration)
    ramps = ex.t < 0.6 * duration
    v = ex.dx_d[ramps]
    for s in SPEEDS:
        assert np.any(np.abs(v - s) < 0.05 * s) and np.any(np.abs(v + s) < 0.05 * s), s


def test_the_seed_draws_the_reference_and_the_same_seed_gives_the_same_bits():
    a = pneumri.excitation("closed-loop", duration=30.0, seed=1, dither=0.1)
    b = pneumri.excitation("closed-loop", duration=30.0, seed=1, dither=0.1)
    c = pneumri.excitation("closed-loop", duration=30.0, seed=2, dither=0.1)
    for name in ("x_d", "dx_d", "ddx_d", "dither"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    late = a.t > 19.0
    # Another seed: another multisine (the ramps are the same, the seed draws phases).
    assert np.max(np.abs(a.x_d[late] - c.x_d[late])) > 2e-3
    np.testing.assert_array_equal(a.x_d[a.t < 12.0], c.x_d[c.t < 12.0])
