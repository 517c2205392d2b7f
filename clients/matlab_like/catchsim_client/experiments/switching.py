"""Chapter 4: the perception-action trade-off, start and switch samples.

``catchsim experiment switching --out results/switching [--quick]``: the classical
method's start sample m (flight samples before the arm moves) and the anticipation
method's switch sample k (flight samples before the classical fit replaces the network's
prediction), each swept over 3 to 30 samples at 40 dB; the fused method (unless ``--no-fused``) has
no switch and runs once, its row repeated at every sample count (``trials.csv`` holds it
once, with ``samples = any``). Writes ``switching.{csv,md}``,
``switching.png``, ``trials.csv`` (per trial and method), ``config.json``.
"""

from __future__ import annotations

import argparse
from typing import Any

from catchsim_client.control.strategies import AnticipationStrategy, ClassicalStrategy, Strategy
from catchsim_client.experiments.figures import plot_lines
from catchsim_client.experiments.fused_method import add_fused_argument, fused_strategy
from catchsim_client.experiments.kinematic_trials import FNNRelease
from catchsim_client.experiments.study import begin, finish, run_methods
from catchsim_client.experiments.study_config import add_common_arguments

FUSED = "fused (no switch)"
"""The fused method has no switch sample; it runs once and its row repeats per sample."""

SAMPLES = (3, 5, 10, 15, 20, 30)
QUICK_SAMPLES = (3, 10, 30)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment switching``."""
    add_common_arguments(parser)
    add_fused_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Success of classical against m and of anticipation against k."""
    study = begin(args, "switching")
    out, cfg, data = study.out, study.cfg, study.data
    training = study.training()
    model = training.model
    rows: list[dict[str, Any]] = []
    log: list[dict[str, Any]] = []
    samples = QUICK_SAMPLES if cfg.quick else SAMPLES
    for n in samples:
        strategies: dict[str, Strategy] = {
            "classical (start m)": ClassicalStrategy(n),
            "anticipation (switch k)": AnticipationStrategy(FNNRelease(model), n, start_on=cfg.L),
        }
        rows += run_methods(data.trials, cfg, strategies, log, samples=n)
    if args.fused:
        fused: dict[str, Strategy] = {FUSED: fused_strategy(training, data, cfg, study.cache)}
        (row,) = run_methods(data.trials, cfg, fused, log, samples="any")
        # No switch to sweep: one run, drawn as a level line across the swept samples.
        rows += [{**row, "samples": n} for n in samples]
    plot_lines(rows, "samples", out / "switching.png", "flight samples (m or k)")
    return finish(
        out, "switching", "Success against start sample m / switch k", rows, study.start, log
    )
