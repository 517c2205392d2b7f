"""Chapter 4: clustering the training set, a network per cluster, success per cluster.

``catchsim experiment clusters --out results/clusters [--quick]``: k-means (3 clusters,
scikit-learn) on the cross-validation throws' true release velocity, and separately on
their landing point (x, y). Each cluster gets its own two-network model (the layouts the
full-data sweep chose, cross-validated on the cluster's throws only); training and its
test throws are clustered by their true feature, which recorded data has.

Test and catching throws are then assigned to the nearest centroid in two ways
(column ``assignment``):

* ``true``: by their true feature, which the robot cannot know when it must choose a
  network; this measures what specialised networks could gain if the cluster were known;
* ``observed``: by what the robot sees at decision time, the full-data network's
  predicted release from the first L phase-A samples (its velocity; its landing point
  by ballistic flight to z = 0). ``other_true_cluster`` counts the trials this puts in
  another cluster than the true feature would.

Per assignment and cluster: classical, the full-data network, the cluster's network, the
oracle. Writes ``clusters.{csv,md}``, ``clusters.png``, ``trials.csv`` (per trial and
method; ``trial`` indexes the study's catching throws, so a throw keeps its number in
both assignments), ``config.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from catchsim_client.control.strategies import AnticipationStrategy
from catchsim_client.dataset import ThrowDataset, anticipation_arrays
from catchsim_client.experiments.cache import cached_training
from catchsim_client.experiments.figures import legend_outside, rate_errorbars, save_figure
from catchsim_client.experiments.kinematic_trials import FNNRelease, simulate
from catchsim_client.experiments.study import (
    begin,
    finish,
    record_methods,
    standard_strategies,
    subset,
)
from catchsim_client.experiments.study_config import add_common_arguments
from catchsim_client.predictors.fnn import NumpyFNN
from catchsim_client.predictors.mccv import release_errors
from catchsim_server.constants import G

CLUSTERS = 3
FEATURES = ("release_velocity", "landing_point")
"""Clustering features: release velocity (3 components, m/s), landing point (x, y; m)."""
ASSIGNMENTS = ("true", "observed")
"""How test and catching throws find their cluster: true feature, or the predicted one."""
METHODS = ("classical", "anticipation (all data)", "anticipation (cluster)", "oracle")
"""The methods compared in each cluster, in table order."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment clusters``."""
    add_common_arguments(parser)


def landing_points(release: NDArray[np.float64], g: float = G) -> NDArray[np.float64]:
    """Where ballistic flights from release states reach z = 0.

    Parameters
    ----------
    release : ndarray, shape (N, 6), m and m/s
        Release ``[x y z vx vy vz]``.
    g : float, m/s^2
        Gravity along -z (the thrower's).

    Returns
    -------
    ndarray, shape (N, 2), m
        Landing (x, y).
    """
    p, v = release[:, :3], release[:, 3:]
    # A predicted release below the floor has no landing; its apex time stands in (t = vz / g).
    disc = np.maximum(v[:, 2] ** 2 + 2.0 * g * p[:, 2], 0.0)
    t = (v[:, 2] + np.sqrt(disc)) / g
    return p[:, :2] + v[:, :2] * t[:, None]


def features_of(release: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """The clustering features of release states ``(N, 6)`` (true or predicted)."""
    return {"release_velocity": release[:, 3:], "landing_point": landing_points(release)}


def true_features(ds: ThrowDataset) -> dict[str, NDArray[np.float64]]:
    """Features from the true release velocity and the thrower's landing point."""
    return {"release_velocity": ds.release[:, 3:], "landing_point": ds.landing[:, :2]}


def observed_features(model: NumpyFNN, ds: ThrowDataset, L: int) -> dict[str, NDArray[np.float64]]:
    """Features of ``model``'s predicted release from each throw's first ``L`` phase-A
    samples: what the robot knows when the anticipation method starts."""
    X, _ = anticipation_arrays(ds, L)
    return features_of(model.predict(X))


def _errors(
    model: NumpyFNN, ds: ThrowDataset, index: NDArray[np.int64], L: int
) -> dict[str, float]:
    if index.size == 0:
        return {"position_error": np.nan, "velocity_error": np.nan}
    X, Y = anticipation_arrays(subset(ds, index), L)
    return release_errors(model.predict(X), Y)


def plot_clusters(rows: list[dict[str, Any]], path: Path) -> Path:
    """Success per cluster and method: a row of panels per assignment, a column per feature."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    assignments = [a for a in ASSIGNMENTS if any(r["assignment"] == a for r in rows)]
    fig, axes = plt.subplots(
        len(assignments), len(FEATURES), figsize=(12, 3.6 * len(assignments)), squeeze=False
    )
    methods = list(dict.fromkeys(r["method"] for r in rows))
    width = 0.8 / len(methods)
    for panel, (assignment, feature) in zip(
        axes.flat, [(a, f) for a in assignments for f in FEATURES], strict=True
    ):
        mine = [r for r in rows if r["feature"] == feature and r["assignment"] == assignment]
        for j, method in enumerate(methods):
            sub = [r for r in mine if r["method"] == method]
            panel.bar(
                [r["cluster"] + j * width for r in sub],
                [r["success"] for r in sub],
                width,
                yerr=rate_errorbars(sub),
                capsize=2,
                label=method,
            )
        moved = "" if assignment == "true" else "\n(moved: true cluster is another)"
        title = f"{feature}, {assignment} assignment{moved}"
        panel.set(title=title, xlabel="cluster", ylim=(0, 1.05))
        panel.set_xticks(np.arange(CLUSTERS) + width * (len(methods) - 1) / 2)
        # Every method runs on the cluster's throws, so the count goes under the cluster.
        counts = {r["cluster"]: (r["n"], r["other_true_cluster"]) for r in mine}
        panel.set_xticklabels(
            [
                f"{c}\nn = {counts[c][0]}"
                + (f", {counts[c][1]} moved" if assignment != "true" else "")
                if c in counts
                else f"{c}\nn = 0"
                for c in range(CLUSTERS)
            ]
        )
        panel.set_ylabel("success rate (95 % Wilson CI)")
        panel.grid(axis="y", alpha=0.3)
    legend_outside(axes[0, -1])
    return save_figure(fig, path)


def run(args: argparse.Namespace) -> int:
    """Cluster, train per cluster, and compare success per cluster and assignment."""
    from sklearn.cluster import KMeans

    study = begin(args, "clusters")
    out, cache, cfg, data = study.out, study.cache, study.cfg, study.data
    full = study.training()
    # The full-data layouts: a whole sweep per cluster would cost six full sweeps.
    sweep = {**cfg.sweep(), "neurons": tuple(sorted(set(full.best_layout.values())))}
    base = standard_strategies(cfg, full.model)
    # Methods that do not depend on the clusters run once on all catching throws; a
    # throw's outcome is the same in whichever cluster and assignment it is counted.
    shared = {
        name: dict(enumerate(simulate(data.trials, base[key], cfg, name)))
        for name, key in (
            ("classical", "classical"),
            ("anticipation (all data)", "anticipation"),
            ("oracle", "oracle"),
        )
    }
    seen = {
        "test": observed_features(full.model, data.test, cfg.L),
        "trials": observed_features(full.model, data.trials_ds, cfg.L),
    }
    truth = {"test": true_features(data.test), "trials": true_features(data.trials_ds)}
    rows = []
    log: list[dict[str, Any]] = []
    for feature in FEATURES:
        kmeans = KMeans(CLUSTERS, n_init=10, random_state=cfg.seed)
        cv_l = kmeans.fit(true_features(data.cv)[feature]).labels_
        labels = {
            (assignment, which): kmeans.predict(source[which][feature])
            for assignment, source in (("true", truth), ("observed", seen))
            for which in ("test", "trials")
        }
        for c in range(CLUSTERS):
            training = cached_training(
                cache,
                subset(data.cv, np.flatnonzero(cv_l == c)),
                subset(data.test, np.flatnonzero(labels["true", "test"] == c)),
                "two",
                cfg.L,
                sweep,
                cfg.train_workers,
                selection=cfg.selection,
            )
            members = {a: np.flatnonzero(labels[a, "trials"] == c) for a in ASSIGNMENTS}
            # the cluster's network once on every throw either assignment gives it
            union = np.union1d(*members.values()).tolist()
            own = simulate(
                [data.trials[i] for i in union],
                AnticipationStrategy(FNNRelease(training.model), cfg.switch_k, cfg.L),
                cfg,
                f"anticipation (cluster) feature={feature} cluster={c}",
            )
            outcomes = {**shared, "anticipation (cluster)": dict(zip(union, own, strict=True))}
            for assignment in ASSIGNMENTS:
                index = members[assignment]
                if index.size == 0:
                    continue
                test_index = np.flatnonzero(labels[assignment, "test"] == c)
                errors = _errors(training.model, data.test, test_index, cfg.L)
                trials = [data.trials[i] for i in index]
                tags = {"feature": feature, "assignment": assignment, "cluster": c}
                results = {name: [outcomes[name][i] for i in index.tolist()] for name in METHODS}
                for row in record_methods(results, trials, log, index.tolist(), **tags):
                    row["cv_throws"] = int(np.sum(cv_l == c))
                    row["other_true_cluster"] = int(np.sum(labels["true", "trials"][index] != c))
                    row["test_throws"] = int(test_index.size)
                    row["cluster_position_error_m"] = errors["position_error"]
                    row["cluster_velocity_error_mps"] = errors["velocity_error"]
                    rows.append(row)
    plot_clusters(rows, out / "clusters.png")
    return finish(out, "clusters", "Success per cluster", rows, study.start, log)
