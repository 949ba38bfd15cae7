"""Tests of the ``pneumri`` command line (module entry point and console script)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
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
    assert data["reference"] == "sine" and data["controller"] == "line-preview"  # the default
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
    out = run_module("simulate", "sine", "--json", "--controller", "dsc", "--gains", "paper-table1",
                     "--duration", "3")  # fmt: skip
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    expected = pneumri.simulate(
        "sine",
        controller="dsc",
        gains=pneumri.DscGains.preset("paper-table1"),
        duration=3.0,
        record=False,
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


# --------------------------------------------------------------------------- help texts


def test_help_shows_no_raw_backticks():
    for args in ([], ["simulate"], ["sweep"], ["tune"]):
        out = run_module(*args, "--help")
        assert out.returncode == 0, out.stderr
        assert "`" not in out.stdout, (args, out.stdout)


def test_simulate_help_documents_every_option():
    out = run_module("simulate", "--help")
    text = " ".join(out.stdout.split())
    # The positional reference has help text naming every reference and its length.
    for name in pneumri.REFERENCE_NAMES:
        assert name in text
    assert "the reference trajectory" in text
    for flag in (
        "--plant",
        "--param NAME=VALUE",
        "--model NAME=VALUE",
        "--hifi NAME=VALUE",
        "--gains NAME=VALUE",
        "--preset",
        "--faults NAME=a,b[,c]",
        "--integrator",
        "--duration",
        "--dt",
        "--observer-init",
        "--out",
        "--json",
    ):
        assert flag in text, flag
    assert "examples:" in out.stdout


# --------------------------------------------------------------------------- simulate options


def sim_json(*args):
    out = run_module("simulate", *args, "--json")
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def assert_same_metrics(data, expected):
    for key in METRIC_KEYS | {"steps", "command_variation"}:
        assert data[key] == expected[key], key


def test_plant_param_model_options():
    data = sim_json(
        "smooth-square", "--duration", "1", "--param", "L_l=5", "--param", "b=6",
        "--model", "L_l=5.5",
    )  # fmt: skip
    expected = pneumri.simulate(
        "smooth-square", params={"L_l": 5.0, "b": 6.0}, model={"L_l": 5.5}, duration=1.0,
        record=False,
    ).metrics  # fmt: skip
    assert_same_metrics(data, expected)
    assert data["plant"] == "lumped"
    # The model differs from the truth: not the same run as with the true model.
    truth = pneumri.simulate(
        "smooth-square", params={"L_l": 5.0, "b": 6.0}, duration=1.0, record=False
    ).metrics
    assert data["rms_error"] != truth["rms_error"]


def test_high_fidelity_plant_and_options():
    data = sim_json("sine", "--plant", "high-fidelity", "--hifi", "n_segments=10",
                    "--duration", "0.3")  # fmt: skip
    expected = pneumri.simulate(
        "sine", plant="high-fidelity", hifi={"n_segments": 10}, duration=0.3, record=False
    )
    assert_same_metrics(data, expected.metrics)
    assert data["plant"] == "high-fidelity"
    assert data["warnings"] == expected.warnings


def test_preset_and_gain_overrides():
    dsc = ("--controller", "dsc")
    data = sim_json("sine", *dsc, "--preset", "paper-table1", "--gains", "k1=20", "--duration", "1")
    gains = pneumri.DscGains.preset("paper-table1").replace(k1=20.0)
    expected = pneumri.simulate("sine", controller="dsc", gains=gains, duration=1.0,
                                record=False).metrics  # fmt: skip
    assert_same_metrics(data, expected)
    assert data["gains"] == "paper-table1 k1=20"
    # A bare preset name given to --gains is the same as --preset.
    same = sim_json("sine", *dsc, "--gains", "paper-table1", "--gains", "k1=20", "--duration", "1")
    assert_same_metrics(same, expected)
    # A DSC gain for the default controller (line-preview) is refused, naming it.
    out = run_module("simulate", "sine", "--gains", "k1=20", "--duration", "1")
    assert out.returncode == 2 and "k1" in out.stderr and "line-preview" in out.stderr


def test_faults_option():
    data = sim_json(
        "disturbance", "--duration", "6", "--faults", "sensor_step=none",
        "--faults", "dropout=4.0,4.2", "--faults", "supply_sag=5,5.5,4e5",
    )  # fmt: skip
    expected = pneumri.simulate(
        "disturbance",
        duration=6.0,
        faults={"sensor_step": None, "dropout": (4.0, 4.2), "supply_sag": (5.0, 5.5, 4e5)},
        record=False,
    ).metrics
    assert_same_metrics(data, expected)
    with_step = pneumri.simulate("disturbance", duration=6.0, record=False).metrics
    assert data["max_abs_error"] != with_step["max_abs_error"]


def test_integrator_and_dt_options():
    data = sim_json("sine", "--integrator", "rk4-fixed,8", "--duration", "0.5")
    expected = pneumri.simulate(
        "sine", integrator=("rk4-fixed", 8), duration=0.5, record=False
    ).metrics
    assert_same_metrics(data, expected)
    data = sim_json("sine", "--integrator", "rk4-adaptive,2,1,50", "--duration", "0.5")
    expected = pneumri.simulate(
        "sine", integrator=("rk4-adaptive", 2.0, 1, 50), duration=0.5, record=False
    ).metrics
    assert_same_metrics(data, expected)
    data = sim_json("sine", "--dt", "0.002", "--duration", "1")
    assert data["steps"] == 500


def test_json_labels_its_units():
    data = sim_json("sine", "--duration", "0.5")
    units = data["units"]
    assert units["max_abs_error"] == "m" and units["observer_error"] == "Pa"
    assert units["valve_saturation"] == "fraction"
    assert METRIC_KEYS <= set(units)


def test_text_output_labels_every_unit():
    out = run_module("simulate", "disturbance", "--duration", "8")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert "plant=lumped" in lines[0] and "controller=line-preview" in lines[0]
    for line in lines[2:]:
        assert line.rstrip().endswith(("mm", "kPa", "%", "V/s", "n/a")), line


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_out_writes_the_trace(tmp_path, suffix):
    """``--out`` writes a log first (``t, u, x, p_v``: the sensor readings the controller
    was given), then the true states under their own names and the other signals."""
    pd = pytest.importorskip("pandas")
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    path = tmp_path / f"run{suffix}"
    out = run_module("simulate", "sine", "--duration", "0.5", "--out", str(path))
    assert out.returncode == 0, out.stderr
    assert str(path) in out.stdout
    expected = pneumri.simulate("sine", duration=0.5).to_pandas()
    got = pd.read_csv(path, index_col="t") if suffix == ".csv" else pd.read_parquet(path)
    assert got.index.name == "t"
    assert list(got.columns[:3]) == ["u", "x", "p_v"]
    renamed = {"x": "x_true", "v": "v_true", "p_a": "p_a_true", "p_l": "p_l_true",
               "x_meas": "x"}  # fmt: skip
    assert sorted(got.columns) == sorted(renamed.get(c, c) for c in expected.columns)
    np.testing.assert_array_equal(got.index.to_numpy(), expected.index.to_numpy())
    for c in expected.columns:
        np.testing.assert_array_equal(got[renamed.get(c, c)].to_numpy(), expected[c].to_numpy())
    # The lumped plant's sensors are exact and no fault is injected: the logged readings
    # are the true position and line pressure.
    np.testing.assert_array_equal(got["x"].to_numpy(), got["x_true"].to_numpy())
    np.testing.assert_array_equal(got["p_v"].to_numpy(), got["p_l_true"].to_numpy())
    if suffix == ".parquet":  # pandas keeps attrs in Parquet metadata
        assert got.attrs["units"]["x"] == "m" and got.attrs["units"]["p_a_true"] == "Pa"
    # --json and --out together: the metrics, and the file named.
    data = sim_json("sine", "--duration", "0.5", "--out", str(path))
    assert data["out"] == str(path)


def test_out_logs_the_sensor_readings_the_controller_saw(tmp_path):
    """On the high-fidelity plant the logged x and p_v carry its sensor noise (not the true
    states), and a sensor step shows in x but not in x_true."""
    pd = pytest.importorskip("pandas")
    path = tmp_path / "hf.csv"
    args = ["--plant", "high-fidelity", "--duration", "0.3", "--out", str(path)]
    assert run_module("simulate", "sine", *args).returncode == 0
    got = pd.read_csv(path, index_col="t")
    noise = got["x"] - got["x_true"]
    assert 0 < noise.abs().max() < 1e-4  # the 5 um position noise, quantised to 1 um
    # p_v is the valve-end sensor (with noise), not the line state recorded as p_l_true.
    assert (got["p_v"] - got["p_l_true"]).abs().max() > 0
    path = tmp_path / "step.csv"
    fault = ["--faults", "sensor_step=0.1,0.2,0.004", "--duration", "0.3", "--out", str(path)]
    assert run_module("simulate", "sine", *fault).returncode == 0
    got = pd.read_csv(path, index_col="t")
    offset = (got["x"] - got["x_true"]).to_numpy()
    t = got.index.to_numpy()
    inside = (t >= 0.1 - 1e-9) & (t < 0.2 - 1e-9)
    np.testing.assert_allclose(offset[inside], 0.004, atol=1e-12)
    assert np.all(offset[~inside] == 0.0)


def test_shell_chain_rehearse_identify_tune_simulate(tmp_path):
    """From a shell: excitation -> rehearse -> identify -> tune -> simulate, and a run of
    simulate --out read back by identify; every file is the next command's input."""
    sh = shutil.which("sh")
    if sh is None:
        pytest.skip("no POSIX shell")
    py = sys.executable
    script = f"""
set -e
pneumri() {{ "{py}" -m pneumri.cli "$@"; }}
pneumri excitation closed-loop --duration 15 --seed 2 --dither 0.1 --out ex.csv
pneumri rehearse ex.csv --param b=13 --param F_f=2.6 --seed 4 --out log.csv
pneumri identify log.csv --fields b,F_f --out rig.json --workers 2
pneumri tune --params rig.json --nominal-only --budget 4 --population 3 --out gains.json \
    --workers 2
pneumri simulate sine --params rig.json --gains gains.json --duration 2 --json > sim.json
pneumri simulate sine --params rig.json --gains gains.json --duration 8 --out run.csv
pneumri identify run.csv --fields b --out rig2.json --workers 2
"""
    # The pneumri under test, also when it is found through a relative PYTHONPATH.
    here = str(Path(pneumri.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([here, os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sh, "-c", script], check=False, cwd=tmp_path, capture_output=True,
                       text=True, timeout=600, env=env)  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    fitted = json.loads((tmp_path / "rig.json").read_text())["params"]
    assert abs(fitted["b"] - 13.0) < 1.3 and abs(fitted["F_f"] - 2.6) < 0.26
    doc = json.loads((tmp_path / "gains.json").read_text())
    assert doc["controller"] == "line-preview"  # the default controller's gains
    assert doc["score"] <= doc["start_score"]
    sim = json.loads((tmp_path / "sim.json").read_text())
    assert sim["controller"] == "line-preview" and sim["gains"] == "gains.json"
    # The same run from Python with the same files.
    params = pneumri.load_params(tmp_path / "rig.json")
    lf = pneumri.load_gains(tmp_path / "gains.json")
    api = pneumri.simulate("sine", params=params, gains=lf.gains, controller=lf.controller,
                           duration=2.0, record=False).metrics  # fmt: skip
    assert sim["max_abs_error"] == api["max_abs_error"]
    refit = json.loads((tmp_path / "rig2.json").read_text())["params"]
    assert abs(refit["b"] - fitted["b"]) < 0.2 * fitted["b"]


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--param", "L_l"], "--param"),
        (["--param", "L_l=abc"], "--param"),
        (["--param", "nope=1"], "nope"),
        (["--model", "nope=1"], "model.nope"),
        (["--hifi", "n_segments=10"], "--hifi"),
        (["--plant", "high-fidelity", "--hifi", "nope=1"], "nope"),
        (["--gains", "k99=1"], "k99"),
        (["--preset", "paper-table1", "--gains", "default"], "--gains"),
        (["--faults", "bogus=1,2"], "--faults"),
        (["--faults", "dropout=1"], "faults.dropout"),
        (["--faults", "dropout=a,b"], "--faults"),
        (["--integrator", "rk4-fixed,2.5"], "integrator"),
        (["--integrator", "nope"], "integrator"),
        (["--dt", "0"], "dt"),
        (["--out", "run.txt"], "--out"),
        (["--out", "/nonexistent-dir/run.csv"], "--out"),
        (["--plant", "hifi"], "--plant"),
    ],
)
def test_bad_input_is_one_line_and_status_2(tmp_path, args, named):
    out = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "simulate", "sine", "--duration", "0.1", *args],
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert "error" in lines[0] and named in lines[0], lines[0]
    assert list(tmp_path.iterdir()) == []  # nothing written


# --------------------------------------------------------------------------- sweep units


def test_sweep_prints_labelled_units(tmp_path):
    pd = pytest.importorskip("pandas")
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(
        '[simulate]\nreference = "sine"\nduration = 1.5\n[grid]\nL_l = [4.0, 12.0]\n'
        '[sweep]\nprogress = false\ncsv = "table.csv"\n'
    )
    out = run_module("sweep", str(cfg))
    assert out.returncode == 0, out.stderr
    header = next(line for line in out.stdout.splitlines() if "run_id" in line).split()
    for col in ("max_abs_error[mm]", "rms_error[mm]", "valve_saturation[%]",
                "reconstruction_error[kPa]", "command_variation[V/s]"):  # fmt: skip
        assert col in header, header
    assert "max_abs_error" not in header  # no unlabelled metric column
    row = next(line for line in out.stdout.splitlines() if line.split()[:1] == ["1"]).split()
    expected = pneumri.simulate("sine", params={"L_l": 12.0}, duration=1.5, record=False).metrics
    col = header.index("max_abs_error[mm]")
    assert row[col] == f"{expected['max_abs_error'] * 1e3:.4g}"
    col = header.index("reconstruction_error[kPa]")
    assert row[col] == f"{expected['reconstruction_error'] / 1e3:.4g}"
    # The default controller has no observer: its observer_error column is nan.
    assert row[header.index("observer_error[kPa]")] == "NaN"
    # The CSV stays in SI units, unlabelled as the API's table.
    table = pd.read_csv(tmp_path / "table.csv")
    assert table.loc[1, "max_abs_error"] == pytest.approx(expected["max_abs_error"], rel=1e-15)


# --------------------------------------------------------------------------- identify


@pytest.fixture(scope="module")
def rig_log_csv(tmp_path_factory):
    """A closed-loop log of a plant the fit never sees (b, F_f, A_max moved 30-40 %),
    with the high-fidelity sensor noise, as a rig's logger would write it."""
    pd = pytest.importorskip("pandas")
    truth = pneumri.PlantParams(b=13.0, F_f=2.6, A_max=2.6e-6)
    ex = pneumri.excitation("closed-loop", duration=15.0, seed=2)
    log = pneumri.simulate_log(ex, params=truth, seed=4)
    path = tmp_path_factory.mktemp("rig") / "log.csv"
    pd.DataFrame(log).to_csv(path, index=False)
    return truth, path


def test_identify_then_simulate_and_tune_with_params(rig_log_csv, tmp_path):
    truth, log = rig_log_csv
    rig = tmp_path / "rig.json"
    r = run_module("identify", str(log), "--fields", "b,F_f,A_max", "--out", str(rig))
    assert r.returncode == 0, r.stderr
    assert "fitted plant written to" in r.stdout
    data = json.loads(rig.read_text())
    for f in ("b", "F_f", "A_max"):
        assert abs(data["params"][f] - getattr(truth, f)) <= 0.1 * getattr(truth, f)
        assert data["identified"][f]["se"] > 0
    sim = run_module("simulate", "sine", "--params", str(rig), "--json")
    assert sim.returncode == 0, sim.stderr
    assert METRIC_KEYS <= set(json.loads(sim.stdout))
    # --param overrides --params
    both = run_module("simulate", "sine", "--params", str(rig), "--param", "b=30", "--json")
    assert both.returncode == 0 and both.stdout != sim.stdout
    gains = tmp_path / "gains.json"
    tuned = run_module(
        "tune", "--params", str(rig), "--budget", "2", "--population", "2",
        "--nominal-only", "--out", str(gains),
    )  # fmt: skip
    assert tuned.returncode == 0, tuned.stderr
    doc = json.loads(gains.read_text())
    assert doc["controller"] == pneumri.DEFAULT_CONTROLLER
    assert pneumri.LinePreviewGains(**doc["gains"])


def test_params_file_with_an_unknown_field_is_refused(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"params": {"b": 5.0, "stiction": 1.0}}))
    for args in (
        ("simulate", "sine", "--params", str(bad)),
        ("tune", "--params", str(bad), "--budget", "1", "--out", str(tmp_path / "g.json")),
    ):
        r = run_module(*args)
        assert r.returncode == 2
        assert "params.stiction" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_identify_refuses_a_field_the_log_cannot_determine(tmp_path):
    """A log at rest: friction has no motion to be seen in; the refusal names F_f."""
    n = 2000
    log = tmp_path / "rest.csv"
    t = np.arange(n) * 1e-3
    rows = np.column_stack([t, np.full(n, 5.0), np.zeros(n), np.full(n, 2.81e5)])
    np.savetxt(log, rows, delimiter=",", header="t,u,x,p_v", comments="")
    r = run_module("identify", str(log), "--fields", "F_f", "--out", str(tmp_path / "r.json"))
    assert r.returncode == 2
    assert r.stderr.startswith("pneumri identify: error: F_f =") and "motion" in r.stderr
    assert not (tmp_path / "r.json").exists()


# --- one-line errors with exit status 2 -----------------------------------------------


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "pneumri.cli", *args],
        check=False,
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "{nonutf8}"],
        ["sweep", "{wrongtypes}"],
        ["sweep", "{wrongtable}"],
        ["sweep", "{good}", "--out", "/proc/nonexistent/out"],
        ["sweep", "{good}", "--csv", "/proc/nonexistent/t.csv"],
        ["tune", "--param", "L_l", "--budget", "1"],
        ["tune", "--param", "nosuch=1", "--budget", "1"],
        ["tune", "--budget", "1", "--out", "/proc/nonexistent/g.json"],
        ["tune", "--budget", "x"],
        ["simulate", "sine", "--duration", "1e400"],
    ],
)
def test_cli_prints_one_line_and_exits_2(tmp_path, argv):
    pytest.importorskip("pandas")
    good = '[simulate]\nreference = "sine"\nduration = 0.1\n[grid]\nb = [1.0]\n'
    contents = {
        "nonutf8": b"[grid]\nb = [1.0]\n# \xff\xfe\n",
        "good": good.encode(),
        "wrongtypes": b'[grid]\nb = [1.0]\n[sweep]\nworkers = "2"\nout = 3\n',
        "wrongtable": b"simulate = 3\n[grid]\nb = [1.0]\n",
    }
    files = {}
    for name, data in contents.items():
        files[name] = tmp_path / f"{name}.toml"
        files[name].write_bytes(data)
    argv = [a.format(**{k: str(v) for k, v in files.items()}) for a in argv]
    r = _cli(*argv, cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in r.stderr, r.stderr
