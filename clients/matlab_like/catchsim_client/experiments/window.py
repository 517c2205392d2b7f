"""Chapter 4: 20 against 30 hand samples as the network's input.

``catchsim experiment window --out results/window [--quick]``: the two-network
cross-validation sweep with L = 20 and with L = 30 phase-A samples (the anticipation
method then starts 10 samples later), test errors and catching success at 40 dB. Writes
``window.{csv,md}``, ``trials.csv`` (per trial), ``config.json``.
"""

from __future__ import annotations

import argparse
from typing import Any

from catchsim_client.control.strategies import AnticipationStrategy
from catchsim_client.experiments.kinematic_trials import FNNRelease
from catchsim_client.experiments.study import begin, finish, run_methods
from catchsim_client.experiments.study_config import add_common_arguments

WINDOWS = (20, 30)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment window``."""
    add_common_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Release errors and anticipation success for each L."""
    study = begin(args, "window")
    out, cfg, data = study.out, study.cfg, study.data
    rows = []
    log: list[dict[str, Any]] = []
    for L in WINDOWS:
        training = study.training(L)
        strategy = AnticipationStrategy(FNNRelease(training.model), cfg.switch_k, L)
        row = run_methods(data.trials, cfg, {"anticipation": strategy}, log, L=L)[0]
        rows.append(
            {
                **row,
                "layout": ", ".join(f"{k} {v}" for k, v in training.best_layout.items()),
                "position_error_m": training.test_errors["position_error"],
                "velocity_error_mps": training.test_errors["velocity_error"],
            }
        )
    return finish(out, "window", "L = 20 against L = 30 hand samples", rows, study.start, log)
