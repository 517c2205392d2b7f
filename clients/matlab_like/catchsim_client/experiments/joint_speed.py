"""Chapter 4: the effect of the maximum joint velocity on catching success.

``catchsim experiment joint_speed --out results/joint_speed [--quick]``: the same trials
(40 dB) with every joint limited to 1 to 6 rad/s, for the three methods and the fused one
(unless ``--no-fused``). Writes
``joint_speed.{csv,md}``, ``joint_speed.png``, ``trials.csv`` (per trial and method),
``config.json``.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

from catchsim_client.control.strategies import Strategy
from catchsim_client.experiments.figures import plot_lines
from catchsim_client.experiments.fused_method import add_fused_argument, fused_strategy
from catchsim_client.experiments.study import begin, finish, run_methods, standard_strategies
from catchsim_client.experiments.study_config import add_common_arguments

SPEEDS = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0)
QUICK_SPEEDS = (1.0, 3.0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment joint_speed``."""
    add_common_arguments(parser)
    add_fused_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Success of the three methods at each joint speed limit."""
    study = begin(args, "joint_speed")
    out, cfg, data = study.out, study.cfg, study.data
    training = study.training()
    fused = fused_strategy(training, data, cfg, study.cache) if args.fused else None
    rows: list[dict[str, Any]] = []
    log: list[dict[str, Any]] = []
    for qdot in QUICK_SPEEDS if cfg.quick else SPEEDS:
        c = replace(cfg, qdot_max=qdot)
        strategies: dict[str, Strategy] = dict(standard_strategies(c, training.model))
        if fused is not None:
            strategies["fused"] = fused
        rows += run_methods(data.trials, c, strategies, log, qdot_max=qdot)
    plot_lines(rows, "qdot_max", out / "joint_speed.png", "joint speed limit (rad/s)")
    return finish(out, "joint_speed", "Success against joint speed limit", rows, study.start, log)
