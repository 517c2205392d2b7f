"""Shared set-up of the 3R catching studies: parameters, seeds, cached data and models, output.

Every study of chapters 3 and 4 builds on the same pieces: the 3R throw distribution, a
cross-validation set, a test set and a set of catching trials drawn with fixed seeds, the
trained anticipation network, and CSV + Markdown + PNG writers. Datasets and models are
cached under ``--cache`` (default ``results/cache``) in folders named by a hash of every
parameter they depend on (for models, also of the trainer's source code), so a rerun with
the same parameters reuses them and a changed parameter or trainer never picks up a stale
file.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import multiprocessing
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.sim3r import CATCH_RADIUS, TrialResult, run_trials
from catchsim_client.control.strategies import Strategy
from catchsim_client.control.trial import Trial
from catchsim_client.dataset import ThrowDataset, anticipation_arrays, generate
from catchsim_client.experiments.stats import wilson_interval
from catchsim_client.predictors.fnn import NumpyFNN
from catchsim_client.predictors.model_io import load_model, save_model
from catchsim_server.thrower import ThrowDistribution

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CATCH_3R_THROWS = ThrowDistribution(
    aim_center=(0.3, 0.0, 1.25),
    aim_radius=0.3,
    outside_fraction=0.2,
    outside_radius=0.9,
)
"""Throws aimed at the 3R arm's workspace, used while ``scenes/catch_3r.yaml`` is absent.

The default distribution aims at a 0.45 m sphere centred 0.35 m in front of the
shoulder, and a third of its flights never enter the 3R arm's reach (0.6 m from the
shoulder at (0, 0, 1.1), and ``q2 >= 0`` removes most of the space below it). This sphere
sits in front of and above the shoulder, inside the reach; 20 % of throws still aim into
the shell outside it, so some balls stay uncatchable.
"""

SCENE = "catch_3r"


def throw_distribution() -> tuple[ThrowDistribution, str]:
    """The 3R study's throws and where they came from.

    Returns
    -------
    dist : ThrowDistribution
        The ``throws:`` section of the ``catch_3r`` scene once that file exists, else
        :data:`CATCH_3R_THROWS`.
    source : str
        ``"scenes/catch_3r.yaml"`` or ``"experiments/common.py (CATCH_3R_THROWS)"``.
    """
    try:
        from catchsim_server.scene import load_scene, scene_path

        if scene_path(SCENE).is_file():
            return load_scene(SCENE).throws, f"scenes/{SCENE}.yaml"
    except ImportError:
        pass
    return CATCH_3R_THROWS, "experiments/common.py (CATCH_3R_THROWS)"


@dataclass(frozen=True)
class StudyConfig:
    """Every parameter a 3R result depends on (stated on the results page).

    Attributes
    ----------
    seed : int
        Base seed; the data seeds below are derived from it.
    n_cv, n_test, n_trials : int
        Cross-validation throws, test throws, catching trials.
    train_snr_db : tuple of 2 float, dB
        Per-throw SNR range of the training and test sets.
    catch_snr_db : float, dB
        SNR of the catching trials.
    rate_hz : float, Hz
        Ideal tracker rate (``mode="snr"``: truth plus AWGN).
    L : int
        Phase-A samples of the network input.
    qdot_max : float, rad/s
        Joint speed limit of every joint.
    catch_radius : float, m
    classical_m : int
        Flight samples before the classical method moves the arm.
    switch_k : int
        Flight samples after which anticipation switches to the classical fit.
    neurons : tuple of int
        Hidden-layer sizes of the cross-validation sweep.
    folds, max_iter, patience : int
        Monte Carlo folds, SCG iteration cap, early-stopping patience.
    workers : int
        Processes for training and trials (results do not depend on it).
    """

    seed: int = 0
    n_cv: int = 1000
    n_test: int = 500
    n_trials: int = 500
    train_snr_db: tuple[float, float] = (35.0, 45.0)
    catch_snr_db: float = 40.0
    rate_hz: float = 100.0
    L: int = 20
    qdot_max: float = 3.0
    catch_radius: float = CATCH_RADIUS
    classical_m: int = 5
    switch_k: int = 10
    neurons: tuple[int, ...] = tuple(range(2, 21))
    folds: int = 50
    max_iter: int = 5000
    patience: int = 250
    workers: int = 2
    quick: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def seeds(self) -> dict[str, int]:
        """Dataset seeds: cross-validation, test, trials, and the network sweep."""
        base = 1000 * self.seed
        return {"cv": base + 1, "test": base + 2, "trials": base + 3, "mccv": base + 4}

    @property
    def train_workers(self) -> int:
        """Training processes: one in a smoke run, where spawning costs more than it saves."""
        return 1 if self.quick else self.workers

    def sweep(self) -> dict[str, Any]:
        """Keyword arguments of :func:`~catchsim_client.predictors.mccv.run_mccv`."""
        return {
            "neurons": self.neurons,
            "folds": self.folds,
            "max_iter": self.max_iter,
            "patience": self.patience,
            "seed": self.seeds["mccv"],
        }


QUICK = {
    "n_cv": 200,
    "n_test": 100,
    "n_trials": 30,
    "neurons": (5, 9),
    "folds": 4,
    "max_iter": 200,
    "patience": 30,
}
"""Smoke-run sizes: a few seconds per study, same code path as the full run."""


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """Options every 3R study takes (``--out``, ``--seed``, ``--quick`` come from the CLI)."""
    parser.add_argument("--cache", default="results/cache", help="dataset and model cache")
    parser.add_argument("--trials", type=int, default=None, help="catching trials (500)")
    parser.add_argument("--qdot-max", type=float, default=3.0, help="joint speed limit, rad/s")
    parser.add_argument("--classical-m", type=int, default=5, help="classical start sample m")
    parser.add_argument("--switch-k", type=int, default=10, help="anticipation switch sample k")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")


def config_from_args(args: argparse.Namespace) -> StudyConfig:
    """The :class:`StudyConfig` of a parsed command line."""
    cfg = StudyConfig(
        seed=args.seed,
        qdot_max=args.qdot_max,
        classical_m=args.classical_m,
        switch_k=args.switch_k,
        workers=args.workers,
        quick=args.quick,
    )
    if args.quick:
        cfg = replace(cfg, **QUICK)
    if args.trials is not None:
        cfg = replace(cfg, n_trials=args.trials)
    return cfg


def describe(cfg: StudyConfig, dist_source: str) -> str:
    """One paragraph naming the set-up, printed by every study."""
    arm = Arm3R()
    return (
        f"3R kinematic study (no server): arm base {arm.base} m, links {arm.l1}/{arm.l2}/"
        f"{arm.l3} m, joint speed {cfg.qdot_max} rad/s, catch radius {cfg.catch_radius} m; "
        f"throws from {dist_source}; ideal tracker {cfg.rate_hz:g} Hz, AWGN "
        f"{cfg.train_snr_db[0]:g}-{cfg.train_snr_db[1]:g} dB (training), "
        f"{cfg.catch_snr_db:g} dB (trials); seed {cfg.seed} -> {cfg.seeds}"
        + (" [quick]" if cfg.quick else "")
    )


def _key(params: dict[str, Any]) -> str:
    text = json.dumps(params, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


TRAINER_MODULES = ("fnn", "mccv", "scg", "init", "batching", "batched_mlp", "mlp_line", "trainer")
"""Modules of :mod:`catchsim_client.predictors` whose source is part of a model's cache key:
a change to them can change the trained networks, if only by rounding."""


def _trainer_fingerprint() -> str:
    from catchsim_client import predictors

    folder = Path(predictors.__file__).parent
    digest = hashlib.sha256()
    for name in TRAINER_MODULES:
        digest.update((folder / f"{name}.py").read_bytes())
    return digest.hexdigest()[:16]


def cached_dataset(
    cache: Path,
    n: int,
    seed: int,
    dist: ThrowDistribution,
    snr_db: float | tuple[float, float],
    rate_hz: float = 100.0,
) -> ThrowDataset:
    """:func:`~catchsim_client.dataset.generate`, stored under ``cache/datasets/<hash>``."""
    params = {
        "n": n,
        "seed": seed,
        "dist": dist.model_dump(mode="json"),
        "snr_db": snr_db,
        "rate_hz": rate_hz,
    }
    folder = Path(cache) / "datasets" / _key(params)
    if (folder / "manifest.json").is_file():
        return ThrowDataset.load(folder)
    ds = generate(n, seed, dist, snr_db, rate_hz, progress=True)
    ds.save(folder)
    return ds


@dataclass
class Training:
    """A cross-validation sweep's outcome, as far as the studies need it.

    Attributes
    ----------
    model : NumpyFNN
        The winning layouts put together.
    rows : list of dict
        :meth:`~catchsim_client.predictors.mccv.MCCVResult.to_rows`.
    best_layout : dict of str to int
    test_errors : dict of str to float
        Position (m) and velocity (m/s) errors and per-output RMSE on the test set.
    wall_time : float, s
        Training time when it was computed (not rerun from the cache).
    """

    model: NumpyFNN
    rows: list[dict[str, Any]]
    best_layout: dict[str, int]
    test_errors: dict[str, float]
    wall_time: float


def cached_training(
    cache: Path,
    cv: ThrowDataset,
    test: ThrowDataset,
    archetype: str,
    L: int,
    sweep: dict[str, Any],
    workers: int = 2,
) -> Training:
    """:func:`~catchsim_client.predictors.mccv.run_mccv`, stored under ``cache/models/<hash>``.

    The key holds the hashes of both data sets, of the trainer's source, the archetype, L
    and the sweep options.
    """
    from catchsim_client.predictors.mccv import data_hash

    X_cv, Y_cv = anticipation_arrays(cv, L)
    X_t, Y_t = anticipation_arrays(test, L)
    params = {
        "cv": data_hash(X_cv, Y_cv),
        "test": data_hash(X_t, Y_t),
        "trainer": _trainer_fingerprint(),
        "archetype": archetype,
        "sweep": {k: list(v) if isinstance(v, tuple | range) else v for k, v in sweep.items()},
    }
    folder = Path(cache) / "models" / _key(params)
    summary = folder / "summary.json"
    if summary.is_file():
        data = json.loads(summary.read_text())
        return Training(load_model(folder / "model.npz"), **data)
    from catchsim_client.predictors.mccv import run_mccv

    # Worker processes split the two cores; results do not depend on the split.
    result = run_mccv(
        X_cv, Y_cv, X_t, Y_t, archetype=archetype, workers=workers, threads=1, **sweep
    )
    folder.mkdir(parents=True, exist_ok=True)
    save_model(folder / "model.npz", result.best_model)
    data = {
        "rows": result.to_rows(),
        "best_layout": result.best_layout,
        "test_errors": result.test_errors,
        "wall_time": result.wall_time,
    }
    summary.write_text(json.dumps(data, indent=1) + "\n")
    return Training(result.best_model, **data)


@dataclass(frozen=True)
class FNNRelease:
    """``release_predictor`` of :class:`AnticipationStrategy` from a trained network.

    A class rather than a lambda so strategies can be sent to worker processes.

    Parameters
    ----------
    model : NumpyFNN
    """

    model: NumpyFNN

    def __call__(self, phase_a: NDArray[np.float64]) -> NDArray[np.float64]:
        """Release ``[x y z vx vy vz]`` (m, m/s) from phase-A samples ``(L, 6)``."""
        return self.model.predict(phase_a[None])[0]


def _run_chunk(args: tuple[list[Trial], Strategy, dict[str, Any]]) -> list[TrialResult]:
    trials, strategy, options = args
    return run_trials(trials, strategy, progress=False, **options)


def simulate(
    trials: Sequence[Trial],
    strategy: Strategy,
    cfg: StudyConfig,
    desc: str,
    **options: Any,
) -> list[TrialResult]:
    """Run the 3R trials with ``cfg``'s joint speed and catch radius, in worker processes.

    Trials are independent and deterministic, so the result is the same for any number
    of workers; chunks keep the progress bar moving.

    Parameters
    ----------
    trials : sequence of Trial
    strategy : Strategy
        Must be picklable when ``cfg.workers > 1``.
    cfg : StudyConfig
    desc : str
        Progress-bar label.
    **options
        Overrides of :func:`~catchsim_client.control.sim3r.simulate_trial` options.
    """
    options = {"qdot_max": cfg.qdot_max, "catch_radius": cfg.catch_radius, **options}
    size = 20
    chunks = [(list(trials[i : i + size]), strategy, options) for i in range(0, len(trials), size)]
    bar = tqdm(total=len(trials), desc=desc, unit="trial")
    results: list[TrialResult] = []
    if cfg.workers <= 1 or len(chunks) == 1:
        for chunk in chunks:
            results.extend(_run_chunk(chunk))
            bar.update(len(chunk[0]))
    else:
        # fork: the workers only run numpy, and inherit the imported modules for free.
        with multiprocessing.get_context("fork").Pool(cfg.workers) as pool:
            for chunk, part in zip(chunks, pool.imap(_run_chunk, chunks), strict=True):
                results.extend(part)
                bar.update(len(chunk[0]))
    bar.close()
    return results


def success_summary(name: str, results: Sequence[TrialResult], **columns: Any) -> dict[str, Any]:
    """One table row: method, trials, caught, success rate with its 95 % Wilson interval
    (``ci_low``, ``ci_high``), mean start time after the release (s)."""
    success = np.array([r.success for r in results])
    start = np.array([r.start_time - r.release_time for r in results])
    low, high = wilson_interval(int(success.sum()), len(results))
    return {
        **columns,
        "method": name,
        "n": len(results),
        "caught": int(success.sum()),
        "success": float(success.mean()),
        "ci_low": low,
        "ci_high": high,
        "start_after_release_s": float(np.nanmean(start)) if np.isfinite(start).any() else np.nan,
    }


def write_table(
    rows: Sequence[dict[str, Any]], out: Path, name: str, title: str, digits: int = 4
) -> str:
    """Write ``name.csv`` and ``name.md`` into ``out``; return the Markdown table.

    Columns are the union of the rows' keys in first-seen order; floats in the Markdown
    copy are shown with ``digits`` significant digits, the CSV keeps full precision.
    """
    out.mkdir(parents=True, exist_ok=True)
    columns: list[str] = []
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    with (out / f"{name}.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    table = markdown_table(rows, columns, digits)
    (out / f"{name}.md").write_text(f"## {title}\n\n{table}\n")
    return table


def _cell(value: Any, digits: int) -> str:
    if isinstance(value, float | np.floating):
        return "nan" if np.isnan(value) else f"{value:.{digits}g}"
    return "" if value is None else str(value)


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str], digits: int = 4) -> str:
    """A GitHub Markdown table of ``rows`` over ``columns``."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        lines.append("| " + " | ".join(_cell(row.get(c), digits) for c in columns) + " |")
    return "\n".join(lines)


def new_figure(width: float = 6.0, height: float = 3.6) -> tuple[Figure, Any]:
    """A matplotlib figure (Agg backend, no display needed) and its axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(width, height))


def save_figure(fig: Figure, path: Path) -> Path:
    """Save at 100 dpi (figures stay well under 200 KB) and close."""
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_config(cfg: StudyConfig, dist: ThrowDistribution, source: str, out: Path) -> Path:
    """``config.json``: the study parameters, the throw distribution and its source."""
    out.mkdir(parents=True, exist_ok=True)
    data = {
        "config": asdict(cfg),
        "seeds": cfg.seeds,
        "throws_source": source,
        "throws": dist.model_dump(mode="json"),
        "arm": asdict(Arm3R()),
    }
    path = out / "config.json"
    path.write_text(json.dumps(data, indent=1, default=str) + "\n")
    return path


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
    """Datasets (cached) and trials of a study, with the 3R distribution by default."""
    from catchsim_client.control.trial import trials_from_dataset

    if dist is None:
        dist, source = throw_distribution()
    snr = cfg.catch_snr_db if catch_snr_db is None else catch_snr_db
    s = cfg.seeds
    cv = cached_dataset(cache, cfg.n_cv, s["cv"], dist, cfg.train_snr_db, cfg.rate_hz)
    test = cached_dataset(cache, cfg.n_test, s["test"], dist, cfg.train_snr_db, cfg.rate_hz)
    trials_ds = cached_dataset(cache, cfg.n_trials, s["trials"], dist, snr, cfg.rate_hz)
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
        """The cached cross-validation sweep of ``archetype`` on this run's data."""
        return cached_training(
            self.cache,
            self.data.cv,
            self.data.test,
            archetype,
            L or self.cfg.L,
            self.cfg.sweep(),
            self.cfg.train_workers,
        )


def begin(args: argparse.Namespace) -> StudyRun:
    """Configuration, data and output folder of a study; prints and writes its set-up."""
    start = time.perf_counter()
    out, cache = Path(args.out), Path(args.cache)
    cfg = config_from_args(args)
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
    **columns: Any,
) -> list[dict[str, Any]]:
    """Success rows of several strategies on the same trials, tagged with ``columns``.

    ``log``, if given, gets one record per trial and method (``columns``, ``method``,
    ``trial`` = index into ``trials``, ``caught`` 0/1): the paired outcomes the results
    page tests methods on.
    """
    label = " ".join(f"{k}={v}" for k, v in columns.items())
    rows = []
    for name, s in strategies.items():
        results = simulate(trials, s, cfg, f"{name} {label}".strip())
        rows.append(success_summary(name, results, **columns))
        if log is not None:
            log += [
                {**columns, "method": name, "trial": i, "caught": int(r.success)}
                for i, r in enumerate(results)
            ]
    return rows


def rate_errorbars(rows: Sequence[dict[str, Any]]) -> NDArray[np.float64]:
    """Error bar lengths ``(2, len(rows))`` below and above ``success`` from the Wilson
    interval columns, for ``Axes.errorbar``/``Axes.bar`` ``yerr``."""
    return np.array(
        [[r["success"] - r["ci_low"] for r in rows], [r["ci_high"] - r["success"] for r in rows]]
    )


def trial_counts(rows: Sequence[dict[str, Any]]) -> str:
    """``n = 300`` when every row has the same trial count, else ``n = 96 to 110``."""
    counts = sorted({int(r["n"]) for r in rows})
    return f"n = {counts[0]}" if len(counts) == 1 else f"n = {counts[0]} to {counts[-1]}"


def legend_outside(ax: Any, title: str | None = None) -> None:
    """Legend to the right of the axes, where it can cover no data."""
    ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        title=title,
        title_fontsize=8,
        borderaxespad=0.0,
    )


def plot_lines(
    rows: Sequence[dict[str, Any]],
    x: str,
    path: Path,
    xlabel: str,
    group: str = "method",
) -> Path:
    """Success rate against ``x``, one line per value of ``group``, with 95 % Wilson
    interval error bars and each line's trial count in the legend."""
    fig, ax = new_figure(7.5)
    groups = list(dict.fromkeys(r[group] for r in rows))
    # Lines at the same x are nudged apart so their error bars do not hide each other.
    xs = sorted({r[x] for r in rows})
    step = 0.012 * (xs[-1] - xs[0]) if len(xs) > 1 else 0.0
    for j, name in enumerate(groups):
        sub = [r for r in rows if r[group] == name]
        shift = (j - (len(groups) - 1) / 2) * step
        ax.errorbar(
            [r[x] + shift for r in sub],
            [r["success"] for r in sub],
            yerr=rate_errorbars(sub),
            marker="o",
            ms=4,
            capsize=3,
            label=f"{name} ({trial_counts(sub)})",
        )
    ax.set(xlabel=xlabel, ylabel="success rate (95 % Wilson CI)", ylim=(0, 1.05))
    ax.grid(alpha=0.3)
    legend_outside(ax)
    return save_figure(fig, path)


def write_trials(out: Path, log: Sequence[dict[str, Any]]) -> Path:
    """``trials.csv``: one row per trial and method (see :func:`run_methods`)."""
    columns = list(dict.fromkeys(k for record in log for k in record))
    path = out / "trials.csv"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(log)
    return path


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
