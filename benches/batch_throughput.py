"""Batch throughput of ``simulate_many`` (issue 25): metrics-only 10 s ``sine`` runs of the
default controller on the lumped and the high-fidelity plant, on one and on two workers.

    python benches/batch_throughput.py                       # 10000 lumped, 1000 hifi
    python benches/batch_throughput.py --lumped 2000 --hifi 200 --rounds 2

Each batch varies the viscous friction ``b`` over the runs (so no two runs are equal) and is
timed on 1 and 2 workers alternately, ``--rounds`` times; the results of the two worker
counts are checked to be identical (determinism). Prints wall times, runs/s and the
speed-up of two workers over one, and beside them the process's CPU time per run and the
cores it got (CPU time over wall time): on a shared machine two workers are only as fast
as the cores the scheduler gives the process (with the kernel's autogroup scheduling, a
session's threads share one session's share of the CPU whatever their number), while an
unchanged CPU time per run shows that the runs do not slow each other down. It never
asserts timings.
"""

from __future__ import annotations

import argparse
import os
import time

import pneumri


def batch(n: int, plant: str) -> list[dict]:
    return [
        {
            "reference": "sine",
            "plant": plant,
            "record": False,
            "params": {"b": 5.0 + 10.0 * i / max(n - 1, 1)},
        }
        for i in range(n)
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lumped", type=int, default=10_000)
    ap.add_argument("--hifi", type=int, default=1_000)
    ap.add_argument("--rounds", type=int, default=1)
    args = ap.parse_args()
    print(f"pneumri from {pneumri.__file__}; load average {os.getloadavg()}")
    for plant, n in (("lumped", args.lumped), ("high-fidelity", args.hifi)):
        if n <= 0:
            continue
        runs = batch(n, plant)
        times: dict[int, list[float]] = {1: [], 2: []}
        cpu: dict[int, list[float]] = {1: [], 2: []}
        metrics = {}
        for _ in range(args.rounds):
            for workers in (2, 1):
                c0, t0 = time.process_time(), time.perf_counter()
                res = pneumri.simulate_many(runs, workers=workers)
                times[workers].append(time.perf_counter() - t0)
                cpu[workers].append(time.process_time() - c0)
                metrics[workers] = [r.metrics for r in res]
                print(
                    f"  {plant}, {workers} worker(s): {times[workers][-1]:.2f} s, CPU "
                    f"{cpu[workers][-1] / n * 1e3:.2f} ms per run, cores "
                    f"{cpu[workers][-1] / times[workers][-1]:.2f}; load {os.getloadavg()[0]:.2f}"
                )
        same = metrics[1] == metrics[2]
        t1, t2 = min(times[1]), min(times[2])
        print(
            f"{plant}: {n} runs, 1 worker {t1:.2f} s ({n / t1:.0f} runs/s), 2 workers "
            f"{t2:.2f} s ({n / t2:.0f} runs/s), speed-up {t1 / t2:.2f}x, results identical: "
            f"{same}; all times 1 worker {[round(t, 2) for t in times[1]]}, "
            f"2 workers {[round(t, 2) for t in times[2]]}; CPU per run 1 worker "
            f"{min(cpu[1]) / n * 1e3:.2f} ms, 2 workers {min(cpu[2]) / n * 1e3:.2f} ms; "
            f"load {os.getloadavg()[0]:.2f}"
        )


if __name__ == "__main__":
    main()
