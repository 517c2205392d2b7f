"""Environment steps per second of ``Catch-v0``: one environment, and make_vec over 2 and 4.

Each sub-environment has its own embedded ``catchsim-server`` (one process each), so a
vector of K environments is K servers plus, in async mode, K worker processes: on a
2-core machine more than two cannot all run at once. The actions hold the arm at its
current posture (a random action would make episodes end at once or never differently
from run to run); episodes end on the throw's catch or floor event and reset
automatically. Rates count sub-environment steps (K per vector step), wall time.

    .venv/bin/python benchmarks/env_steps.py [--steps 1000] [--vec 2,4]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
from machine import cpu_name

import catchsim_client.envs  # noqa: F401  (registers catchsim/Catch-v0)


def single(steps: int) -> tuple[float, float, float]:
    """One environment: steps per second with resets, without, and the median reset (s)."""
    env = gym.make("catchsim/Catch-v0")
    try:
        obs, _ = env.reset(seed=0)
        hold = obs["joint_position"]
        episode, resets, step_s = 0, [], 0.0
        tic = time.perf_counter()
        for _ in range(steps):
            t0 = time.perf_counter()
            obs, _, terminated, truncated, _ = env.step(hold)
            step_s += time.perf_counter() - t0
            if terminated or truncated:
                episode += 1
                t0 = time.perf_counter()
                obs, _ = env.reset(seed=episode)
                resets.append(time.perf_counter() - t0)
                hold = obs["joint_position"]
        wall = time.perf_counter() - tic
        return steps / wall, steps / step_s, float(np.median(resets)) if resets else float("nan")
    finally:
        env.close()


def vector(k: int, mode: str, steps: int) -> float:
    """Sub-environment steps per second of make_vec with ``k`` environments."""
    kwargs: dict[str, Any] = {"vector_kwargs": {"context": "spawn"}} if mode == "async" else {}
    envs = gym.make_vec("catchsim/Catch-v0", num_envs=k, vectorization_mode=mode, **kwargs)
    try:
        obs, _ = envs.reset(seed=list(range(k)))
        tic = time.perf_counter()
        for _ in range(steps // k):
            # autoreset: a finished sub-environment's next step resets it
            obs, *_ = envs.step(np.asarray(obs["joint_position"]))
        return (steps // k) * k / (time.perf_counter() - tic)
    finally:
        envs.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="sub-environment steps per row")
    parser.add_argument("--vec", default="2,4", help="comma-separated vector sizes")
    args = parser.parse_args()
    rate, no_reset, reset_s = single(args.steps)
    rows = [("single", 1, rate)]
    for k in (int(v) for v in args.vec.split(",") if v.strip()):
        for mode in ("sync", "async"):
            rows.append((f"make_vec {mode}", k, vector(k, mode, args.steps)))
    print(f"Catch-v0 steps per second ({cpu_name()}), {args.steps} steps per row")
    print()
    print("| form | sub-environments | env steps/s | x single | x real time (100 Hz) |")
    print("|---|---|---|---|---|")
    base = rows[0][2]
    for form, k, rate in rows:
        print(f"| {form} | {k} | {rate:.0f} | {rate / base:.2f} | {rate / 100:.1f} |")
    print()
    print(
        f"single, steps alone (resets not counted): {no_reset:.0f} steps/s; "
        f"median reset (reset, start, idle steps, throw): {reset_s * 1e3:.0f} ms"
    )


if __name__ == "__main__":
    main()
