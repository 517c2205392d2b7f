"""Per-step cost of the 6-DOF catch over zenoh, with the scene's rendered camera.

Runs ``--throws`` throws per method (classical and oracle: no network to train) on an
embedded ``catch_6dof`` server and prints, per control step, the client's time (strategy,
catch-point choice, DMP; without the ``solve_ik`` round trips, shown apart), the ``step``
round trip, and the throughput in throws per minute, with the CPU in the header.

    python benchmarks/catch6.py [--throws 10]
"""

from __future__ import annotations

import argparse
import os
import time

from catchsim_client.control.strategies import ClassicalStrategy, OraclePredictor
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.experiments.catch6 import (
    SCENE,
    ServerRun,
    cpu_name,
    run_server,
    timing_rows,
    trial_seeds,
)
from catchsim_client.experiments.catch6_trial import Catch6Worker
from catchsim_client.experiments.shards import client_opener
from catchsim_client.experiments.tables import markdown_table
from catchsim_server.scene import load_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--throws", type=int, default=10, help="throws per method")
    args = parser.parse_args()
    scene = load_scene(SCENE)
    methods = {"classical": ClassicalStrategy(5), "oracle": OraclePredictor()}
    seeds = trial_seeds(0, args.throws)
    worker = Catch6Worker(methods, scene)
    with EmbeddedServer(SCENE, seed=0) as server:
        tic = time.perf_counter()
        logs = run_server(
            [client_opener(worker, [server.zenoh_endpoint])], list(methods), seeds, "camera"
        )
        run = ServerRun(logs, time.perf_counter() - tic, 0.0)
    rows = timing_rows({"camera": run})
    print(f"## 6-DOF catch per control step ({cpu_name()}, {os.cpu_count()} logical cores)\n")
    print(markdown_table(rows, list(rows[0])))


if __name__ == "__main__":
    main()
