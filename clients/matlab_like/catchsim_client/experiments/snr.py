"""Chapter 4: robustness to sensor noise, catching success against the trials' SNR.

``catchsim experiment snr --out results/snr [--quick]``: the network is trained on the
usual 35 to 45 dB data; the catching trials are drawn at 20, 30, 40, 50 and 60 dB (the same
throws, only the noise differs); the fused method (unless ``--no-fused``) takes the
trials' SNR as its tracker noise model. The oracle reads the true flight, so it does not depend
on the SNR and runs once. Writes ``snr.{csv,md}``, ``snr.png``, ``trials.csv`` (per trial
and method), ``config.json``.
"""

from __future__ import annotations

import argparse
from typing import Any

from catchsim_client.control.strategies import Strategy
from catchsim_client.experiments.figures import plot_lines
from catchsim_client.experiments.fused_method import add_fused_argument, fused_strategy
from catchsim_client.experiments.study import (
    begin,
    finish,
    load_study,
    run_methods,
    standard_strategies,
)
from catchsim_client.experiments.study_config import add_common_arguments

LEVELS_DB = (20.0, 30.0, 40.0, 50.0, 60.0)
QUICK_LEVELS_DB = (20.0, 40.0, 60.0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment snr``."""
    add_common_arguments(parser)
    add_fused_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Success of classical and anticipation at each SNR, the oracle once."""
    study = begin(args, "snr")
    out, cache, cfg, base = study.out, study.cache, study.cfg, study.data
    training = study.training()
    strategies = standard_strategies(cfg, training.model)
    rows: list[dict[str, Any]] = []
    log: list[dict[str, Any]] = []
    for snr in QUICK_LEVELS_DB if cfg.quick else LEVELS_DB:
        data = load_study(cfg, cache, base.dist, base.source, catch_snr_db=snr)
        methods: dict[str, Strategy] = {k: v for k, v in strategies.items() if k != "oracle"}
        if args.fused:
            # The tracker's noise model at the trials' SNR: the fused filter's R.
            methods["fused"] = fused_strategy(training, base, cfg, cache, snr_db=snr)
        rows += run_methods(data.trials, cfg, methods, log, snr_db=snr)
    oracle = run_methods(base.trials, cfg, {"oracle": strategies["oracle"]}, log, snr_db="any")
    plot_lines(rows, "snr_db", out / "snr.png", "trial SNR (dB)")
    return finish(out, "snr", "Success against sensor SNR", rows + oracle, study.start, log)
