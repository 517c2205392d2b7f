"""Chapter 3's choice of L (figure 3.6): release-state error against phase-A samples.

``catchsim experiment lcurve --out results/lcurve [--quick]``: for each L, 20 networks
of 10 neurons (one network, six outputs) on the 1000 cross-validation throws split
70/15/15 (training, validation, test; the test 15 % is the same for every L and network).
Per L: the median validation MSE of the 20 networks and the test error of the best one.
Writes ``lcurve.{csv,md}``, ``lcurve.png``, ``config.json``.
"""

from __future__ import annotations

import argparse

import numpy as np

from catchsim_client.experiments.cache import cached_training
from catchsim_client.experiments.figures import new_figure, save_figure
from catchsim_client.experiments.study import begin, finish, subset
from catchsim_client.experiments.study_config import add_common_arguments

WINDOWS = (5, 10, 15, 20, 25, 30, 35, 40)
QUICK_WINDOWS = (10, 20)
NETWORKS, NEURONS = 20, 10
SPLIT = (0.70, 0.15, 0.15)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment lcurve``."""
    add_common_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Errors against L, table and figure."""
    study = begin(args, "lcurve")
    out, cache, cfg, data = study.out, study.cache, study.cfg, study.data
    order = np.random.default_rng(cfg.seeds["mccv"]).permutation(len(data.cv))
    n_test = int(round(SPLIT[2] * len(order)))
    cv = subset(data.cv, np.sort(order[n_test:]))
    test = subset(data.cv, np.sort(order[:n_test]))
    sweep = {
        **cfg.sweep(),
        "neurons": (NEURONS,),
        "folds": 3 if cfg.quick else NETWORKS,
        "train_fraction": SPLIT[0] / (SPLIT[0] + SPLIT[1]),
    }
    rows = []
    for L in QUICK_WINDOWS if cfg.quick else WINDOWS:
        training = cached_training(
            cache, cv, test, "one", L, sweep, cfg.train_workers, selection=cfg.selection
        )
        (row,) = training.rows
        rows.append(
            {
                "L": L,
                "inputs": 6 * L,
                "val_mse_median": row["val_mse_median"],
                "best_val_mse": row["val_mse"],
                "test_mse": row["test_mse"],
                "position_error_m": training.test_errors["position_error"],
                "velocity_error_mps": training.test_errors["velocity_error"],
            }
        )
    fig, ax = new_figure()
    ax.plot(
        [r["L"] for r in rows],
        [r["val_mse_median"] for r in rows],
        "o-",
        label="median validation MSE (20 nets)",
    )
    ax.plot(
        [r["L"] for r in rows],
        [r["test_mse"] for r in rows],
        "s-",
        label="test MSE of the best net",
    )
    ax.set(xlabel="L (phase-A samples)", ylabel="MSE (scaled outputs)", yscale="log")
    ax.grid(alpha=0.3)
    ax.legend()
    save_figure(fig, out / "lcurve.png")
    return finish(out, "lcurve", "Error against L (figure 3.6)", rows, study.start)
