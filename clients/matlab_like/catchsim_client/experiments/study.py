"""A study's lifecycle: load the data and models, run the methods on the trials, finish."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from catchsim_client.control.sim3r import TrialResult
from catchsim_client.control.strategies import Strategy
from catchsim_client.control.trial import Trial
from catchsim_client.dataset import ThrowDataset
from catchsim_client.experiments.cache import Training, cached_dataset, cached_training
from catchsim_client.experiments.kinematic_trials import FNNRelease, simulate
from catchsim_client.experiments.study_config import (
    StudyConfig,
    config_from_args,
    describe,
    throw_distribution,
    write_config,
)
from catchsim_client.experiments.tables import success_summary, write_table, write_trials
from catchsim_client.predictors.fnn import NumpyFNN
from catchsim_server.thrower import ThrowDistribution


@dataclass
class StudyData:
    """The data every 3R study starts from."""

    cfg: StudyConfig
    dist: ThrowDistribution
    source: str
    cv: ThrowDataset
    test: ThrowDataset
    trials_ds: ThrowDataset
    trials: list[Trial]


def load_study(
    cfg: StudyConfig,
    cache: Path,
    dist: ThrowDistribution | None = None,
    source: str | None = None,
    catch_snr_db: float | None = None,
) -> StudyData:
    """Datasets (cached) and trials of a study, with the 3R distribution by default; every
    dataset has the tracker noise ``cfg.noise``."""
    from catchsim_client.control.trial import trials_from_dataset

    if dist is None:
        dist, source = throw_distribution()
    snr = cfg.catch_snr_db if catch_snr_db is None else catch_snr_db
    s = cfg.seeds
    train_snr, rate, noise = cfg.train_snr_db, cfg.rate_hz, cfg.noise
    cv = cached_dataset(cache, cfg.n_cv, s["cv"], dist, train_snr, rate, noise)
    test = cached_dataset(cache, cfg.n_test, s["test"], dist, train_snr, rate, noise)
    trials_ds = cached_dataset(cache, cfg.n_trials, s["trials"], dist, snr, rate, noise)
    return StudyData(
        cfg, dist, source or "given", cv, test, trials_ds, trials_from_dataset(trials_ds)
    )


@dataclass
class StudyRun:
    """A study run under way: where it writes, its configuration and its data.

    ``start`` (s, ``time.perf_counter``) is when it began, for the wall time it reports.
    """

    start: float
    out: Path
    cache: Path
    cfg: StudyConfig
    data: StudyData

    def training(self, L: int | None = None, archetype: str = "two") -> Training:
        """The cached cross-validation sweep of ``archetype`` on this run's data, with the
        configured selection protocol's model in use."""
        return cached_training(
            self.cache,
            self.data.cv,
            self.data.test,
            archetype,
            L or self.cfg.L,
            self.cfg.sweep(),
            self.cfg.train_workers,
            selection=self.cfg.selection,
        )


def begin(args: argparse.Namespace, study: str) -> StudyRun:
    """Configuration, data and output folder of a study; prints and writes its set-up.

    ``study`` (a key of :data:`~catchsim_client.experiments.study_config.TRIAL_STREAMS`)
    picks the study's catching throws.
    """
    start = time.perf_counter()
    out, cache = Path(args.out), Path(args.cache)
    cfg = config_from_args(args, study)
    data = load_study(cfg, cache)
    print(describe(cfg, data.source))
    write_config(cfg, data.dist, data.source, out)
    return StudyRun(start, out, cache, cfg, data)


def standard_strategies(
    cfg: StudyConfig, model: NumpyFNN, L: int | None = None
) -> dict[str, Callable[..., Any]]:
    """Oracle, classical (start sample m) and anticipation (switch sample k) of ``cfg``."""
    from catchsim_client.control.oracle import BoundOracle
    from catchsim_client.control.strategies import AnticipationStrategy, ClassicalStrategy

    return {
        "classical": ClassicalStrategy(cfg.classical_m),
        "anticipation": AnticipationStrategy(FNNRelease(model), cfg.switch_k, start_on=L or cfg.L),
        "oracle": BoundOracle(catch_radius=cfg.catch_radius),
    }


def run_methods(
    trials: Sequence[Trial],
    cfg: StudyConfig,
    strategies: dict[str, Strategy],
    log: list[dict[str, Any]] | None = None,
    ids: Sequence[int] | None = None,
    **columns: Any,
) -> list[dict[str, Any]]:
    """Success rows of several strategies on the same trials, tagged with ``columns``.

    ``log``, if given, gets one record per trial and method (``columns``, ``method``,
    ``trial``, ``seed`` = the throw's seed, ``caught`` 0/1): the paired outcomes the
    results page tests methods on. ``trial`` is ``ids[i]`` for ``trials[i]`` (default
    ``i``), so a study that runs subsets of its trials can number them as in the whole.
    """
    label = " ".join(f"{k}={v}" for k, v in columns.items())
    results = {
        name: simulate(trials, s, cfg, f"{name} {label}".strip()) for name, s in strategies.items()
    }
    return record_methods(results, trials, log, ids, **columns)


def record_methods(
    results: Mapping[str, Sequence[TrialResult]],
    trials: Sequence[Trial],
    log: list[dict[str, Any]] | None = None,
    ids: Sequence[int] | None = None,
    **columns: Any,
) -> list[dict[str, Any]]:
    """:func:`run_methods`' rows and ``log`` records from outcomes already simulated:
    ``results[name][i]`` is method ``name`` on ``trials[i]``, for studies that reuse a
    method's outcomes on several subsets of their trials."""
    if ids is not None and len(ids) != len(trials):
        raise ValueError(f"ids: {len(ids)} numbers for {len(trials)} trials")
    numbers = range(len(trials)) if ids is None else [int(i) for i in ids]
    rows = []
    for name, outcome in results.items():
        rows.append(success_summary(name, outcome, **columns))
        if log is not None:
            log += [
                {**columns, "method": name, "trial": i, "seed": t.seed, "caught": int(r.success)}
                for i, t, r in zip(numbers, trials, outcome, strict=True)
            ]
    return rows


def finish(
    out: Path,
    name: str,
    title: str,
    rows: Sequence[dict[str, Any]],
    start: float,
    log: Sequence[dict[str, Any]] | None = None,
) -> int:
    """Write the study's table (and ``trials.csv`` from ``log``), print it with the wall
    time; the CLI's exit code."""
    import time

    print(write_table(rows, out, name, title))
    if log:
        write_trials(out, log)
    print(f"{time.perf_counter() - start:.1f} s -> {out}")
    return 0


def subset(ds: ThrowDataset, index: NDArray[np.int64]) -> ThrowDataset:
    """The throws ``index`` of ``ds`` as a dataset of their own (same metadata)."""
    return ThrowDataset(
        **{k: v[index] for k, v in ds.arrays().items()},
        seed=ds.seed,
        rate_hz=ds.rate_hz,
        distribution=ds.distribution,
        noise=ds.noise,
    )
