"""Datasets and trained models cached under ``--cache``, in folders named by a hash of every
parameter they depend on (for models, also of the trainer's source code), so a rerun with the
same parameters reuses them and a changed parameter or trainer never picks up a stale file."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from catchsim_client.dataset import (
    DepthCamera,
    NoiseSetting,
    ThrowDataset,
    anticipation_arrays,
    generate,
)
from catchsim_client.predictors.fnn import NumpyFNN
from catchsim_client.predictors.model_io import load_model, save_model
from catchsim_client.predictors.selection import DEFAULT, check_protocol
from catchsim_server.thrower import ThrowDistribution


def _key(params: dict[str, Any]) -> str:
    text = json.dumps(params, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


TRAINER_MODULES = (
    "fnn",
    "mccv",
    "selection",
    "scg",
    "init",
    "batching",
    "batched_mlp",
    "mlp_line",
    "trainer",
)
"""Modules of :mod:`catchsim_client.predictors` whose source is part of a model's cache key:
a change to them can change the trained or the selected networks, if only by rounding."""

MODEL_CACHE_FORMAT = 2
"""Layout of a model cache folder, part of its key: 2 holds one model per selection protocol
(``model_clean.npz``, ``model_test.npz``); folders of 1 (one ``model.npz``) are never read."""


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
    camera: DepthCamera | None = None,
) -> ThrowDataset:
    """:func:`~catchsim_client.dataset.generate`, stored under ``cache/datasets/<hash>``."""
    params: dict[str, object] = {
        "n": n,
        "seed": seed,
        "dist": dist.model_dump(mode="json"),
        "snr_db": snr_db,
        "rate_hz": rate_hz,
        "noise": noise,
    }
    if camera is not None:  # absent otherwise, so the SNR datasets keep their keys
        params["camera"] = camera.as_dict()
    folder = Path(cache) / "datasets" / _key(params)
    if (folder / "manifest.json").is_file():
        return ThrowDataset.load(folder)
    ds = generate(n, seed, dist, snr_db, rate_hz, progress=True, noise=noise, camera=camera)
    ds.save(folder)
    return ds


@dataclass(frozen=True)
class Selected:
    """What one selection protocol chose from a sweep.

    Attributes
    ----------
    model : NumpyFNN
        Its layouts put together.
    best_layout : dict of str to int
        Hidden neurons of each sub-network.
    test_errors : dict of str to float
        Position (m) and velocity (m/s) errors and per-output RMSE on the test set.
    """

    model: NumpyFNN
    best_layout: dict[str, int]
    test_errors: dict[str, float]


@dataclass(frozen=True)
class Training:
    """A cross-validation sweep's outcome under both selection protocols, one of them in use.

    Attributes
    ----------
    protocols : dict of str to Selected
        ``"clean"`` and ``"test"`` (:data:`~catchsim_client.predictors.selection.PROTOCOLS`).
    rows : list of dict
        :meth:`~catchsim_client.predictors.mccv.MCCVResult.to_rows`.
    wall_time : float, s
        Training time when it was computed (not rerun from the cache).
    selection : str
        The protocol whose choice ``model``, ``best_layout`` and ``test_errors`` give.
    """

    protocols: dict[str, Selected]
    rows: list[dict[str, Any]]
    wall_time: float
    selection: str = DEFAULT

    @property
    def chosen(self) -> Selected:
        """The choice of the protocol in use."""
        return self.protocols[self.selection]

    @property
    def model(self) -> NumpyFNN:
        return self.chosen.model

    @property
    def best_layout(self) -> dict[str, int]:
        return self.chosen.best_layout

    @property
    def test_errors(self) -> dict[str, float]:
        return self.chosen.test_errors

    def using(self, selection: str) -> Training:
        """The same sweep with ``selection``'s choice in use."""
        return replace(self, selection=check_protocol(selection))

    def selected_rows(self) -> list[dict[str, Any]]:
        """The ``rows`` of the layouts this protocol chose, one per sub-network."""
        return [r for r in self.rows if r[f"selected_{self.selection}"]]


def cached_training(
    cache: Path,
    cv: ThrowDataset,
    test: ThrowDataset,
    archetype: str,
    L: int,
    sweep: dict[str, Any],
    workers: int = 2,
    ray: str | None = None,
    selection: str = DEFAULT,
) -> Training:
    """:func:`~catchsim_client.predictors.mccv.run_mccv`, stored under ``cache/models/<hash>``.

    The key holds the hashes of both data sets, of the trainer's source, the archetype, L,
    the sweep options and :data:`MODEL_CACHE_FORMAT`; not where it trains (``workers``
    processes, or Ray tasks at the address ``ray``), which does not change the result, nor
    ``selection``: both protocols' models are stored, and ``selection`` picks the one in use.
    """
    from catchsim_client.predictors.mccv import data_hash

    check_protocol(selection)
    X_cv, Y_cv = anticipation_arrays(cv, L)
    X_t, Y_t = anticipation_arrays(test, L)
    params = {
        "format": MODEL_CACHE_FORMAT,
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
        protocols = {
            name: Selected(load_model(folder / f"model_{name}.npz"), **chosen)
            for name, chosen in data.pop("protocols").items()
        }
        return Training(protocols, **data, selection=selection)
    from catchsim_client.predictors.mccv import run_mccv

    # Worker processes split the two cores; results do not depend on the split.
    result = run_mccv(
        X_cv, Y_cv, X_t, Y_t, archetype=archetype, workers=workers, threads=1, ray=ray, **sweep
    )
    test_model, test_layout = result.test_selected_model, result.test_selected_layout
    if test_model is None or test_layout is None or result.test_selected_errors is None:
        raise ValueError("the test set's targets are not finite: no test-set selection")
    protocols = {
        "clean": Selected(result.best_model, result.best_layout, result.test_errors),
        "test": Selected(test_model, test_layout, result.test_selected_errors),
    }
    folder.mkdir(parents=True, exist_ok=True)
    for name, chosen in protocols.items():
        save_model(folder / f"model_{name}.npz", chosen.model)
    data = {"rows": result.to_rows(), "wall_time": result.wall_time}
    record = {
        name: {"best_layout": c.best_layout, "test_errors": c.test_errors}
        for name, c in protocols.items()
    }
    # summary.json last: its presence marks the folder complete.
    summary.write_text(json.dumps({**data, "protocols": record}, indent=1) + "\n")
    return Training(protocols, **data, selection=selection)
