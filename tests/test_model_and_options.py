"""The controller's model apart from the truth, the warning counters, and options that
either take effect or are refused (never accepted and ignored)."""

from __future__ import annotations

import numpy as np
import pytest

import pneumri
from pneumri import ParameterError, PlantParams


def test_model_equal_to_the_truth_gives_the_old_run_bit_for_bit():
    base = pneumri.simulate("sine", duration=3.0)
    for model in (PlantParams(), {}, {"L_l": PlantParams().L_l}):
        same = pneumri.simulate("sine", duration=3.0, model=model)
        assert np.array_equal(base.trace, same.trace)
        assert base.metrics == same.metrics


def test_a_ten_percent_longer_line_in_the_model_changes_the_run():
    base = pneumri.simulate("sine", duration=3.0)
    longer = pneumri.simulate("sine", duration=3.0, model={"L_l": 1.1 * PlantParams().L_l})
    # The plant is the truth: same start; the controller's estimates differ right away.
    assert base.p_a[0] == longer.p_a[0]
    assert not np.array_equal(base.p_a_rec[1:], longer.p_a_rec[1:])
    # So does the DSC's observer (it integrates the model's line volume).
    dsc = pneumri.simulate("sine", duration=3.0, controller="dsc")
    dsc_longer = pneumri.simulate(
        "sine", duration=3.0, controller="dsc", model={"L_l": 1.1 * PlantParams().L_l}
    )
    assert not np.array_equal(dsc.p_l_hat[1:], dsc_longer.p_l_hat[1:])
    assert base.metrics["max_abs_error"] != longer.metrics["max_abs_error"]
    # A dict model is applied on top of the true params, not on the defaults.
    truth = {"b": 6.0, "L_l": 8.0}
    a = pneumri.simulate("sine", duration=2.0, params=truth, model={"L_l": 8.8})
    b = pneumri.simulate(
        "sine",
        duration=2.0,
        params=truth,
        model=PlantParams(**truth).replace(L_l=8.8),
    )
    assert np.array_equal(a.trace, b.trace)


def test_model_in_batches_and_a_bad_model_names_its_field():
    runs = [{"reference": "sine", "duration": 2.0, "model": {"V_a0": 2 * PlantParams().V_a0}}]
    (batch,) = pneumri.simulate_many(runs)
    single = pneumri.simulate("sine", duration=2.0, model=runs[0]["model"])
    assert np.array_equal(batch.trace, single.trace)
    with pytest.raises(ParameterError) as e:
        pneumri.simulate("sine", duration=1.0, model={"m": -1.0})
    assert e.value.field == "model.m"
    with pytest.raises(ParameterError) as e:
        pneumri.simulate("sine", duration=1.0, model=3.0)
    assert e.value.field == "model"


def test_controller_takes_its_model_and_names_its_pressure():
    k = pneumri.Controller(model=PlantParams(L_l=11.0))
    assert k.measures == "p_v"
    assert pneumri.Controller(controller="no-line-compensation").measures == "p_a"


def test_warnings_count_substep_cap_hits():
    ok = pneumri.simulate("sine", duration=1.0)
    assert ok.warnings["substep_cap"] == 0
    assert ok.warnings["total_substeps"] >= 1000
    assert ok.warnings["max_substeps"] >= 2
    # At most 2 substeps: the zero-speed friction rate alone asks for 2 in every period
    # (h lambda <= 2), the chamber near the cylinder's stop for more.
    capped = pneumri.simulate("sine", duration=1.0, integrator=("rk4-adaptive", 2.0, 1, 2))
    assert capped.warnings["substep_cap"] > 0
    assert capped.warnings["max_substeps"] == 2
    assert capped.warnings["total_substeps"] == 2000


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"hifi": {"n_segments": 10}}, "hifi"),  # the lumped plant has no such options
        ({"plant": "high-fidelity", "integrator": ("ros2", 4)}, "integrator"),
        ({"plant": "high-fidelity", "integrator": ("etd4-adaptive",)}, "integrator"),
        ({"integrator": ("rk4-fixed", 2.7)}, "integrator"),  # refused, not truncated
        ({"integrator": ("rk4-fixed", True)}, "integrator"),
        ({"integrator": ()}, "integrator"),
        ({"integrator": ("rk4-fixed",)}, "integrator"),
        ({"plant": "high-fidelity", "hifi": {"h_lambda": 1.0}}, "h_lambda"),
    ],
)
def test_options_that_cannot_take_effect_are_refused(kwargs, field):
    with pytest.raises(ParameterError) as e:
        pneumri.simulate("sine", duration=0.5, **kwargs)
    assert e.value.field == field


def test_the_high_fidelity_plant_takes_an_rk4_integrator():
    default = pneumri.simulate("sine", plant="high-fidelity", duration=0.5)
    fixed = pneumri.simulate(
        "sine", plant="high-fidelity", duration=0.5, integrator=("rk4-fixed", 6)
    )
    assert fixed.warnings["max_substeps"] == 6
    assert fixed.warnings["total_substeps"] == 6 * 500
    assert not np.array_equal(default.trace, fixed.trace)
    # Partial adaptive settings take the plant's own defaults (n_max 100000 here).
    partial = pneumri.simulate(
        "sine", plant="high-fidelity", duration=0.5, integrator=("rk4-adaptive", 2.0)
    )
    assert np.array_equal(default.trace, partial.trace)


def test_open_loop_replays_a_closed_loop_run_on_its_plant():
    """A high-fidelity run's voltages, replayed open loop from the run's start state, give
    the run's plant trajectory and sensor readings back bit for bit."""
    run = pneumri.simulate("sine", plant="high-fidelity", duration=1.0)
    ol = pneumri.open_loop(run.u, plant="high-fidelity", x0=run.x[0])
    n = run.u.size
    for name in ("x", "v", "p_a", "p_l"):
        assert np.array_equal(getattr(ol, name)[:n], getattr(run, name)), name
    assert ol.warnings["total_substeps"] == run.warnings["total_substeps"]
    # The sensor model applies: noisy, quantized readings around the truth.
    assert not np.array_equal(ol.x_sensor, ol.x)
    assert np.max(np.abs(ol.x_sensor - ol.x)) < 1e-4
    assert np.max(np.abs(ol.p_v_sensor - ol.p_v)) < 5e3
    # The lumped plant's sensors are exact, and its replay is as before.
    lumped = pneumri.open_loop(np.full(10, 6.0))
    assert np.array_equal(lumped.x_sensor, lumped.x)
    assert np.array_equal(lumped.p_v, lumped.p_l)


def test_the_step_api_takes_the_high_fidelity_plant_with_checkpoints():
    import pickle

    plant = pneumri.Plant(plant="high-fidelity", hifi={"n_segments": 10})
    assert plant.plant == "high-fidelity"
    for _ in range(50):
        plant.step(7.0)
    blob = pickle.dumps(plant)
    saved = plant.state_bytes()
    a = [plant.step(4.0) for _ in range(30)]
    twin = pickle.loads(blob)
    b = [twin.step(4.0) for _ in range(30)]
    assert a == b  # noise sequence included
    # Restoring the bytes into a plant of the same options resumes too.
    other = pneumri.Plant(plant="high-fidelity", hifi={"n_segments": 10})
    other.restore(saved)
    assert [other.step(4.0) for _ in range(30)] == a
    # A plant of another layout refuses the bytes.
    with pytest.raises(ParameterError):
        pneumri.Plant(plant="high-fidelity").restore(saved)
    with pytest.raises(ParameterError):
        pneumri.Plant().restore(saved)


def test_frequency_response_is_public_and_validated():
    fr = pneumri.frequency_response([1.0, 7.0])
    assert fr.plant == "high-fidelity" and fr.gain.shape == (2,)
    assert fr.gain[1] > 2 * fr.gain[0]  # the line's first resonance near 7 Hz
    lumped = pneumri.frequency_response([1.0, 7.0], plant="lumped")
    assert np.all(np.abs(lumped.gain - 1) < 0.05)  # no waves in the lumped line
    for bad in ([0.0], [0.01], [2000.0], np.full(10_001, 1.0)):
        # Below 0.05 Hz one point would simulate minutes of plant time; bounded, not hung.
        with pytest.raises(ParameterError):
            pneumri.frequency_response(bad)
    with pytest.raises(ParameterError):
        pneumri.frequency_response([1.0], plant="lumped", hifi={"n_segments": 5})


def test_command_variation_is_a_metric():
    res = pneumri.simulate("sine", duration=6.0)
    u = res.u
    steady = res.t >= 5.0 - 1e-9
    k = np.flatnonzero(steady)
    want = np.mean(np.abs(u[k] - u[k - 1])) / 1e-3
    assert res.metrics["command_variation"] == pytest.approx(want, rel=1e-12)
    short = pneumri.simulate("sine", duration=2.0)
    assert short.metrics["command_variation"] is None


def test_scenarios_are_the_one_source():
    from pneumri import scenarios

    assert scenarios.TRACKING == ("sine", "smooth-square", "periodic-4s")
    for name in scenarios.REFERENCES:
        ref = pneumri.Reference(name)
        assert ref.default_duration == scenarios.DURATIONS[name]
    assert pneumri.Reference("disturbance").sensor_step == scenarios.DISTURBANCE_STEP
    run = pneumri.simulate("disturbance", record=False)
    assert run.metrics["steps"] == round(scenarios.DURATIONS["disturbance"] / scenarios.DT)
    assert "steady_error_excl_edges" in run.metrics


def test_the_step_api_plant_counts_its_substeps():
    plant = pneumri.Plant()
    for _ in range(5):
        plant.step(6.0)
    w = plant.warnings
    assert w["substep_cap"] == 0 and w["total_substeps"] >= 5 and w["max_substeps"] >= 1
