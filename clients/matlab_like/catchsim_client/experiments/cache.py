"""Datasets and trained models cached under ``--cache``, in folders named by a hash of every
parameter they depend on (for models, also of the trainer's source code), so a rerun with the
same parameters reuses them and a changed parameter or trainer never picks up a stale file."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from catchsim_client.dataset import NoiseSetting, ThrowDataset, anticipation_arrays, generate
from catchsim_client.predictors.fnn import NumpyFNN
from catchsim_client.predictors.model_io import load_model, save_model
from catchsim_server.thrower import ThrowDistribution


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
    noise: NoiseSetting = "sensor",
) -> ThrowDataset:
    """:func:`~catchsim_client.dataset.generate`, stored under ``cache/datasets/<hash>``."""
    params = {
        "n": n,
        "seed": seed,
        "dist": dist.model_dump(mode="json"),
        "snr_db": snr_db,
        "rate_hz": rate_hz,
        "noise": noise,
    }
    folder = Path(cache) / "datasets" / _key(params)
    if (folder / "manifest.json").is_file():
        return ThrowDataset.load(folder)
    ds = generate(n, seed, dist, snr_db, rate_hz, progress=True, noise=noise)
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
    ray: str | None = None,
) -> Training:
    """:func:`~catchsim_client.predictors.mccv.run_mccv`, stored under ``cache/models/<hash>``.

    The key holds the hashes of both data sets, of the trainer's source, the archetype, L
    and the sweep options; not where it trains (``workers`` processes, or Ray tasks at the
    address ``ray``), which does not change the result.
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
        X_cv, Y_cv, X_t, Y_t, archetype=archetype, workers=workers, threads=1, ray=ray, **sweep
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
