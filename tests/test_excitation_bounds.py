"""Issue 28, the remainder: an excitation of 10^8 rows is refused before anything is
allocated, a many-tone multisine needs memory of one signal (not tones x samples), and
``simulate_log`` records a log under the default controller, line-preview."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import pneumri
from pneumri.identification import MAX_SAMPLES


@pytest.mark.parametrize(("duration", "dt"), [(1000.0, 1e-5), (3600.0, 3.6e-5), (3600.0, 1e-5)])
def test_excitation_of_1e8_rows_is_refused_before_allocating(duration, dt):
    tracemalloc.start()
    try:
        with pytest.raises(pneumri.ParameterError) as exc:
            pneumri.excitation("closed-loop", duration=duration, dt=dt)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert exc.value.field == "duration"
    assert f"{MAX_SAMPLES:,} samples" in str(exc.value)
    # 10^8 rows would be 800 MB per column; nothing of that size was allocated.
    assert peak < 1e6


def test_excitation_at_the_bound_is_accepted():
    # One hour at 1 kHz is within the bound (3.6 million samples).
    assert 3600 / 1e-3 <= MAX_SAMPLES
    ex = pneumri.excitation("steps", duration=3600.0, dt=3600.0 / MAX_SAMPLES)
    assert ex.t.size == MAX_SAMPLES
    with pytest.raises(pneumri.ParameterError, match="duration"):
        pneumri.excitation("steps", duration=3600.0, dt=3600.0 / (MAX_SAMPLES + 1))


def test_multisine_memory_is_one_signal_not_tones_times_samples():
    n = 50_000
    tracemalloc.start()
    try:
        ex = pneumri.excitation("multisine", duration=n * 1e-3, tones=400)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # tones x samples would be 400 x 50,000 x 8 B = 160 MB; a few signals are ~0.4 MB each.
    assert peak < 20 * n * 8
    # Still a unit-peak multisine of amplitude 0.3 V around 5 V.
    assert np.isclose(np.max(np.abs(ex.u - 5.0)), 0.3)


def test_simulate_log_under_line_preview_records_and_tracks():
    ex = pneumri.excitation("closed-loop", duration=4.0)
    log = pneumri.simulate_log(ex, controller="line-preview", noise=False)
    assert set(log) == {"t", "u", "x", "p_v"}
    assert all(np.all(np.isfinite(v)) for v in log.values())
    # The default controller tracks the excitation: its error is a few mm, far below
    # the 15 mm it travels.
    err = np.abs(log["x"] - ex.x_d)
    assert np.max(err) < 5e-3, np.max(err)
    assert np.ptp(log["x"]) > 0.01


# Rows of issue 28's table that still failed when re-checked (issue 28, round c).


def test_simulate_log_refuses_hifi_that_is_not_a_mapping():
    ex = pneumri.excitation("steps", duration=0.5)
    for bad in (3, "n_segments=40", [("n_segments", 40)]):
        with pytest.raises(pneumri.ParameterError, match=r"^hifi = .*a dict of high-fidelity"):
            pneumri.simulate_log(ex, hifi=bad)


@pytest.mark.parametrize("speed", [1e-300, 5e-324, 1e-12, 1e-6])
def test_tiny_closed_loop_speeds_keep_the_guarantee(speed):
    # A move far below the float resolution of its duration divided by zero.
    ex = pneumri.excitation("ramps", duration=2.0, speeds=[speed])
    assert np.all(np.isfinite(ex.x_d)) and np.all(np.isfinite(ex.ddx_d))
    # (the finite differences of the sampled path exceed the speed by a few ppm)
    assert np.max(np.abs(ex.dx_d)) <= speed * (1 + 1e-4) + 1e-15
    assert np.max(np.abs(ex.ddx_d)) <= 1.0 + 1e-9
