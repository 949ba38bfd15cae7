"""The line-preview controller (``controller="line-preview"``, an extension): the paper's
figures on the lumped plant, 1.5x them on the high-fidelity plant with sensor noise, a
smooth valve command on both, a wrong model of the line, the valve, the dead volume and the
gas temperature within twice the paper's figures, estimates that converge to the true
friction and stay bounded, and the argument checks. Every threshold is a target of
docs/scenarios.md or the true plant's parameters, not an output of the code."""

from __future__ import annotations

import numpy as np
import pytest

import pneumri
from pneumri import scenarios

TARGETS = scenarios.PAPER_TARGETS
TRACKING = scenarios.TRACKING
NOMINAL = pneumri.PlantParams()


def _runs(plant: str, **kw):
    return pneumri.simulate_many(
        [
            {"reference": ref, "controller": "line-preview", "plant": plant, "record": False, **kw}
            for ref in TRACKING
        ]
    )


def _check(res, ref: str, factor: float) -> list[str]:
    m, t = res.metrics, TARGETS[ref]
    bad = []
    for key in ("max_abs_error", "steady_error"):
        if not m[key] <= factor * t[key]:
            bad.append(f"{ref} {key} {m[key] * 1e3:.2f} mm > {factor:g} x {t[key] * 1e3:.2f} mm")
    if not m["valve_saturation"] <= scenarios.SATURATION_LIMIT:
        bad.append(f"{ref} valve_saturation {m['valve_saturation']:.3f}")
    if not m["command_variation"] <= scenarios.COMMAND_VARIATION_LIMIT:
        bad.append(f"{ref} command_variation {m['command_variation']:.0f} V/s")
    return bad


@pytest.mark.parametrize(
    ("plant", "factor"),
    [("lumped", 1.0), ("high-fidelity", scenarios.HIFI_TARGET_FACTOR)],
)
def test_meets_the_targets_on_both_plants(plant, factor):
    bad = []
    for ref, res in zip(TRACKING, _runs(plant)):
        bad += _check(res, ref, factor)
    assert not bad, bad


@pytest.mark.parametrize(
    "model",
    [
        {"L_l": NOMINAL.L_l * 0.9},
        {"L_l": NOMINAL.L_l * 1.1},
        {"A_max": NOMINAL.A_max * 0.8},
        {"A_max": NOMINAL.A_max * 1.2},
        {"V_a0": NOMINAL.V_a0 * 2.0},
        {"T_s": 293.0},
    ],
    ids=["L_l-10%", "L_l+10%", "A_max-20%", "A_max+20%", "V_a0x2", "T_s293"],
)
@pytest.mark.parametrize("plant", ["lumped", "high-fidelity"])
def test_a_wrong_model_of_line_valve_volume_or_temperature_stays_within_2x(plant, model):
    bad = []
    for ref, res in zip(TRACKING, _runs(plant, model=model)):
        bad += _check(res, ref, scenarios.MISMATCH_TARGET_FACTOR)
    assert not bad, bad


@pytest.mark.parametrize("plant", ["lumped", "high-fidelity"])
def test_estimates_converge_to_the_true_friction_from_a_wrong_model(plant):
    """The model believes b = 7 N s/m, F_f = 1.5 N and d_f = 0; the truth is the default
    plant (10, 2, 1). After a minute of the sine the estimates are near the truth."""
    res = pneumri.simulate(
        "sine",
        controller="line-preview",
        plant=plant,
        duration=60.0,
        model={"b": 7.0, "F_f": 1.5, "d_f": 0.0},
    )
    b, f, d = res.b_hat[-1], res.F_f_hat[-1], res.d_f_hat[-1]
    assert abs(b - NOMINAL.b) < 0.25 * NOMINAL.b, b
    assert abs(f - NOMINAL.F_f) < 0.4, f
    assert abs(d - NOMINAL.d_f) < 0.4, d


def test_estimates_stay_bounded_and_hold_at_rest():
    """A long run with holds (smooth square, 4 s period) on the high-fidelity plant: the
    estimates stay inside their projection bounds, and over the last hold (the piston at
    rest) they do not move."""
    g = pneumri.DscGains()
    res = pneumri.simulate("smooth-square", controller="line-preview", plant="high-fidelity",
                           duration=120.0)  # fmt: skip
    for name, lo, hi in (("b_hat", g.b_min, g.b_max), ("F_f_hat", g.F_f_min, g.F_f_max),
                         ("d_f_hat", g.d_f_min, g.d_f_max)):  # fmt: skip
        v = getattr(res, name)
        assert np.all((v >= lo) & (v <= hi)), name
    # The last hold is [119, 120) s; over its last 0.2 s the piston and the estimator's
    # filtered velocity have settled.
    hold = (res.t >= 119.8) & (res.t < 120.0)
    assert np.ptp(res.x_d[hold]) == 0.0
    assert np.ptp(res.b_hat[hold]) == 0.0
    assert np.ptp(res.F_f_hat[hold]) == 0.0


def test_observer_init_is_refused_for_the_line_preview_controller():
    with pytest.raises(pneumri.ParameterError, match="observer_init"):
        pneumri.simulate("sine", controller="line-preview", observer_init=3e5)


def test_its_gains_take_effect_and_the_dscs_are_refused():
    """A line-preview gain changes the line-preview run; a DSC gain given to it, or a
    line-preview gain given to the DSC, is refused naming the field (never accepted and
    ignored), and so is the other law's gains object, and a gain under its old lp_ name
    with a hint to the new one."""
    base = pneumri.simulate("sine", controller="line-preview", duration=3.0)
    other = pneumri.simulate("sine", controller="line-preview", duration=3.0,
                             gains={"kp": 100.0})  # fmt: skip
    assert not np.array_equal(base.u, other.u)
    with pytest.raises(pneumri.ParameterError) as e:
        pneumri.simulate("sine", controller="line-preview", gains={"k1": 20.0})
    assert e.value.field == "k1"
    with pytest.raises(pneumri.ParameterError) as e:
        pneumri.simulate("sine", controller="dsc", gains={"kp": 100.0})
    assert e.value.field == "kp"
    with pytest.raises(pneumri.ParameterError) as e:
        pneumri.Controller(controller="line-preview", gains=pneumri.DscGains.preset("two-plant"))
    assert e.value.field == "gains" and "LinePreviewGains" in e.value.allowed
    with pytest.raises(pneumri.ParameterError) as e:
        pneumri.simulate("sine", controller="dsc", gains=pneumri.LinePreviewGains())
    assert e.value.field == "gains" and "DscGains" in e.value.allowed
    with pytest.raises(pneumri.ParameterError) as e:
        pneumri.simulate("sine", gains={"lp_kp": 100.0})
    assert e.value.field == "lp_kp" and "without the lp_ prefix, here kp" in e.value.allowed
    g = pneumri.LinePreviewGains(kp=100.0)
    same = pneumri.simulate("sine", controller="line-preview", duration=3.0, gains=g)
    assert np.array_equal(same.u, other.u)
    ctrl = pneumri.Controller(gains={"kp": 100.0})
    assert ctrl.controller == "line-preview" and ctrl.gains == g


def test_step_api_requires_the_reference_acceleration():
    ctrl = pneumri.Controller(controller="line-preview")
    with pytest.raises(pneumri.ParameterError) as e:
        ctrl.step(0.0, 2.8e5, 0.0, 0.0)
    assert e.value.field == "ddx_d"
    assert ctrl.state["steps"] == 0


def test_an_estimator_delay_beyond_its_history_is_refused():
    with pytest.raises(pneumri.ParameterError, match="est_delay"):
        pneumri.simulate("sine", controller="line-preview", gains={"est_delay": 0.5})


def test_step_api_equals_the_batch_run_and_checkpoints_resume():
    """The step API (for a real-time host) gives the batch run's commands bit for bit, and a
    checkpoint mid-run resumes identically: a controller and a plant restored from the bytes
    saved at step 700 and stepped to the end (1300 steps) give the uninterrupted run's
    commands and readings bit for bit."""
    run = pneumri.simulate("sine", controller="line-preview", duration=2.0)
    ctrl = pneumri.Controller(controller="line-preview")
    plant = pneumri.Plant(state0=(run.x[0], 0.0, NOMINAL.rest_pressure(), NOMINAL.rest_pressure()))
    # Sampled past the run: the controller is given the reference ahead (as simulate is).
    x_d, dx_d, ddx_d = pneumri._core.reference_samples("sine", len(run.t) + 200, scenarios.DT)
    steps = ctrl.preview_steps

    def ahead(k):
        return tuple((x_d[k + n], dx_d[k + n], ddx_d[k + n]) for n in steps)

    x, p_v = plant.measure()
    u, readings = [], []
    saved = None
    for k in range(len(run.t)):
        if k == 700:
            saved = (ctrl.state_bytes(), plant.state_bytes(), (x, p_v))
        u.append(ctrl.step(x, p_v, x_d[k], dx_d[k], ddx_d[k], ahead=ahead(k)))
        x, p_v = plant.step(u[-1])
        readings.append((x, p_v))
    assert np.array_equal(np.asarray(u), run.u)
    again = pneumri.Controller(controller="line-preview")
    again.restore(saved[0])
    assert again.state_bytes() == saved[0]
    plant_again = pneumri.Plant(
        state0=(run.x[0], 0.0, NOMINAL.rest_pressure(), NOMINAL.rest_pressure())
    )
    plant_again.restore(saved[1])
    x, p_v = saved[2]
    u_again, readings_again = [], []
    for k in range(700, len(run.t)):
        u_again.append(again.step(x, p_v, x_d[k], dx_d[k], ddx_d[k], ahead=ahead(k)))
        x, p_v = plant_again.step(u_again[-1])
        readings_again.append((x, p_v))
    assert len(u_again) >= 300
    assert np.asarray(u_again).tobytes() == np.asarray(u[700:]).tobytes()
    assert np.asarray(readings_again).tobytes() == np.asarray(readings[700:]).tobytes()
    assert again.state_bytes() == ctrl.state_bytes()
    assert plant_again.state_bytes() == plant.state_bytes()


#: The tuner's friction and load corners the line-preview controller meets at twice the
#: paper's figures with the default model (b = 10 N s/m, F_f = 2 N, d_f = 1 N): measured,
#: the others are outside (issue 14: a friction error at the first motion, through the
#: line's delay, moves the piston before the estimator can see it; the low-damping corners
#: run into the end stops). A strict xfail turns into a failure the day a corner passes.
PASSING_CORNERS = {4, 6}


@pytest.mark.parametrize(
    "i",
    [
        i if i in PASSING_CORNERS else pytest.param(i, marks=pytest.mark.xfail(strict=True))
        for i in range(len(pneumri.tune.DEFAULT_CORNERS))
    ],
)
def test_friction_and_load_corners_with_the_default_model(i):
    corner = pneumri.tune.DEFAULT_CORNERS[i]
    model = {k: getattr(NOMINAL, k) for k in corner}
    bad = []
    for plant in ("lumped", "high-fidelity"):
        res = pneumri.simulate_many(
            [
                {
                    "reference": ref,
                    "controller": "line-preview",
                    "plant": plant,
                    "record": False,
                    "params": dict(corner),
                    "model": model,
                }
                for ref in TRACKING
            ]
        )
        for ref, r in zip(TRACKING, res):
            m, t = r.metrics, TARGETS[ref]
            for key in ("max_abs_error", "steady_error"):
                if not m[key] <= scenarios.MISMATCH_TARGET_FACTOR * t[key]:
                    bad.append(f"{plant} {ref} {key} {m[key] * 1e3:.2f} mm")
    assert not bad, bad


def test_feedback_that_follows_the_model_holds_a_low_damping_rig():
    """A low-damping rig (b = 1 N s/m, F_f = 0.4 N, d_f = 1 N, model = truth): the fixed
    nominal feedback (``model_scaling=0``) runs it into the end stops on the line with
    waves; rescaled to the model (the default) it tracks the sine within 2x the paper's
    figures there (measured 2.4 / 1.6 mm). On the nominal model the scaling changes
    nothing, bit for bit."""
    rig = {"b": 1.0, "F_f": 0.4, "d_f": 1.0}
    fixed = pneumri.LinePreviewGains(model_scaling=0.0)
    paper = pneumri.scenarios.PAPER_TARGETS["sine"]
    m = pneumri.simulate("sine", plant="high-fidelity", params=rig, gains=fixed).metrics
    assert m["max_abs_error"] > 0.03, m
    m = pneumri.simulate("sine", plant="high-fidelity", params=rig).metrics
    assert m["max_abs_error"] <= 2.0 * paper["max_abs_error"], m
    assert m["steady_error"] <= 2.0 * paper["steady_error"], m
    a = pneumri.simulate("sine", duration=3.0)
    b = pneumri.simulate("sine", duration=3.0, gains=fixed)
    assert np.array_equal(a.trace, b.trace)
    with pytest.raises(pneumri.ParameterError) as e:
        pneumri.LinePreviewGains(model_scaling=-1.0)
    assert e.value.field == "model_scaling"


def test_the_timing_follows_the_models_line_and_friction():
    """The preview scales with the model's line transit `L_l / sqrt(1.4 R T_s)` and the
    Coulomb switch's lead with its reversal swing: none without Coulomb friction."""
    g = pneumri.LinePreviewGains()
    dt = scenarios.DT
    nominal = pneumri.Controller().preview_steps
    assert nominal == (round(g.preview / dt), round((g.preview + g.friction_preview) / dt))
    for length in (5.0, 14.0):
        n_p, _ = pneumri.Controller(NOMINAL.replace(L_l=length)).preview_steps
        assert n_p == round(g.preview * length / NOMINAL.L_l / dt)
    n_p, n_f = pneumri.Controller(NOMINAL.replace(F_f=0.0)).preview_steps
    assert n_f == n_p  # no friction: nothing to swing, no lead
    # More friction swings further: a longer lead (the line's share unchanged).
    steps = [pneumri.Controller(NOMINAL.replace(F_f=f)).preview_steps for f in (0.5, 2.0, 4.0)]
    lead = [n_f - n_p for n_p, n_f in steps]
    assert lead[0] < lead[1] < lead[2]
    # The fixed gains (model_scaling = 0) keep the nominal timing on any model.
    fixed = pneumri.Controller(NOMINAL.replace(L_l=14.0, F_f=4.0), gains={"model_scaling": 0.0})
    assert fixed.preview_steps == nominal


def test_the_reference_ahead_is_checked_and_refused_where_unused():
    ctrl = pneumri.Controller()
    p = NOMINAL.rest_pressure()
    ok = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for bad in ((0.0, 0.0, 0.0), ((0.0, 0.0), (0.0, 0.0, 0.0)), 3.0, ((0.0, 0.0, "a"),) * 2):
        with pytest.raises(pneumri.ParameterError) as info:
            ctrl.step(0.0, p, 0.0, 0.0, 0.0, ahead=bad)
        assert info.value.field.startswith("ahead"), info.value.field
    # A reference ahead that is not finite or beyond the stroke is a fault (5 V), as the
    # present reference's would be.
    for bad, flag in (
        (((float("nan"), 0.0, 0.0), (0.0, 0.0, 0.0)), pneumri.FAULT_FLAGS["REF_NON_FINITE"]),
        (((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)), pneumri.FAULT_FLAGS["REF_OUT_OF_RANGE"]),
    ):
        c = pneumri.Controller()
        assert c.step(0.0, p, 0.0, 0.0, 0.0, ahead=bad) == 5.0
        assert c.fault & flag
        assert c.step(0.0, p, 0.0, 0.0, 0.0, ahead=ok) is not None and c.fault == 0
    dsc = pneumri.Controller(controller="dsc")
    assert dsc.preview_steps is None
    with pytest.raises(pneumri.ParameterError) as info:
        dsc.step(0.0, p, 0.0, 0.0, 0.0, ahead=ok)
    assert info.value.field == "ahead"


def test_a_short_move_to_rest_is_not_taken_for_a_reversal():
    """Given the reference ahead, a ramp-and-hold's short moves come to rest where they
    should; extrapolated from the present sample (the step API without `ahead`), the
    quintic's deceleration looks like a reversal 70 ms ahead and the piston stops short.
    The benchmark's tuning-set ramp-and-hold on rig 4 (F_f 1.7 N), lumped plant."""
    rig = pneumri.benchmark.rigs("tuning")[4]
    ref = next(r for r in pneumri.benchmark.references("tuning") if r.kind == "ramp-hold")
    given = pneumri.simulate(ref.reference, params=rig, record=True)
    ctrl = pneumri.Controller(pneumri.PlantParams().replace(**rig))
    p_eq = pneumri.PlantParams().replace(**rig).rest_pressure()
    plant = pneumri.Plant(pneumri.PlantParams().replace(**rig), (ref.x[0], 0.0, p_eq, p_eq))
    x, p_v = plant.measure()
    xs = np.empty(len(given.t))
    for k in range(len(given.t)):
        xs[k] = plant.state[0]
        x, p_v = plant.step(ctrl.step(x, p_v, ref.x[k], ref.dx[k], ref.ddx[k]))
    e_given = np.max(np.abs(given.x - ref.x[: len(given.t)]))
    e_extrapolated = np.max(np.abs(xs - ref.x[: len(given.t)]))
    assert e_given < 0.75 * e_extrapolated, (e_given, e_extrapolated)


def test_the_estimators_dead_zone_takes_effect_and_is_checked():
    """``est_dead_zone``: a dead zone wider than any force error the run makes leaves the
    estimates at the model's for the whole run; a moderate one walks less far from the truth
    than none (it only removes learning); a negative or non-finite one is refused by name."""
    walks = {}
    for dz in (0.0, 0.3, 1e3):
        r = pneumri.simulate(
            "sine", plant="lumped", gains=pneumri.LinePreviewGains(est_dead_zone=dz)
        )
        walks[dz] = max(
            float(np.max(np.abs(r.b_hat - NOMINAL.b))) / NOMINAL.b,
            float(np.max(np.abs(r.F_f_hat - NOMINAL.F_f))) / NOMINAL.F_f,
        )
    assert walks[1e3] == 0.0
    assert 0.0 < walks[0.3] < walks[0.0]
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(pneumri.ParameterError, match="est_dead_zone"):
            pneumri.LinePreviewGains(est_dead_zone=bad)


def test_a_wrong_coulomb_friction_is_learnt_through_the_dead_zone():
    """Started wrong (the model's F_f 2 N, the rig's 0.5 N), the estimator with a dead zone
    of 0.2 N still learns the friction while the sine excites it: F_f^ ends within 0.3 N of
    the truth on both plants."""
    for plant in ("lumped", "high-fidelity"):
        r = pneumri.simulate(
            "sine",
            plant=plant,
            params={"F_f": 0.5},
            model={"F_f": 2.0},
            gains=pneumri.LinePreviewGains(est_dead_zone=0.2),
        )
        assert abs(r.F_f_hat[-1] - 0.5) < 0.3, (plant, r.F_f_hat[-1])


def _hifi_sine(**gains):
    """The high-fidelity ``sine`` with these line-preview gains (the defaults otherwise)."""
    return pneumri.simulate("sine", plant="high-fidelity", gains=pneumri.LinePreviewGains(**gains))


def test_the_line_drop_takes_effect_and_is_checked():
    """``est_line_drop``: 0 (the default) is the lossless reconstruction, bit for bit; 1
    lowers the reconstructed chamber pressure while the chamber fills (the laminar drop of
    the flow into it: positive on the extending strokes of ``sine``) and changes what the
    estimator learns; a weight outside [0, 2] or not finite is refused by name."""
    base, zero, one = _hifi_sine(), _hifi_sine(est_line_drop=0.0), _hifi_sine(est_line_drop=1.0)
    assert np.array_equal(base.x, zero.x) and np.array_equal(base.p_a_rec, zero.p_a_rec)
    assert not np.array_equal(base.b_hat, one.b_hat)
    # While the piston extends fast (v > 20 mm/s; the estimator's frame is about 24 ms
    # behind), the reconstruction with the drop is below the lossless one.
    extending = base.v > 0.02
    lower = one.p_a_rec[extending] < base.p_a_rec[extending]
    assert lower.mean() > 0.9, lower.mean()
    for bad in (-0.1, 2.5, float("nan"), float("inf")):
        with pytest.raises(pneumri.ParameterError, match="est_line_drop"):
            pneumri.LinePreviewGains(est_line_drop=bad)


def test_the_rate_gate_takes_effect_and_is_checked():
    """``est_rate_gate``: 0 (the default) changes nothing, bit for bit; with the weight
    learning less during fast force swings, the estimator started at the truth walks less
    far from it on the high-fidelity ``sine`` (its reversals are the swings), and a wrong
    model's friction is still learnt (b 7 N s/m, F_f 1.5 N, d_f 0 -> the default plant's 10,
    2, 1 within 15 % / 0.3 N / 0.2 N after a minute); a negative or non-finite gate is
    refused by name."""
    base, zero, gated = _hifi_sine(), _hifi_sine(est_rate_gate=0.0), _hifi_sine(est_rate_gate=0.3)
    assert np.array_equal(base.x, zero.x) and np.array_equal(base.b_hat, zero.b_hat)

    def walk(r):
        return max(
            float(np.max(np.abs(r.b_hat - NOMINAL.b))) / NOMINAL.b,
            float(np.max(np.abs(r.F_f_hat - NOMINAL.F_f))) / NOMINAL.F_f,
        )

    assert walk(gated) < 0.8 * walk(base), (walk(gated), walk(base))
    wrong = pneumri.simulate(
        "sine",
        plant="high-fidelity",
        duration=60.0,
        model={"b": 7.0, "F_f": 1.5, "d_f": 0.0},
        gains=pneumri.LinePreviewGains(est_rate_gate=0.3),
    )
    assert abs(wrong.b_hat[-1] - NOMINAL.b) < 0.15 * NOMINAL.b, wrong.b_hat[-1]
    assert abs(wrong.F_f_hat[-1] - NOMINAL.F_f) < 0.3, wrong.F_f_hat[-1]
    assert abs(wrong.d_f_hat[-1] - NOMINAL.d_f) < 0.2, wrong.d_f_hat[-1]
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(pneumri.ParameterError, match="est_rate_gate"):
            pneumri.LinePreviewGains(est_rate_gate=bad)


def test_feedback_that_follows_the_estimate_survives_a_wrong_damping():
    """``feedback_estimate``: 0 (the default) changes nothing, bit for bit. With a model
    whose damping is 17x the rig's (model b 10 N s/m, rig 0.6 N s/m, F_f 0.3 N, the
    high-fidelity plant), the feedback designed on the model's b drives the piston into an
    end stop (over 50 mm of error); designed on the estimate b^ it settles within twice the
    high-fidelity steady target. A weight outside [0, 1] is refused by name."""
    base = _hifi_sine()
    zero = _hifi_sine(feedback_estimate=0.0)
    assert np.array_equal(base.x, zero.x) and np.array_equal(base.u, zero.u)
    rig, model = {"b": 0.6, "F_f": 0.3}, {"b": 10.0}
    runs = {
        w: pneumri.simulate(
            "sine",
            plant="high-fidelity",
            params=rig,
            model=model,
            gains=pneumri.LinePreviewGains(feedback_estimate=w),
            record=False,
        ).metrics
        for w in (0.0, 1.0)
    }
    assert runs[0.0]["max_abs_error"] > 0.05, runs[0.0]
    steady = scenarios.HIFI_TARGET_FACTOR * TARGETS["sine"]["steady_error"]
    assert runs[1.0]["steady_error"] < 2 * steady, runs[1.0]
    assert runs[1.0]["max_abs_error"] < 0.015, runs[1.0]
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(pneumri.ParameterError, match="feedback_estimate"):
            pneumri.LinePreviewGains(feedback_estimate=bad)
