"""Tests of the paper-reproduction job ``pneumri.reproduce`` and ``pneumri reproduce``.

The run is shortened (``duration_scale = 0.25``: 2.5 s, 10 s for ``disturbance``); the
numbers in the report are checked against direct ``pneumri.simulate`` calls, not against
constants copied from the output.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

import pneumri
from pneumri import reproduce

REFERENCES = ("sine", "smooth-square", "periodic-4s", "disturbance")
CONTROLLERS = ("dsc", "no-line-compensation")
FIGURES = (
    "fig4_no_line_compensation.png",
    "fig5_tracking.png",
    "fig6_errors.png",
    "fig7_estimates.png",
    "fig8_pressure.png",
    "fig9_disturbance.png",
    "fig_comparison_errors.png",
    "fig_robustness.png",
    "fig_hifi.png",
    "fig_line_response.png",
    "fig_tradeoff.png",
    "fig_command.png",
    "fig_line_preview.png",
)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SCALE = 0.25
#: docs/scenarios.md run lengths, s.
FULL_DURATION = {"sine": 10.0, "smooth-square": 10.0, "periodic-4s": 10.0, "disturbance": 40.0}
#: docs/scenarios.md, the paper's experimental figures, mm.
PAPER_MM = {
    "sine": (2.51, 0.96),
    "smooth-square": (2.68, 1.05),
    "periodic-4s": (1.81, 1.39),
}


#: The commissioning section, cheaply: one rig, the lumped plant, one reference, 10 s.
ACCEPT = {"plants": ["lumped"], "rigs": ["corner 4"], "references": ["sine"], "duration": 10.0}


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    res = reproduce.run(out, duration_scale=SCALE, progress=False, commissioning=ACCEPT)
    return out, res


@pytest.fixture(scope="module")
def report(result):
    out, _ = result
    return json.loads((out / "report.json").read_text(encoding="utf-8"))


@pytest.mark.parametrize("name", FIGURES)
def test_figure_is_a_nontrivial_png(result, name):
    out, res = result
    path = out / name
    assert path.is_file()
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert data[12:16] == b"IHDR"
    width = int.from_bytes(data[16:20], "big")
    height = int.from_bytes(data[20:24], "big")
    assert width >= 400 and height >= 300
    assert len(data) > 10_000
    assert Path(res["figures"][name]) == path


def test_return_value_lists_paths_and_metrics(result):
    out, res = result
    assert Path(res["report_json"]) == out / "report.json"
    assert Path(res["report_md"]) == out / "report.md"
    assert set(res["figures"]) == set(FIGURES)
    assert set(res["metrics"]) == set(REFERENCES)
    for ref in REFERENCES:
        assert set(res["metrics"][ref]) == set(CONTROLLERS)


def test_report_json_has_every_run_with_finite_metrics(report):
    settings = report["settings"]
    assert settings["plant"] == "lumped"
    assert settings["observer_init"] == 2.0e5
    assert settings["duration_scale"] == SCALE
    assert settings["gains"] == pneumri.DscGains().to_dict()
    for ref in REFERENCES:
        assert settings["durations"][ref] == pytest.approx(FULL_DURATION[ref] * SCALE)
        for ctrl in CONTROLLERS:
            m = report["runs"][ref][ctrl]
            for key in ("max_abs_error", "rms_error", "valve_saturation", "observer_error"):
                assert isinstance(m[key], float) and math.isfinite(m[key]), (ref, ctrl, key)
            assert m["max_abs_error"] >= m["rms_error"] >= 0
            assert 0 <= m["valve_saturation"] <= 1
            assert m["steps"] == round(FULL_DURATION[ref] * SCALE / 1e-3)
            # steady_error is defined over t >= 5 s: absent for runs shorter than that
            if FULL_DURATION[ref] * SCALE > 5.0:
                assert math.isfinite(m["steady_error"])
            else:
                assert m["steady_error"] is None
        assert math.isfinite(report["runs"]["disturbance"][ctrl]["steady_error_excl_edges"])


def test_report_json_table_rows(report):
    rows = {(r["reference"], r["metric"]): r for r in report["table"]}
    for ref in REFERENCES:
        for metric in ("max_abs_error", "steady_error", "rms_error", "valve_saturation"):
            assert (ref, metric) in rows
        assert (ref, "observer_error") in rows
    assert ("disturbance", "steady_error_excl_edges") in rows
    for ref, (max_mm, steady_mm) in PAPER_MM.items():
        assert rows[ref, "max_abs_error"]["paper"] == pytest.approx(max_mm * 1e-3)
        assert rows[ref, "steady_error"]["paper"] == pytest.approx(steady_mm * 1e-3)
        row = rows[ref, "max_abs_error"]
        assert row["dsc_meets_paper"] == (row["dsc"] <= row["paper"])
        assert row["dsc"] == report["runs"][ref]["dsc"]["max_abs_error"]
    for key in ("max_abs_error", "steady_error"):
        assert rows["disturbance", key]["paper"] is None
        assert rows["disturbance", key]["dsc_meets_paper"] is None


def test_report_md_table_and_references(result, report):
    out, _ = result
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "| reference | metric | paper experiment | DSC (preset default, extensions" in md
    for ref in REFERENCES:
        assert f"| {ref} |" in md
    for metric in ("max_abs_error", "steady_error", "rms_error", "valve_saturation"):
        assert metric in md
    assert "observer_error" in md and "steady_error excl" in md
    assert "n/a" in md
    assert "pneumri reproduce --out" in md
    assert "lumped" in md
    assert json.dumps(report["settings"]["gains"]) in md
    # the paper's figure and the simulated one, with the verdict, in the sine row
    sine_max = report["runs"]["sine"]["dsc"]["max_abs_error"] * 1e3
    line = next(ln for ln in md.splitlines() if ln.startswith("| sine | max_abs_error"))
    assert "2.51" in line and f"{sine_max:.3f}" in line
    assert ("✓" if sine_max <= 2.51 else "✗") in line


@pytest.mark.parametrize(
    ("reference", "controller"),
    [("periodic-4s", "no-line-compensation"), ("disturbance", "dsc")],
)
def test_report_numbers_equal_a_direct_simulation(report, reference, controller):
    direct = pneumri.simulate(
        reference,
        controller=controller,
        plant="lumped",
        duration=FULL_DURATION[reference] * SCALE,
        observer_init=2.0e5,
        record=False,
    ).metrics
    got = report["runs"][reference][controller]
    assert set(got) == set(direct)
    for key, value in direct.items():
        assert got[key] == value, key


def test_sensor_view_of_the_disturbance_matches_the_traces(report):
    # 10 s run: no sensor step yet, so the sensor view equals the true error
    res = pneumri.simulate(
        "disturbance", controller="dsc", duration=FULL_DURATION["disturbance"] * SCALE
    )
    seen = report["disturbance_sensor_view"]["disturbance_dsc"]
    assert seen["sensor_max_abs_error"] == pytest.approx(float(max(abs(res.x - res.x_d))))


def test_gains_are_used_and_progress_goes_to_stderr(tmp_path, capsys):
    gains = pneumri.DscGains().replace(k1=30.0)
    res = reproduce.run(tmp_path / "a", gains=gains, duration_scale=0.05, progress=True)
    captured = capsys.readouterr()
    assert "running 8 simulations" in captured.err
    assert "writing fig5_tracking.png" in captured.err
    assert "report.json" in captured.err
    assert captured.out == ""
    doc = json.loads(Path(res["report_json"]).read_text(encoding="utf-8"))
    assert doc["settings"]["gains"]["k1"] == 30.0
    direct = pneumri.simulate(
        "sine", controller="dsc", gains=gains, duration=0.5, record=False
    ).metrics
    assert doc["runs"]["sine"]["dsc"]["max_abs_error"] == direct["max_abs_error"]
    default = pneumri.simulate("sine", controller="dsc", duration=0.5, record=False).metrics
    assert direct["max_abs_error"] != default["max_abs_error"]


def test_progress_false_is_silent(tmp_path, capsys):
    res = reproduce.run(tmp_path, duration_scale=0.05, progress=False)
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == ""
    # The commissioning acceptance is opt-in: no section without it.
    assert "commissioning" not in json.loads(Path(res["report_json"]).read_text("utf-8"))
    assert "Commissioning acceptance" not in Path(res["report_md"]).read_text("utf-8")


def test_figures_of_the_second_process_equal_one_process_drawing_all(tmp_path, monkeypatch, capsys):
    """Half of the figures are drawn by a spawned process: byte for byte what one process
    drawing every figure writes."""
    from pneumri.reproduce import figures, job

    worker = job._figure_worker()
    if worker is None:
        pytest.skip("a single core: the reproduction draws every figure in one process")
    worker.shutdown()
    two = reproduce.run(tmp_path / "two", duration_scale=0.05, progress=True)
    assert "in a second process" in capsys.readouterr().err
    monkeypatch.setattr(job, "_figure_worker", lambda: None)
    one = reproduce.run(tmp_path / "one", duration_scale=0.05, progress=False)
    assert list(two["figures"]) == list(one["figures"]) == list(FIGURES)
    assert set(figures.WORKER_FIGURES) < set(FIGURES)
    for name in FIGURES:
        a = Path(two["figures"][name]).read_bytes()
        b = Path(one["figures"][name]).read_bytes()
        assert a == b, name


def test_cli_reproduce_quick(tmp_path):
    out = tmp_path / "cli-out"
    proc = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "reproduce", "--quick", "--out", str(out)],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "running 8 simulations" in proc.stderr
    for name in FIGURES:
        assert (out / name).is_file()
    doc = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert doc["settings"]["duration_scale"] == 0.3
    assert doc["settings"]["durations"]["disturbance"] == pytest.approx(12.0)
    assert doc["runs"]["sine"]["dsc"]["steps"] == 3000


def test_report_has_robustness_and_presets(result, report):
    """The report spreads the default gains over random plants and lists the presets."""
    out, _ = result
    doc = report
    rob = doc["robustness"]
    assert rob["plants"] >= 1 and rob["spread"]
    refs = {r["reference"] for r in rob["runs"]}
    assert {"sine", "smooth-square", "periodic-4s"} <= refs
    presets = {"default", "two-plant", "paper-table1", "tuned-paper-law"}
    assert {p["preset"] for p in doc["presets"]} == presets
    assert {(p["preset"], p["plant"]) for p in doc["presets"]} == {
        (n, plant) for n in presets for plant in ("lumped", "high-fidelity")
    }
    # Both controllers with every preset on the high-fidelity plant, each run with its
    # metrics (command_variation included) or its error.
    hifi = doc["high_fidelity"]
    assert sorted((r["reference"], r["controller"], r["preset"]) for r in hifi) == sorted(
        (ref, c, n)
        for ref in ("sine", "smooth-square", "periodic-4s")
        for c in CONTROLLERS
        for n in pneumri.DscGains.presets
    )
    for r in hifi:
        assert "error" in r or ("command_variation" in r and "max_abs_error" in r), r
    direct = pneumri.simulate(
        "sine", controller="no-line-compensation", plant="high-fidelity",
        gains=pneumri.DscGains.preset("two-plant"), duration=FULL_DURATION["sine"] * SCALE,
        record=False,
    ).metrics  # fmt: skip
    row = next(
        r for r in hifi
        if (r["reference"], r["controller"], r["preset"])
        == ("sine", "no-line-compensation", "two-plant")
    )  # fmt: skip
    assert row["max_abs_error"] == direct["max_abs_error"]
    assert doc["fig4_verdict_high_fidelity"].startswith("The paper's Fig. 4 verdict")
    # The line's measured facts: the dissipative line's first peak near 7.3 Hz and its
    # front nearer the adiabatic travel time than the plain ladder's.
    phys = doc["line_physics"]
    f1 = phys["peaks"]["dissipative"][0]["freq"]
    assert 6.5 < f1 < 8.0
    assert phys["peaks"]["dissipative"][0]["gain"] < phys["peaks"]["plain ladder"][0]["gain"]
    assert phys["small_step"]["dissipative"]["t10"] < phys["small_step"]["plain ladder"]["t10"]
    # Closed-loop responses: shipped and two-plant gains on both plants; on the lumped plant
    # the gain is near 1 at the lowest frequency (the loop tracks slow references; on the
    # high-fidelity plant the shipped gains chatter, which pollutes the first harmonic).
    closed = doc["closed_loop_response"]
    assert {(c["name"], c["plant"]) for c in closed} == {
        (n, plant) for n in ("shipped gains", "two-plant") for plant in ("lumped", "high-fidelity")
    }
    for c in closed:
        assert all(g >= 0.0 for g in c["gain"]) and len(c["gain"]) == len(c["freqs"])
        if c["plant"] == "lumped":
            assert 0.85 < c["gain"][0] < 1.15, (c["name"], c["gain"][0])
    lumped = next(c for c in closed if c["name"] == "shipped gains" and c["plant"] == "lumped")
    assert lumped["bandwidth_hz"] is not None and 0.5 < lumped["bandwidth_hz"] < 16.0
    # The trade-off: the blend starts at the shipped defaults and ends at the preset.
    trade = doc["tradeoff"]
    assert trade["blend"][0]["variant"].endswith("w=0.00")
    assert trade["ablation"][0]["variant"] == "two-plant"
    assert all(r["lumped_x_target"] > 0 and r["hifi_x_target"] > 0 for r in trade["blend"])
    # The line resonates near c/(4 L) = 7.3 Hz on the high-fidelity plant, not on the lumped.
    resp = doc["line_response"]
    f = resp["freqs"]
    peak = f[max(range(len(f)), key=lambda i: resp["high-fidelity"]["gain"][i])]
    assert 5.0 < peak < 9.5
    assert max(resp["lumped (paper's model)"]["gain"]) < 1.1
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "## High-fidelity plant" in md
    assert "## Robustness of the default gains" in md and "## Gain presets" in md
    assert "## Trade-off between the lumped and the high-fidelity plant" in md
    assert "the dissipative line (matched to the exact dissipative line model)" in md
    assert "sqrt(R T_s), ~34 ms" not in md and "frequency-dependent friction" not in md
    assert doc["fig4_verdict_high_fidelity"] in md
    assert "command_variation (V/s)" in md


def test_command_variation_is_in_the_lumped_table(report):
    rows = {(r["reference"], r["metric"]): r for r in report["table"]}
    for ref in REFERENCES:
        row = rows[ref, "command_variation"]
        for ctrl in CONTROLLERS:
            assert row[ctrl] == report["runs"][ref][ctrl]["command_variation"]


def test_report_has_the_benchmark_of_rigs_per_plant_and_controller(report, result):
    """The held-out benchmark's distribution, one row per plant and controller, in the JSON
    and the Markdown report; the ratios are the benchmark's own (median <= p90 <= worst)."""
    from pneumri.reproduce.job import DEFAULT_GAINS_LABEL, REAL_LINE_LABEL

    rows = report["benchmark"]
    assert {(r["plant"], r["controller"], r["gains"]) for r in rows} == {
        (p, c, DEFAULT_GAINS_LABEL)
        for p in ("lumped", "high-fidelity")
        for c in pneumri.CONTROLLER_NAMES
    } | {(p, "line-preview", REAL_LINE_LABEL) for p in ("lumped", "high-fidelity")}
    for r in rows:
        assert r["split"] == "held-out" and r["cases"] == 4  # --quick: 2 rigs x 2 references
        assert r["median"] <= r["p90"] <= r["worst"]
    md = Path(result[1]["report_md"]).read_text(encoding="utf-8")
    assert "## The benchmark of rigs and references (held-out set)" in md


def test_report_has_the_commissioning_acceptance_table(report, result):
    """``commissioning=`` writes the acceptance into report.json and report.md: the rows of
    ``pneumri.commissioning.acceptance`` with the same arguments, called here directly
    (deterministic: the same numbers to the bit), and its markdown table."""
    from pneumri.commissioning import acceptance, acceptance_markdown

    df = acceptance(**ACCEPT)
    rows = report["commissioning"]
    assert len(rows) == len(df) == 1
    for k, v in df.iloc[0].items():
        assert rows[0][k] == v, k
    assert rows[0]["plant"] == "lumped" and rows[0]["rig"] == "corner 4"
    md = Path(result[1]["report_md"]).read_text(encoding="utf-8")
    assert "## Commissioning acceptance" in md
    for line in acceptance_markdown(df):
        assert line in md.splitlines()
    assert report["settings"]["command"].endswith("--commissioning")


def test_commissioning_is_opt_in_and_its_arguments_are_checked(tmp_path):
    """A bad value or an unknown keyword of ``commissioning`` is refused before anything
    runs or is written (test_progress_false_is_silent: no section without it)."""
    for bad, named in (("yes", "commissioning"), ({"rig": ["corner 4"]}, "commissioning")):
        with pytest.raises(pneumri.ParameterError) as exc:
            reproduce.run(tmp_path / "b", duration_scale=0.05, commissioning=bad)
        assert exc.value.field == named
    assert not (tmp_path / "b").exists()
    help_text = subprocess.run(
        [sys.executable, "-m", "pneumri.cli", "reproduce", "--help"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    assert "--commissioning" in help_text and "not in the default run" in help_text


def test_missing_matplotlib_fails_before_any_run(tmp_path):
    """Without matplotlib, ``pneumri reproduce`` stops at once with the extra to install,
    runs no simulation and writes nothing."""
    import subprocess
    import sys

    out = tmp_path / "out"
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "import pneumri._api as api\n"
        "def boom(*a, **k): raise SystemExit('a simulation ran')\n"
        "api.simulate_many = boom\n"
        "import pneumri.reproduce.job as job; job.simulate_many = boom\n"
        "from pneumri.cli import main\n"
        f"sys.exit(main(['reproduce', '--quick', '--out', {str(out)!r}]))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       check=False, timeout=120)  # fmt: skip
    assert r.returncode == 2, r.stdout + r.stderr
    assert "matplotlib" in r.stderr and "pneumri[plot]" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
