"""Sweep throughput: metrics-only 10 s ``sine`` runs through ``pneumri.sweep``.

Prints (no assertions, never fails on timing):

1. the time of a ``--runs`` (default 10,000) run local sweep (``workers=None``: every
   core), its runs per second and runs per second per core;
2. on a ``--dask-runs`` (default 2,000) run sweep, best of ``--repeat`` (default 3), the
   paths taken round robin in one process: the pure Rust batch (``_core.simulate_many`` on
   prebuilt specs, the floor), one ``pneumri.simulate_many`` call, the local sweep, and
   the same sweep on a Dask ``LocalCluster`` (one process per core, one thread each,
   ``workers=1`` per chunk), with its overhead against the local sweep in wall and CPU
   time; cluster start-up is reported apart.

Other work on the machine slows every figure: the load average is printed before and
after, and CPU seconds beside wall seconds.

Usage: ``python benches/sweep_bench.py [--runs N] [--dask-runs N] [--repeat N]
[--chunk-size N] [--no-dask]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import pneumri
from pneumri import _api, _core


def _build() -> str:
    from pneumri.sweep import build_id

    return build_id()


def space(n: int) -> dict:
    """``n`` distinct runs: the true viscous friction b swept over [5, 15] N s/m."""
    return {"b": np.linspace(5.0, 15.0, n).tolist()}


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def cpu_tree() -> float:
    """CPU seconds used so far by this process and its children (Dask workers)."""
    try:
        import psutil
    except ImportError:
        return time.process_time()
    me = psutil.Process()
    total = 0.0
    for proc in [me, *me.children(recursive=True)]:
        try:
            t = proc.cpu_times()
        except psutil.Error:
            continue
        total += t.user + t.system
    return total


def busy_cpu() -> float:
    """CPU seconds the whole machine has been busy (every process), or NaN."""
    try:
        import psutil
    except ImportError:
        return float("nan")
    t = psutil.cpu_times()
    return sum(t) - t.idle - getattr(t, "iowait", 0.0)


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min)"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--dask-runs", type=int, default=2_000)
    ap.add_argument("--chunk-size", type=int, default=None)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of [2] (best is shown)")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    kw = {"reference": "sine", "duration": 10.0, "progress": False, "chunk_size": args.chunk_size}
    print(f"machine: {platform.machine()}, {cores} cores, Python {platform.python_version()}")
    print(f"runs: sine, 10 s (10,000 control steps), metrics only, chunk_size {args.chunk_size}")

    print(f"pneumri build {_build()}")
    print(f"before: {load()} (other work on the machine slows every figure)")

    cpu0, busy0 = time.process_time(), busy_cpu()
    t, df = timed(lambda: pneumri.sweep(space(args.runs), **kw))
    cpu, busy = time.process_time() - cpu0, busy_cpu() - busy0
    assert df["error"].isna().all()
    print(f"\n[1] local sweep of {args.runs} runs: {t:.1f} s wall, {cpu:.1f} s CPU")
    print(f"    {args.runs / t:.1f} runs/s, {args.runs / t / cores:.1f} runs/s per core (wall)")
    print(f"    {args.runs / cpu:.1f} runs per CPU second ({cpu / args.runs * 1e3:.2f} ms a run)")
    print(f"    other processes' CPU meanwhile: {busy - cpu:.1f} s (0 on a quiet machine)")
    print(f"    after: {load()}")

    n = args.dask_runs
    runs = [
        {"reference": "sine", "params": pneumri.PlantParams(b=b), "duration": 10.0, "record": False}
        for b in space(n)["b"]
    ]
    specs = [_api.run_spec(**r)[0] for r in runs]
    paths = {
        "pure Rust batch (prebuilt specs)": lambda: _core.simulate_many(specs, None),
        "pneumri.simulate_many (one call)": lambda: pneumri.simulate_many(runs),
        "sweep, local": lambda: pneumri.sweep(space(n), **kw),
    }
    cluster = client = None
    t_start = float("nan")
    if not args.no_dask:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            print("(distributed not installed: no Dask figures)")
        else:
            t_start, cluster = timed(
                lambda: LocalCluster(
                    n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None
                )
            )
            client = Client(cluster)
            ex = client.get_executor()
            # A tiny sweep first, so that the workers have imported pneumri.
            pneumri.sweep(
                {"b": [1.0]}, reference="sine", duration=0.01, executor=ex, progress=False
            )
            paths["sweep, Dask LocalCluster"] = lambda: pneumri.sweep(
                space(n), executor=ex, workers=1, **kw
            )
    # Round robin over the paths, best of --repeat each: other load hits all alike.
    best: dict[str, tuple[float, float, float]] = {}
    tables = {}
    for _ in range(args.repeat):
        for name, fn in paths.items():
            c0, b0 = cpu_tree(), busy_cpu()
            t, res = timed(fn)
            c = cpu_tree() - c0
            other = busy_cpu() - b0 - c
            if name not in best or t < best[name][0]:
                best[name] = (t, c, other)
            if name.startswith("sweep"):
                tables[name] = res
    print(f"\n[2] {n} runs, best of {args.repeat}")
    t_rust, t_local = best["pure Rust batch (prebuilt specs)"][0], best["sweep, local"][0]
    print(f"    {'':34s} {'wall':>9s}  {'rate':>12s}  {'CPU':>8s}  {'others':>8s}")
    for name, (t, c, other) in best.items():
        base, against = (t_local, "local sweep") if "Dask" in name else (t_rust, "Rust")
        vs = "" if t is t_rust else f"   {100 * (t / base - 1):+5.1f} % vs {against}"
        print(f"    {name:34s} {t:7.2f} s  {n / t:7.1f} runs/s  {c:6.1f} s  {other:6.1f} s{vs}")
    if client is not None:
        dask, local = tables["sweep, Dask LocalCluster"], tables["sweep, local"]
        c_dask, c_local = best["sweep, Dask LocalCluster"][1], best["sweep, local"][1]
        print(f"    identical tables, Dask and local: {dask.equals(local)}")
        print(
            f"    CPU time of the Dask path (client, scheduler, workers) against local: "
            f"{100 * (c_dask / c_local - 1):+.1f} %"
        )
        print(f"    Dask cluster start-up ({cores} worker processes): {t_start:.2f} s, not counted")
        client.close()
        cluster.close()
    print(f"    after: {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
