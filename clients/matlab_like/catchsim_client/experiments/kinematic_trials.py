"""Kinematic 3R catching trials in parallel worker processes, and the network wrapper they use."""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from catchsim_client.control.sim3r import TrialResult, run_trials
from catchsim_client.control.strategies import Strategy
from catchsim_client.control.trial import Trial
from catchsim_client.experiments.study_config import StudyConfig
from catchsim_client.predictors.fnn import NumpyFNN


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
