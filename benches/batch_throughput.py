"""Batch throughput of ``simulate_many`` (issue 25): metrics-only 10 s ``sine`` runs of the
default controller on the lumped and the high-fidelity plant, on one and on two workers.

    python benches/batch_throughput.py                       # 10000 lumped, 1000 hifi
    python benches/batch_throughput.py --lumped 2000 --hifi 200 --rounds 2
    python benches/batch_throughput.py --lumped 2000 --hifi 200 --rounds 3 --control

Each batch varies the viscous friction ``b`` over the runs (so no two runs are equal) and is
timed on 1 and 2 workers alternately, ``--rounds`` times; the results of the two worker
counts are checked to be identical (determinism). Prints wall times, runs/s and the
speed-up of two workers over one, and beside them the process's CPU time per run and the
cores it got (CPU time over wall time): on a shared machine two workers are only as fast
as the cores the scheduler gives the process (with the kernel's autogroup scheduling, a
session's threads share one session's share of the CPU whatever their number), while an
unchanged CPU time per run shows that the runs do not slow each other down. It never
asserts timings.

``--control`` adds, in every round, the machine's own two-core speed-up: the batch split
in two halves run by two separate processes at once (one worker each; nothing in memory
shared, no lock possible between them), timed beside the one-worker and two-worker runs
of the same round. Two workers can be no faster than that; on a machine whose second
core is not free (a VM's vCPU on a busy host) both fall short of 2x together.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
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


def halves_in_two_processes(n: int, plant: str) -> float:
    """Wall time of two processes running the two halves of the batch at once, s (from
    the start of both to the end of the later; their imports are timed out: each child
    waits for a line on stdin before it runs)."""
    cmd = [sys.executable, __file__, "--child", plant]
    children = [
        subprocess.Popen(
            [*cmd, str(lo), str(hi), str(n)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for lo, hi in ((0, n // 2), (n // 2, n))
    ]
    for c in children:  # ready: imported
        c.stdout.readline()
    t0 = time.perf_counter()
    for c in children:
        c.stdin.write("go\n")
        c.stdin.flush()
    for c in children:
        c.communicate()
    return time.perf_counter() - t0


def child(plant: str, lo: int, hi: int, n: int) -> None:
    runs = batch(n, plant)[lo:hi]
    print("ready", flush=True)
    sys.stdin.readline()
    pneumri.simulate_many(runs, workers=1)


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        plant, lo, hi, n = sys.argv[2], *map(int, sys.argv[3:6])
        child(plant, lo, hi, n)
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lumped", type=int, default=10_000)
    ap.add_argument("--hifi", type=int, default=1_000)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument(
        "--control",
        action="store_true",
        help="also time the batch as two halves in two separate processes",
    )
    args = ap.parse_args()
    print(f"pneumri from {pneumri.__file__}; load average {os.getloadavg()}")
    for plant, n in (("lumped", args.lumped), ("high-fidelity", args.hifi)):
        if n <= 0:
            continue
        runs = batch(n, plant)
        times: dict[int, list[float]] = {1: [], 2: []}
        cpu: dict[int, list[float]] = {1: [], 2: []}
        metrics = {}
        control: list[float] = []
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
            if args.control:
                control.append(halves_in_two_processes(n, plant))
                print(
                    f"  {plant}, two processes of {n // 2} runs at once: {control[-1]:.2f} s; "
                    f"this round's speed-ups over 1 worker: 2 workers "
                    f"{times[1][-1] / times[2][-1]:.2f}x, two processes "
                    f"{times[1][-1] / control[-1]:.2f}x"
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
        if control:
            ratios_w = [a / b for a, b in zip(times[1], times[2])]
            ratios_p = [a / b for a, b in zip(times[1], control)]
            print(
                f"{plant}: per round, in order, speed-up over 1 worker: 2 workers "
                f"{[round(r, 2) for r in ratios_w]}, two processes "
                f"{[round(r, 2) for r in ratios_p]} (medians "
                f"{statistics.median(ratios_w):.2f}x, {statistics.median(ratios_p):.2f}x)"
            )


if __name__ == "__main__":
    main()
