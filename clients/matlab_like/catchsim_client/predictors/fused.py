"""The fused estimator: the network's release-state prediction as the prior of a Kalman filter.

The ball flies a drag-free parabola with known gravity, so its whole flight is fixed by one
6-vector, the ball state ``x = [p (m), v (m/s)]`` at a reference time ``tau``:
``p(t) = p + v (t - tau) + a (t - tau)^2 / 2`` with ``a = (0, 0, -g)``. There is no process
noise, so a Kalman filter on the current state and a filter on this fixed state give the
same posterior; the fixed-state form is used because a measurement at time ``t`` is then
linear in ``x`` with ``H(t) = [I, (t - tau) I]`` (3 x 6) and nothing needs propagating.

* Prior: the anticipation network's predicted release state with covariance ``P0``
  (:func:`residual_covariance` of cross-validation residuals), placed at the middle of
  the interval in which the release happened (between the last hand sample and the first
  flight sample) with the timing uncertainty of that interval added
  (:func:`timing_covariance`).
* Measurements: flight positions with covariance ``R_k`` from a noise model
  (:class:`SnrNoise`, :class:`CameraNoise`, :class:`FixedNoise`).
* Gate (optional): when the first flight samples disagree with the prior beyond a
  chi-square quantile of their normalised innovation, the prior covariance is inflated
  by the ratio of that innovation to its expectation (:func:`prior_gate`).

:func:`fused_posterior` computes the posterior from all samples at once (information form,
used by the stateless strategy); :class:`FusedFilter` is the same filter one sample at a
time (covariance form, for a loop that keeps state). They agree to rounding.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import chi2

from catchsim_client.predictors.parabola import Parabola
from catchsim_server.constants import G
from catchsim_server.tracker.noise import (
    KINECT_K,
    KINECT_LATERAL_K,
    KINECT_SIGMA0,
    NoisePower,
    camera_rotation,
    check_power,
    depth_sigma,
)

FloatArray = NDArray[np.float64]

MeasurementNoise = Callable[["Gaussian", FloatArray, FloatArray], FloatArray]
"""``noise(prior, t (n,) s, z (n, 3) m) -> R``: the noise of each flight sample, as per-axis
sigmas ``(n, 3)`` m or covariances ``(n, 3, 3)`` m^2, given the prior (for models that need
the signal) and the samples."""


def _gravity(g: float) -> FloatArray:
    return np.array([0.0, 0.0, -g])


def residual_covariance(residuals: ArrayLike) -> FloatArray:
    """Sample covariance of release-state prediction errors.

    Parameters
    ----------
    residuals : array_like, shape (N, 6)
        Predicted minus true release ``[x y z vx vy vz]`` (m, m/s), N >= 7.

    Returns
    -------
    cov : ndarray, shape (6, 6), m^2, m^2/s, m^2/s^2
        Full covariance about the residuals' mean (the network's bias is left in the
        prior mean; it is part of what the flight samples correct).
    """
    r = np.asarray(residuals, dtype=float)
    if r.ndim != 2 or r.shape[1] != 6 or r.shape[0] < 7:
        raise ValueError(f"residuals must have shape (N >= 7, 6), got {r.shape}")
    # About zero, not the mean: the filter's prior mean is the raw prediction, so its
    # error includes the bias, and an honest covariance must too.
    return r.T @ r / r.shape[0]


def timing_covariance(state: ArrayLike, width: float, g: float = G) -> FloatArray:
    """Covariance a release-time uncertainty adds to a state placed mid-interval.

    The release lies somewhere in an interval of ``width`` s, taken as uniform, so placing
    the state at the interval's middle misplaces it in time by ``delta`` with variance
    ``width^2 / 12``; to first order the state error is ``delta [v, a]``.

    Parameters
    ----------
    state : array_like, shape (6,)
        Release position (m) and velocity (m/s).
    width : float, s
        Length of the interval holding the release (one sample period of the tracker).
    g : float, m/s^2

    Returns
    -------
    cov : ndarray, shape (6, 6)
    """
    x = np.asarray(state, dtype=float)
    j = np.concatenate([x[3:], _gravity(g)])
    return (width**2 / 12.0) * np.outer(j, j)


def _as_covariances(noise: ArrayLike, n: int) -> FloatArray:
    """Measurement covariances ``(n, 3, 3)`` from sigmas (3,), (n, 3) or covariances."""
    r = np.asarray(noise, dtype=float)
    if r.shape == (3,) or r.shape == (n, 3):
        sigma = np.broadcast_to(r, (n, 3))
        out = np.zeros((n, 3, 3))
        out[:, [0, 1, 2], [0, 1, 2]] = sigma**2
        return out
    if r.shape == (n, 3, 3):
        return r
    raise ValueError(
        f"noise must be sigmas (3,) or ({n}, 3), or covariances ({n}, 3, 3); got {r.shape}"
    )


@dataclass(frozen=True)
class Gaussian:
    """A ball state estimate at a reference time.

    Attributes
    ----------
    t : float, s
        Time at which the state holds.
    mean : ndarray, shape (6,)
        Position (m) and velocity (m/s).
    cov : ndarray, shape (6, 6)
    """

    t: float
    mean: FloatArray
    cov: FloatArray

    def parabola(self, g: float = G) -> Parabola:
        """The ballistic flight of the mean state."""
        return Parabola.from_release(self.mean[:3], self.mean[3:], self.t, g)


def _predicted(prior: Gaussian, t: FloatArray, g: float) -> tuple[FloatArray, FloatArray]:
    """Measurement matrices ``(n, 3, 6)`` and the prior mean's predicted positions ``(n, 3)``."""
    dt = t - prior.t
    n = t.size
    H = np.zeros((n, 3, 6))
    idx = np.arange(3)
    H[:, idx, idx] = 1.0
    H[:, idx, idx + 3] = dt[:, None]
    z_hat = prior.mean[:3] + prior.mean[3:] * dt[:, None] + 0.5 * _gravity(g) * dt[:, None] ** 2
    return H, z_hat


def prior_gate(
    prior: Gaussian,
    t: ArrayLike,
    z: ArrayLike,
    R: ArrayLike,
    probability: float = 0.99,
    g: float = G,
) -> float:
    """Inflation of the prior covariance the first flight samples ask for.

    The samples' joint innovation against the prior, ``y = z - z_hat``, has covariance
    ``S = H P0 H^T + R`` if the prior is honest, so ``y^T S^-1 y`` is chi-square with
    ``3 n`` degrees of freedom. Beyond its ``probability`` quantile the prior is taken to
    be too confident by the ratio of that statistic to its mean ``3 n``.

    Parameters
    ----------
    prior : Gaussian
    t : array_like, shape (n,), s
    z : array_like, shape (n, 3), m
    R : array_like
        Sigmas (3,) or (n, 3) m, or covariances (n, 3, 3) m^2.
    probability : float
        Chi-square quantile of the gate.
    g : float, m/s^2

    Returns
    -------
    factor : float, >= 1
        1 when the samples agree with the prior.
    """
    t = np.asarray(t, dtype=float)
    z = np.asarray(z, dtype=float)
    H, z_hat = _predicted(prior, t, g)
    Hs = H.reshape(-1, 6)
    S = Hs @ prior.cov @ Hs.T
    r = np.asarray(R, dtype=float)
    if r.shape in ((3,), (t.size, 3)):
        S[np.diag_indices_from(S)] += np.broadcast_to(r**2, (t.size, 3)).reshape(-1)
    else:
        for k, Rk in enumerate(_as_covariances(r, t.size)):
            S[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] += Rk
    y = (z - z_hat).reshape(-1)
    nis = float(y @ np.linalg.solve(S, y))
    dof = 3 * t.size
    return max(1.0, nis / dof) if nis > _chi2_quantile(probability, dof) else 1.0


@lru_cache(maxsize=256)
def _chi2_quantile(probability: float, dof: int) -> float:
    # scipy's quantile costs ~100 us a call; the gate asks for a handful of values.
    return float(chi2.ppf(probability, dof))


def fused_posterior(
    prior: Gaussian, t: ArrayLike, z: ArrayLike, R: ArrayLike, g: float = G
) -> Gaussian:
    """Posterior of the state at ``prior.t`` given flight samples (information form).

    Parameters
    ----------
    prior : Gaussian
        State at ``prior.t`` (s): position m, velocity m/s, covariance.
    t : array_like, shape (n,), s
        Sample times, any order, n >= 0.
    z : array_like, shape (n, 3), m
        Measured ball positions.
    R : array_like
        Measurement noise: sigmas (3,) or (n, 3) in m, or covariances (n, 3, 3) in m^2.
    g : float, m/s^2

    Returns
    -------
    posterior : Gaussian
        At ``prior.t``; the prior itself when n = 0.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    z = np.asarray(z, dtype=float).reshape(-1, 3)
    if z.shape[0] != t.size:
        raise ValueError(f"z: {z.shape[0]} samples against {t.size} times")
    if t.size == 0:
        return prior
    dt = t - prior.t
    resid = z - 0.5 * _gravity(g) * dt[:, None] ** 2
    info = np.linalg.inv(prior.cov)
    r = np.asarray(R, dtype=float)
    if r.shape in ((3,), (t.size, 3)):
        # Diagonal noise, the common case: the information sums need no 3 x 3 inverses.
        w = np.broadcast_to(1.0 / r**2, (t.size, 3))
        w0, w1, w2 = np.diag(w.sum(axis=0)), np.diag(dt @ w), np.diag(dt**2 @ w)
        Wr = w * resid
    else:
        W = np.linalg.inv(_as_covariances(r, t.size))
        w0 = W.sum(axis=0)
        w1 = np.einsum("k,kij->ij", dt, W)
        w2 = np.einsum("k,kij->ij", dt**2, W)
        Wr = np.einsum("kij,kj->ki", W, resid)
    Lam = info.copy()
    Lam[:3, :3] += w0
    Lam[:3, 3:] += w1
    Lam[3:, :3] += w1
    Lam[3:, 3:] += w2
    eta = info @ prior.mean + np.concatenate([Wr.sum(axis=0), dt @ Wr])
    cov = np.linalg.inv(Lam)
    cov = 0.5 * (cov + cov.T)
    return Gaussian(prior.t, cov @ eta, cov)


class FusedFilter:
    """The fused filter one sample at a time (covariance form), for a loop with state.

    Parameters
    ----------
    prior : Gaussian
        State at the reference time ``prior.t``.
    g : float, m/s^2

    Attributes
    ----------
    state : Gaussian
        The current posterior, at ``prior.t``; :meth:`parabola` is its flight.
    """

    def __init__(self, prior: Gaussian, g: float = G) -> None:
        self.g = g
        self.reset(prior)

    def reset(self, prior: Gaussian) -> None:
        """Start a new throw from ``prior``."""
        self._t = float(prior.t)
        self._x = np.array(prior.mean, dtype=float)
        self._P = np.array(prior.cov, dtype=float)

    @property
    def state(self) -> Gaussian:
        return Gaussian(self._t, self._x.copy(), self._P.copy())

    def update(self, t: float, z: ArrayLike, R: FloatArray) -> None:
        """Take one flight sample.

        Parameters
        ----------
        t : float, s
        z : array_like, shape (3,), m
        R : ndarray, shape (3, 3), m^2
            Its noise covariance.
        """
        dt = t - self._t
        P, x = self._P, self._x
        # P H^T and H P H^T without forming H = [I, dt I].
        PHt = P[:, :3] + dt * P[:, 3:]
        S = PHt[:3] + dt * PHt[3:] + R
        K = np.linalg.solve(S, PHt.T).T
        z_hat = x[:3] + dt * x[3:]
        z_hat[2] -= 0.5 * self.g * dt * dt
        self._x = x + K @ (np.asarray(z, dtype=float) - z_hat)
        self._P = P - K @ PHt.T

    def parabola(self) -> Parabola:
        """The flight of the current mean state."""
        return Parabola.from_release(self._x[:3], self._x[3:], self._t, self.g)


@dataclass(frozen=True)
class FixedNoise:
    """The same measurement noise on every sample.

    Parameters
    ----------
    sigma : array_like, shape (3,), m
        Per-axis standard deviation, world frame.
    """

    sigma: tuple[float, float, float]

    def __call__(self, prior: Gaussian, t: FloatArray, z: FloatArray) -> FloatArray:
        return np.broadcast_to(np.asarray(self.sigma, dtype=float), (t.size, 3))


@dataclass(frozen=True)
class SnrNoise:
    """The ideal tracker's AWGN: per axis, ``sigma^2 = P / 10^(snr/10)``, P the flight's power.

    ``power`` is the tracker's rule (:func:`catchsim_server.tracker.noise.snr_sigma`): the
    flight series' variance ``mean((x - mean x)^2)`` (``"variation"``) or its mean square
    ``mean(x^2)`` (``"measured"``, the dissertation's). The tracker takes it over the whole
    flight, which is not known while the ball flies, so its expectation under the prior
    stands in for it, along the prior's flight sampled on the tracker's grid from the first
    flight sample to the floor (z = 0): ``mean_k (x_hat_k^2 + var x_k)`` for the mean
    square, and ``mean_k ((x_hat_k - mean x_hat)^2 + var(x_k - mean x))`` for the variance.
    The variance terms matter where the signal is small against the prior's spread (the
    lateral axis of a throw aimed straight at the robot); without the mean square's, sigma_y
    is underestimated there, by half in one throw of twenty, and the filter is
    over-confident. Under ``"variation"`` a position offset moves every sample alike and
    drops out; the velocity's spread remains.

    Parameters
    ----------
    snr_db : float, dB
        The tracker's SNR (its specification, not estimated).
    rate_hz : float, Hz
        The tracker's sample rate.
    g : float, m/s^2
    power : {"variation", "measured"}
        The tracker's power rule.
    """

    snr_db: float
    rate_hz: float = 100.0
    g: float = G
    power: NoisePower = "variation"

    def __post_init__(self) -> None:
        check_power(self.power)

    def sigma(self, prior: Gaussian, t_first: float) -> FloatArray:
        """Per-axis sigma (3,) m from the prior's flight, first sample at ``t_first`` s."""
        t_floor = prior.parabola(self.g).time_at_height(0.0)
        if not np.isfinite(t_floor) or t_floor <= t_first:
            t_floor = t_first
        n = int(np.floor((t_floor - t_first) * self.rate_hz + 1e-9)) + 1
        t = t_first + np.arange(n) / self.rate_hz
        H, x = _predicted(prior, t, self.g)
        if self.power == "variation":
            H, x = H - H.mean(axis=0), x - x.mean(axis=0)
        var = np.einsum("kij,jl,kil->ki", H, prior.cov, H)
        return np.sqrt(np.mean(x**2 + var, axis=0) / 10.0 ** (self.snr_db / 10.0))

    def __call__(self, prior: Gaussian, t: FloatArray, z: FloatArray) -> FloatArray:
        return np.broadcast_to(self.sigma(prior, float(t[0])), (t.size, 3))


@dataclass(frozen=True)
class CameraNoise:
    """The depth camera's noise (Kinect-like) at each measured point, as a full covariance.

    Axial sigma ``sigma0 + k d^2`` along the optical axis and lateral ``lateral_k d``
    across it, ``d`` the measured point's depth (the model of
    :mod:`catchsim_server.tracker.noise`), rotated into the world frame.

    Parameters
    ----------
    camera_position, camera_target : tuple of 3 float, m, world frame
    sigma0 : float, m
    k : float, 1/m
    lateral_k : float, m/m
    """

    camera_position: tuple[float, float, float]
    camera_target: tuple[float, float, float]
    sigma0: float = KINECT_SIGMA0
    k: float = KINECT_K
    lateral_k: float = KINECT_LATERAL_K

    def __call__(self, prior: Gaussian, t: FloatArray, z: FloatArray) -> FloatArray:
        rot = camera_rotation(self.camera_position, self.camera_target)
        depth = (z - np.asarray(self.camera_position, dtype=float)) @ rot[:, 2]
        axial, lateral = depth_sigma(depth, self.sigma0, self.k, self.lateral_k)
        var = np.stack([lateral**2, lateral**2, axial**2], axis=-1)
        return np.einsum("ij,kj,lj->kil", rot, var, rot)
