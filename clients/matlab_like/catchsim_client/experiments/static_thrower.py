"""Chapter 4: generalisation with a static thrower.

``catchsim experiment static_thrower --out results/static_thrower [--quick]``: a thrower
who always stands at the same spot (3.5 m in front, on the robot's axis; release height,
speed and aim still vary) against the varied thrower of the other studies (3 to 4 m,
+-0.5 m sideways). A network trained on each; test errors of both on both test sets, and
catching success of both on the static trials and of the static network on the varied
trials (does a network that saw one thrower position generalise?). The static network
uses the layouts the varied data's sweep chose. Writes ``static_thrower.{csv,md}``,
``trials.csv`` (per trial and method), ``config.json``.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

from catchsim_client.control.strategies import AnticipationStrategy, Strategy
from catchsim_client.dataset import anticipation_arrays
from catchsim_client.experiments.cache import cached_training
from catchsim_client.experiments.kinematic_trials import FNNRelease
from catchsim_client.experiments.study import (
    begin,
    finish,
    load_study,
    run_methods,
    standard_strategies,
)
from catchsim_client.experiments.study_config import add_common_arguments
from catchsim_client.predictors.mccv import release_errors

STATIC = {"distance": (3.5, 3.5), "lateral": (0.0, 0.0)}
"""The static thrower's position, m."""
SEED_OFFSET = 100
"""Keeps the static thrower's datasets apart from the varied ones."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment static_thrower``."""
    add_common_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Train on each thrower, test on both, catch on both."""
    study = begin(args, "static_thrower")
    out, cache, cfg, varied = study.out, study.cache, study.cfg, study.data
    static_cfg = replace(cfg, seed=cfg.seed + SEED_OFFSET)
    static_dist = varied.dist.model_copy(update=STATIC)
    static = load_study(static_cfg, cache, static_dist, f"{varied.source} + {STATIC}")
    models = {"varied": study.training()}
    sweep = {**cfg.sweep(), "neurons": tuple(sorted(set(models["varied"].best_layout.values())))}
    models["static"] = cached_training(
        cache,
        static.cv,
        static.test,
        "two",
        cfg.L,
        sweep,
        cfg.train_workers,
        selection=cfg.selection,
    )
    base = standard_strategies(cfg, models["varied"].model)
    strategies: dict[str, Strategy] = {
        "classical": base["classical"],
        **{
            f"anticipation ({name} net)": AnticipationStrategy(
                FNNRelease(training.model), cfg.switch_k, cfg.L
            )
            for name, training in models.items()
        },
        "oracle": base["oracle"],
    }
    rows = []
    log: list[dict[str, Any]] = []
    for thrower, data in (("static", static), ("varied", varied)):
        X, Y = anticipation_arrays(data.test, cfg.L)
        for row in run_methods(data.trials, cfg, strategies, log, thrower=thrower):
            trained = row["method"].partition("(")[2].partition(" net")[0]
            if trained:
                errors = release_errors(models[trained].model.predict(X), Y)
                row["position_error_m"] = errors["position_error"]
                row["velocity_error_mps"] = errors["velocity_error"]
            rows.append(row)
    return finish(out, "static_thrower", "Static against varied thrower", rows, study.start, log)
