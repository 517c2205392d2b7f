"""Studies and the cross-validation sweep on a local Ray instance (``ray.init(num_cpus=2)``):
the same results as local servers and the process pool. Skipped without the optional
``cluster`` extra."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

ray = pytest.importorskip(
    "ray", reason="Ray (the optional 'cluster' extra) is not installed: pip install .[cluster]"
)


@pytest.fixture(scope="module")
def local_ray() -> Iterator[Any]:
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_trials_on_ray_actors_give_the_same_rows_as_a_local_server(local_ray: Any) -> None:
    from catchsim_client.control.strategies import OraclePredictor
    from catchsim_client.experiments.catch6 import SCENE, ServerRun, trial_rows, trial_seeds
    from catchsim_client.experiments.catch6_trial import Catch6Trial, Catch6Worker
    from catchsim_client.experiments.ray_shards import ray_openers
    from catchsim_client.experiments.shards import (
        ServerSpec,
        client_opener,
        embedded_servers,
        gather,
    )
    from catchsim_server.scene import load_scene

    worker = Catch6Worker({"oracle": OraclePredictor()}, load_scene(SCENE))
    trials = [Catch6Trial("oracle", s, count_reachable=True) for s in trial_seeds(0, 6)]
    ideal = ("--camera", "ideal")
    with embedded_servers(1, SCENE, extra_args=ideal) as (server,):
        local = gather(trials, [client_opener(worker, [server.zenoh_endpoint])])
    # the address is unused: Ray is already initialised in this process
    with ray_openers("auto", None, ServerSpec(SCENE, 0, ideal), worker, len(trials)) as openers:
        assert len(openers) == 2  # one actor per CPU of the instance
        on_ray = gather(trials, openers)

    def per_throw(logs: list) -> list[str]:
        rows = trial_rows({"ideal": ServerRun({"oracle": logs}, 1.0, 0.0)})
        timing = ("client_step_ms", "step_call_ms")
        return [repr({k: v for k, v in r.items() if k not in timing}) for r in rows]

    assert all(log.flight_reachable >= 0 for log in on_ray)
    assert per_throw(on_ray) == per_throw(local)


def test_run_mccv_on_ray_matches_the_process_pool(local_ray: Any) -> None:
    from catchsim_client.predictors.mccv import run_mccv

    rng = np.random.default_rng(3)
    Y = np.column_stack([rng.uniform(2, 3, (90, 3)), rng.uniform(-5, 1, (90, 3))])
    t = np.arange(4)[None, :, None] * 0.01
    pos = Y[:, None, :3] - Y[:, None, 3:] * (0.2 - t)
    X = np.concatenate([pos, np.broadcast_to(Y[:, None, 3:], pos.shape)], axis=2)
    X = X + rng.normal(0, 1e-3, X.shape)
    kw: dict[str, Any] = {"neurons": [2, 3, 4], "folds": 3, "max_iter": 100, "threads": 1}
    pool = run_mccv(X[:60], Y[:60], X[60:], Y[60:], "two", workers=2, **kw)
    on_ray = run_mccv(X[:60], Y[:60], X[60:], Y[60:], "two", ray="auto", **kw)
    np.testing.assert_array_equal(on_ray.val_mse, pool.val_mse)
    np.testing.assert_array_equal(on_ray.epochs, pool.epochs)
    np.testing.assert_array_equal(on_ray.test_rmse, pool.test_rmse)
    assert on_ray.best_layout == pool.best_layout
    assert on_ray.val_mse.min() > 0  # trained, not empty
