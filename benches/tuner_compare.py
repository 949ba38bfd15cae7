"""The tuner's two searches side by side: CMA-ES (``method="cma"``, the default, the ``cma``
package) against the earlier home-made (mu, lambda) evolution strategy (``method="es"``),
at equal budget, population, initial step and seeds, on the same objective.

The problem is the one of issue 16's remark: the paper's law (no desired-compensation
extension, ``friction_ref = friction_lead = 0``) on the nominal lumped plant, the three
paper references, the twelve gains of ``tune.PAPER_LAW_SPACE``, started from the ``default``
preset with the extension switched off (what ``pneumri tune --paper-law --nominal-only``
searches). The score is the tuner's (worst normalised figure: max and steady error
against the paper's figures, valve saturation against its limit; <= 1 meets all six
figures and the saturation limit). ``--corners`` tunes the shipped defaults' problem
instead: the extension's fourteen gains on the nominal plant and its nine robustness
corners, ``robust_factor`` 10 (``pneumri tune``'s default; ten times the runs per gain
set).

Prints one row per (seed, method): best score, gain sets evaluated, wall seconds, the
nominal max errors per reference (mm) and the generation at which the best was found;
then the mean and median per method, the number of seeds on which each method found the
lower score, and reference points scored under the same objective: the starting gains
and the presets ``tuned-paper-law`` and ``paper-table1``.

Usage: ``python benches/tuner_compare.py [--budget N] [--seeds N] [--population N]
[--sigma0 S] [--workers N] [--corners] [--quick]`` (defaults: budget 1000, the CLI's; 5
seeds; population 16 and sigma0 0.5, tune's; ``--quick``: budget 40, one seed, a smoke
test).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import pneumri
from pneumri import tune


def problem(corners: bool) -> dict:
    if corners:
        return {
            "base": pneumri.DscGains.preset("default"),
            "space": dict(tune.DSC_SPACE),
            "plants": tune.training_plants(),
            "robust_factor": 10.0,
        }
    return {
        "base": pneumri.DscGains.preset("default").replace(friction_ref=0.0, friction_lead=0.0),
        "space": dict(tune.PAPER_LAW_SPACE),
        "plants": None,
        "robust_factor": 10.0,
    }


def nominal_mm(cases) -> str:
    return " / ".join(f"{c['max_abs_error'] * 1e3:.2f}" for c in cases if c["plant"] == 0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--budget", type=int, default=1000, help="gain sets per search")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0 .. N-1")
    ap.add_argument("--population", type=int, default=16, help="gain sets per generation")
    ap.add_argument("--sigma0", type=float, default=0.5, help="initial step (tune's default)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--corners", action="store_true", help="the defaults' robust problem")
    ap.add_argument("--quick", action="store_true", help="budget 40, one seed")
    args = ap.parse_args(argv)
    if args.quick:
        args.budget, args.seeds = 40, 1
    prob = problem(args.corners)
    label = "extension, nominal + 9 corners" if args.corners else "paper's law, nominal plant"
    print(
        f"tuner_compare: {label}; budget {args.budget}, population {args.population}, "
        f"sigma0 {args.sigma0}, seeds 0..{args.seeds - 1}, load {os.getloadavg()[0]:.1f}"
    )
    head = f"{'seed':>4}  {'method':6}  {'best score':>10}  {'evals':>5}  {'s':>5}  "
    print(head + f"{'gen of best':>11}  nominal max error sine / square / 4 s, mm")
    scores: dict[str, list[float]] = {m: [] for m in tune.METHODS}
    for seed in range(args.seeds):
        for method in ("es", "cma"):
            t0 = time.perf_counter()
            r = tune.tune(
                **prob,
                budget=args.budget,
                population=args.population,
                sigma0=args.sigma0,
                seed=seed,
                method=method,
                workers=args.workers,
                progress=False,
            )
            wall = time.perf_counter() - t0
            scores[method].append(r.score)
            gen = r.history.index(r.score)
            print(
                f"{seed:>4}  {method:6}  {r.score:>10.3f}  {r.evaluations:>5}  {wall:>5.1f}  "
                f"{gen:>11}  {nominal_mm(r.cases)}",
                flush=True,
            )
    print()
    for method in ("es", "cma"):
        v = scores[method]
        wins = sum(
            1
            for a, b in zip(v, scores["cma" if method == "es" else "es"])
            if a < b  # strictly lower score
        )
        print(
            f"{method:6} mean {statistics.fmean(v):.3f}  median {statistics.median(v):.3f}  "
            f"best {min(v):.3f}  lower score on {wins}/{len(v)} seeds  "
            f"meets all figures (score <= 1) on {sum(s <= 1 for s in v)}/{len(v)}"
        )
    print("\nreference points (same objective):")
    refs = [("start", prob["base"])]
    refs += [(p, pneumri.DscGains.preset(p)) for p in ("tuned-paper-law", "paper-table1")]
    for name, gains in refs:
        s, cases = tune.evaluate(
            gains,
            plants=prob["plants"],
            robust_factor=prob["robust_factor"],
            workers=args.workers,
        )
        print(f"  {name:16} score {s:8.3f}  nominal max error {nominal_mm(cases)} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
