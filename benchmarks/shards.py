"""Throughput of the 6-DOF study sharded over 1, 2 and 4 local servers, and over Ray.

Runs the same trials (classical and oracle, ``--throws`` each: no network to train) on
``N`` embedded ``catch_6dof`` servers (the scene's rendered camera) for each ``N`` of
``--servers``, and prints throws per minute, the efficiency against one server
(``rate_N / (N rate_1)``) and, when Ray is installed, the same trials on Ray actors
(``ray.init(num_cpus=2)``): the Ray path's extra time per trial against local servers
of the same number. Server start-up is timed apart, not in the rates. Every run's
per-throw results are checked equal to the one-server run's.

    python benchmarks/shards.py [--throws 8] [--servers 1,2,4]
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from typing import Any

from catchsim_client.control.strategies import ClassicalStrategy, OraclePredictor
from catchsim_client.experiments.catch6 import SCENE, cpu_name, trial_seeds
from catchsim_client.experiments.catch6_trial import Catch6Log, Catch6Trial, Catch6Worker
from catchsim_client.experiments.shards import (
    Opener,
    ServerSpec,
    client_opener,
    embedded_servers,
    gather,
)
from catchsim_client.experiments.tables import markdown_table
from catchsim_server.scene import load_scene


def _outcomes(logs: Sequence[Catch6Log]) -> list[tuple[Any, ...]]:
    return [(g.seed, g.outcome, g.event_time, g.closest_approach()) for g in logs]


def _timed(trials: list[Catch6Trial], openers: Sequence[Opener]) -> tuple[list[Catch6Log], float]:
    tic = time.perf_counter()
    logs = gather(trials, openers)
    return logs, time.perf_counter() - tic


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--throws", type=int, default=8, help="throws per method")
    parser.add_argument("--servers", default="1,2,4", help="server counts (default 1,2,4)")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray rows")
    args = parser.parse_args()
    worker = Catch6Worker(
        {"classical": ClassicalStrategy(5), "oracle": OraclePredictor()}, load_scene(SCENE)
    )
    seeds = trial_seeds(0, args.throws)
    trials = [Catch6Trial(m, s) for m in ("classical", "oracle") for s in seeds]
    rows: list[dict[str, Any]] = []
    reference: list[tuple[Any, ...]] | None = None
    walls: dict[int, float] = {}
    for n in (int(v) for v in args.servers.split(",")):
        tic = time.perf_counter()
        with embedded_servers(n, SCENE) as servers:
            startup = time.perf_counter() - tic
            logs, wall = _timed(
                trials, [client_opener(worker, [s.zenoh_endpoint]) for s in servers]
            )
        reference = reference or _outcomes(logs)
        assert _outcomes(logs) == reference, f"{n} servers changed the results"
        walls[n] = wall
        rate = 60 * len(trials) / wall
        rate_1 = 60 * len(trials) / walls[min(walls)] / min(walls)
        rows.append(
            {
                "path": "local",
                "servers": n,
                "throws": len(trials),
                "wall_s": wall,
                "throws_per_min": rate,
                "efficiency": rate / (n * rate_1),
                "startup_s": startup,
                "extra_s_per_trial": 0.0,
            }
        )
    if not args.no_ray:
        rows += _ray_rows(trials, worker, walls, reference)
    cpu = f"{cpu_name()}, {os.cpu_count()} logical cores"
    print(f"## 6-DOF study sharded over servers ({cpu})\n")
    print(markdown_table(rows, list(rows[0])))


def _ray_rows(
    trials: list[Catch6Trial],
    worker: Catch6Worker,
    walls: dict[int, float],
    reference: list[tuple[Any, ...]] | None,
) -> list[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        print("Ray is not installed (pip install .[cluster]): no Ray rows")
        return []
    from catchsim_client.experiments.ray_shards import ray_openers

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        tic = time.perf_counter()
        with ray_openers("local", None, ServerSpec(SCENE), worker, len(trials)) as openers:
            n = len(openers)
            # the actors start their servers on first use: one call each outside the timing
            gather(trials[:n], openers)
            startup = time.perf_counter() - tic
            logs, wall = _timed(trials, openers)
    finally:
        ray.shutdown()
    assert _outcomes(logs) == reference, "Ray changed the results"
    rate = 60 * len(trials) / wall
    rate_1 = 60 * len(trials) / walls[min(walls)] / min(walls)
    local = walls.get(n)
    return [
        {
            "path": "ray",
            "servers": n,
            "throws": len(trials),
            "wall_s": wall,
            "throws_per_min": rate,
            "efficiency": rate / (n * rate_1),
            "startup_s": startup,
            "extra_s_per_trial": float("nan") if local is None else (wall - local) / len(trials),
        }
    ]


if __name__ == "__main__":
    main()
