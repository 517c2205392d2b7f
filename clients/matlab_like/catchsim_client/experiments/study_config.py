"""The 3R studies' parameters: throws, the shared configuration, its flags and its record."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.sim3r import CATCH_RADIUS
from catchsim_client.dataset import NOISE_SETTINGS, NoiseSetting, describe_noise, noise_rules
from catchsim_server.thrower import ThrowDistribution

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

TRIAL_STREAMS: dict[str, int] = {
    "anticipation": 0,
    "lcurve": 0,
    "fused": 0,
    "snr": 1,
    "switching": 2,
    "joint_speed": 3,
    "window": 4,
    "clusters": 5,
    "static_thrower": 6,
}
"""Catching-throw stream of each 3R study (:attr:`StudyConfig.trials_stream`).

The headline study (``anticipation``) and the studies compared with it throw for throw
(``fused``) use stream 0; ``lcurve`` catches nothing. Each chapter-4 study catches on a
stream of its own, so its throws are disjoint from the headline's and from each other's,
while all share the cross-validation and test throws and so the networks.
"""


def throw_distribution() -> tuple[ThrowDistribution, str]:
    """The 3R study's throws and where they came from.

    Returns
    -------
    dist : ThrowDistribution
        The ``throws:`` section of the ``catch_3r`` scene once that file exists, else
        :data:`CATCH_3R_THROWS`.
    source : str
        ``"scenes/catch_3r.yaml"`` or ``"experiments/study_config.py (CATCH_3R_THROWS)"``.
    """
    try:
        from catchsim_server.scene import load_scene, scene_path

        if scene_path(SCENE).is_file():
            return load_scene(SCENE).throws, f"scenes/{SCENE}.yaml"
    except ImportError:
        pass
    return CATCH_3R_THROWS, "experiments/study_config.py (CATCH_3R_THROWS)"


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
    noise : {"sensor", "dissertation"}
        The ideal tracker's noise (:data:`~catchsim_client.dataset.NoiseSetting`): SNR against
        each series' variance and line-fit velocities, or the dissertation's mean-square
        power and noisy true velocities.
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
    selection : {"clean", "test"}
        Selection protocol of the networks the study uses
        (:mod:`~catchsim_client.predictors.selection`): ``clean`` chooses on validation
        folds only, ``test`` on the test set as the dissertation did.
    trials_stream : int
        Which catching throws: stream 0 is the headline study's, stream ``j >= 1`` a
        chapter-4 study's own (:data:`TRIAL_STREAMS`, :attr:`seeds`).
    """

    seed: int = 0
    n_cv: int = 1000
    n_test: int = 500
    n_trials: int = 500
    train_snr_db: tuple[float, float] = (35.0, 45.0)
    catch_snr_db: float = 40.0
    rate_hz: float = 100.0
    noise: NoiseSetting = "sensor"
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
    selection: str = "clean"
    quick: bool = False
    extra: dict[str, Any] = field(default_factory=dict)
    trials_stream: int = 0

    @property
    def seeds(self) -> dict[str, int]:
        """Dataset seeds: cross-validation, test, trials, and the network sweep.

        The catching throws of stream ``j`` have seed ``1000 seed + 10 j + 3``: stream 0
        is the headline's ``+ 3``; the others stay clear of the ``+ 1`` to ``+ 5`` of the
        other data sets (``+ 5``: the fused method's calibration throws) and below the
        next base seed's.
        """
        base = 1000 * self.seed
        trials = base + 10 * self.trials_stream + 3
        return {"cv": base + 1, "test": base + 2, "trials": trials, "mccv": base + 4}

    def __post_init__(self) -> None:
        noise_rules(self.noise)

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


QUICK: dict[str, Any] = {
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
    parser.add_argument(
        "--selection",
        choices=("clean", "test"),
        default="clean",
        help="network selection: on validation folds only (clean, default) or on the test "
        "set as the dissertation did (test)",
    )
    parser.add_argument(
        "--noise",
        choices=NOISE_SETTINGS,
        default="sensor",
        help="ideal tracker noise: sensor (SNR against each series' variance, line-fit "
        "velocities) or dissertation (against its mean square, noisy true velocities); "
        "default sensor",
    )


def config_from_args(args: argparse.Namespace, study: str = "anticipation") -> StudyConfig:
    """The :class:`StudyConfig` of a parsed command line for ``study``.

    Raises
    ------
    ValueError
        If ``study`` has no entry in :data:`TRIAL_STREAMS`.
    """
    if study not in TRIAL_STREAMS:
        raise ValueError(
            f"study: {study!r} has no catching-throw stream; one of {list(TRIAL_STREAMS)}"
        )
    cfg = StudyConfig(
        seed=args.seed,
        qdot_max=args.qdot_max,
        classical_m=args.classical_m,
        switch_k=args.switch_k,
        workers=args.workers,
        selection=args.selection,
        noise=args.noise,
        quick=args.quick,
        trials_stream=TRIAL_STREAMS[study],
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
        f"{cfg.catch_snr_db:g} dB (trials), {describe_noise(cfg.noise)}; "
        f"seed {cfg.seed} -> {cfg.seeds}; "
        + (
            "the headline's catching throws"
            if cfg.trials_stream == 0
            else f"catching throws of stream {cfg.trials_stream}, disjoint from the headline's"
        )
        + (" [quick]" if cfg.quick else "")
    )


def write_config(cfg: StudyConfig, dist: ThrowDistribution, source: str, out: Path) -> Path:
    """``config.json``: the study parameters, their data seeds beside the headline study's
    (the same but for the catching throws of a chapter-4 study), the throw distribution
    and its source."""
    out.mkdir(parents=True, exist_ok=True)
    data = {
        "config": asdict(cfg),
        "seeds": cfg.seeds,
        "headline_seeds": replace(cfg, trials_stream=0).seeds,
        "throws_source": source,
        "throws": dist.model_dump(mode="json"),
        "arm": asdict(Arm3R()),
    }
    path = out / "config.json"
    path.write_text(json.dumps(data, indent=1, default=str) + "\n")
    return path
