"""The tuner: scoring, determinism, improvement over its start, robustness helpers."""

from __future__ import annotations

import json

import pytest

import pneumri
from pneumri import DscGains, PlantParams, tune


class _Res:
    def __init__(self, **m):
        self.metrics = m


def test_score_is_the_worst_normalised_figure():
    cases = [(0, None, "sine"), (1, None, "sine")]
    results = [
        _Res(max_abs_error=1.255e-3, steady_error=0.96e-3, valve_saturation=0.05),
        _Res(max_abs_error=7.53e-3, steady_error=0.5e-3, valve_saturation=0.5),
    ]
    targets = {"sine": (2.51e-3, 0.96e-3)}
    s, rows = tune.score_runs(results, cases, targets, 0.25, robust_factor=3.0)
    # nominal: max(0.5, 1.0, 0.2) = 1; corner: max(3, 0.52, 2) / 3 = 1.
    assert rows[0]["score"] == pytest.approx(1.0)
    assert rows[1]["score"] == pytest.approx(3.0)
    assert s == pytest.approx(1.0)
    s1, _ = tune.score_runs(results, cases, targets, 0.25, robust_factor=1.0)
    assert s1 == pytest.approx(3.0)


def test_tune_is_deterministic_and_never_worse_than_its_start():
    kw = {
        "space": {"k1": (5.0, 100.0), "k3": (5.0, 1000.0)},
        "references": ("sine",),
        "budget": 13,
        "population": 6,
        "seed": 3,
        "workers": 2,
        "progress": False,
        "duration": 2.0,
        "controller": "dsc",
    }
    a = tune.tune(**kw)
    b = tune.tune(**kw)
    assert a.gains == b.gains and a.score == b.score and a.history == b.history
    start, _ = tune.evaluate(DscGains(), references=("sine",), duration=2.0)
    assert a.history[0] == pytest.approx(start)
    assert a.score <= start
    assert all(x >= y for x, y in zip(a.history, a.history[1:])), "best score never rises"
    c = tune.tune(**{**kw, "seed": 4})
    assert c.history != a.history


def test_training_plants_scale_with_the_rig():
    default = tune.training_plants()
    assert default[0] == PlantParams()
    assert len(default) == 1 + len(tune.DEFAULT_CORNERS)
    assert default[1].b == tune.DEFAULT_CORNERS[0]["b"]
    rig = PlantParams(b=20.0, F_f=4.0, p_b=3.6e5, d_f=2.0)
    plants = tune.training_plants(rig)
    c = tune.DEFAULT_CORNERS[2]
    assert plants[3].b == pytest.approx(c["b"] * 2.0)
    assert plants[3].F_f == pytest.approx(c["F_f"] * 2.0)
    assert plants[3].p_b == pytest.approx(c["p_b"] * 1.2)
    assert plants[3].d_f == pytest.approx(2.0 - 1.0 + c["d_f"])


def test_robustness_rows_and_spread():
    rows = tune.robustness(n_plants=2, include_held_out_references=True)
    refs = {r["reference"] for r in rows}
    assert len(refs) == 3 + len(tune.held_out_references())
    assert len(rows) == 2 * len(refs)
    for r in rows:
        for k, (lo, hi) in tune.ROBUSTNESS_RANGES.items():
            assert lo <= r[k] <= hi
    spread = tune.spread(rows)
    for s in spread:
        m = s["max_abs_error"]
        assert m["median"] <= m["p90"] <= m["max"]


def test_held_out_references_start_at_rest_inside_the_stroke():
    for name, ref in tune.held_out_references():
        _t, x, dx, _ = ref.sample()
        assert abs(dx[0]) < 1e-12, name
        assert abs(x).max() < 0.075, name
        res = pneumri.simulate(ref, duration=1.0, record=False)
        assert res.metrics["max_abs_error"] < 0.02, name


def test_cli_writes_gains(tmp_path):
    out = tmp_path / "g.json"
    rc = tune.main(
        ["--budget", "3", "--nominal-only", "--seed", "1", "--out", str(out), "--workers", "2"]
    )
    assert rc == 0
    import json

    doc = json.loads(out.read_text())
    # The default controller's gains, by default, in a file that names its law.
    assert doc["controller"] == pneumri.DEFAULT_CONTROLLER == "line-preview"
    g = pneumri.LinePreviewGains(**doc["gains"])
    assert pneumri.load_gains(out) == ("line-preview", g)


def test_plant_cases_carry_their_own_run_options_and_factor():
    """A ``PlantCase`` runs with its own ``simulate`` options (here the high-fidelity plant)
    and is scored against the targets times its own factor."""
    gains = DscGains()
    hifi = tune.PlantCase(simulate={"plant": "high-fidelity"}, factor=2.0, name="hi-fi")
    s, rows = tune.evaluate(gains, plants=[PlantParams(), hifi], references=("sine",),
                            duration=2.0)  # fmt: skip
    # The tuner tunes the DSC unless told otherwise.
    lumped = pneumri.simulate("sine", controller="dsc", gains=gains, duration=2.0,
                              record=False).metrics  # fmt: skip
    hi = pneumri.simulate(
        "sine", controller="dsc", gains=gains, duration=2.0, record=False, plant="high-fidelity"
    ).metrics
    assert rows[0]["max_abs_error"] == lumped["max_abs_error"]
    assert rows[1]["max_abs_error"] == hi["max_abs_error"]
    assert rows[0]["max_abs_error"] != rows[1]["max_abs_error"]
    # The worst case divided by its own factor (1 for the first plant).
    assert s == pytest.approx(max(rows[0]["score"], rows[1]["score"] / 2.0))


def test_cli_tunes_on_both_plants(tmp_path, capsys):
    """``--hifi-factor`` adds the high-fidelity plant as a case (printed with its figures),
    ``--line-extensions`` searches the line extensions too."""
    out = tmp_path / "g.json"
    rc = tune.main(
        ["--budget", "3", "--nominal-only", "--hifi-factor", "2", "--line-extensions"]
        + ["--controller", "dsc", "--seed", "2", "--out", str(out), "--workers", "2"]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "hi-fi   sine" in text and "nominal sine" in text
    import json

    written = json.loads(out.read_text())
    assert written["controller"] == "dsc"
    assert {"ref_lead", "obs_injection"} <= set(written["gains"])
    DscGains(**written["gains"])  # valid gains


KW = {
    "space": {"k1": (5.0, 100.0), "k3": (5.0, 1000.0), "tau1": (3e-4, 0.03)},
    "references": ("sine",),
    "budget": 14,
    "population": 4,
    "seed": 5,
    "workers": 2,
    "progress": False,
    "duration": 1.0,
    "controller": "dsc",
}


def test_cma_is_the_default_and_the_earlier_search_stays_selectable():
    """CMA-ES (the cma package) by default, ``method="es"`` the earlier (mu, lambda)
    strategy: both deterministic for a seed, both start with the base gains, and they
    search differently. Neither touches numpy's global random state."""
    import numpy as np

    state = np.random.get_state()
    a = tune.tune(**KW)
    assert a.method == "cma"
    assert tune.tune(**KW, method="cma").history == a.history
    es = tune.tune(**KW, method="es")
    es2 = tune.tune(**KW, method="es")
    assert es.method == "es"
    assert es.gains == es2.gains and es.history == es2.history and es.score == es2.score
    assert es.history[0] == a.history[0]
    assert es.history != a.history
    after = np.random.get_state()
    assert state[0] == after[0] and np.array_equal(state[1], after[1]) and state[2:] == after[2:]


@pytest.mark.parametrize("method", tune.METHODS)
def test_budget_is_exact_and_each_generation_is_one_batch(method, monkeypatch):
    """``budget`` gain sets in all: the base, then one ``simulate_many`` batch per
    generation of ``population`` gain sets, the last cut to the budget; the scores are
    those of ``evaluate`` for the gains returned."""
    calls = []
    real = tune.search.simulate_many  # what tune() calls

    def counting(runs, **kw):
        calls.append(len(runs))
        return real(runs, **kw)

    monkeypatch.setattr(tune.search, "simulate_many", counting)
    plants = [PlantParams(), PlantParams(b=2.0)]
    r = tune.tune(**{**KW, "budget": 11}, plants=plants, method=method)
    n_cases = len(plants) * len(KW["references"])
    assert calls == [n_cases, 4 * n_cases, 4 * n_cases, 2 * n_cases]
    assert r.evaluations == 11 and len(r.history) == 4
    monkeypatch.setattr(tune.search, "simulate_many", real)
    s, _ = tune.evaluate(r.gains, plants=plants, references=("sine",), robust_factor=3.0,
                         duration=1.0)  # fmt: skip
    assert s == r.score
    for name, (lo, hi) in KW["space"].items():
        assert lo <= getattr(r.gains, name) <= hi


def test_cma_restarts_when_it_stops_before_the_budget(monkeypatch):
    """A flat objective (a field that changes nothing: the notch's Q with the notch off)
    makes CMA-ES stop on its own flat-fitness condition; the search restarts and still
    spends exactly the budget."""
    cma = pytest.importorskip("cma")
    starts = []

    class Counting(cma.CMAEvolutionStrategy):
        def __init__(self, *args, **kwargs):
            starts.append(args[1])
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(cma, "CMAEvolutionStrategy", Counting)
    r = tune.tune(**{**KW, "space": {"notch_q": (0.5, 2.0)}, "budget": 25})
    assert r.evaluations == 25 and len(r.history) == 1 + 6
    assert len(set(r.history)) == 1
    assert len(starts) > 1 and set(starts) == {0.5 / 4}


def test_bad_method_and_population_name_the_field():
    with pytest.raises(pneumri.ParameterError, match="method"):
        tune.tune(method="nelder-mead", progress=False)
    with pytest.raises(pneumri.ParameterError, match="population"):
        tune.tune(population=1, progress=False)  # CMA-ES needs two
    for field, kw in (("budget", {"budget": 0}), ("population", {"population": 0}),
                      ("parents", {"parents": 0}), ("sigma0", {"sigma0": 0.0})):  # fmt: skip
        with pytest.raises(pneumri.ParameterError, match=field):
            tune.tune(**kw, method="es", progress=False)
    for field, kw in (("budget", {"budget": tune.MAX_BUDGET + 1}),
                      ("population", {"population": 10**400})):  # fmt: skip
        for method in tune.METHODS:
            with pytest.raises(pneumri.ParameterError, match=field):
                tune.tune(**kw, method=method, progress=False)
    r = tune.tune(**{**KW, "population": 1, "budget": 3}, method="es")
    assert r.evaluations == 3


def test_cli_method_flag(tmp_path, capsys):
    out = tmp_path / "g.json"
    args = ["--budget", "5", "--nominal-only", "--seed", "1", "--workers", "2", "--out", str(out)]
    assert tune.main(args + ["--method", "es", "--population", "2"]) == 0
    assert "score" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        tune.main(args + ["--method", "bogus"])


def test_tuner_compare_bench_quick():
    """``benches/tuner_compare.py --quick`` (the side-by-side of the two searches) runs."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "benches" / "tuner_compare.py"
    run = subprocess.run(
        [sys.executable, str(script), "--quick", "--workers", "2"],
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    rows = [line.split() for line in run.stdout.splitlines()]
    methods = [r[1] for r in rows if len(r) > 4 and r[0] == "0"]
    assert methods == ["es", "cma"]
    assert "tuned-paper-law" in run.stdout


# --- never worse than the start; the default law; the gains file ----------------------


def test_the_default_law_is_tuned_by_default_and_the_start_is_reported():
    """Without a controller, tune() tunes the default controller's gains in its own space;
    the start's score, recomputed here by evaluate() on the same cases, is reported beside
    the result's, and the result is never worse."""
    plants = tune.training_plants()[:3]
    kw = {"references": ("sine",), "duration": 1.0, "workers": 2}
    r = tune.tune(plants=plants, budget=7, population=3, seed=1, robust_factor=10.0,
                  progress=False, **kw)  # fmt: skip
    assert r.controller == pneumri.DEFAULT_CONTROLLER
    assert isinstance(r.gains, pneumri.LinePreviewGains)
    start, rows = tune.evaluate(pneumri.LinePreviewGains(), plants=plants, robust_factor=10.0,
                                **kw)  # fmt: skip
    assert r.start_score == start
    assert [c["max_abs_error"] for c in r.start_cases] == [c["max_abs_error"] for c in rows]
    assert r.score <= r.start_score
    d = r.dominant(start=True)
    assert d["weighted"] == pytest.approx(start)
    assert d["label"] == ("nominal" if d["plant"] == 0 else r.plant_labels[d["plant"]])
    # Another law's start is refused by name.
    with pytest.raises(pneumri.ParameterError, match="line-preview"):
        tune.tune(base=DscGains(), controller="line-preview", budget=1, progress=False)


def test_a_start_that_cannot_be_beaten_is_returned(monkeypatch):
    """Every candidate scores worse than the start (the simulations are faked: the start
    wins): the result is the start, reported as not improved."""
    real = tune.search.simulate_many
    base = DscGains()

    def rigged(runs, workers=None):
        out = real(runs, workers=workers)
        for run, res in zip(runs, out):
            if run["gains"] != base:
                res.metrics["max_abs_error"] = 1.0  # a metre: far worse than any start
        return out

    monkeypatch.setattr(tune.search, "simulate_many", rigged)
    r = tune.tune(**{**KW, "budget": 9})
    assert r.gains == base and r.score == r.start_score and not r.improved


def test_cli_names_a_dominating_corner_and_drops_it(tmp_path, capsys):
    """A rig whose corner 1 (the lowest friction) cannot be held: the CLI names it as the
    case that sets the score; --drop-corner leaves it out and --corner-factor reweights."""
    out = tmp_path / "g.json"
    common = ["--budget", "1", "--workers", "2", "--out", str(out), "--controller", "dsc",
              "--param", "b=3", "--param", "F_f=0.5"]  # fmt: skip
    assert tune.main(common) == 0
    text = capsys.readouterr().out
    assert "the start scores" in text and "score set by" in text
    doc = json.loads(out.read_text())
    first = doc["set_by"]
    assert first.startswith(("corner", "nominal"))
    if first.startswith("corner"):
        n = first.split()[1]
        assert tune.main(common + ["--drop-corner", n]) == 0
        assert not json.loads(out.read_text())["set_by"].startswith(f"corner {n} ")
        assert tune.main(common + ["--corner-factor", f"{n}=1000"]) == 0
        assert not json.loads(out.read_text())["set_by"].startswith(f"corner {n} ")
    assert tune.main(common + ["--drop-corner", "10"]) == 2
    assert "--corner" in capsys.readouterr().err


def test_tuned_file_runs_in_simulate_controller_and_the_api(tmp_path):
    """The file of tune --out is accepted by simulate --gains FILE (its law chosen from the
    file), by Controller(gains=...) and by simulate(); another law is refused by name."""
    import subprocess
    import sys

    out = tmp_path / "g.json"
    assert tune.main(["--budget", "2", "--population", "2", "--nominal-only", "--workers",
                      "2", "--out", str(out), "--controller", "dsc"]) == 0  # fmt: skip
    lf = pneumri.load_gains(out)
    assert lf.controller == "dsc" and isinstance(lf.gains, DscGains)
    cli = subprocess.run([sys.executable, "-m", "pneumri.cli", "simulate", "sine", "--gains",
                          str(out), "--duration", "1", "--json"], capture_output=True,
                         text=True, check=False)  # fmt: skip
    assert cli.returncode == 0, cli.stderr
    data = json.loads(cli.stdout)
    api = pneumri.simulate("sine", gains=lf.gains, controller="dsc", duration=1.0)
    assert data["controller"] == "dsc" and data["max_abs_error"] == api.metrics["max_abs_error"]
    ctl = pneumri.Controller(gains=lf.gains, controller=lf.controller)
    assert ctl.gains == lf.gains
    bad = subprocess.run([sys.executable, "-m", "pneumri.cli", "simulate", "sine", "--gains",
                          str(out), "--controller", "line-preview"], capture_output=True,
                         text=True, check=False)  # fmt: skip
    assert bad.returncode == 2 and "controller" in bad.stderr and "dsc" in bad.stderr
    with pytest.raises(pneumri.ParameterError, match="dsc"):
        pneumri.load_gains(out, "line-preview")
    plain = tmp_path / "plain.json"
    plain.write_text(json.dumps({"kp": 120.0}))
    assert pneumri.load_gains(plain, "line-preview").gains.kp == 120.0
    with pytest.raises(pneumri.ParameterError, match="controller"):
        pneumri.load_gains(plain)
    with pytest.raises(pneumri.ParameterError, match="k1"):
        pneumri.load_gains(plain.write_text('{"controller": "line-preview", "gains": '
                                            '{"k1": 3}}') and plain)  # fmt: skip
