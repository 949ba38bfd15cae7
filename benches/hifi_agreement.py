"""Closed-loop agreement of two builds of the high-fidelity plant (issue 25).

    PYTHONPATH=<old build> python benches/hifi_agreement.py --dump old.npz
    PYTHONPATH=<new build> python benches/hifi_agreement.py --dump new.npz
    python benches/hifi_agreement.py --compare old.npz new.npz

The runs: the paper's three references (``sine``, ``smooth-square``, ``periodic-4s``) x the
three controllers on the high-fidelity plant with its default options (sensor noise on, seeded:
the same noise in both builds), 10 s each, traces recorded. ``--hifi`` and ``--integrator``
(JSON) change the plant for a converged reference, e.g. ``--hifi '{"n_segments": 40}'
--integrator '["rk4-adaptive", 0.5, 1, 100000]'``. ``--compare`` prints, for each run, the
largest position difference (um) and the RMS difference of ``p_a`` (kPa), against the
tolerances of issue 25 (20 um, 2 kPa), and exits 1 if one is exceeded.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

REFERENCES = ("sine", "smooth-square", "periodic-4s")
X_TOL_UM = 20.0
PA_TOL_KPA = 2.0


def dump(path: str, hifi: dict | None, integrator) -> None:
    import pneumri

    out = {}
    for ref in REFERENCES:
        for ctrl in pneumri.CONTROLLER_NAMES:
            r = pneumri.simulate(
                ref, controller=ctrl, plant="high-fidelity", hifi=hifi, integrator=integrator
            )
            out[f"{ref}/{ctrl}/x"] = np.asarray(r.x)
            out[f"{ref}/{ctrl}/p_a"] = np.asarray(r.p_a)
    np.savez(path, **out)
    print(f"{len(out) // 2} runs written to {path} (pneumri from {pneumri.__file__})")


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    worst_x = worst_p = 0.0
    print(f"{'run':36s} {'max |dx| um':>12s} {'rms dp_a kPa':>13s}")
    for key in sorted(k[:-2] for k in a.files if k.endswith("/x")):
        dx = np.max(np.abs(a[key + "/x"] - b[key + "/x"])) * 1e6
        dp = np.sqrt(np.mean((a[key + "/p_a"] - b[key + "/p_a"]) ** 2)) / 1e3
        worst_x, worst_p = max(worst_x, dx), max(worst_p, dp)
        print(f"{key:36s} {dx:12.3g} {dp:13.3g}")
    ok = worst_x <= X_TOL_UM and worst_p <= PA_TOL_KPA
    print(
        f"worst: {worst_x:.3g} um (tolerance {X_TOL_UM:g}), {worst_p:.3g} kPa RMS "
        f"(tolerance {PA_TOL_KPA:g}): {'within' if ok else 'OUTSIDE'} the tolerance"
    )
    return 0 if ok else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dump", metavar="NPZ")
    ap.add_argument("--compare", nargs=2, metavar="NPZ")
    ap.add_argument("--hifi", type=json.loads, default=None)
    ap.add_argument("--integrator", type=json.loads, default=None)
    args = ap.parse_args()
    if args.dump:
        integ = tuple(args.integrator) if isinstance(args.integrator, list) else args.integrator
        dump(args.dump, args.hifi, integ)
    if args.compare:
        return compare(*args.compare)
    if not (args.dump or args.compare):
        ap.error("give --dump or --compare")
    return 0


if __name__ == "__main__":
    sys.exit(main())
