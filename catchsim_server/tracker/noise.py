"""Measurement noise models for tracked 3-D points (pure numpy).

* :func:`awgn`: docs/method.md's additive white Gaussian noise at a signal-to-noise ratio,
  per coordinate series against that series' power (:data:`NoisePower`):

  - ``"variation"`` (default): the series' variance ``mean((x - mean x)**2)``, the power of
    the motion itself, so moving the world origin leaves the noise unchanged;
  - ``"measured"``: ``mean(x**2)`` of the absolute coordinate, as MATLAB's
    ``awgn(x, snr, 'measured')`` per column and the dissertation's data; it depends on
    where the origin is (a hand 3.8 m down x gets 13 times the noise it gets along y).

  :class:`RunningSnrSigma` is the same noise level online, from the samples so far.
* :func:`depth_noise`: a Kinect-like depth camera. Axial (depth) noise grows with the
  square of the depth, ``sigma_z = sigma0 + k z**2``, with ``k = 1.425e-3 1/m`` from
  Khoshelham & Elberink (2012, Sensors 12(2), 1437-1454: random depth error of ~1.4 mm at
  1 m rising to ~3.6 cm at 5 m). Lateral noise grows linearly with depth,
  ``sigma_xy = lateral_k z``, default ``lateral_k = 1.4e-3`` (Nguyen, Izadi & Lovell 2012:
  ~0.8 px at a 585 px focal length).
"""

from __future__ import annotations

from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
NoisePower = Literal["variation", "measured"]
"""What an SNR is taken against, per series: its variance, or its mean square."""
NOISE_POWERS: tuple[NoisePower, ...] = get_args(NoisePower)

KINECT_SIGMA0 = 0.0
"""Constant part of the axial depth noise, m."""
KINECT_K = 1.425e-3
"""Quadratic coefficient of the axial depth noise, 1/m (Khoshelham & Elberink 2012)."""
KINECT_LATERAL_K = 1.4e-3
"""Lateral noise per metre of depth, m/m (Nguyen, Izadi & Lovell 2012)."""


def check_power(power: str) -> NoisePower:
    """``power`` as a :data:`NoisePower`, or a ValueError naming the choices."""
    if power not in NOISE_POWERS:
        raise ValueError(f"noise power must be one of {NOISE_POWERS}, got {power!r}")
    return power  # type: ignore[return-value]


def snr_sigma(
    signal: ArrayLike, snr_db: float, axis: int = 0, power: NoisePower = "variation"
) -> FloatArray:
    """Noise standard deviation giving ``snr_db`` against each series' power.

    Parameters
    ----------
    signal : array_like, shape (..., n, ...)
    snr_db : float, dB
    axis : int
        The axis along which one series runs (time).
    power : {"variation", "measured"}
        The series' variance ``mean((x - mean x)**2)``, or its mean square ``mean(x**2)``.

    Returns
    -------
    sigma : ndarray, ``signal``'s shape with ``axis`` of length 1, signal units
    """
    x = np.asarray(signal, dtype=float)
    if check_power(power) == "variation":
        x = x - np.mean(x, axis=axis, keepdims=True)
    return np.sqrt(np.mean(x**2, axis=axis, keepdims=True) / 10.0 ** (snr_db / 10.0))


def awgn(
    signal: ArrayLike,
    snr_db: float,
    rng: np.random.Generator,
    axis: int = 0,
    power: NoisePower = "variation",
) -> FloatArray:
    """Add white Gaussian noise at ``snr_db`` per series along ``axis``.

    Parameters
    ----------
    signal : array_like, shape (..., n, ...)
        E.g. positions of shape (n, 3): three series of n samples each.
    snr_db : float, dB
        ``10 log10(P / sigma**2)`` for every series, P its power (see ``power``).
    rng : numpy.random.Generator
    axis : int
        The time axis.
    power : {"variation", "measured"}
        See :func:`snr_sigma`.

    Returns
    -------
    noisy : ndarray, same shape as ``signal``
    """
    x = np.asarray(signal, dtype=float)
    return x + snr_sigma(x, snr_db, axis, power) * rng.standard_normal(x.shape)


class RunningSnrSigma:
    """:func:`snr_sigma` of a 3-D series online: the power of the samples so far.

    A tracker does not know a series' future, so the power of the samples it has seen
    stands in for the whole series' (variance by Welford's update, which a far origin
    does not cancel away).

    Parameters
    ----------
    snr_db : float, dB
    power : {"variation", "measured"}
    """

    def __init__(self, snr_db: float, power: NoisePower = "variation") -> None:
        self.snr_db = snr_db
        self.power = check_power(power)
        self.count = 0
        self._mean = np.zeros(3)
        self._sum = np.zeros(3)

    def update(self, point: ArrayLike) -> FloatArray:
        """Take the true point of one more sample; return the noise sigma for it.

        Parameters
        ----------
        point : array_like, shape (3,), signal units

        Returns
        -------
        sigma : ndarray, shape (3,), signal units; zero for a first sample under
            ``"variation"`` (one sample has no variance)
        """
        x = np.asarray(point, dtype=float)
        self.count += 1
        if self.power == "measured":
            self._sum += x**2
            # the series so far stands for the whole series: its RMS is a one-row series
            rms = np.sqrt(self._sum / self.count)
            return snr_sigma(rms[None, :], self.snr_db, axis=0, power="measured")[0]
        delta = x - self._mean
        self._mean += delta / self.count
        self._sum += delta * (x - self._mean)
        return np.sqrt(self._sum / self.count / 10.0 ** (self.snr_db / 10.0))


def depth_sigma(
    depth: ArrayLike,
    sigma0: float = KINECT_SIGMA0,
    k: float = KINECT_K,
    lateral_k: float = KINECT_LATERAL_K,
) -> tuple[FloatArray, FloatArray]:
    """Axial and lateral noise standard deviations at ``depth``.

    Parameters
    ----------
    depth : array_like, shape (...), m along the optical axis

    Returns
    -------
    sigma_axial : ndarray, shape (...), m
    sigma_lateral : ndarray, shape (...), m
    """
    z = np.asarray(depth, dtype=float)
    return sigma0 + k * z**2, lateral_k * z


def depth_noise(
    points_cam: ArrayLike,
    rng: np.random.Generator,
    sigma0: float = KINECT_SIGMA0,
    k: float = KINECT_K,
    lateral_k: float = KINECT_LATERAL_K,
) -> FloatArray:
    """Corrupt camera-frame points with depth-dependent noise.

    Parameters
    ----------
    points_cam : array_like, shape (..., 3), m
        Camera frame with z the depth along the optical axis.
    rng : numpy.random.Generator
    sigma0 : float, m
    k : float, 1/m
        ``sigma_z = sigma0 + k z**2``.
    lateral_k : float, m/m
        ``sigma_x = sigma_y = lateral_k z``.

    Returns
    -------
    noisy : ndarray, shape (..., 3), m
    """
    p = np.asarray(points_cam, dtype=float)
    axial, lateral = depth_sigma(p[..., 2], sigma0, k, lateral_k)
    sigma = np.stack([lateral, lateral, axial], axis=-1)
    return p + sigma * rng.standard_normal(p.shape)


def camera_rotation(position: ArrayLike, target: ArrayLike) -> FloatArray:
    """World-from-camera rotation of a camera at ``position`` looking at ``target``.

    Columns are the camera's x (right), y (down) and z (optical axis) in world coordinates;
    world z is up. The view must not be vertical.

    Returns
    -------
    rotation : ndarray, shape (3, 3)
    """
    forward = np.asarray(target, dtype=float) - np.asarray(position, dtype=float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    norm = np.linalg.norm(right)
    if norm < 1e-9:
        raise ValueError("camera looks straight up or down; its roll is undefined")
    right /= norm
    return np.stack([right, np.cross(forward, right), forward], axis=1)


def depth_noise_world(
    points: ArrayLike,
    camera_position: ArrayLike,
    camera_target: ArrayLike,
    rng: np.random.Generator,
    sigma0: float = KINECT_SIGMA0,
    k: float = KINECT_K,
    lateral_k: float = KINECT_LATERAL_K,
    rotation: ArrayLike | None = None,
) -> FloatArray:
    """:func:`depth_noise` for world-frame points seen by a camera at ``camera_position``.

    Parameters
    ----------
    points : array_like, shape (..., 3), m, world frame
    camera_position, camera_target : array_like, shape (3,), m, world frame
    rotation : array_like, shape (3, 3), optional
        ``camera_rotation(camera_position, camera_target)``, for callers that corrupt one
        point at a time from a fixed camera (computing it is most of the cost of a point).

    Returns
    -------
    noisy : ndarray, shape (..., 3), m, world frame
    """
    if rotation is None:
        rotation = camera_rotation(camera_position, camera_target)
    rotation = np.asarray(rotation, dtype=float)
    origin = np.asarray(camera_position, dtype=float)
    cam = (np.asarray(points, dtype=float) - origin) @ rotation
    return depth_noise(cam, rng, sigma0, k, lateral_k) @ rotation.T + origin
