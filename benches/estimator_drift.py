"""The line-preview estimator on the benchmark of rigs and references: started at the truth
(the model equal to the rig), how far its estimates walk; started wrong (the model's
friction and load the defaults, b 10 N s/m, F_f 2 N, d_f 1 N, the rest of the model the
rig's), how close they end. Per plant: the cases whose ``b^`` stays within 15 % and ``F_f^``
within 0.3 N of the truth over the whole run, the largest and median walk, and the
wrong start's median end errors and tracking ratio; and the force error of the law's
pressure reconstruction itself (``p_a_rec`` against the plant's ``p_a`` the estimator's
delay earlier, times ``A_a``) fitted by least squares on ``(v, sgn v, 1)`` while the piston
moves: its ``v`` coefficient is the damping the estimator would learn from a perfect fit
to those data, beyond the truth (median and range over the cases). The figures of
docs/controllers.md ("The estimator started at the truth") come from

    python benches/estimator_drift.py --split tuning
    python benches/estimator_drift.py --split held-out
    python benches/estimator_drift.py --split held-out --lp-gain est_dead_zone=0.2

(about 15 s per split on two cores)."""

from __future__ import annotations

import argparse

import numpy as np

import pneumri
from pneumri import benchmark as B

#: The wrong start: the model's friction and load fields.
WRONG = {"b": 10.0, "F_f": 2.0, "d_f": 1.0}


def runs(plant: str, split: str, gains, wrong: bool) -> list[tuple[dict, object]]:
    cases = [(rig, ref) for rig in B.rigs(split) for ref in B.references(split)]
    specs = [
        {
            "reference": ref.reference,
            "controller": "line-preview",
            "plant": plant,
            "params": rig,
            "model": {**rig, **WRONG} if wrong else None,
            "gains": gains,
        }
        for rig, ref in cases
    ]
    return list(zip((c[0] for c in cases), pneumri.simulate_many(specs)))


def reconstruction_bias(rig: dict, res, gains) -> float:
    """The ``v`` coefficient of the reconstruction's force error (see the module), N s/m,
    on the estimator's own regressors ``(v, S_f(v), 1)``, ``S_f`` Eq. 1's Coulomb shape.
    The estimator's delay is the core's rule (``model_timing``): ``est_delay`` scaled by
    the line's transit ``L_l / sqrt(1.4 R T_s)`` over the nominal line's, in periods, 1 to
    64."""
    p = pneumri.PlantParams().replace(**rig)

    def transit(q):
        return q.L_l / np.sqrt(1.4 * q.R * q.T_s)

    scale = transit(p) / transit(pneumri.PlantParams())
    d = int(min(64, max(1, round(scale * gains.est_delay / 1e-3))))
    err = (res.p_a_rec[d:] - res.p_a[:-d]) * p.A_a
    v = res.v[:-d]
    moving = np.abs(v) > gains.est_v_min
    shape = (2 / np.pi) * np.arctan(900.0 * v)
    regressors = np.c_[v, shape, np.ones_like(v)][moving]
    return float(np.linalg.lstsq(regressors, err[moving], rcond=None)[0][0])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="held-out", choices=B.SPLITS)
    ap.add_argument("--plants", default="lumped,high-fidelity")
    ap.add_argument("--lp-gain", action="append", default=[], metavar="NAME=VALUE")
    args = ap.parse_args(argv)
    gains = pneumri.LinePreviewGains(
        **{k: float(v) for k, v in (item.split("=", 1) for item in args.lp_gain)}
    )
    nominal = pneumri.PlantParams()
    print(
        "| plant | cases | within 15 % / 0.3 N throughout | b walk: median / worst "
        "(N s/m) | F_f walk: median / worst (N) | wrong start, end error b / F_f "
        "(median) | wrong start, median ratio | reconstruction's error along v (N s/m): "
        "median [min, max] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for plant in args.plants.split(","):
        t_max, t_steady = B.targets(plant)
        db, df, ok, bias = [], [], 0, []
        for rig, res in runs(plant, args.split, gains, wrong=False):
            bias.append(reconstruction_bias(rig, res, gains))
            b = rig.get("b", nominal.b)
            f = rig.get("F_f", nominal.F_f)
            db.append(float(np.max(np.abs(res.b_hat - b))))
            df.append(float(np.max(np.abs(res.F_f_hat - f))))
            ok += db[-1] <= 0.15 * b and df[-1] <= 0.3
        eb, ef, ratio = [], [], []
        for rig, res in runs(plant, args.split, gains, wrong=True):
            eb.append(abs(res.b_hat[-1] - rig.get("b", nominal.b)))
            ef.append(abs(res.F_f_hat[-1] - rig.get("F_f", nominal.F_f)))
            m = res.metrics
            ratio.append(max(m["max_abs_error"] / t_max, m["steady_error"] / t_steady))
        print(
            f"| {plant} | {len(db)} | {ok} | {np.median(db):.2f} / {max(db):.2f} | "
            f"{np.median(df):.2f} / {max(df):.2f} | {np.median(eb):.2f} / "
            f"{np.median(ef):.2f} | {np.median(ratio):.2f} | {np.median(bias):+.2f} "
            f"[{min(bias):+.2f}, {max(bias):+.2f}] |"
        )


if __name__ == "__main__":
    main()
