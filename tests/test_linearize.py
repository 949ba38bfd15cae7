"""``pneumri.linearize``: the lumped plant's exact Jacobians against central differences of
the independent reference model (tests/reference_model.py), the high-fidelity plant's
linear ``p_a/p_v`` against the measured ``pneumri.frequency_response`` (piston held), the
step study of its central differences, the python-control form, a point of a run, and the
refusals."""

from __future__ import annotations

import control
import numpy as np
import pytest
import reference_model as ref

import pneumri
from pneumri.linear import LinearModel

#: Operating points (x, v, p_a, p_l) and voltages: rest, charging while moving, exhausting.
POINTS = [
    ((0.0, 0.0, None, None), 5.0),
    ((-0.05, 0.04, 2.6e5, 3.1e5), 6.3),
    ((0.03, -0.1, 3.2e5, 2.9e5), 3.1),
]


def _reference_jacobians(y, u, par):
    """Central differences of the reference model's right-hand side in the state and in
    ``u`` (at 5 V the mean of the two one-sided differences: the closed valve's kink)."""
    y = np.asarray(y, dtype=float)
    a = np.empty((4, 4))
    for j, h in enumerate((1e-7, 1e-7, 1.0, 1.0)):
        yp, ym = y.copy(), y.copy()
        yp[j] += h
        ym[j] -= h
        a[:, j] = (
            np.array(ref.plant_rhs(yp, ref.valve_area(u, par), par))
            - np.array(ref.plant_rhs(ym, ref.valve_area(u, par), par))
        ) / (2 * h)
    hu = 1e-6
    f = np.array(ref.plant_rhs(y, ref.valve_area(u, par), par))
    fp = np.array(ref.plant_rhs(y, ref.valve_area(u + hu, par), par))
    fm = np.array(ref.plant_rhs(y, ref.valve_area(u - hu, par), par))
    b = 0.5 * ((fp - f) / hu + (f - fm) / hu)
    return a, b, f


@pytest.mark.parametrize(("state", "u"), POINTS)
def test_the_lumped_plant_linearization_matches_finite_differences_to_1e_6(state, u):
    par = ref.make_params()
    rest = ref.rest_pressure(par)
    y = tuple(rest if v is None else v for v in state)
    point = dict(zip(("x", "v", "p_a", "p_l"), y, strict=True))
    model = pneumri.linearize(
        operating_point=point, u=u, outputs=["x", "v", "p_a", "p_l"], form="arrays"
    )
    assert model.method == "exact"
    a_fd, b_fd, f_ref = _reference_jacobians(y, u, par)
    # Entry by entry, relative to the largest entry of its row (rows mix units).
    for i in range(4):
        scale = max(np.abs(a_fd[i]).max(), 1e-300)
        assert np.abs(model.A[i] - a_fd[i]).max() <= 1e-6 * scale, (i, model.A[i], a_fd[i])
    assert np.abs(model.B[:, 0] - b_fd).max() <= 1e-6 * np.abs(b_fd).max()
    assert np.all(np.abs(model.f - f_ref) <= 1e-9 * np.abs(f_ref) + 1e-9)
    assert np.array_equal(model.C, np.eye(4))


#: 1 to 20 Hz.
FREQS = np.array([1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0, 14.0, 17.0, 20.0])


def test_the_hifi_linearization_matches_the_measured_frequency_response_within_10_percent():
    """``p_a/p_v`` of the linear model (the ratio of the two outputs' responses to ``u``)
    against the sinusoidal measurement on the nonlinear plant, piston held (large ``m``):
    the complex error relative to the measured gain."""
    params = pneumri.PlantParams(m=1e6)
    model = pneumri.linearize("high-fidelity", params=params, outputs=["p_a", "p_v"], form="arrays")
    assert model.method == "central-difference"
    lin = model.frequency_response(FREQS, "p_a") / model.frequency_response(FREQS, "p_v")
    measured = pneumri.frequency_response(FREQS, params=params)
    meas = measured.gain * np.exp(1j * measured.phase)
    err = np.abs(lin - meas) / np.abs(meas)
    assert err.max() < 0.10, dict(zip(FREQS, err, strict=True))


def test_the_hifi_central_differences_converge_in_the_step():
    """The step study: the linear p_a/p_v at relative steps 1e-5, 1e-6 and 1e-7 agrees to
    1e-5 (and A at 1e-6 and 1e-7 entry by entry to 1e-4 of each row's largest)."""
    params = pneumri.PlantParams(m=1e6)
    models = {
        h: pneumri.linearize(
            "high-fidelity", params=params, outputs=["p_a", "p_v"], rel_step=h, form="arrays"
        )
        for h in (1e-5, 1e-6, 1e-7)
    }
    resp = {
        h: m.frequency_response(FREQS, "p_a") / m.frequency_response(FREQS, "p_v")
        for h, m in models.items()
    }
    for h in (1e-5, 1e-7):
        assert np.abs(resp[h] / resp[1e-6] - 1).max() < 1e-5
    a6, a7 = models[1e-6].A, models[1e-7].A
    scale = np.maximum(np.abs(a6).max(axis=1, keepdims=True), 1e-300)
    assert (np.abs(a6 - a7) / scale).max() < 1e-4


def test_python_control_statespace_with_names_and_the_same_response():
    sys = pneumri.linearize(outputs=["x", "p_a", "p_v"])
    assert isinstance(sys, control.StateSpace)
    assert sys.input_labels == ["u"]
    assert sys.output_labels == ["x", "p_a", "p_v"]
    assert sys.state_labels == ["x", "v", "p_a", "p_l"]
    arrays = pneumri.linearize(outputs=["x", "p_a", "p_v"], form="arrays")
    assert isinstance(arrays, LinearModel)
    w = 2 * np.pi * FREQS
    resp = sys.frequency_response(w)
    for i, name in enumerate(arrays.outputs):
        ours = arrays.frequency_response(FREQS, name)
        theirs = resp.complex[i, 0] if resp.complex.ndim == 3 else resp.complex[i]
        assert np.allclose(theirs, ours, rtol=1e-9)


@pytest.mark.parametrize("plant", ["lumped", "high-fidelity"])
def test_a_point_of_a_run(plant):
    """A Plant stepped through a run is linearized about its current state; the state the
    model reports is the Plant's, and away from rest its derivative is not zero."""
    p = pneumri.Plant(plant=plant)
    for _ in range(30):
        p.step(6.0)
    model = pneumri.linearize(plant, operating_point=p, u=6.0, form="arrays")
    x, v, p_a, _ = p.state
    assert tuple(model.z0[:3]) == (x, v, p_a)
    assert np.abs(model.f).max() > 0
    rest = pneumri.linearize(plant, form="arrays")
    assert np.abs(rest.f[:3]).max() < 1e-6


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"plant": "rig"}, "plant"),
        ({"outputs": ["q"]}, "outputs[0]"),
        ({"outputs": []}, "outputs"),
        ({"inputs": ["p_s"]}, "inputs[0]"),
        ({"rel_step": 1e-6}, "rel_step"),
        ({"plant": "high-fidelity", "rel_step": 0.5}, "rel_step"),
        ({"u": 11.0}, "u"),
        ({"operating_point": {"y": 1.0}}, "operating_point.y"),
        ({"operating_point": {"x": 0.2}}, "x"),
        ({"operating_point": {"u": 6.0}, "u": 6.0}, "u"),
        ({"operating_point": 3}, "operating_point"),
        ({"form": "scipy"}, "form"),
        ({"hifi": {"n_segments": 10}}, "hifi"),
    ],
)
def test_bad_arguments_are_refused_naming_the_field(kwargs, field):
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.linearize(**kwargs)
    assert exc.value.field == field


def test_a_plant_of_the_other_kind_is_refused():
    with pytest.raises(pneumri.ParameterError) as exc:
        pneumri.linearize("lumped", operating_point=pneumri.Plant(plant="high-fidelity"))
    assert exc.value.field == "operating_point"
