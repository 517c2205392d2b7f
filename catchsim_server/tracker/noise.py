"""Measurement noise models for tracked 3-D points (pure numpy).

* :func:`awgn`: docs/method.md's additive white Gaussian noise at a signal-to-noise ratio. The
  SNR is taken per coordinate series against that series' measured power, ``mean(x**2)``
  (the method's [open] default, the same as MATLAB's ``awgn(x, snr, 'measured')`` per column).
* :func:`depth_noise`: a Kinect-like depth camera. Axial (depth) noise grows with the
  square of the depth, ``sigma_z = sigma0 + k z**2``, with ``k = 1.425e-3 1/m`` from
  Khoshelham & Elberink (2012, Sensors 12(2), 1437-1454: random depth error of ~1.4 mm at
  1 m rising to ~3.6 cm at 5 m). Lateral noise grows linearly with depth,
  ``sigma_xy = lateral_k z``, default ``lateral_k = 1.4e-3`` (Nguyen, Izadi & Lovell 2012:
  ~0.8 px at a 585 px focal length).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

KINECT_SIGMA0 = 0.0
"""Constant part of the axial depth noise, m."""
KINECT_K = 1.425e-3
"""Quadratic coefficient of the axial depth noise, 1/m (Khoshelham & Elberink 2012)."""
KINECT_LATERAL_K = 1.4e-3
"""Lateral noise per metre of depth, m/m (Nguyen, Izadi & Lovell 2012)."""


def snr_sigma(signal: ArrayLike, snr_db: float, axis: int = 0) -> FloatArray:
    """Noise standard deviation giving ``snr_db`` against each series' power ``mean(x**2)``.

    Parameters
    ----------
    signal : array_like, shape (..., n, ...)
    snr_db : float, dB
    axis : int
        The axis along which one series runs (time).

    Returns
    -------
    sigma : ndarray, ``signal``'s shape with ``axis`` of length 1, signal units
    """
    x = np.asarray(signal, dtype=float)
    power = np.mean(x**2, axis=axis, keepdims=True)
    return np.sqrt(power / 10.0 ** (snr_db / 10.0))


def awgn(signal: ArrayLike, snr_db: float, rng: np.random.Generator, axis: int = 0) -> FloatArray:
    """Add white Gaussian noise at ``snr_db`` per series along ``axis``.

    Parameters
    ----------
    signal : array_like, shape (..., n, ...)
        E.g. positions of shape (n, 3): three series of n samples each.
    snr_db : float, dB
        ``10 log10(mean(x**2) / sigma**2)`` for every series.
    rng : numpy.random.Generator
    axis : int
        The time axis.

    Returns
    -------
    noisy : ndarray, same shape as ``signal``
    """
    x = np.asarray(signal, dtype=float)
    return x + snr_sigma(x, snr_db, axis) * rng.standard_normal(x.shape)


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
