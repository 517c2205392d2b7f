"""The ideal tracker: a throw's truth sampled at the camera rate plus a noise model, no rendering.

Samples are taken at ``t_k = t0 + k / rate_hz`` on the throw clock from the start of phase A
(k = 0) until the ball reaches the floor. While ``t_k <= T1`` (release) the hand is the seen
object (the ball rides in it); afterwards the ball is. The seen object's track is therefore
continuous in position and velocity across the release, which the velocity fit relies on.

Noise (``mode``):

* ``"snr"``: the AWGN of docs/method.md at ``snr_db``, per coordinate series against its power
  (``power``: its variance, the default, or its mean square, the dissertation's; see
  :mod:`catchsim_server.tracker.noise`); the hand's phase-A samples and the ball's flight
  samples are separate series.
* ``"depth"``: Kinect-like depth-dependent noise for a camera at ``camera_position`` looking
  at ``camera_target`` (see :mod:`catchsim_server.tracker.noise`).
* ``"none"``: truth.

Velocities (``velocity``):

* ``"noisy_truth"`` (default for ``snr`` and ``none``): the true velocity with the same SNR
  noise applied to the velocity series. This is the dissertation's training data, where the
  sensor reports the ball state {pos, vel} with AWGN on each; no camera measures it.
* ``"fit"`` (default for ``depth``): slope of a causal least-squares line through the last
  ``window`` noisy positions of the seen track. It is what a real camera-only tracker can do
  online; its lag is ``(window - 1) / 2`` samples. The track may start with ``rest_samples``
  samples of the hand at rest at its wind-up pose before the throw (``t < 0``; the idle hand
  holds that pose, and the server's tracker sees it), which enter the fit only: with
  ``rest_samples >= window - 1`` the first phase-A sample has a full window. Without them
  the fit has fewer samples at the start and none (NaN) at the first sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from catchsim_server.thrower import Throw
from catchsim_server.tracker.noise import (
    KINECT_K,
    KINECT_LATERAL_K,
    KINECT_SIGMA0,
    NoisePower,
    awgn,
    check_power,
    depth_noise_world,
    snr_sigma,
)

FloatArray = NDArray[np.float64]
NoiseMode = Literal["snr", "depth", "none"]
VelocityMode = Literal["noisy_truth", "fit"]

DEFAULT_CAMERA_POSITION = (2.0, -4.0, 1.5)
"""m, world: 4 m to the side of the throw, as the scene's default camera."""
DEFAULT_CAMERA_TARGET = (2.0, 0.0, 1.3)
"""m, world: midway between the thrower and the robot."""


@dataclass(frozen=True, eq=False)
class TrackerSamples:
    """Timestamped tracker samples of one throw.

    ====================== ========= ====== ==================================================
    field                  shape     unit   meaning
    ====================== ========= ====== ==================================================
    ``t``                  (n,)      s      sample time (throw clock plus ``t0``)
    ``step``               (n,)      1      control step of the sample (int)
    ``hand``               (n, 3)    m      measured hand position, NaN where not seen
    ``hand_velocity``      (n, 3)    m/s    hand velocity estimate, NaN where not seen
    ``hand_valid``         (n,)      bool   the hand is the seen object (t <= release)
    ``ball``               (n, 3)    m      measured ball position in flight, NaN otherwise
    ``ball_velocity``      (n, 3)    m/s    ball velocity estimate, NaN where not seen
    ``ball_valid``         (n,)      bool   the ball is the seen object (t > release)
    ``ball_true``          (n, 3)    m      true ball position (in the hand during phase A)
    ``ball_velocity_true`` (n, 3)    m/s    true ball velocity
    ====================== ========= ====== ==================================================

    World frame throughout. ``position``/``velocity`` give the seen object's track.
    """

    t: FloatArray
    step: NDArray[np.int64]
    hand: FloatArray
    hand_velocity: FloatArray
    hand_valid: NDArray[np.bool_]
    ball: FloatArray
    ball_velocity: FloatArray
    ball_valid: NDArray[np.bool_]
    ball_true: FloatArray
    ball_velocity_true: FloatArray

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Some object is seen, shape (n,)."""
        return self.hand_valid | self.ball_valid

    @property
    def position(self) -> FloatArray:
        """Seen object's measured position, shape (n, 3), m."""
        return np.where(self.hand_valid[:, None], self.hand, self.ball)

    @property
    def velocity(self) -> FloatArray:
        """Seen object's velocity estimate, shape (n, 3), m/s."""
        return np.where(self.hand_valid[:, None], self.hand_velocity, self.ball_velocity)

    def __len__(self) -> int:
        return int(self.t.shape[0])


def causal_slope(x: ArrayLike, dt: float, window: int) -> FloatArray:
    """Slope of the least-squares line through each sample and up to ``window - 1`` before it.

    Parameters
    ----------
    x : array_like, shape (n, d)
        Uniformly sampled series.
    dt : float, s
    window : int, >= 2

    Returns
    -------
    slope : ndarray, shape (n, d), units of x per s; NaN at the first sample
    """
    if window < 2:
        raise ValueError("window must be >= 2")
    x = np.asarray(x, dtype=float)
    slope = np.full_like(x, np.nan)
    for k in range(1, min(window, x.shape[0])):
        slope[k] = _line_slope(x[: k + 1], dt)
    if x.shape[0] >= window:
        centred = np.arange(window) - (window - 1) / 2
        weights = centred / (dt * np.sum(centred**2))
        frames = np.lib.stride_tricks.sliding_window_view(x, window, axis=0)
        slope[window - 1 :] = frames @ weights
    return slope


def _line_slope(x: FloatArray, dt: float) -> FloatArray:
    centred = np.arange(x.shape[0]) - (x.shape[0] - 1) / 2
    return centred @ x / (dt * np.sum(centred**2))


def ideal_track(
    throw: Throw,
    rng: np.random.Generator,
    *,
    rate_hz: float = 100.0,
    mode: NoiseMode = "snr",
    snr_db: float = 40.0,
    camera_position: ArrayLike = DEFAULT_CAMERA_POSITION,
    camera_target: ArrayLike = DEFAULT_CAMERA_TARGET,
    sigma0: float = KINECT_SIGMA0,
    k: float = KINECT_K,
    lateral_k: float = KINECT_LATERAL_K,
    velocity: VelocityMode | None = None,
    window: int = 5,
    power: NoisePower = "variation",
    rest_samples: int = 0,
    t0: float = 0.0,
    start_step: int = 0,
) -> TrackerSamples:
    """Sample ``throw`` at ``rate_hz`` from phase-A start until landing and add noise.

    Parameters
    ----------
    throw : Throw
    rng : numpy.random.Generator
        All noise comes from it.
    rate_hz : float, Hz
    mode : {"snr", "depth", "none"}
    snr_db : float, dB, for ``mode="snr"``
    camera_position, camera_target : array_like, shape (3,), m, for ``mode="depth"``
    sigma0, k, lateral_k : float
        Depth-noise constants (m, 1/m, m/m), for ``mode="depth"``.
    velocity : {"noisy_truth", "fit"}, optional
        Defaults to ``"fit"`` for ``depth`` and ``"noisy_truth"`` otherwise.
    window : int
        Samples in the causal velocity fit.
    power : {"variation", "measured"}
        What ``snr_db`` is taken against, per series (``mode="snr"``).
    rest_samples : int, >= 0
        Samples of the hand at rest at its wind-up pose, one sample period apart before
        ``t = 0``, at the front of the fitted track (``velocity="fit"``); they get the
        phase-A series' noise (SNR: its sigma; depth: at the wind-up pose) and are not
        returned.
    t0 : float, s
        Added to the sample times.
    start_step : int
        Step number of the first sample.

    Returns
    -------
    TrackerSamples
    """
    velocity = velocity or ("fit" if mode == "depth" else "noisy_truth")
    check_power(power)
    if mode == "depth" and velocity == "noisy_truth":
        raise ValueError("velocity='noisy_truth' needs an SNR noise model; use 'fit'")
    if rest_samples < 0 or (rest_samples and velocity != "fit"):
        raise ValueError(f"rest_samples={rest_samples}: a count >= 0, used by velocity='fit' only")
    dt = 1.0 / rate_hz
    n = int(np.floor(throw.duration * rate_hz + 1e-9)) + 1
    k_index = np.arange(n)
    t = k_index * dt
    true_pos, true_vel = throw.ball_state(t)
    in_hand = t <= throw.phase_a_duration
    pos, vel = true_pos.copy(), true_vel.copy()
    for seen in (in_hand, ~in_hand):
        if not seen.any():
            continue
        if mode == "snr":
            pos[seen] = awgn(true_pos[seen], snr_db, rng, axis=0, power=power)
            if velocity == "noisy_truth":
                vel[seen] = awgn(true_vel[seen], snr_db, rng, axis=0, power=power)
        elif mode == "depth":
            pos[seen] = depth_noise_world(
                true_pos[seen], camera_position, camera_target, rng, sigma0, k, lateral_k
            )
    rest, _ = throw.ball_state(np.arange(-rest_samples, 0) * dt)
    if rest_samples and mode == "snr":
        # the rest is the front of the hand's track, so it gets the hand's noise level
        sigma = snr_sigma(true_pos[in_hand], snr_db, axis=0, power=power)
        rest = rest + sigma * rng.standard_normal(rest.shape)
    elif rest_samples and mode == "depth":
        rest = depth_noise_world(rest, camera_position, camera_target, rng, sigma0, k, lateral_k)
    if velocity == "fit":
        vel = causal_slope(np.vstack([rest, pos]), dt, window)[rest_samples:]
    hand_mask, ball_mask = in_hand[:, None], ~in_hand[:, None]
    return TrackerSamples(
        t=np.asarray(t + t0, dtype=np.float64),
        step=k_index + start_step,
        hand=np.where(hand_mask, pos, np.nan),
        hand_velocity=np.where(hand_mask, vel, np.nan),
        hand_valid=in_hand,
        ball=np.where(ball_mask, pos, np.nan),
        ball_velocity=np.where(ball_mask, vel, np.nan),
        ball_valid=~in_hand,
        ball_true=true_pos,
        ball_velocity_true=true_vel,
    )
