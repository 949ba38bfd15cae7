"""The tuner: scoring, determinism, improvement over its start, robustness helpers."""

from __future__ import annotations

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

    g = DscGains(**json.loads(out.read_text()))
    assert isinstance(g, DscGains)


def test_plant_cases_carry_their_own_run_options_and_factor():
    """A ``PlantCase`` runs with its own ``simulate`` options (here the high-fidelity plant)
    and is scored against the targets times its own factor."""
    gains = DscGains()
    hifi = tune.PlantCase(simulate={"plant": "high-fidelity"}, factor=2.0, name="hi-fi")
    s, rows = tune.evaluate(gains, plants=[PlantParams(), hifi], references=("sine",),
                            duration=2.0)  # fmt: skip
    lumped = pneumri.simulate("sine", gains=gains, duration=2.0, record=False).metrics
    hi = pneumri.simulate(
        "sine", gains=gains, duration=2.0, record=False, plant="high-fidelity"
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
        + ["--seed", "2", "--out", str(out), "--workers", "2"]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "hi-fi   sine" in text and "nominal sine" in text
    import json

    written = json.loads(out.read_text())
    assert {"ref_lead", "obs_injection"} <= set(written)
    DscGains(**written)  # valid gains
