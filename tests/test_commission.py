"""Identification through the line and commissioning (``pneumri.identify(...,
plant="high-fidelity")``, ``pneumri.commission``, ``pneumri commission``).

The references are independent of the code under test: the simulated rig's own true
parameters and states (the plant that recorded the log), the stroke of the cylinder, and
what a rig wrapper did (its own counters)."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("scipy")
pytest.importorskip("pandas")

import pneumri
from pneumri import PlantParams, _core
from pneumri.commissioning import MAX_APPROACH, STOP_MARGIN, STROKE_FRACTION, run_excitation
from pneumri.identification.shooting import _savgol


def _log(truth, plant, duration=30.0, noise=True, p_a=False, hifi=None):
    ex = pneumri.excitation("closed-loop", duration=duration, seed=1)
    return pneumri.simulate_log(
        ex, plant=plant, params=truth, controller="line-preview", noise=noise, p_a=p_a, hifi=hifi
    )


@pytest.mark.parametrize("plant", ["lumped", "high-fidelity"])
def test_the_replay_follows_the_plants_own_chamber_pressure(plant):
    """The kinematic replay (the model's line and chamber driven by the logged u, the piston
    moved along the logged x, corrected toward the logged p_v) with the exact model gives
    the chamber pressure the plant had: checked against the log's true p_a, at 60 points
    of a 30 s closed-loop log with the sensor noise on."""
    truth = PlantParams().replace(b=3.0, F_f=1.5, d_f=2.0)
    log = _log(truth, plant, p_a=True, noise=True)
    dt = 1e-3
    n = log["t"].size
    x0, v0 = _savgol(log["x"], 10, 0, dt), _savgol(log["x"], 10, 1, dt)
    x = np.append(x0, x0[-1])
    v = np.append(v0, v0[-1])
    pv = np.append(log["p_v"], log["p_v"][-1])
    starts = list(range(1000, n - 1, 480))
    _, _, pa = _core.line_state_windows(
        np.ascontiguousarray(log["u"]), x, v, pv, starts, 1,
        [(x[0], 0.0, pv[0], pv[0])], truth, dt, plant=plant, tau=0.05,
    )  # fmt: skip
    true_pa = log["p_a"][np.array(starts) + 1]  # the log's p_a carries 200 Pa of noise
    err = pa - true_pa
    assert np.sqrt(np.mean(err**2)) < 600.0, err
    # Without the correction and from a wrong start (30 kPa off), the replay does not
    # forget its start: the correction is what makes it an observer.
    wrong = [(x[0], 0.0, pv[0] - 3e4, pv[0] - 3e4)]
    _, _, pa_open = _core.line_state_windows(
        np.ascontiguousarray(log["u"]), x, v, pv, starts, 1, wrong, truth, dt, plant=plant
    )
    _, _, pa_fixed = _core.line_state_windows(
        np.ascontiguousarray(log["u"]), x, v, pv, starts, 1, wrong, truth, dt, plant=plant,
        tau=0.05,
    )  # fmt: skip
    assert np.sqrt(np.mean((pa_fixed - true_pa) ** 2)) < 600.0
    assert np.sqrt(np.mean((pa_open - true_pa) ** 2)) > 3000.0


def test_line_state_windows_refuses_bad_arguments():
    u = np.full(100, 5.0)
    x = np.zeros(101)
    with pytest.raises(ValueError, match="one more sample than u"):
        _core.line_state_windows(u, x[:100], x, x, [10], 5, [(0.0, 0.0, 3e5, 3e5)])
    with pytest.raises(ValueError, match="tau"):
        _core.line_state_windows(u, x, x, x + 3e5, [10], 5, [(0.0, 0.0, 3e5, 3e5)], tau=-1.0)
    with pytest.raises(ValueError, match="init"):
        _core.line_state_windows(u, x, x, x + 3e5, [10, 20], 5, [], burn_in=5)


def test_identification_through_the_line_recovers_the_rig():
    """A 30 s closed-loop log of a high-fidelity rig away from the nominal one (low damping,
    a 14 m line, the valve's area 15 % off), recorded through the step API with the plant's
    own sensor noise: identify(plant="high-fidelity") from the default model with the line's
    length 2 m off recovers b, F_f, A_max within 10 %, d_f within 0.4 N, and the line's
    length (which the waves' delay determines) within 2 %."""
    truth = PlantParams().replace(b=2.0, F_f=0.8, d_f=-1.5, L_l=14.0, A_max=1.15e-6 * 2)
    log = _log(truth, "high-fidelity")
    known = PlantParams().replace(L_l=12.0)
    fields = ("b", "F_f", "d_f", "A_max", "L_l")
    res = pneumri.identify(log, fields=fields, params=known, plant="high-fidelity")
    got = res.params
    for f in ("b", "F_f", "A_max"):
        assert abs(getattr(got, f) / getattr(truth, f) - 1) < 0.10, (f, getattr(got, f))
    assert abs(got.d_f - truth.d_f) < 0.4
    assert abs(got.L_l / truth.L_l - 1) < 0.02
    # The fit explains the log to about the sensor noise (5 um, 200 Pa).
    assert res.prediction.rms["p_v"] < 400.0 and res.prediction.rms["x"] < 1e-4


def test_start_argument_is_checked():
    log = _log(PlantParams(), "lumped", duration=6.0, noise=False)
    with pytest.raises(ValueError, match="start"):
        pneumri.identify(log, start="uniform")
    with pytest.raises(ValueError, match="start"):
        pneumri.identify(log, start=-1.0)


def _corners():
    return [
        {"b": b, "F_f": f, "d_f": d, "L_l": L}
        for b, f, d, L in itertools.product((0.5, 15.0), (0.05, 4.5), (-5.0, 5.0), (5.0, 15.0))
    ]


@pytest.mark.parametrize("plant", ["lumped", "high-fidelity"])
def test_the_commissioning_loop_keeps_away_from_the_stops_on_the_envelope_corners(plant):
    """The guarantee: the commissioning loop (``run_excitation``, what ``commission`` runs
    on the rig: line-preview with the commissioning gains and the default model, the
    excitation within STROKE_FRACTION of the half stroke, the seeded dither) keeps the
    piston more than STOP_MARGIN from both end stops on all 16 corners of the envelope (b
    0.5-15 N s/m, F_f 0.05-4.5 N, d_f -5..5 N, line 5-15 m)."""
    half = PlantParams().L_c / 2
    for c in _corners():
        rig = pneumri.Plant(PlantParams().replace(**c), plant=plant)
        log, info = run_excitation(rig, timeout=None)
        assert info["stroke_fraction"] == STROKE_FRACTION
        assert np.max(np.abs(log["x"])) < half - STOP_MARGIN, (c, np.max(np.abs(log["x"])))


def test_the_seed_draws_the_dither_and_the_multisine():
    a, info = run_excitation(pneumri.Plant(), duration=5.0, seed=1, timeout=None)
    b, _ = run_excitation(pneumri.Plant(), duration=5.0, seed=2, timeout=None)
    c, _ = run_excitation(pneumri.Plant(), duration=5.0, seed=1, timeout=None)
    assert a.equals(c) and not a["u"].equals(b["u"])
    # The approach and the ramps are the seed's alike; the multisine (the excitation's
    # last 40 %) is drawn from it.
    t = a["t"].to_numpy() - info["approach"]
    np.testing.assert_array_equal(a["x_d"][t < 2.0], b["x_d"][t < 2.0])
    assert np.max(np.abs(a["x_d"][t > 3.5] - b["x_d"][t > 3.5])) > 1e-3


class _Rig:
    """A simulated rig behind a user's wrapper, counting what it was asked to do; ``fail``
    is ``(step, what)``: at that step it raises, reads in mm, reads gauge pressure, hangs
    or sends Ctrl-C."""

    def __init__(self, truth=None, plant="lumped", fail=None):
        self.plant = pneumri.Plant(truth or PlantParams(), plant=plant)
        self.steps = 0
        self.commands: list[float] = []
        self.fail = fail

    def measure(self):
        return self.plant.measure()

    def step(self, u):
        self.commands.append(u)
        self.steps += 1
        x, p = self.plant.step(u)
        if self.fail is not None and self.steps >= self.fail[0]:
            what = self.fail[1]
            if what == "raise" and self.steps == self.fail[0]:
                raise OSError("the valve driver's bus is gone")
            if what == "mm":
                return x * 1e3 + 70.0, p
            if what == "gauge":
                return x, p - 1.01325e5 - 2e5
            if what == "hang" and self.steps == self.fail[0]:
                time.sleep(0.6)
            if what == "ctrl-c" and self.steps == self.fail[0]:
                raise KeyboardInterrupt
        return x, p


def test_commission_a_lumped_rig_and_use_the_result(tmp_path):
    truth = PlantParams().replace(b=3.0, F_f=1.0, d_f=-2.0)
    rig = _Rig(truth)
    res = pneumri.commission(rig, plant="lumped", duration=15.0)
    for f in ("b", "F_f"):
        assert abs(getattr(res.params, f) / getattr(truth, f) - 1) < 0.10
    assert abs(res.params.d_f - truth.d_f) < 0.4
    # Rig time as stated: the approach, the excitation, and the final neutral command.
    assert rig.steps == round(res.settings["rig_time"] / 1e-3)
    assert res.settings["rig_time"] <= 15.0 + MAX_APPROACH + 1e-3
    assert rig.commands[-1] == 5.0
    half = truth.L_c / 2
    assert np.max(np.abs(res.log["x"])) < half - STOP_MARGIN
    assert res.min_stop_distance > STOP_MARGIN
    assert list(res.log.columns) == ["t", "u", "x", "x_d", "p_v"]
    assert "identified" in res.summary()
    # The commissioned model runs the default controller and is the parameter file the
    # other front ends read.
    ctl = res.controller()
    assert ctl.controller == "line-preview"
    path = tmp_path / "rig.json"
    res.save(path)
    assert pneumri.load_params(path) == res.params
    assert json.loads(path.read_text())["params"]["b"] == res.params.b
    # Fitted on the lumped model: the default gains, in the same file as a gains file.
    assert res.gains == pneumri.LinePreviewGains()
    assert pneumri.load_gains(path) == ("line-preview", res.gains)


def test_a_rig_commissioned_through_the_line_runs_the_real_line_gains(tmp_path):
    """Fitted through the line (``plant="high-fidelity"``, a real line), the result's
    gains are the defaults with ``REAL_LINE_GAINS`` (the estimator's line drop and rate
    gate), its controller runs them, and the saved file carries them for every reader."""
    from pneumri.commissioning import REAL_LINE_GAINS

    truth = PlantParams().replace(b=4.0, F_f=1.5, d_f=-1.0)
    res = pneumri.commission(pneumri.Plant(truth, plant="high-fidelity"), duration=8.0)
    assert res.gains == pneumri.LinePreviewGains(**REAL_LINE_GAINS)
    assert res.gains != pneumri.LinePreviewGains()
    assert res.controller().gains == res.gains
    path = tmp_path / "rig.json"
    res.save(path)
    assert pneumri.load_gains(path) == ("line-preview", res.gains)
    assert pneumri.load_params(path) == res.params


@pytest.mark.parametrize(
    ("fail", "reason", "neutral"),
    [
        ((700, "raise"), "the rig raised OSError", True),
        ((700, "mm"), "closer than 10 mm to an end stop", True),
        ((700, "gauge"), "outside the supply range", True),
        ((700, "hang"), "did not answer within 0.3 s", False),
        ((700, "ctrl-c"), "interrupted", True),
    ],
)
def test_commission_aborts_cleanly(fail, reason, neutral):
    rig = _Rig(fail=fail)
    with pytest.raises(pneumri.CommissionError) as info:
        pneumri.commission(rig, plant="lumped", duration=10.0, timeout=0.3)
    err = info.value
    assert reason in err.reason
    assert err.neutral is neutral
    # The log is kept up to the abort: one row per command sent before it.
    assert 600 <= len(err.log) <= 701
    if neutral:
        assert rig.commands[-1] == 5.0


def test_commission_refuses_bad_arguments_before_touching_the_rig():
    rig = _Rig()
    with pytest.raises(ValueError, match="duration"):
        pneumri.commission(rig, duration=61.0)
    with pytest.raises(ValueError, match="rig"):
        pneumri.commission(object())
    with pytest.raises(ValueError, match="plant"):
        pneumri.commission(rig, plant="wave")
    assert rig.steps == 0


def test_cli_commission_writes_a_model_the_simulate_command_reads(tmp_path):
    out = tmp_path / "rig.json"
    log = tmp_path / "log.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "commission", "--plant", "lumped",
         "--param", "b=4", "--param", "F_f=1.5", "--duration", "10", "--out", str(out),
         "--log", str(log)],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    got = pneumri.load_params(out)
    assert abs(got.b / 4.0 - 1) < 0.1 and abs(got.F_f / 1.5 - 1) < 0.1
    assert log.read_text().splitlines()[0].split(",") == ["t", "u", "x", "x_d", "p_v"]
    sim = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "simulate", "sine", "--params", str(out),
         "--duration", "2"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert sim.returncode == 0, sim.stderr
    bad = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "commission", "--duration", "100", "--out",
         str(out)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert bad.returncode == 2 and "duration" in bad.stderr and "Traceback" not in bad.stderr
    missing = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "commission", "--model-file",
         str(tmp_path / "none.json"), "--out", str(out)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert missing.returncode == 2 and "--model-file" in missing.stderr


def test_cli_identify_through_the_line(tmp_path):
    """``pneumri identify LOG --plant high-fidelity`` fits through the line (a 10 s log of
    the nominal rig: b from a start 40 % off)."""
    log = _log(PlantParams(), "high-fidelity", duration=10.0)
    path = tmp_path / "log.csv"
    np.savetxt(path, np.column_stack([log[c] for c in ("t", "u", "x", "p_v")]),
               delimiter=",", header="t,u,x,p_v", comments="")  # fmt: skip
    out = tmp_path / "rig.json"
    proc = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "identify", str(path), "--plant", "high-fidelity",
         "--fields", "b", "--param", "b=6", "--out", str(out)],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert abs(pneumri.load_params(out).b / PlantParams().b - 1) < 0.1
    bad = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "identify", str(path), "--start", "sideways"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert bad.returncode == 2 and "--start" in bad.stderr


# ------------------------------------------------------------------ the acceptance table


def test_acceptance_one_rig_one_reference_is_the_commissioned_runs_own_metrics():
    """``acceptance`` on one rig of the lumped plant and one reference: the identified
    fields near the truth (the rig is corner 4 of the tuner's corners), the run's metrics
    those of ``simulate`` with the identified model (rebuilt here from the row), and
    ``passed`` the issue's rule (2x the paper's sine figures, saturation <= 25 %, command
    variation <= 100 V/s) applied to them."""
    from pneumri import tune
    from pneumri.commissioning import acceptance, acceptance_markdown

    df = acceptance(plants="lumped", rigs=["corner 4"], references=["sine"], duration=10.0)
    assert len(df) == 1
    row = df.iloc[0]
    assert (row["plant"], row["rig"], row["reference"], row["commission_error"]) == (
        "lumped", "corner 4", "sine", ""
    )  # fmt: skip
    truth = PlantParams().replace(**tune.DEFAULT_CORNERS[4])
    for f in ("b", "F_f", "A_max"):
        assert abs(row[f] / getattr(truth, f) - 1) < 0.02, f
        assert row[f"{f}_error"] == row[f] / getattr(truth, f) - 1
    model = PlantParams().replace(**{f: float(row[f]) for f in ("b", "F_f", "d_f", "A_max")})
    m = pneumri.simulate("sine", plant="lumped", params=truth, model=model).metrics
    for k in ("max_abs_error", "steady_error", "valve_saturation", "command_variation"):
        assert row[k] == m[k], k
    rule = (
        m["max_abs_error"] <= 2 * 2.51e-3
        and m["steady_error"] <= 2 * 0.96e-3
        and m["valve_saturation"] <= 0.25
        and m["command_variation"] <= 100.0
    )
    assert bool(row["passed"]) == rule
    md = "\n".join(acceptance_markdown(df))
    assert f"| corner 4 | {100 * row['b_error']:+.1f} |" in md
    assert f"{1e3 * m['max_abs_error']:.2f} / {1e3 * m['steady_error']:.2f}" in md


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"plants": ["lumpy"]}, "plants"),
        ({"plants": []}, "plants"),
        ({"rigs": ["corner 99"]}, "rigs"),
        ({"rigs": {"mine": {"b": -1.0}}}, "b"),
        ({"rigs": {"mine": 3.0}}, "rigs['mine']"),
        ({"references": ["sine", "nope"]}, "references"),
        ({"references": "sine"}, "references"),
        ({"progress": 3}, "progress"),
    ],
)
def test_acceptance_refuses_bad_arguments_before_running(kwargs, field):
    from pneumri.commissioning import acceptance

    with pytest.raises(pneumri.ParameterError) as exc:
        acceptance(**kwargs)
    assert exc.value.field == field
