"""The benchmark of rigs and references (``pneumri.benchmark``): the envelope it promises,
its two disjoint sets, determinism, and that a case is the run it says it is."""

from __future__ import annotations

import numpy as np
import pytest

import pneumri
from pneumri import benchmark as B


@pytest.mark.parametrize("split", B.SPLITS)
def test_references_stay_inside_the_envelope_and_start_at_rest(split):
    env = B.REFERENCE_ENVELOPE
    refs = B.references(split, 16)
    assert [r.kind for r in refs[:4]] == list(B.REFERENCE_KINDS)
    for r in refs:
        assert r.t.size == round(B.DURATION / 1e-3)
        assert np.max(np.abs(r.x)) <= env["stroke"] + 1e-12, r.name
        assert np.max(np.abs(r.dx)) <= env["speed"] + 1e-12, r.name
        assert np.max(np.abs(r.ddx)) <= env["accel"] + 1e-12, r.name
        # The plant starts at rest at x_d(0): the reference starts at rest too.
        assert abs(r.dx[0]) < 1e-12 and abs(r.ddx[0]) < 1e-9, r.name
        # The analytic derivatives are the derivatives (an independent finite difference).
        fd = np.gradient(r.x, 1e-3)
        assert np.max(np.abs(fd - r.dx)[1:-1]) < 1e-4, r.name  # h^2 x'''/6 of the moves
        fdd = np.gradient(r.dx, 1e-3)
        assert np.max(np.abs(fdd - r.ddx)[1:-1]) < 5e-2, r.name  # jerk steps at the moves
    # The slow pass stops without reversing: its speed keeps one sign.
    for r in (r for r in refs if r.kind == "slow-pass"):
        assert np.all(r.dx >= -1e-15) or np.all(r.dx <= 1e-15)
        assert np.sum(np.abs(r.dx) < 1e-4) > 10  # it does come to rest on the way


def test_rigs_cover_the_envelope_and_the_sets_are_disjoint():
    nominal = pneumri.PlantParams()
    tuning, held = B.rigs("tuning", 64), B.rigs("held-out", 64)
    for rig in tuning + held:
        for name, (lo, hi, _) in B.ENVELOPE.items():
            scale = getattr(nominal, name) if name in ("A_max", "V_a0") else 1.0
            assert lo * scale <= rig[name] <= hi * scale, (name, rig[name])
        pneumri.PlantParams(**rig)  # every rig is a valid plant
    assert not {tuple(r.values()) for r in tuning} & {tuple(r.values()) for r in held}
    # Spread over the envelope: each field's draws reach both its lower and upper quarter.
    for name, (lo, hi, scale) in B.ENVELOPE.items():
        v = np.array([r[name] for r in held]) / (
            getattr(nominal, name) if name in ("A_max", "V_a0") else 1.0
        )
        u = (np.log(v / lo) / np.log(hi / lo)) if scale == "log" else (v - lo) / (hi - lo)
        assert u.min() < 0.25 and u.max() > 0.75, name
    # Deterministic: the same call, the same sets.
    assert B.rigs("tuning", 64) == tuning
    a, b = B.references("held-out", 4), B.references("held-out", 4)
    assert all(np.array_equal(x.x, y.x) for x, y in zip(a, b))
    assert not np.array_equal(B.references("tuning", 1)[0].x, a[0].x)


def test_a_case_is_the_run_it_names():
    pytest.importorskip("pandas")
    df = pneumri.benchmark("dsc", split="tuning", n_rigs=2, n_references=2)
    assert len(df) == 4 and pneumri.benchmark is B
    assert df.attrs["controller"] == "dsc" and df.attrs["plant"] == "lumped"
    t_max, t_steady = B.targets("lumped")
    assert (t_max, t_steady) == (2.51e-3, 0.96e-3)
    assert B.targets("high-fidelity")[0] == pytest.approx(1.5 * 2.51e-3)
    row = df.iloc[3]
    rig = B.rigs("tuning", 2)[int(row["rig"])]
    ref = next(r for r in B.references("tuning", 2) if r.name == row["reference"])
    # The controller's model is the rig (the truth): simulate with params=rig, no model.
    m = pneumri.simulate(ref.reference, controller="dsc", params=rig, record=False).metrics
    assert row["max_abs_error"] == m["max_abs_error"]
    assert row["ratio_max"] == m["max_abs_error"] / t_max
    assert row["ratio"] == max(row["ratio_max"], m["steady_error"] / t_steady)
    assert row["meets"] == (
        row["ratio"] <= 1
        and m["valve_saturation"] <= pneumri.scenarios.SATURATION_LIMIT
        and m["command_variation"] <= pneumri.scenarios.COMMAND_VARIATION_LIMIT
    )
    s = B.summary([df])[0]
    assert s["cases"] == 4 and s["worst"] == df["ratio"].max()
    assert s["median"] <= s["p90"] <= s["worst"]


def test_bad_arguments_are_refused():
    with pytest.raises(pneumri.ParameterError) as e:
        B.rigs("test", 4)
    assert e.value.field == "split"
    with pytest.raises(pneumri.ParameterError) as e:
        B.references("tuning", 0)
    assert e.value.field == "n"
    with pytest.raises(pneumri.ParameterError) as e:
        B.targets("rig")
    assert e.value.field == "plant"
