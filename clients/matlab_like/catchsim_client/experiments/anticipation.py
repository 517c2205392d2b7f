"""The headline study: chapter 3's network tables and the catching success of three methods.

``catchsim experiment anticipation --out results/anticipation [--quick]``:

1. draws the cross-validation (1000), test (500) and catching (500, 40 dB) throws of the 3R
   throw distribution with the ideal tracker (same thrower and tracker code as the server);
2. runs the Monte Carlo cross-validation of the one-, two- and four-network archetypes
   (tables 3.1 to 3.3: test error against hidden neurons) and plots error against neurons;
   every archetype's layouts are chosen by both selection protocols
   (:mod:`~catchsim_client.predictors.selection`: ``clean``, on validation folds only, and
   ``test``, the dissertation's), and both are reported;
3. simulates the 3R arm catching with the classical method (start sample m), the
   anticipation method (the two-network model of ``--selection``, switch sample k; when
   the other protocol chose different layouts, its model too, as "anticipation
   (test-selected)" or "anticipation (clean)") and the oracle
   (:class:`~catchsim_client.control.oracle.BoundOracle`), and with ``--fused`` the fused
   estimator (:mod:`~catchsim_client.experiments.fused_method`) after them, at the
   configured joint speed and at ``--also-qdot`` slower ones, and prints the success
   table.

Writes ``table_3_1_one.{csv,md}``, ``table_3_2_two``, ``table_3_3_four``,
``mccv_summary`` (per archetype and protocol), ``success`` (n, caught, rate and its 95 %
Wilson interval), ``trials.csv`` (caught or not per joint speed, method and trial),
``test_errors.csv`` (release errors per archetype, protocol and test throw),
``error_vs_neurons.png``, ``success.png``, ``config.json`` and
``summary.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from catchsim_client.control.strategies import AnticipationStrategy, Strategy
from catchsim_client.dataset import ThrowDataset, anticipation_arrays
from catchsim_client.experiments.cache import Training, cached_training
from catchsim_client.experiments.figures import (
    legend_outside,
    new_figure,
    rate_errorbars,
    save_figure,
    trial_counts,
)
from catchsim_client.experiments.fused_method import add_fused_argument, fused_strategy
from catchsim_client.experiments.kinematic_trials import FNNRelease
from catchsim_client.experiments.study import (
    StudyData,
    load_study,
    run_methods,
    standard_strategies,
)
from catchsim_client.experiments.study_config import (
    StudyConfig,
    add_common_arguments,
    config_from_args,
    describe,
    throw_distribution,
    write_config,
)
from catchsim_client.experiments.tables import write_table, write_trials
from catchsim_client.predictors.fnn import NumpyFNN
from catchsim_client.predictors.selection import PROTOCOLS

ARCHETYPE_TABLES = {"one": "table_3_1_one", "two": "table_3_2_two", "four": "table_3_3_four"}
DISSERTATION = {
    "one": {"layout": "5", "position_error": 3.55e-2, "velocity_error": 0.474},
    "two": {"layout": "9 (pos), 7 (vel)", "position_error": 2.44e-2, "velocity_error": 0.471},
    "four": {"layout": "-", "position_error": np.nan, "velocity_error": np.nan},
}
"""Chapter 3's test errors (its own synthetic data), from docs/method.md section 2."""


def _rms(components: list[float | None]) -> float:
    """Norm of per-axis RMS errors; NaN when an axis has none (an archetype that lacks it)."""
    present = [c for c in components if c is not None]
    return float(np.sqrt(sum(c**2 for c in present))) if len(present) == len(components) else np.nan


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim experiment anticipation``."""
    add_common_arguments(parser)
    parser.add_argument(
        "--also-qdot",
        type=float,
        nargs="*",
        default=[1.5],
        help="further joint speed limits for the success table, rad/s (default: 1.5)",
    )
    add_fused_argument(parser)


def layout_rows(training: Training) -> list[dict[str, Any]]:
    """Per (sub-network, neurons): validation and test errors, RMS by group, the picks.

    ``val_mse`` is the best fold's validation MSE (best-of-K), ``val_mse_mean`` the mean
    over the folds (the clean protocol's criterion); ``test_mse`` and the RMS errors are
    the best fold's on the test set. ``pos_rms`` (m) and ``vel_rms`` (m/s) are the root of
    the summed per-axis test MSE of the sub-network's position or velocity outputs (NaN
    where it has none). ``selected_clean`` and ``selected_test`` mark each protocol's layout.
    """
    rows = []
    for r in training.rows:
        pos = [r.get(f"test_rmse_{a}") for a in ("x", "y", "z")]
        vel = [r.get(f"test_rmse_{a}") for a in ("vx", "vy", "vz")]
        rows.append(
            {
                "subnet": r["subnet"],
                "neurons": r["neurons"],
                "best_fold": r["best_fold"],
                "val_mse": r["val_mse"],
                "val_mse_mean": r["val_mse_mean"],
                "test_mse": r["test_mse"],
                "pos_rms": _rms(pos),
                "vel_rms": _rms(vel),
                **{
                    f"rmse_{a}": r[f"test_rmse_{a}"]
                    for a in ("vx", "vy", "vz")
                    if f"test_rmse_{a}" in r
                },
                "epochs": r["epochs"],
                "selected_clean": r["selected_clean"],
                "selected_test": r["selected_test"],
            }
        )
    return rows


def summary_row(archetype: str, training: Training, protocol: str) -> dict[str, Any]:
    """One protocol's layouts and test errors beside the dissertation's; ``used`` marks the
    protocol whose model the study runs."""
    chosen = training.protocols[protocol]
    e = chosen.test_errors
    ref = DISSERTATION[archetype]
    return {
        "archetype": archetype,
        "protocol": protocol,
        "selection": PROTOCOLS[protocol],
        "used": protocol == training.selection,
        "best_layout": ", ".join(f"{k} {v}" for k, v in chosen.best_layout.items()),
        "position_error_m": e["position_error"],
        "velocity_error_mps": e["velocity_error"],
        "rmse_vx": e["rmse_vx"],
        "rmse_vy": e["rmse_vy"],
        "rmse_vz": e["rmse_vz"],
        "dissertation_layout": ref["layout"],
        "dissertation_position_error_m": ref["position_error"],
        "dissertation_velocity_error_mps": ref["velocity_error"],
        "train_wall_s": training.wall_time,
    }


def plot_error_vs_neurons(tables: dict[str, list[dict[str, Any]]], path: Path) -> Path:
    """Test position and velocity RMS error against hidden neurons, one line per sub-net."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for archetype, rows in tables.items():
        for subnet in dict.fromkeys(r["subnet"] for r in rows):
            sub = [r for r in rows if r["subnet"] == subnet]
            n = [r["neurons"] for r in sub]
            for ax, key in zip(axes, ("pos_rms", "vel_rms"), strict=True):
                y = [r[key] for r in sub]
                if not np.all(np.isnan(y)):
                    ax.plot(n, y, marker="o", ms=3, label=f"{archetype}: {subnet}")
    axes[0].set(xlabel="hidden neurons", ylabel="test position RMS error (m)")
    axes[1].set(xlabel="hidden neurons", ylabel="test velocity RMS error (m/s)")
    for ax in axes:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
        legend_outside(ax)
    return save_figure(fig, path)


def plot_success(rows: list[dict[str, Any]], path: Path) -> Path:
    """Grouped bars: success rate of each method at each joint speed limit, with 95 %
    Wilson intervals and the throw count."""
    fig, ax = new_figure(7.5)
    speeds = sorted({r["qdot_max"] for r in rows}, reverse=True)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    width = 0.8 / len(methods)
    for j, method in enumerate(methods):
        sub = [
            next(r for r in rows if r["method"] == method and r["qdot_max"] == s) for s in speeds
        ]
        ax.bar(
            np.arange(len(speeds)) + j * width,
            [r["success"] for r in sub],
            width,
            yerr=rate_errorbars(sub),
            capsize=3,
            label=f"{method} ({trial_counts(sub)})",
        )
    ax.set_xticks(np.arange(len(speeds)) + width * (len(methods) - 1) / 2)
    ax.set_xticklabels([f"{s:g} rad/s" for s in speeds])
    ax.set(ylabel="success rate (95 % Wilson CI)", ylim=(0, 1.05))
    legend_outside(ax)
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


def other_protocol_model(training: Training) -> tuple[str, NumpyFNN] | None:
    """The method name and model of the protocol not in use, when it chose other layouts
    than the one in use (else its model is the same network and adds nothing)."""
    (other,) = set(training.protocols) - {training.selection}
    chosen = training.protocols[other]
    if chosen.best_layout == training.best_layout:
        return None
    return f"anticipation ({'test-selected' if other == 'test' else other})", chosen.model


def success_table(
    cfg: StudyConfig,
    data: StudyData,
    model: NumpyFNN,
    speeds: list[float],
    out: Path,
    fused: Strategy | None = None,
    also: tuple[str, NumpyFNN] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Success of the three methods at each joint speed, with ``also`` (method name and
    model: anticipation with another network) after anticipation and ``fused`` after them
    when given; per-trial CSV; bound checks."""
    rows: list[dict[str, Any]] = []
    log: list[dict[str, Any]] = []
    for qdot in speeds:
        c = replace(cfg, qdot_max=qdot)
        strategies: dict[str, Strategy] = {}
        for name, strategy in standard_strategies(c, model).items():
            strategies[name] = strategy
            if name == "anticipation" and also is not None:
                release = FNNRelease(also[1])
                strategies[also[0]] = AnticipationStrategy(release, c.switch_k, start_on=c.L)
        if fused is not None:
            strategies["fused"] = fused
        rows += run_methods(data.trials, c, strategies, log, qdot_max=qdot)
    write_trials(out, log)
    caught = {(r["qdot_max"], r["method"], r["trial"]): r["caught"] for r in log}
    methods = ["classical", "anticipation"]
    methods += [also[0]] if also is not None else []
    methods += ["fused"] if fused is not None else []
    checks = {}
    for qdot in speeds:
        for name in methods:
            beyond = sum(
                caught[qdot, name, i] and not caught[qdot, "oracle", i]
                for i in range(len(data.trials))
            )
            checks[f"{name}_caught_oracle_missed@{qdot:g}"] = int(beyond)
    return rows, checks


def write_test_errors(
    trainings: dict[str, Training], test: ThrowDataset, L: int, out: Path
) -> Path:
    """``test_errors.csv``: each archetype's release errors throw by throw on the test set
    (position m, velocity m/s) under each selection protocol, for paired comparisons of
    the archetypes."""
    X, Y = anticipation_arrays(test, L)
    records = []
    for archetype, training in trainings.items():
        for protocol, chosen in training.protocols.items():
            diff = chosen.model.predict(X) - Y
            pos, vel = np.linalg.norm(diff[:, :3], axis=1), np.linalg.norm(diff[:, 3:], axis=1)
            records += [
                {
                    "archetype": archetype,
                    "protocol": protocol,
                    "throw": i,
                    "position_error_m": p,
                    "velocity_error_mps": v,
                }
                for i, (p, v) in enumerate(zip(pos, vel, strict=True))
            ]
    path = out / "test_errors.csv"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, list(records[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(records)
    return path


def gain(rows: list[dict[str, Any]], qdot: float) -> dict[str, float]:
    """Anticipation over classical at one joint speed: absolute points and relative."""
    rate = {r["method"]: r["success"] for r in rows if r["qdot_max"] == qdot}
    a, c = rate["anticipation"], rate["classical"]
    return {"absolute": a - c, "relative": (a - c) / c if c else np.nan}


def run(args: argparse.Namespace) -> int:
    """``catchsim experiment anticipation``: tables 3.1-3.3 and the success table."""
    start = time.perf_counter()
    out, cache = Path(args.out), Path(args.cache)
    cfg = config_from_args(args)
    dist, source = throw_distribution()
    print(describe(cfg, source))
    data = load_study(cfg, cache, dist, source)
    write_config(cfg, dist, source, out)

    trainings, tables, summary = {}, {}, []
    for archetype, name in ARCHETYPE_TABLES.items():
        print(f"cross-validation sweep: {archetype} network(s)")
        trainings[archetype] = cached_training(
            cache,
            data.cv,
            data.test,
            archetype,
            cfg.L,
            cfg.sweep(),
            cfg.train_workers,
            selection=cfg.selection,
        )
        tables[archetype] = layout_rows(trainings[archetype])
        write_table(tables[archetype], out, name, f"{name}: {archetype} archetype")
        summary += [summary_row(archetype, trainings[archetype], p) for p in PROTOCOLS]
    mccv_md = write_table(
        summary, out, "mccv_summary", "Layouts and test errors per selection protocol"
    )
    plot_error_vs_neurons(tables, out / "error_vs_neurons.png")
    write_test_errors(trainings, data.test, cfg.L, out)

    speeds = [cfg.qdot_max, *[s for s in args.also_qdot if s != cfg.qdot_max]]
    fused = fused_strategy(trainings["two"], data, cfg, cache) if args.fused else None
    also = other_protocol_model(trainings["two"])
    rows, checks = success_table(cfg, data, trainings["two"].model, speeds, out, fused, also)
    success_md = write_table(rows, out, "success", "Catching success")
    plot_success(rows, out / "success.png")
    gains = {f"{s:g}": gain(rows, s) for s in speeds}
    elapsed = time.perf_counter() - start
    (out / "summary.json").write_text(
        json.dumps(
            {
                "gains": gains,
                "bound_checks": checks,
                "selection": cfg.selection,
                "wall_s": elapsed,
                "source": source,
            },
            indent=1,
        )
        + "\n"
    )
    print(mccv_md)
    print()
    print(success_md)
    for s, g in gains.items():
        print(
            f"anticipation - classical at {s} rad/s: {100 * g['absolute']:+.1f} points "
            f"({100 * g['relative']:+.1f} % relative)"
        )
    print(f"trials the oracle missed but a method caught: {checks}")
    print(f"{elapsed:.1f} s -> {out}")
    return 0
