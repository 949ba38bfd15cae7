"""The FMI 2.0 co-simulation units (pneumri.export_fmu, docs/fmu.md) run by a client this
project did not write: FMPy (the ``fmu`` extra). The units' outputs are compared with
``pneumri.simulate`` bit for bit where the step order is the same (it is for all three
kinds: each FMU step is one control period in the order of the simulated loop).

Needs the FMU binary (``cargo build --release -p pneu_fmu``; scripts/test.sh builds it):
without it, or without fmpy, the tests are skipped saying which is missing."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pneumri
from pneumri import ParameterError
from pneumri.fmu import find_binary

fmpy = pytest.importorskip("fmpy", reason="the fmu extra: pip install 'pneumri[fmu]'")
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import FMICallException, FMU2Slave
from fmpy.validation import validate_fmu

DOCS = Path(__file__).resolve().parent.parent / "docs" / "fmu.md"
DT = 1e-3

try:
    BINARY = find_binary()
except ParameterError as exc:  # pragma: no cover - scripts/test.sh builds it
    pytest.skip(f"no FMU binary: {exc}", allow_module_level=True)


@pytest.fixture(scope="module")
def units(tmp_path_factory):
    """The default unit of each kind (and a few variants), written once."""
    d = tmp_path_factory.mktemp("fmu")
    spec = {
        "plant": {"kind": "plant"},
        "plant-hifi": {"kind": "plant", "plant": "high-fidelity", "hifi": {"n_segments": 10}},
        "controller": {"kind": "controller"},
        "controller-dsc": {"kind": "controller", "controller": "dsc"},
        "controller-nlc": {"kind": "controller", "controller": "no-line-compensation"},
        "closed-loop": {"kind": "closed-loop"},
        "closed-loop-dsc-model": {
            "kind": "closed-loop",
            "controller": "dsc",
            "model": {"L_l": 11.0},
        },
    }
    return {name: pneumri.export_fmu(d / f"{name}.fmu", **kw) for name, kw in spec.items()}


def _run(path, stop, **kw):
    return simulate_fmu(str(path), stop_time=stop, output_interval=DT, **kw)


@pytest.mark.parametrize(
    "name",
    ["plant", "plant-hifi", "controller", "controller-dsc", "controller-nlc", "closed-loop",
     "closed-loop-dsc-model"],
)  # fmt: skip
def test_fmpy_validation_reports_nothing(units, name):
    assert validate_fmu(str(units[name])) == []
    md = read_model_description(str(units[name]))
    cs = md.coSimulation
    assert cs.canHandleVariableCommunicationStepSize is False
    assert md.defaultExperiment.stepSize == DT
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate


def test_closed_loop_reproduces_simulate_bit_for_bit(units):
    res = _run(units["closed-loop"], 10.0, output=["x", "u", "x_d", "p_v", "fault"])
    ref = pneumri.simulate("sine")
    n = ref.t.size
    assert res.size == n + 1  # the FMU also reports t = 10 s
    np.testing.assert_array_equal(res["time"][:n], ref.t)
    assert np.max(np.abs(res["x"][:n] - ref.x)) < 1e-6  # the bound
    for s in ("x", "u", "x_d", "p_v"):
        np.testing.assert_array_equal(res[s][:n], getattr(ref, s), err_msg=s)
    assert not res["fault"].any()


def test_closed_loop_with_a_model_and_the_dsc(units):
    res = _run(units["closed-loop-dsc-model"], 2.0, output=["x", "u"])
    ref = pneumri.simulate("sine", controller="dsc", model={"L_l": 11.0}, duration=2.0)
    n = ref.t.size
    np.testing.assert_array_equal(res["x"][:n], ref.x)
    np.testing.assert_array_equal(res["u"][:n], ref.u)
    # The model differs from the truth: not the run of a controller that knows it.
    known = pneumri.simulate("sine", controller="dsc", duration=2.0)
    assert not np.array_equal(known.u, ref.u)


def _inputs(names_values, t):
    dtype = [("time", np.float64)] + [(n, np.float64) for n, _ in names_values]
    arr = np.zeros(t.size, dtype=dtype)
    arr["time"] = t
    for n, v in names_values:
        arr[n] = v
    return arr


@pytest.mark.parametrize(
    ("unit", "controller", "pressure"),
    [("controller", "line-preview", "p_v"), ("controller-dsc", "dsc", "p_v"),
     ("controller-nlc", "no-line-compensation", "p_a")],
)  # fmt: skip
def test_controller_unit_driven_by_a_recorded_trace_returns_its_u(
    units, unit, controller, pressure
):
    ref = pneumri.simulate("sine", controller=controller, duration=3.0)
    _, x_d, dx_d, ddx_d = pneumri.Reference("sine").sample(3.0)
    p = ref.p_a if pressure == "p_a" else ref.p_v
    inputs = _inputs(
        [("x", ref.x_meas), (pressure, p), ("x_d", x_d), ("dx_d", dx_d), ("ddx_d", ddx_d)], ref.t
    )
    res = _run(units[unit], 3.0, input=inputs, output=["u", "fault"])
    expected = ref.u
    if controller == "line-preview":
        # The unit is given the present reference only: it extrapolates it, as the step
        # API does without `ahead` (simulate reads the reference ahead).
        ctl = pneumri.Controller(controller=controller)
        expected = np.array(
            [ctl.step(*row) for row in zip(ref.x_meas, p, x_d, dx_d, ddx_d, strict=True)]
        )
        assert not np.array_equal(expected, ref.u)
    # u at t_{k+1} is the command computed from the inputs at t_k (held one period).
    np.testing.assert_array_equal(res["u"][1:], expected)
    assert res["u"][0] == 5.0  # the neutral valve before the first sample
    assert not res["fault"].any()


def test_plant_unit_driven_by_a_recorded_u_returns_its_x(units):
    ref = pneumri.simulate("sine", duration=3.0)
    inputs = _inputs([("u", ref.u)], ref.t)
    res = _run(units["plant"], 3.0 - DT, input=inputs, start_values={"x0": ref.x[0]},
               output=["x", "p_v", "p_a", "p_l", "v"])  # fmt: skip
    for name in ("x", "p_v", "p_a", "p_l", "v"):
        np.testing.assert_array_equal(res[name], getattr(ref, name), err_msg=name)


def test_high_fidelity_plant_unit_reads_its_noisy_sensors_as_a_run_does(units):
    ref = pneumri.simulate("sine", plant="high-fidelity", hifi={"n_segments": 10}, duration=0.3)
    res = _run(units["plant-hifi"], 0.3 - DT, input=_inputs([("u", ref.u)], ref.t),
               start_values={"x0": ref.x[0]}, output=["x", "p_v", "p_a"])  # fmt: skip
    np.testing.assert_array_equal(res["x"], ref.x_meas)  # noise and quantization included
    np.testing.assert_array_equal(res["p_v"], ref.p_v)
    np.testing.assert_array_equal(res["p_a"], ref.p_a)


@pytest.mark.parametrize(
    ("start_values", "kwargs"),
    [({"L_l": 5.0}, {"params": {"L_l": 5.0}}), ({"kp": 150.0}, {"gains": {"kp": 150.0}}),
     ({"b": 6.0, "p_b": 2.5e5}, {"params": {"b": 6.0, "p_b": 2.5e5}})],
)  # fmt: skip
def test_parameters_set_through_fmpy_take_effect(units, start_values, kwargs):
    res = _run(units["closed-loop"], 2.0, start_values=start_values, output=["x", "u"])
    ref = pneumri.simulate("sine", duration=2.0, **kwargs)
    default = pneumri.simulate("sine", duration=2.0)
    n = ref.t.size
    np.testing.assert_array_equal(res["x"][:n], ref.x)
    np.testing.assert_array_equal(res["u"][:n], ref.u)
    assert not np.array_equal(ref.u, default.u)


def _errors(capsys) -> list[str]:
    """The error messages the units logged through FMPy's default logger (which prints
    them). A custom ``logger=`` is not used: FMPy 0.3.22 keeps the last one in a global
    of its logging proxy, which its default callbacks then call after it is freed."""
    out = capsys.readouterr().out
    return [line[len("[ERROR] ") :] for line in out.splitlines() if line.startswith("[ERROR] ")]


@pytest.mark.parametrize(
    ("start_values", "field"),
    [({"m": -1.0}, "m"), ({"kp": -5.0}, "kp"), ({"L_c": 0.01}, "reference")],
)
def test_bad_parameters_are_refused_through_the_status_and_the_log(
    units, start_values, field, capsys
):
    with pytest.raises(FMICallException) as info:
        _run(units["closed-loop"], 0.1, start_values=start_values)
    assert info.value.status == 3  # fmi2Error
    errors = _errors(capsys)
    assert errors
    assert re.search(rf"\b{field}\b", errors[-1]) and "not allowed" in errors[-1], errors


def test_a_step_other_than_the_period_is_refused(units, capsys):
    with pytest.raises(FMICallException):
        simulate_fmu(str(units["plant"]), stop_time=0.01, output_interval=2e-3)
    assert "communicationStepSize = 2e-3 s is not allowed" in _errors(capsys)[-1]


def test_a_valve_voltage_outside_its_range_is_refused(units, capsys):
    t = np.arange(5) * DT
    with pytest.raises(FMICallException):
        _run(units["plant"], 3 * DT, input=_inputs([("u", np.full(5, 11.0))], t))
    assert _errors(capsys)[-1].startswith("u = 1.1e1 is not allowed")


def _slave(path, tmp_path):
    md = read_model_description(str(path))
    unzip = fmpy.extract(str(path), str(tmp_path / Path(path).stem))
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzip,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="t",
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr


def _steps(fmu, vr, t0, n, names=("x", "u", "p_a")):
    out = []
    for k in range(n):
        fmu.doStep(currentCommunicationPoint=t0 + k * DT, communicationStepSize=DT)
        out.append(fmu.getReal([vr[s] for s in names]))
    return np.array(out)


@pytest.mark.parametrize("unit", ["closed-loop", "closed-loop-dsc-model", "plant-hifi"])
def test_state_rollback_and_serialization_restore_bit_for_bit(units, unit, tmp_path):
    fmu, vr = _slave(units[unit], tmp_path)
    names = ("x", "u", "p_a") if unit != "plant-hifi" else ("x", "p_v", "p_a")
    if unit == "plant-hifi":
        fmu.setReal([vr["u"]], [6.0])
    _steps(fmu, vr, 0.0, 100, names)
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    first = _steps(fmu, vr, 100 * DT, 200, names)
    fmu.setFMUstate(state)
    again = _steps(fmu, vr, 100 * DT, 200, names)
    np.testing.assert_array_equal(again, first)
    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    np.testing.assert_array_equal(_steps(fmu, vr, 100 * DT, 200, names), first)
    corrupt = bytearray(blob)
    corrupt[20] ^= 1
    with pytest.raises(FMICallException):
        fmu.deSerializeFMUstate(bytes(corrupt))
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(restored)
    fmu.terminate()
    fmu.freeInstance()


def test_unsupported_calls_are_errors(units, tmp_path):
    fmu, vr = _slave(units["controller"], tmp_path)
    with pytest.raises(FMICallException):
        fmu.getDirectionalDerivative([vr["u"]], [vr["x"]], [1.0])
    with pytest.raises(FMICallException):
        fmu.setRealInputDerivatives([vr["x"]], [1], [0.0])
    with pytest.raises(FMICallException):  # parameters are fixed after initialization
        fmu.setReal([vr["kp"]], [100.0])
    with pytest.raises(FMICallException):
        fmu.setReal([12345], [1.0])
    fmu.terminate()
    fmu.freeInstance()


def test_export_refuses_bad_input_naming_it(tmp_path):
    out = tmp_path / "u.fmu"
    cases = [
        ({"kind": "rig"}, "kind"),
        ({"kind": "controller", "params": {"m": 0.5}}, "params"),
        ({"kind": "plant", "controller": "dsc"}, "controller"),
        ({"kind": "plant", "reference": "sine"}, "reference"),
        ({"kind": "closed-loop", "reference": "ramp"}, "reference"),
        ({"kind": "closed-loop", "params": {"m": -1.0}}, "m"),
        ({"kind": "controller", "controller": "dsc", "gains": {"kp": 1.0}}, "kp"),
        ({"kind": "closed-loop", "plant": "lumped", "hifi": {"n_segments": 4}}, "hifi"),
        (
            {"kind": "closed-loop", "plant": "high-fidelity", "hifi": {"n_segments": 0}},
            "n_segments",
        ),
        ({"kind": "closed-loop", "dt": 0.5}, "dt"),
        (
            {"kind": "closed-loop", "controller": "line-preview", "observer_init": 3e5},
            "observer_init",
        ),
    ]
    for kw, field in cases:
        with pytest.raises(ParameterError, match=re.escape(field)):
            pneumri.export_fmu(out, **kw)
    with pytest.raises(ParameterError, match="path"):
        pneumri.export_fmu(tmp_path / "u.zip")
    with pytest.raises(ParameterError, match="cargo build --release -p pneu_fmu"):
        pneumri.export_fmu(out, binary=tmp_path / "missing.so")
    assert not out.exists()


def test_the_docs_variable_tables_are_the_model_descriptions(units):
    """docs/fmu.md's signal table of each kind lists the modelDescription's inputs and
    outputs with their value references and units; its parameter table, each group's
    first value reference and count."""
    text = DOCS.read_text(encoding="utf-8")
    for kind in ("plant", "controller", "closed-loop"):
        md = read_model_description(str(units[kind]))
        section = text.split(f"<!-- variables: {kind} -->")[1].split("<!-- end -->")[0]
        rows = [
            [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
            for line in section.splitlines()
            if line.startswith("| `")
        ]
        want = [
            [v.name, str(v.valueReference), v.causality, v.unit or "1"]
            for v in md.modelVariables
            if v.causality in ("input", "output")
        ]
        assert [r[:4] for r in rows] == want, kind


def test_cli_writes_a_unit_and_refuses_bad_input_in_one_line(tmp_path):
    out = tmp_path / "cl.fmu"
    cmd = [sys.executable, "-m", "pneumri.cli", "fmu", "--kind", "closed-loop", "--out", str(out)]
    done = subprocess.run(
        cmd + ["--controller", "dsc", "--param", "L_l=5"],
        check=False,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    md = read_model_description(str(out))
    assert {v.name: v.start for v in md.modelVariables}["L_l"] in ("5.0", "5e0", 5.0)
    bad = subprocess.run(cmd + ["--param", "m=-1"], check=False, capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "m = " in bad.stderr
