"""Throw datasets: phase-A hand tracks, release states and flights, and ``catchsim dataset``.

The throws come from :mod:`catchsim_server.thrower` and the samples from
:mod:`catchsim_server.tracker.ideal`, the same code the server runs. Throw i of a dataset with
seed s is ``throw_from_seed(throw_seed(s, i), dist)``; its noise (and SNR draw) comes from
``default_rng(SeedSequence((throw_seed(s, i), 1)))``, so every throw is reproducible alone.

``generate`` with the defaults is the method's training data (docs/method.md): ideal
tracker at 100 Hz, AWGN with a per-throw SNR drawn uniformly from 35 to 45 dB, position and
velocity of the ball (in the hand) during phase A. Its ``noise`` setting
(:data:`NoiseSetting`) says what the SNR is taken against and where the velocities come
from:

* ``"sensor"`` (default): each series' variance, so the noise does not depend on where the
  world origin is; velocities the causal line fit of the last :data:`VELOCITY_WINDOW` noisy
  positions, over a track that starts with the hand at rest at its wind-up pose, as a
  camera-based tracker (the server's) measures them;
* ``"dissertation"``: each series' mean square (MATLAB's ``'measured'``) and the true
  velocity plus noise, the dissertation's data; the same seed gives the same arrays as
  before the setting existed.

Given a :class:`DepthCamera`, ``generate`` replaces the SNR's AWGN with that camera's
depth-dependent noise at its pose (the server's ``camera.noise`` model ``depth``), with the
``"sensor"`` setting's line-fit velocities: training data as a particular camera sees the
throws.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from catchsim_server.thrower import ThrowDistribution, throw_from_seed, throw_seed
from catchsim_server.tracker.config import CameraConfig
from catchsim_server.tracker.ideal import VelocityMode, ideal_track
from catchsim_server.tracker.noise import (
    KINECT_K,
    KINECT_LATERAL_K,
    KINECT_SIGMA0,
    NoisePower,
)

NoiseSetting = Literal["sensor", "dissertation"]
"""The tracker noise of a dataset: what a sensor would give, or what the dissertation used."""
NOISE_SETTINGS: tuple[NoiseSetting, ...] = get_args(NoiseSetting)
VELOCITY_WINDOW = 5
"""Samples of the ``"sensor"`` velocity fit: the server camera's default ``velocity_window``."""

FORMAT_VERSION = 1
NOISE_STREAM = 1
"""Second word of a throw's noise SeedSequence, keeping noise apart from the throw draw."""
NPZ_NAME = "throws.npz"
MANIFEST_NAME = "manifest.json"

ARRAYS: dict[str, tuple[str, str]] = {
    "phase_a": ("m, m/s", "(N, T, 6) measured hand [x y z vx vy vz] at t <= release, NaN pad"),
    "phase_a_truth": ("m, m/s", "(N, T, 6) true hand state at the same samples, NaN pad"),
    "phase_a_t": ("s", "(N, T) sample times, t = 0 at phase-A start, NaN pad"),
    "phase_a_len": ("1", "(N,) phase-A samples of each throw"),
    "release": ("m, m/s", "(N, 6) true release [x y z vx vy vz]"),
    "release_time": ("s", "(N,) release time T1 on the throw clock"),
    "flight": ("m", "(N, F, 3) measured ball positions after release, NaN pad"),
    "flight_velocity": ("m/s", "(N, F, 3) measured ball velocities after release, NaN pad"),
    "flight_truth": ("m", "(N, F, 3) true ball positions at the same samples, NaN pad"),
    "flight_t": ("s", "(N, F) sample times on the throw clock, NaN pad"),
    "flight_len": ("1", "(N,) flight samples of each throw"),
    "flight_time": ("s", "(N,) release until the ball reaches z = 0"),
    "wind_up": ("m", "(N, 3) hand position at phase-A start"),
    "landing": ("m", "(N, 3) landing point (z = 0)"),
    "aim": ("m", "(N, 3) aim point the flight passes through"),
    "inside_aim": ("bool", "(N,) aim point inside the aim sphere"),
    "snr_db": ("dB", "(N,) SNR of the throw's noise"),
    "seeds": ("1", "(N,) throw seeds (uint64), throw_from_seed(seed, distribution)"),
}


@dataclass(eq=False)
class ThrowDataset:
    """N throws as plain arrays (see ``ARRAYS`` for shapes and units) plus metadata."""

    phase_a: NDArray[np.float64]
    phase_a_truth: NDArray[np.float64]
    phase_a_t: NDArray[np.float64]
    phase_a_len: NDArray[np.int64]
    release: NDArray[np.float64]
    release_time: NDArray[np.float64]
    flight: NDArray[np.float64]
    flight_velocity: NDArray[np.float64]
    flight_truth: NDArray[np.float64]
    flight_t: NDArray[np.float64]
    flight_len: NDArray[np.int64]
    flight_time: NDArray[np.float64]
    wind_up: NDArray[np.float64]
    landing: NDArray[np.float64]
    aim: NDArray[np.float64]
    inside_aim: NDArray[np.bool_]
    snr_db: NDArray[np.float64]
    seeds: NDArray[np.uint64]
    seed: int = 0
    rate_hz: float = 100.0
    distribution: ThrowDistribution = field(default_factory=ThrowDistribution)
    noise: dict[str, object] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.release.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """The array fields by name."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name in ARRAYS}

    def save(self, folder: str | Path) -> Path:
        """Write ``throws.npz`` and ``manifest.json`` into ``folder``; return the manifest path."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        npz = folder / NPZ_NAME
        # mypy matches the unpacked arrays against numpy 2's allow_pickle: bool keyword; naming
        # allow_pickle here instead would store it as an array under numpy 1.26, which we support.
        np.savez(npz, **self.arrays())  # type: ignore[arg-type]
        manifest = {
            "version": FORMAT_VERSION,
            "seed": self.seed,
            "n": len(self),
            "rate_hz": self.rate_hz,
            "noise": self.noise,
            "distribution": self.distribution.model_dump(mode="json"),
            "npz": NPZ_NAME,
            "sha256": _sha256(npz),
            "arrays": {
                name: {"unit": unit, "shape": list(self.arrays()[name].shape), "meaning": text}
                for name, (unit, text) in ARRAYS.items()
            },
        }
        path = folder / MANIFEST_NAME
        path.write_text(json.dumps(manifest, indent=2) + "\n")
        return path

    @classmethod
    def load(cls, folder: str | Path) -> ThrowDataset:
        """Read a dataset written by :meth:`save`, checking the NPZ against its sha256."""
        folder = Path(folder)
        manifest = json.loads((folder / MANIFEST_NAME).read_text())
        if manifest["version"] != FORMAT_VERSION:
            raise ValueError(f"dataset format {manifest['version']}, expected {FORMAT_VERSION}")
        npz = folder / manifest["npz"]
        if _sha256(npz) != manifest["sha256"]:
            raise ValueError(f"{npz}: sha256 does not match the manifest")
        with np.load(npz) as data:
            arrays = {name: data[name] for name in ARRAYS}
        return cls(
            **arrays,
            seed=manifest["seed"],
            rate_hz=manifest["rate_hz"],
            distribution=ThrowDistribution.model_validate(manifest["distribution"]),
            noise=manifest["noise"],
        )


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class DepthCamera:
    """A depth camera's pose and noise constants (the server's ``camera.noise`` ``depth``).

    Attributes
    ----------
    position, target : tuple of 3 float, m, world frame
    sigma0 : float, m
    k : float, 1/m
        Axial sigma ``sigma0 + k d^2`` at depth ``d``.
    lateral_k : float, m/m
        Lateral sigma ``lateral_k d``.
    """

    position: tuple[float, float, float]
    target: tuple[float, float, float]
    sigma0: float = KINECT_SIGMA0
    k: float = KINECT_K
    lateral_k: float = KINECT_LATERAL_K

    @classmethod
    def from_scene(cls, camera: CameraConfig) -> DepthCamera:
        """The camera of a scene (its pose and ``noise`` constants, whatever its model)."""
        (px, py, pz), (tx, ty, tz), noise = camera.position, camera.target, camera.noise
        return cls((px, py, pz), (tx, ty, tz), noise.sigma0, noise.k, noise.lateral_k)

    def as_dict(self) -> dict[str, object]:
        """JSON-able fields, for manifests and cache keys."""
        return {
            "position": list(self.position),
            "target": list(self.target),
            "sigma0": self.sigma0,
            "k": self.k,
            "lateral_k": self.lateral_k,
        }


def _padded(rows: list[np.ndarray], width: int) -> np.ndarray:
    out = np.full((len(rows), width, *rows[0].shape[1:]), np.nan)
    for i, row in enumerate(rows):
        out[i, : row.shape[0]] = row
    return out


def noise_rules(setting: NoiseSetting) -> tuple[NoisePower, VelocityMode]:
    """The SNR power rule and the velocity source of a :data:`NoiseSetting`."""
    if setting == "sensor":
        return "variation", "fit"
    if setting == "dissertation":
        return "measured", "noisy_truth"
    raise ValueError(f"noise setting must be one of {NOISE_SETTINGS}, got {setting!r}")


def describe_noise(setting: NoiseSetting) -> str:
    """A few words naming the noise of a :data:`NoiseSetting`, for study set-ups."""
    if noise_rules(setting)[1] == "fit":
        return (
            f"{setting} noise (SNR against each series' variance, velocities a causal "
            f"{VELOCITY_WINDOW}-sample line fit of the noisy positions)"
        )
    return f"{setting} noise (SNR against each series' mean square, velocities truth + AWGN)"


def _snr_bounds(snr_db: float | tuple[float, float]) -> tuple[float, float]:
    """``(low, high)`` in dB from one SNR or a range."""
    bounds = np.asarray(snr_db, dtype=np.float64)
    if bounds.shape == ():
        return float(bounds), float(bounds)
    if bounds.shape != (2,):
        raise ValueError(
            f"snr_db must be one SNR or a (low, high) pair in dB, got shape {bounds.shape}"
        )
    return float(bounds[0]), float(bounds[1])


def generate(
    n_throws: int,
    seed: int,
    dist: ThrowDistribution | None = None,
    snr_db: float | tuple[float, float] = (35.0, 45.0),
    rate_hz: float = 100.0,
    progress: bool = True,
    noise: NoiseSetting = "sensor",
    camera: DepthCamera | None = None,
) -> ThrowDataset:
    """Sample ``n_throws`` throws and track them with the ideal tracker (AWGN at an SNR).

    Parameters
    ----------
    n_throws : int
    seed : int
        Throw i depends only on (seed, i).
    dist : ThrowDistribution, optional
        Defaults to ``ThrowDistribution()``.
    snr_db : float or (float, float), dB
        Fixed SNR, or a range each throw's SNR is drawn from uniformly.
    rate_hz : float, Hz
    progress : bool
        Show a tqdm bar on stderr.
    noise : {"sensor", "dissertation"}
        See the module's docstring; recorded in the dataset's ``noise`` dict.
    camera : DepthCamera, optional
        Its depth noise instead of the SNR's (``snr_db`` is then unused and ``snr_db`` of the
        dataset NaN); needs ``noise="sensor"``, whose velocity fit it keeps.
    """
    dist = dist or ThrowDistribution()
    low, high = _snr_bounds(snr_db)
    power, velocity = noise_rules(noise)
    if camera is not None and velocity != "fit":
        raise ValueError(f"camera noise needs the line-fit velocities of 'sensor', not {noise!r}")
    # the rest samples give the first phase-A sample a full window, as the server's fit has
    rest = VELOCITY_WINDOW - 1 if velocity == "fit" else 0
    record: dict[str, object] = {"setting": noise, "velocity": velocity}
    if camera is None:
        record["power"] = power
    if velocity == "fit":
        record |= {"window": VELOCITY_WINDOW, "rest_samples": rest}
    noise_model: dict[str, Any] = (
        {"mode": "snr", "power": power}
        if camera is None
        else {
            "mode": "depth",
            "camera_position": camera.position,
            "camera_target": camera.target,
            "sigma0": camera.sigma0,
            "k": camera.k,
            "lateral_k": camera.lateral_k,
        }
    )
    phase_a, phase_a_truth, phase_a_t, flight, flight_v, flight_truth, flight_t = (
        [] for _ in range(7)
    )
    throws, snrs, seeds = [], [], []
    for i in tqdm(range(n_throws), desc="throws", disable=not progress, unit="throw"):
        s = throw_seed(seed, i)
        throw = throw_from_seed(s, dist)
        rng = np.random.default_rng(np.random.SeedSequence((s, NOISE_STREAM)))
        snr = float(rng.uniform(low, high))
        samples = ideal_track(
            throw,
            rng,
            rate_hz=rate_hz,
            snr_db=snr,
            velocity=velocity,
            window=VELOCITY_WINDOW,
            rest_samples=rest,
            **noise_model,
        )
        hand, ball = samples.hand_valid, samples.ball_valid
        phase_a.append(np.hstack([samples.hand[hand], samples.hand_velocity[hand]]))
        phase_a_truth.append(np.hstack([samples.ball_true[hand], samples.ball_velocity_true[hand]]))
        phase_a_t.append(samples.t[hand])
        flight.append(samples.ball[ball])
        flight_v.append(samples.ball_velocity[ball])
        flight_truth.append(samples.ball_true[ball])
        flight_t.append(samples.t[ball])
        throws.append(throw)
        snrs.append(snr if camera is None else float("nan"))
        seeds.append(s)
    a_len = np.array([len(x) for x in phase_a_t], dtype=np.int64)
    f_len = np.array([len(x) for x in flight_t], dtype=np.int64)
    T, F = int(a_len.max()), int(f_len.max())
    return ThrowDataset(
        phase_a=_padded(phase_a, T),
        phase_a_truth=_padded(phase_a_truth, T),
        phase_a_t=_padded(phase_a_t, T),
        phase_a_len=a_len,
        release=np.array([t.release.as_array() for t in throws]),
        release_time=np.array([t.phase_a_duration for t in throws]),
        flight=_padded(flight, F),
        flight_velocity=_padded(flight_v, F),
        flight_truth=_padded(flight_truth, F),
        flight_t=_padded(flight_t, F),
        flight_len=f_len,
        flight_time=np.array([t.flight_time for t in throws]),
        wind_up=np.array([t.wind_up_position for t in throws]),
        landing=np.array([t.landing_point for t in throws]),
        aim=np.array([t.aim_point for t in throws]),
        inside_aim=np.array([t.inside_aim for t in throws], dtype=bool),
        snr_db=np.array(snrs),
        seeds=np.array(seeds, dtype=np.uint64),
        seed=int(seed),
        rate_hz=float(rate_hz),
        distribution=dist,
        noise=(
            {"mode": "snr", "snr_db": [float(low), float(high)], **record}
            if camera is None
            else {"mode": "depth", "camera": camera.as_dict(), **record}
        ),
    )


def anticipation_arrays(ds: ThrowDataset, L: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """The anticipation inputs and targets of docs/method.md section 2.

    Parameters
    ----------
    ds : ThrowDataset
    L : int
        Phase-A samples per input.

    Returns
    -------
    X : ndarray, shape (N, L, 6)
        First L phase-A samples, [x y z] m then [vx vy vz] m/s.
    Y : ndarray, shape (N, 6)
        True release position m and velocity m/s.
    """
    short = int(np.sum(ds.phase_a_len < L))
    if short:
        raise ValueError(f"{short} throws have fewer than L = {L} phase-A samples")
    return ds.phase_a[:, :L, :].copy(), ds.release.copy()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim dataset``."""
    parser.add_argument("--throws", type=int, default=1500, help="throws (default: %(default)s)")
    parser.add_argument(
        "--scene", default="catch_6dof", help="scene whose throw distribution is used"
    )
    parser.add_argument(
        "--snr-db",
        nargs=2,
        type=float,
        default=(35.0, 45.0),
        metavar=("LO", "HI"),
        help="per-throw SNR range, dB (default: 35 45)",
    )
    parser.add_argument("--rate-hz", type=float, default=100.0, help="tracker rate, Hz")
    parser.add_argument(
        "--noise",
        choices=NOISE_SETTINGS,
        default="sensor",
        help="tracker noise: sensor (SNR against each series' variance, line-fit velocities) "
        "or dissertation (against its mean square, noisy true velocities); default sensor",
    )
    parser.add_argument(
        "--plots", action=argparse.BooleanOptionalAction, default=True, help="write figures"
    )


def scene_distribution(scene: str) -> ThrowDistribution:
    """The scene's ``throws:`` section; the defaults while no scene loader is installed."""
    try:
        from catchsim_server.scene import load_scene
    except ImportError:
        print("catchsim dataset: no scene loader, using the default throws", file=sys.stderr)
        return ThrowDistribution()
    return load_scene(scene).throws


def run(args: argparse.Namespace) -> int:
    """``catchsim dataset``: generate, save, plot; print where it went."""
    try:
        dist = scene_distribution(args.scene)
    except ValueError as exc:
        print(f"catchsim dataset: {exc}", file=sys.stderr)
        return 2
    n = min(args.throws, 50) if args.quick else args.throws
    start = time.perf_counter()
    ds = generate(n, args.seed, dist, tuple(args.snr_db), args.rate_hz, True, args.noise)
    manifest = ds.save(args.out)
    elapsed = time.perf_counter() - start
    if args.plots:
        from catchsim_client.dataset_plots import plot_dataset

        plot_dataset(ds, args.out)
    print(
        f"{n} throws ({np.mean(ds.inside_aim):.0%} aimed inside) in {elapsed:.2f} s -> {manifest}"
    )
    return 0
