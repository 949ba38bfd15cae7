"""Environment steps per second of ``pneumri/Track-v0`` (``pneumri.gym``).

Prints (no assertions, never fails on timing), for each plant: one environment stepped
with random voltages through ``gymnasium.make`` (the default wrappers), the residual form
(the default controller stepped too), and ``gymnasium.make_vec(..., num_envs=N,
vectorization_mode="sync")`` (N environments per call; steps/s counts environment steps,
N per call). The load average is printed before and after: other work on the machine
slows every figure.

Usage: ``python benches/gym_bench.py [--steps N] [--num-envs N]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium
import numpy as np

import pneumri.gym  # noqa: F401  (registers pneumri/Track-v0)


def single(steps: int, **kwargs) -> float:
    env = gymnasium.make("pneumri/Track-v0", **kwargs)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(
        env.action_space.low, env.action_space.high, size=(steps, 1)
    )
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - t0)


def vector(steps: int, num_envs: int, **kwargs) -> float:
    venv = gymnasium.make_vec(
        "pneumri/Track-v0", num_envs=num_envs, vectorization_mode="sync", **kwargs
    )
    venv.reset(seed=0)
    calls = max(1, steps // num_envs)
    rng = np.random.default_rng(0)
    low, high = venv.single_action_space.low, venv.single_action_space.high
    actions = rng.uniform(low, high, size=(calls, num_envs, 1))
    t0 = time.perf_counter()
    for a in actions:
        venv.step(a)  # autoreset at an episode's end
    rate = calls * num_envs / (time.perf_counter() - t0)
    venv.close()
    return rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--num-envs", type=int, default=8)
    args = ap.parse_args()
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores")
    print(f"load average before: {os.getloadavg()}")
    for plant in ("lumped", "high-fidelity"):
        kw = {"plant": plant}
        print(f"{plant}:")
        print(f"  single env, voltage action:   {single(args.steps, **kw):9.0f} steps/s")
        rate = single(args.steps, residual=True, **kw)
        print(f"  single env, residual action:  {rate:9.0f} steps/s")
        rate = vector(args.steps, args.num_envs, **kw)
        print(f"  make_vec sync, {args.num_envs} envs:       {rate:9.0f} env steps/s")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
