"""The fused method in the 3R studies: its prior covariance from held-out residuals.

The cross-validation sweep keeps, per sub-network, the fold with the lowest validation
error; its validation rows (a quarter of the cross-validation throws) were never trained
on by that sub-network. The folds are the sweep's seeded permutations, so they are
recomputed here rather than stored. The prior covariance is the second moment of the
winning networks' residuals on held-out rows, in two full 3 x 3 blocks:

* position block: the position sub-network's validation rows (250 of 1000);
* velocity block: the velocity sub-network's validation rows;
* position-velocity block: zero by default. Only the rows held out from both
  sub-networks (about a sixteenth of the set) could measure it, and that estimate makes
  the prior over-confident on the test throws (``cross=True`` gives it, for comparison).

The test throws are not used (they check the covariance, docs/fused.md).

Those residuals measure the network inside its training range of SNR (35 to 45 dB). At a
trial SNR outside it the network's input is noisier or cleaner than it learned on, and its
error is another (at 20 dB about five times larger); there the prior covariance is the
residual second moment on calibration throws of their own drawn at that SNR
(:func:`calibration_covariance`, seed ``1000 * seed + 5``: not the cross-validation, test
or trial throws).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from catchsim_client.control.strategies import FusedStrategy
from catchsim_client.dataset import ThrowDataset, anticipation_arrays, noise_rules
from catchsim_client.experiments.cache import Training, cached_dataset
from catchsim_client.experiments.kinematic_trials import FNNRelease
from catchsim_client.experiments.study import StudyData
from catchsim_client.experiments.study_config import StudyConfig
from catchsim_client.predictors.fused import SnrNoise, residual_covariance
from catchsim_client.predictors.mccv import _folds
from catchsim_server.thrower import ThrowDistribution

TRAIN_FRACTION = 0.75
"""The sweep's training share of each fold (``run_mccv``'s default, which the studies use)."""

CALIBRATION_SEED = 5
"""Offset of the calibration throws' seed from ``1000 * cfg.seed`` (after the study's 1 to 4)."""

GATE_SAMPLES = 5
"""Flight samples the fused method's prior gate tests the prior on."""

COLUMNS = {"position": slice(0, 3), "velocity": slice(3, 6)}


def held_out_rows(training: Training, n_cv: int, cfg: StudyConfig) -> dict[str, NDArray[np.int64]]:
    """Cross-validation rows each selected sub-network never trained on.

    Parameters
    ----------
    training : Training
        A two-network sweep (sub-networks ``position`` and ``velocity``); the layouts of
        its selection protocol.
    n_cv : int
        Cross-validation throws.
    cfg : StudyConfig
        Its sweep seed and fold count.

    Returns
    -------
    rows : dict of str to ndarray of int
        ``{"position": ..., "velocity": ...}``, indices into the cross-validation set.
    """
    sweep = cfg.sweep()
    perms, n_train = _folds(
        np.random.default_rng(sweep["seed"]), n_cv, sweep["folds"], TRAIN_FRACTION
    )
    out = {}
    for name in COLUMNS:
        row = next(r for r in training.selected_rows() if r["subnet"] == name)
        out[name] = np.sort(perms[int(row["best_fold"])][n_train:])
    return out


def prior_covariance(
    training: Training, cv: ThrowDataset, cfg: StudyConfig, cross: bool = False
) -> tuple[NDArray[np.float64], dict[str, int]]:
    """The fused prior's covariance (6, 6) from held-out residuals, and the row counts.

    Parameters
    ----------
    training : Training
    cv : ThrowDataset
    cfg : StudyConfig
    cross : bool
        Also fill the position-velocity block, from the rows held out from both
        sub-networks (about 60 of 1000), as correlations scaled by the blocks' standard
        deviations. Off by default: so few rows overstate the correlations, and the prior
        comes out over-confident on the test throws (docs/fused.md).

    Returns
    -------
    cov : ndarray, shape (6, 6), m^2, m^2/s, m^2/s^2
    counts : dict of str to int
        Rows behind the position, velocity and cross blocks.
    """
    X, Y = anticipation_arrays(cv, cfg.L)
    residual = training.model.predict(X) - Y
    rows = held_out_rows(training, len(Y), cfg)
    both = np.intersect1d(rows["position"], rows["velocity"])
    cov = np.zeros((6, 6))
    for name, cols in COLUMNS.items():
        cov[cols, cols] = residual_covariance(residual[rows[name]])[cols, cols]
    if cross:
        shared = residual_covariance(residual[both])
        sd = np.sqrt(np.diag(shared))
        corr = shared / np.outer(sd, sd)
        scale = np.sqrt(np.diag(cov))
        cov[:3, 3:] = corr[:3, 3:] * np.outer(scale[:3], scale[3:])
        cov[3:, :3] = cov[:3, 3:].T
    counts = {
        "position": len(rows["position"]),
        "velocity": len(rows["velocity"]),
        "both": len(both),
    }
    return cov, counts


def calibration_covariance(
    training: Training, cfg: StudyConfig, snr_db: float, cache: Path, dist: ThrowDistribution
) -> NDArray[np.float64]:
    """Second moment (6, 6) of the network's release errors on ``cfg.n_cv`` calibration
    throws drawn at ``snr_db`` (cached like the study's data sets)."""
    seed = 1000 * cfg.seed + CALIBRATION_SEED
    calibration = cached_dataset(cache, cfg.n_cv, seed, dist, snr_db, cfg.rate_hz, cfg.noise)
    X, Y = anticipation_arrays(calibration, cfg.L)
    return residual_covariance(training.model.predict(X) - Y)


def fused_strategy(
    training: Training,
    data: StudyData,
    cfg: StudyConfig,
    cache: Path,
    snr_db: float | None = None,
    gate: bool = True,
) -> FusedStrategy:
    """The fused method of a 3R study: :func:`fused_from` on the study's cross-validation
    set and thrower."""
    return fused_from(training, data.cv, data.dist, cfg, cache, snr_db, gate)


def fused_from(
    training: Training,
    cv: ThrowDataset,
    dist: ThrowDistribution,
    cfg: StudyConfig,
    cache: Path,
    snr_db: float | None = None,
    gate: bool = True,
    without_prior_after: int | None = None,
) -> FusedStrategy:
    """The fused method at the trials' SNR ``snr_db`` (``cfg.catch_snr_db`` by default):
    ``training``'s network (trained on ``cv``, throws of ``dist``); its held-out covariance
    inside the training SNR range, else :func:`calibration_covariance`; the ideal tracker's
    noise at that SNR, by the power rule of ``cfg.noise``; ``without_prior_after`` as
    :class:`~catchsim_client.control.strategies.FusedStrategy` takes it.
    """
    snr = cfg.catch_snr_db if snr_db is None else snr_db
    low, high = cfg.train_snr_db
    if low <= snr <= high:
        cov, _ = prior_covariance(training, cv, cfg)
    else:
        cov = calibration_covariance(training, cfg, snr, cache, dist)
    return FusedStrategy(
        FNNRelease(training.model),
        cov,
        SnrNoise(snr, cfg.rate_hz, power=noise_rules(cfg.noise)[0]),
        start_on=cfg.L,
        gate_samples=GATE_SAMPLES if gate else None,
        without_prior_after=without_prior_after,
    )


def add_fused_argument(parser: argparse.ArgumentParser) -> None:
    """``--no-fused``: leave the fused method out of a study (it runs by default)."""
    parser.add_argument(
        "--no-fused",
        dest="fused",
        action="store_false",
        help="leave out the fused estimator (network prior + Kalman filter)",
    )
