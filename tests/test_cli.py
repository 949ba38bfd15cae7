"""Tests of the ``pneumri`` command line (module entry point and console script)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

import pneumri

METRIC_KEYS = {
    "max_abs_error",
    "steady_error",
    "rms_error",
    "valve_saturation",
    "observer_error",
    "observer_error_p_l",
}


def run_module(*args):
    return subprocess.run(
        [sys.executable, "-m", "pneumri.cli", *args],
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )


def console_script():
    path = shutil.which("pneumri")
    assert path is not None, "the `pneumri` console script is not on PATH"
    return path


def run_script(*args):
    return subprocess.run(
        [console_script(), *args], check=False, capture_output=True, text=True, timeout=60
    )


def test_module_simulate_sine_text():
    out = run_module("simulate", "sine")
    assert out.returncode == 0, out.stderr
    assert "max_abs_error" in out.stdout
    assert "steady_error" in out.stdout
    assert "10000" in out.stdout  # steps of the 10 s run at 1 ms
    # The printed max error is the API's, in mm with three decimals.
    m = pneumri.simulate("sine", record=False).metrics
    assert f"{m['max_abs_error'] * 1e3:.3f} mm" in out.stdout


def test_console_script_simulate_sine():
    out = run_script("simulate", "sine")
    assert out.returncode == 0, out.stderr
    assert "max_abs_error" in out.stdout


@pytest.mark.parametrize("runner", [run_module, run_script])
def test_json_output(runner):
    out = runner("simulate", "sine", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert METRIC_KEYS <= set(data)
    assert data["reference"] == "sine" and data["controller"] == "dsc"
    expected = pneumri.simulate("sine", record=False).metrics
    for key in METRIC_KEYS:
        assert data[key] == expected[key], key


def test_json_options_are_applied():
    out = run_module(
        "simulate",
        "periodic-4s",
        "--json",
        "--duration",
        "2",
        "--controller",
        "no-line-compensation",
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["controller"] == "no-line-compensation"
    assert data["steps"] == 2000
    assert data["steady_error"] is None  # run shorter than 5 s
    expected = pneumri.simulate(
        "periodic-4s",
        controller="no-line-compensation",
        duration=2.0,
        record=False,
    ).metrics
    assert data["max_abs_error"] == expected["max_abs_error"]
    # The comparison controller has no observer: a start value for it is refused.
    out = run_module(
        "simulate", "sine", "--controller", "no-line-compensation", "--observer-init", "250000"
    )
    assert out.returncode == 2 and "observer_init" in out.stderr


def test_gains_preset_option():
    out = run_module("simulate", "sine", "--json", "--gains", "paper-table1", "--duration", "3")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    expected = pneumri.simulate(
        "sine", gains=pneumri.DscGains.preset("paper-table1"), duration=3.0, record=False
    ).metrics
    assert data["rms_error"] == expected["rms_error"]


def test_disturbance_prints_edge_metric():
    out = run_module("simulate", "disturbance", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["steps"] == 40000
    assert "steady_error_excl_edges" in data


@pytest.mark.parametrize("runner", [run_module, run_script])
def test_bad_reference_exits_nonzero(runner):
    out = runner("simulate", "cosine")
    assert out.returncode != 0
    assert "cosine" in out.stderr
    assert "sine" in out.stderr


def test_bad_duration_exits_nonzero():
    out = run_module("simulate", "sine", "--duration", "-1")
    assert out.returncode != 0
    assert "duration" in out.stderr
    assert out.stdout == ""


def test_missing_command_exits_nonzero():
    out = run_module()
    assert out.returncode != 0
