"""Chapter 4: clustering the training set, a network per cluster, success per cluster.

``catchsim experiment clusters --out results/clusters [--quick]``: k-means (3 clusters,
scikit-learn) on the cross-validation throws' true release velocity, and separately on
their landing point (x, y). Each cluster gets its own two-network model (the layouts the
full-data sweep chose, cross-validated on the cluster's throws only). Test and catching
throws are assigned to the nearest centroid by their true feature, so this measures what
specialised networks could gain if the cluster were known. Per cluster: classical, the
full-data network, the cluster's network, the oracle. Writes ``clusters.{csv,md}``,
``clusters.png``, ``trials.csv`` (per trial and method, ``trial`` indexing the
cluster's throws), ``config.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from catchsim_client.control.strategies import AnticipationStrategy, Strategy
from catchsim_client.dataset import ThrowDataset
from catchsim_client.experiments.cache import cached_training
from catchsim_client.experiments.figures import legend_outside, rate_errorbars, save_figure
from catchsim_client.experiments.kinematic_trials import FNNRelease
from catchsim_client.experiments.study import (
    begin,
    finish,
    run_methods,
    standard_strategies,
    subset,
)
from catchsim_client.experiments.study_config import add_common_arguments

CLUSTERS = 3
FEATURES = {
    "release_velocity": lambda ds: ds.release[:, 3:],
    "landing_point": lambda ds: ds.landing[:, :2],
}
"""Clustering features of a dataset, (N, 3) m/s and (N, 2) m."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment clusters``."""
    add_common_arguments(parser)


def _labels(feature: str, cv: ThrowDataset, others: list[ThrowDataset], seed: int) -> list:
    from sklearn.cluster import KMeans

    kmeans = KMeans(CLUSTERS, n_init=10, random_state=seed).fit(FEATURES[feature](cv))
    return [kmeans.labels_] + [kmeans.predict(FEATURES[feature](ds)) for ds in others]


def plot_clusters(rows: list[dict[str, Any]], path: Path) -> Path:
    """Success per cluster and method, one panel per clustering feature."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(FEATURES), figsize=(12, 3.6), sharey=True)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    width = 0.8 / len(methods)
    for ax, feature in zip(axes, FEATURES, strict=True):
        for j, method in enumerate(methods):
            sub = [r for r in rows if r["feature"] == feature and r["method"] == method]
            ax.bar(
                [r["cluster"] + j * width for r in sub],
                [r["success"] for r in sub],
                width,
                yerr=rate_errorbars(sub),
                capsize=2,
                label=method,
            )
        ax.set(title=feature, xlabel="cluster", ylim=(0, 1.05))
        ax.set_xticks(np.arange(CLUSTERS) + width * (len(methods) - 1) / 2)
        # Every method runs on the cluster's throws, so the count goes under the cluster.
        counts = {r["cluster"]: r["n"] for r in rows if r["feature"] == feature}
        ax.set_xticklabels([f"{c}\nn = {counts[c]}" for c in range(CLUSTERS)])
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("success rate (95 % Wilson CI)")
    legend_outside(axes[-1])
    return save_figure(fig, path)


def run(args: argparse.Namespace) -> int:
    """Cluster, train per cluster, and compare success per cluster."""
    study = begin(args, "clusters")
    out, cache, cfg, data = study.out, study.cache, study.cfg, study.data
    full = study.training()
    # The full-data layouts: a whole sweep per cluster would cost six full sweeps.
    sweep = {**cfg.sweep(), "neurons": tuple(sorted(set(full.best_layout.values())))}
    base = standard_strategies(cfg, full.model)
    rows = []
    log: list[dict[str, Any]] = []
    for feature in FEATURES:
        cv_l, test_l, trial_l = _labels(feature, data.cv, [data.test, data.trials_ds], cfg.seed)
        for c in range(CLUSTERS):
            training = cached_training(
                cache,
                subset(data.cv, np.flatnonzero(cv_l == c)),
                subset(data.test, np.flatnonzero(test_l == c)),
                "two",
                cfg.L,
                sweep,
                cfg.train_workers,
            )
            strategies: dict[str, Strategy] = {
                "classical": base["classical"],
                "anticipation (all data)": base["anticipation"],
                "anticipation (cluster)": AnticipationStrategy(
                    FNNRelease(training.model), cfg.switch_k, cfg.L
                ),
                "oracle": base["oracle"],
            }
            trials = [data.trials[i] for i in np.flatnonzero(trial_l == c)]
            for row in run_methods(trials, cfg, strategies, log, feature=feature, cluster=c):
                row["cv_throws"] = int(np.sum(cv_l == c))
                row["cluster_position_error_m"] = training.test_errors["position_error"]
                row["cluster_velocity_error_mps"] = training.test_errors["velocity_error"]
                rows.append(row)
    plot_clusters(rows, out / "clusters.png")
    return finish(out, "clusters", "Success per cluster", rows, study.start, log)
