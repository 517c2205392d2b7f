"""Chapter 4: robustness to sensor noise, catching success against the trials' SNR.

``catchsim experiment snr --out results/snr [--quick]``: the network is trained on the
usual 35 to 45 dB data; the catching trials are drawn at 20, 30, 40, 50 and 60 dB (the same
throws, only the noise differs). The oracle reads the true flight, so it does not depend
on the SNR and runs once. Writes ``snr.{csv,md}``, ``snr.png``, ``trials.csv`` (per trial
and method), ``config.json``.
"""

from __future__ import annotations

import argparse
from typing import Any

from catchsim_client.experiments import common

LEVELS_DB = (20.0, 30.0, 40.0, 50.0, 60.0)
QUICK_LEVELS_DB = (20.0, 40.0, 60.0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment snr``."""
    common.add_common_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Success of classical and anticipation at each SNR, the oracle once."""
    study = common.begin(args)
    out, cache, cfg, base = study.out, study.cache, study.cfg, study.data
    model = study.training().model
    strategies = common.standard_strategies(cfg, model)
    rows: list[dict[str, Any]] = []
    log: list[dict[str, Any]] = []
    for snr in QUICK_LEVELS_DB if cfg.quick else LEVELS_DB:
        data = common.load_study(cfg, cache, base.dist, base.source, catch_snr_db=snr)
        methods = {k: v for k, v in strategies.items() if k != "oracle"}
        rows += common.run_methods(data.trials, cfg, methods, log, snr_db=snr)
    oracle = common.run_methods(
        base.trials, cfg, {"oracle": strategies["oracle"]}, log, snr_db="any"
    )
    common.plot_lines(rows, "snr_db", out / "snr.png", "trial SNR (dB)")
    return common.finish(out, "snr", "Success against sensor SNR", rows + oracle, study.start, log)
