"""System identification (pneumri.identification): excitations, simulated rig logs, the
multiple-shooting fit, its refusals, the fitted model on held-out data and in tuning.

The true plants are perturbed from the defaults and never seen by the fits: every fit
starts from ``PlantParams()`` (or what a user would know) and sees only the log, which
carries the high-fidelity plant's sensor noise model (position: 5 um Gaussian then 1 um
quantisation; pressure: 200 Pa Gaussian), seeded. Tolerances are physical: 10 % per field,
friction to 0.2 N and 0.5 N s/m (what a controller working through the line's ~45 ms
delay needs, issue 14), a held-out prediction within 1 mm / 5 kPa RMS. Nothing asserts a
number copied from this code's own output.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import pneumri
from pneumri import identification as ident
from pneumri import tune

#: Moved 20-50 % from the defaults (b 10, F_f 2, d_f 1, A_max 2e-6, V_a0 6e-7).
TRUE_UP = pneumri.PlantParams(b=14.0, F_f=2.8, d_f=1.5, A_max=2.5e-6, V_a0=9e-7)
TRUE_DOWN = pneumri.PlantParams(b=7.0, F_f=1.4, d_f=0.5, A_max=1.6e-6, V_a0=4e-7)

FIELDS = ("b", "F_f", "d_f", "A_max")


@pytest.fixture(scope="module")
def rich():
    return ident.excitation("closed-loop", duration=30.0, seed=1)


@pytest.fixture(scope="module")
def log_up(rich):
    return ident.simulate_log(rich, params=TRUE_UP, seed=3)


@pytest.fixture(scope="module")
def fit_up(log_up):
    return pneumri.identify(log_up, fields=FIELDS)


def assert_recovered(res, truth):
    for f in res.fields:
        true = getattr(truth, f)
        got = res.values[f]
        assert abs(got - true) <= 0.1 * abs(true), (f, got, true)
    if "F_f" in res.fields:
        assert abs(res.values["F_f"] - truth.F_f) <= 0.2
    if "b" in res.fields:
        assert abs(res.values["b"] - truth.b) <= 0.5


# --------------------------------------------------------------------------- excitation


@pytest.mark.parametrize("kind", ["steps", "chirp", "multisine"])
def test_open_loop_excitations_keep_the_valve_within_their_amplitude(kind):
    ex = pneumri.excitation(kind, duration=5.0, seed=2, amplitude=0.4, levels=(0.2, 0.4))
    assert not ex.closed_loop and ex.u is not None
    assert ex.t.size == 5000 and ex.dt == 0.001
    assert np.max(np.abs(ex.u - 5.0)) <= 0.4 + 1e-12
    assert "NOT bounded" in ex.guarantees
    again = pneumri.excitation(kind, duration=5.0, seed=2, amplitude=0.4, levels=(0.2, 0.4))
    np.testing.assert_array_equal(ex.u, again.u)


@pytest.mark.parametrize("kind", ["ramps", "closed-loop"])
def test_closed_loop_excitations_keep_their_stated_bounds(kind):
    speeds = (0.01, 0.03, 0.06)
    ex = pneumri.excitation(
        kind, duration=20.0, seed=4, speeds=speeds, stroke_fraction=0.5, dither=0.2
    )
    assert ex.closed_loop and ex.u is None
    half = pneumri.PlantParams().L_c / 2
    assert np.max(np.abs(ex.x_d)) <= 0.5 * half + 1e-12
    # The moves cruise at the stated speeds (the multisine part of closed-loop is slower).
    assert np.max(np.abs(ex.dx_d)) <= max(speeds) * 1.02
    assert np.max(np.abs(ex.dither)) <= 0.2 + 1e-12
    # Every speed level is visited, in both directions.
    for s in speeds:
        assert np.any(np.abs(ex.dx_d - s) < 0.1 * s) and np.any(np.abs(ex.dx_d + s) < 0.1 * s)
    ref = ex.reference
    assert isinstance(ref, pneumri.Reference)


def test_a_closed_loop_log_stays_in_the_stroke(rich, log_up):
    """The shipped controller tracks the rich reference well within its margin."""
    half = pneumri.PlantParams().L_c / 2
    assert np.max(np.abs(log_up["x"])) < half - 0.02
    assert np.max(np.abs(log_up["x"] - rich.x_d)) < 0.02
    assert set(log_up) == {"t", "u", "x", "p_v"}
    # the sensor model: positions on the 1 um grid
    q = pneumri.HIFI_DEFAULTS["x_quantum"]
    np.testing.assert_allclose(log_up["x"] / q, np.round(log_up["x"] / q), atol=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"kind": "square"}, "kind"),
        ({"duration": -1.0}, "duration"),
        ({"duration": float("nan")}, "duration"),
        ({"dt": 0.1}, "dt"),
        ({"kind": "chirp", "amplitude": 6.0}, "amplitude"),
        ({"kind": "steps", "levels": (0.2, 5.0)}, "levels"),
        ({"kind": "chirp", "f_max": 0.1}, "f_max"),
        ({"kind": "ramps", "speeds": (0.01, -0.02)}, "speeds"),
        ({"kind": "ramps", "stroke_fraction": 1.2}, "stroke_fraction"),
        ({"kind": "multisine", "dither": 0.2}, "dither"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_excitation_arguments_name_the_field(kwargs, named):
    args = {"kind": "ramps", "duration": 5.0, **kwargs}
    kind = args.pop("kind")
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.excitation(kind, **args)
    assert exc.value.field == named
    assert "is not allowed" in str(exc.value)


# --------------------------------------------------------------------------- identify


def test_fields_are_recovered_from_a_closed_loop_log(fit_up):
    """b, F_f, d_f, A_max moved 25-50 % up; V_a0 moved 50 % and unknown to the fit."""
    assert_recovered(fit_up, TRUE_UP)
    # the fitted fields, and only they, differ from the start
    assert fit_up.params.V_a0 == pneumri.PlantParams().V_a0
    assert fit_up.stages[0]["fields"] == ["A_max"]  # valve first
    for f in FIELDS:
        assert 0 < fit_up.se[f] < 0.1 * abs(fit_up.values[f])
    # a model that explains the log leaves the sensor noise: 5 um / 200 Pa, well below
    # the 1 mm / 5 kPa bar
    assert fit_up.rms["x"] < 5e-5 and fit_up.rms["p_v"] < 1e3
    assert fit_up.warnings == []


def test_fields_moved_down_are_recovered_too():
    """b, F_f, d_f moved 30-50 % down, A_max 20 %, V_a0 33 % (unknown to the fit); the
    log has a 0.2 V dither on the controller's output."""
    ex = ident.excitation(
        "closed-loop", duration=20.0, seed=5, speeds=(0.01, 0.02, 0.05, 0.1), dither=0.2
    )
    log = ident.simulate_log(ex, params=TRUE_DOWN, seed=8)
    assert np.max(np.abs(log["x"])) < TRUE_DOWN.L_c / 2 - 0.02
    res = pneumri.identify(log, fields=FIELDS)
    assert_recovered(res, TRUE_DOWN)


def test_held_out_prediction_within_1_mm_and_5_kpa(fit_up):
    """Multiple-shooting prediction of a held-out log (another excitation and noise seed):
    0.5 s windows, each started from the state measured at its start (no fitting on the
    held-out data). The starting model does not meet the bar, so the check can fail."""
    ex = ident.excitation("closed-loop", duration=12.0, seed=7, speeds=(0.015, 0.03, 0.06))
    held = ident.simulate_log(ex, params=TRUE_UP, seed=11)
    pred = fit_up.predict(held, window=0.5)
    assert pred.rms["x"] < 1e-3 and pred.rms["p_v"] < 5e3
    prior = ident.predict(held, params=pneumri.PlantParams(), window=0.5)
    assert prior.rms["x"] > 1e-3


def test_gains_tuned_on_the_identified_model_meet_the_paper_on_the_truth(fit_up):
    """A small CMA-ES budget on the identified plant, then the paper's three scenarios on
    the true plant, the controller's model being the identified one: every figure within
    the paper's (score <= 1: max and steady error, valve saturation)."""
    pytest.importorskip("cma")
    best = tune.tune(plants=[fit_up.params], budget=24, population=8, seed=0, progress=False)
    score, rows = tune.evaluate(best.gains, plants=[TRUE_UP], model=fit_up.params)
    assert score <= 1.0, rows
    assert {r["reference"] for r in rows} == set(tune.PAPER_TARGETS)


def test_refuses_v_a0_which_the_log_does_not_determine(log_up):
    """The lumped chamber follows the line within ~0.4 ms: a 1 ms log of x and p_v does
    not pin the dead volume (moved 50 %) to 10 %, and identify says so, naming the
    field, instead of returning a value with a misleading standard error."""
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.identify(log_up, fields=(*FIELDS, "V_a0"))
    assert exc.value.field == "V_a0"
    assert "relative standard error" in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_valve_area_from_an_open_loop_pressure_test():
    """A chirp on the valve, open loop: the piston runs to its stop within a second, and
    the pressure response then carries the valve. Friction is unknown to the fit (b and
    F_f moved 40 %), so only the pressure channel is fitted; A_max moved 25 %."""
    truth = pneumri.PlantParams(A_max=2.5e-6, b=14.0, F_f=2.8)
    log = ident.simulate_log(ident.excitation("chirp", duration=10.0, seed=2), params=truth)
    assert np.mean(log["x"] > truth.L_c / 2 - 1e-4) > 0.5  # at the stop most of the time
    res = pneumri.identify(log, fields=("A_max",))
    assert res.stages[-1]["channels"] == ["p_v"]
    assert abs(res.values["A_max"] - truth.A_max) <= 0.1 * truth.A_max
    # the line length cannot be told from the valve area there: refused, named
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.identify(log, fields=("A_max", "L_l"))
    assert exc.value.field == "L_l" and "correlated with A_max" in str(exc.value)


def test_refuses_friction_without_motion():
    """A log at rest (valve closed): no motion for b or F_f, no flow for A_max."""
    ex = pneumri.Excitation(kind="hold", t=np.arange(3000) * 1e-3, dt=1e-3, u=np.full(3000, 5.0))
    log = ident.simulate_log(ex, seed=1)
    for field in ("F_f", "b"):
        with pytest.raises(pneumri.ParameterError) as exc:
            pneumri.identify(log, fields=(field, "A_max"))
        assert exc.value.field == field
        assert "motion" in str(exc.value)
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.identify(log, fields=("A_max",))
    assert exc.value.field == "A_max"


def test_refuses_d_f_with_p_b_and_bad_input(log_up, tmp_path):
    with pytest.raises(pneumri.ParameterError, match="p_b A_b"):
        pneumri.identify(log_up, fields=("d_f", "p_b"))
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.identify(log_up, fields=("b", "friction"))
    assert exc.value.field == "fields" and "friction" in str(exc.value)
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.identify({k: v for k, v in log_up.items() if k != "p_v"})
    assert exc.value.field == "log.p_v"
    bad = dict(log_up, u=np.where(np.arange(log_up["u"].size) == 7, 11.0, log_up["u"]))
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.identify(bad)
    assert exc.value.field == "log.u[7]"
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.identify(log_up, weights={"v": 1.0})
    assert exc.value.field == "weights.v"
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.identify(tmp_path / "missing.csv")
    assert exc.value.field == "log"


def test_logs_load_from_csv_parquet_and_dataframes(log_up, tmp_path):
    pd = pytest.importorskip("pandas")
    df = pd.DataFrame(log_up)
    csv = tmp_path / "log.csv"
    df.to_csv(csv, index=False)
    loaded = ident.load_log(csv)
    for c in ident.LOG_COLUMNS:
        np.testing.assert_allclose(loaded[c], log_up[c], rtol=1e-12)
    np.testing.assert_array_equal(ident.load_log(df)["x"], log_up["x"])
    pytest.importorskip("pyarrow")
    pq = tmp_path / "log.parquet"
    df.to_parquet(pq)
    np.testing.assert_array_equal(ident.load_log(pq)["p_v"], log_up["p_v"])


def test_result_saves_loads_and_plots(fit_up, tmp_path):
    path = tmp_path / "rig.json"
    fit_up.save(path)
    data = json.loads(path.read_text())
    assert set(data["identified"]) == set(FIELDS)
    assert pneumri.load_params(path) == fit_up.params
    (tmp_path / "bad.json").write_text(json.dumps({"params": {"b": 3.0, "bore": 1.0}}))
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.load_params(tmp_path / "bad.json")
    assert exc.value.field == "params.bore"
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    fig = fit_up.plot()
    # One unit per axis: position, pressure, and each channel's error on its own axis.
    assert len(fig.axes) == 4
    units = [ax.get_ylabel() for ax in fig.axes]
    assert units == ["x [mm]", "p_v [bar]", "x error [mm]", "p_v error [kPa]"]
    assert "b" in fit_up.summary() and "rms prediction error" in str(fit_up)


def test_batched_windows_equal_single_replays(log_up):
    """The batched core replay (one call, threads) equals open_loop window by window."""
    u = np.ascontiguousarray(log_up["u"])
    starts, w = [0, 1000, 5000], 200
    states = [(0.001 * i, 0.0, 2.8e5, 2.8e5) for i in range(3)]
    x, p_v, p_a = pneumri._core.open_loop_windows(u, starts, w, states, TRUE_UP, workers=2)
    for i, (k, s) in enumerate(zip(starts, states)):
        r = pneumri.open_loop(u[k : k + w], params=TRUE_UP, state0=s)
        np.testing.assert_array_equal(x[i * w : (i + 1) * w], r.x[1:])
        np.testing.assert_array_equal(p_v[i * w : (i + 1) * w], r.p_v[1:])
        np.testing.assert_array_equal(p_a[i * w : (i + 1) * w], r.p_a[1:])
    with pytest.raises(pneumri.ParameterError):
        pneumri._core.open_loop_windows(u, [u.size - 10], w, states[:1], TRUE_UP)


# --------------------------------------------------------------------------- high fidelity


@pytest.fixture(scope="module")
def hifi_log(rich):
    truth = pneumri.PlantParams(b=14.0, F_f=2.8, d_f=1.5, A_max=2.5e-6)
    return ident.simulate_log(rich, params=truth, plant="high-fidelity", hifi={"seed": 5})


def test_lumped_fit_of_a_high_fidelity_log(hifi_log):
    """What the lumped model cannot explain on a line with waves: the valve-end pressure
    (the waves and the ~30 ms delay between p_v and p_a are not in it), so its p_v
    prediction stays far above the sensor noise, while the position is still predicted
    to a fraction of a mm over a window (docs/identification.md reports the figures)."""
    with pytest.warns(ident.ModelInadequacyWarning, match="p_v errors"):
        res = pneumri.identify(hifi_log, fields=FIELDS, check=False)
    assert res.rms["p_v"] > 5e3  # 25x the sensor noise: unexplained
    assert res.rms["x"] < 1e-3
    assert any("p_v" in w for w in res.warnings)


def test_unit_mistakes_are_named_with_their_likely_cause(log_up):
    """A log in other units than SI is refused at load, with the probable mistake named:
    a position in mm, pressures in bar or kPa, gauge pressures, times in ms; a missing
    column lists the columns found."""
    atm = 101325.0
    cases = [
        ({"x": log_up["x"] * 1e3}, "log.x", "mm"),
        ({"p_v": log_up["p_v"] / 1e5}, "log.p_v", "bar"),
        ({"p_v": log_up["p_v"] / 1e3}, "log.p_v", "kPa"),
        ({"p_v": log_up["p_v"] - 3 * atm}, "log.p_v", "gauge"),
        ({"p_v": log_up["p_v"] - atm}, "log.p_v", "gauge"),  # above MIN_P: identify() sees it
        ({"t": log_up["t"] * 1e3}, "log.t", "ms"),
    ]
    for change, field, hint in cases:
        with pytest.raises(pneumri.ParameterError) as exc:
            pneumri.identify({**log_up, **change}, fields=("b",))
        assert exc.value.field.startswith(field), (hint, exc.value.field)
        assert hint in str(exc.value), str(exc.value)
    renamed = {("pos" if k == "x" else k): v for k, v in log_up.items()}
    with pytest.raises(pneumri.ParameterError) as exc:
        ident.load_log(renamed)
    assert exc.value.field == "log.x" and "found: t, u, pos, p_v" in str(exc.value)
    # The log itself, in SI units, loads.
    assert set(ident.load_log(log_up)) >= {"t", "u", "x", "p_v"}


def test_a_lumped_fit_of_a_long_line_log_is_refused_for_the_model_not_the_excitation(hifi_log):
    """The lumped fit of a high-fidelity (long-line) log leaves p_v errors far above the
    noise, and its large standard errors come from that: the refusal says the model does
    not explain the log and names the channels, instead of asking for more excitation."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ident.ModelInadequacyWarning)
        with pytest.raises(pneumri.ParameterError) as exc:
            pneumri.identify(hifi_log, fields=("b", "F_f"))
    text = str(exc.value)
    assert "the lumped model does not explain this log" in text, text
    assert "p_v errors of" in text and "waves" in text, text
    assert "excite it more" not in text, text
    res = exc.value.result
    assert res.warnings, "the refusal and the ModelInadequacyWarning go together"


def test_why_asks_for_excitation_only_when_the_model_explains_the_log():
    """``_why`` on an uncorrelated, weak column: "excite it more" when the model explains
    the log, the model named as the cause when a channel is unexplained."""
    from pneumri.identification.covariance import _why

    JtJ = np.diag([1e-6, 1.0])
    assert "excite it more" in _why("b", JtJ, 0, ["b", "F_f"])
    text = _why("b", JtJ, 0, ["b", "F_f"], ["p_v errors of 46 kPa RMS, over 5x 1 kPa"])
    assert "does not explain this log" in text and "p_v errors" in text
    assert "excite it more" not in text
