"""Issue 28, the controller's remainder: the estimators protected from bad data and the
plausibility monitoring. Each probe of the issue corrupts what the controller reads (the
plant is healthy) and must raise its named flag; after the probe the controller must
*recover*: |x - x_d| back under max(the largest error over the reference's last period
before the probe, the paper's sine target 2.51 mm) within 2 s of the probe's end, and
staying there (checked for 1 s more). And no flag where nothing is wrong: the paper's
references, a sample of the benchmark's held-out cases (both plants, sensor noise on),
a piston driven into its end stops."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pneumri

P = pneumri.PlantParams()
FLAGS = pneumri.FAULT_FLAGS
DT = 1e-3
T0 = 4.0  # the probe's start: the last period before it (2-4 s) is past the start's transient
PERIOD = 2.0  # the paper's sine, 0.5 Hz
TARGET = 2.51e-3  # the paper's sine figure of the maximum error
RECOVERY = 2.0
AFTER = 3.0  # run on for this long after the probe's end

#: name -> (what is corrupted, the value read, duration s, the flag expected)
PROBES = {
    "p frozen at 6 bar 0.3 s": ("p", 6e5, 0.3, "P_STUCK"),
    "p frozen at 6 bar 0.1 s": ("p", 6e5, 0.1, "P_STUCK"),
    "p NaN 3 s": ("p", math.nan, 3.0, "P_INVALID"),
    "x frozen 1 s": ("x", "hold", 1.0, "X_STALE"),
    "ddx_d 9999 m/s^2 1 s": ("ddx_d", 9999.0, 1.0, "REF_OUT_OF_RANGE"),
    "dx_d 9.99 m/s 1 s": ("dx_d", 9.99, 1.0, "REF_OUT_OF_RANGE"),
    "p stuck at the supply 1 s": ("p", P.p_s, 1.0, "P_STUCK"),
    "p stuck at the exhaust 1 s": ("p", P.p_0, 1.0, "P_STUCK"),
}


def run(controller, probe=None, *, drift=0.0, ref="sine", duration=None, noise=False):
    """Steps the nominal lumped plant under ``controller`` on ``ref`` (a scenario's name or
    a ``pneumri.Reference``), the reading the controller gets corrupted by ``probe`` from
    ``T0`` (or the position reading drifting by ``drift`` m/s from ``T0``); ``noise``
    adds the high-fidelity plant's sensor noise model (5 um Gaussian quantised to 1 um,
    200 Pa) before the probe. Returns t, the true error x - x_d and the flags."""
    what, value, length, _ = PROBES[probe] if probe else (None, None, 0.0, None)
    total = duration or T0 + length + AFTER
    reference = ref if isinstance(ref, pneumri.Reference) else pneumri.Reference(ref)
    t, xd, dxd, ddxd = reference.sample(total, DT)
    plant = pneumri.Plant(P, dt=DT)
    ctl = pneumri.Controller(controller=controller, dt=DT)
    xm, pm = plant.measure()
    err = np.empty(t.size)
    flags = np.zeros(t.size, dtype=np.int64)
    held = None
    rng = np.random.default_rng(0)
    for k in range(t.size):
        x, p, v, a = xm, pm, dxd[k], ddxd[k]
        if noise:
            x = round((x + rng.normal(0.0, 5e-6)) / 1e-6) * 1e-6
            p += rng.normal(0.0, 200.0)
        if T0 <= t[k] < T0 + length:
            if what == "p":
                p = value
            elif what == "x":
                held = x if held is None else held
                x = held
            elif what == "dx_d":
                v = value
            elif what == "ddx_d":
                a = value
        if drift and t[k] >= T0:
            x += drift * (t[k] - T0)
        u = ctl.step(x, p, xd[k], v, a)
        flags[k] = ctl.fault
        err[k] = plant.state[0] - xd[k]
        xm, pm = plant.step(u)
    return t, err, flags


def recovery_time(t, err, start, length):
    """Time from the probe's end until |err| stays under the bound, s; and the bound."""
    pre = np.max(np.abs(err[(t >= start - PERIOD) & (t < start)]))
    bound = max(pre, TARGET)
    end = start + length
    bad = np.nonzero((t >= end - 1e-9) & (np.abs(err) > bound))[0]
    return (0.0 if bad.size == 0 else t[bad[-1]] + DT - end), bound


@pytest.mark.parametrize("noise", [False, True], ids=["exact", "noisy"])
@pytest.mark.parametrize("controller", ["line-preview", "dsc"])
@pytest.mark.parametrize("probe", list(PROBES))
def test_each_probe_is_flagged_and_recovered_within_2_s(controller, probe, noise):
    _, _, length, flag = PROBES[probe]
    t, err, flags = run(controller, probe, noise=noise)
    during = (t >= T0) & (t < T0 + length)
    # Its named flag is raised during the probe, and nothing before it.
    assert np.any(flags[during] & FLAGS[flag]), np.unique(flags[during])
    assert not np.any(flags[t < T0])
    rec, bound = recovery_time(t, err, T0, length)
    assert rec <= RECOVERY, f"{probe}: {rec:.2f} s to get under {bound * 1e3:.2f} mm"
    # And no flag after the probe: the controller is healthy again.
    assert not np.any(flags[t >= T0 + length + 0.1])


@pytest.mark.parametrize("controller", ["line-preview", "dsc"])
def test_a_drifting_position_reading_contradicts_the_command(controller):
    # Holding at mid-stroke, the position reading drifts down at 5 cm/s from the truth:
    # the controller chases it, the piston climbs onto the upper stop (the reading then
    # 75 mm below it), and there the valve drives the piston up while the reading
    # keeps falling.
    total = T0 + 3.0
    hold = pneumri.Reference.from_arrays(
        np.arange(round(total / DT)) * DT, np.zeros(round(total / DT))
    )
    t, _, flags = run(controller, drift=-0.05, ref=hold, duration=total)
    hit = np.nonzero(flags & FLAGS["X_CONTRADICTS"])[0]
    assert hit.size, np.unique(flags)
    assert not np.any(flags[t < T0])
    # Detected within CONTRA_TIME (0.3 s) + the time the drift takes to put 10 mm against
    # the valve (0.2 s) after the piston has reached the stop (the 1.5 s the drift takes
    # to open 75 mm) and the pressure has risen 1 bar past the balance (line-preview's
    # integrator: measured 2.26 s in all, the DSC 1.84 s), within 2.5 s.
    assert t[hit[0]] - T0 < 1.5 + 0.3 + 0.2 + 0.5
    # It stays raised CONTRA_HOLD (0.5 s) at a time: neutral valve.
    first = hit[0]
    assert np.all(flags[first : first + 490] & FLAGS["X_CONTRADICTS"])


def test_estimates_are_restored_to_trusted_values_after_a_stuck_pressure():
    # Without the protection the 0.3 s freeze at 6 bar ran line-preview's estimator to
    # F^ 19.5, b^ 1.5; now the estimates after the probe are the ones before it.
    dt = DT
    t, xd, dxd, ddxd = pneumri.Reference("sine").sample(T0 + 0.3 + 0.5, dt)
    plant = pneumri.Plant(P, dt=dt)
    ctl = pneumri.Controller(controller="line-preview", dt=dt)
    xm, pm = plant.measure()
    before = after = None
    for k in range(t.size):
        p = 6e5 if T0 <= t[k] < T0 + 0.3 else pm
        if abs(t[k] - (T0 - 0.6)) < dt / 2:
            before = (ctl.b_hat, ctl.F_f_hat, ctl.d_f_hat)
        u = ctl.step(xm, p, xd[k], dxd[k], ddxd[k])
        if abs(t[k] - (T0 + 0.3)) < dt / 2:
            after = (ctl.b_hat, ctl.F_f_hat, ctl.d_f_hat)
        xm, pm = plant.step(u)
    # Trusted values are 0.5-1 s old: within that the estimator moves little.
    assert after is not None and before is not None
    for a, b, scale in zip(after, before, (15.0, 20.0, 10.0)):
        assert abs(a - b) < 0.05 * scale, (after, before)


@pytest.mark.parametrize("controller", ["line-preview", "dsc", "no-line-compensation"])
@pytest.mark.parametrize("reference", ["sine", "smooth-square", "periodic-4s", "disturbance"])
def test_no_flag_on_the_papers_references(controller, reference):
    if reference not in pneumri.scenarios.DURATIONS:
        pytest.skip(f"no reference {reference}")
    res = pneumri.simulate(reference, controller=controller, record=False)
    assert res.metrics["fault_steps"] == 0


@pytest.mark.parametrize("plant", ["lumped", "high-fidelity"])
@pytest.mark.parametrize("controller", ["line-preview", "dsc"])
def test_no_flag_on_a_sample_of_the_benchmark(plant, controller):
    df = pneumri.benchmark(controller, plant=plant, split="held-out", n_rigs=4, n_references=4)
    assert df["error"].isna().all()
    assert (df["fault_steps"] == 0).all(), df[df["fault_steps"] > 0][["rig", "reference"]]


@pytest.mark.parametrize("controller", ["line-preview", "dsc"])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_no_flag_at_the_end_stops(controller, side):
    # A reference on the stop itself: the piston rests against it with the valve open
    # to the supply (or the exhaust) and the pressure settles there exactly.
    n = 4000
    half = P.L_c / 2
    plant = pneumri.Plant(P, dt=DT)
    ctl = pneumri.Controller(controller=controller, dt=DT)
    xm, pm = plant.measure()
    faults = 0
    for k in range(n):
        x_d = side * half * min(1.0, k / 1000)
        dx_d = side * half / 1.0 if k < 1000 else 0.0
        u = ctl.step(xm, pm, x_d, dx_d, 0.0)
        faults |= ctl.fault
        xm, pm = plant.step(u)
    assert abs(plant.state[0]) > half - 2e-3
    assert faults == 0
