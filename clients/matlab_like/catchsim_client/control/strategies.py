"""Prediction strategies of the catching simulation: what the arm believes the ball will do.

A strategy is any callable ``strategy(k, obs) -> Parabola | None`` called once per 100 Hz
control tick ``k`` with the observations so far; None means "no prediction yet" (the arm
keeps its last catch point, or stays if it never had one). Strategies are stateless, so
one instance serves every trial and a trial's result depends on its data only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from catchsim_client.predictors.classical import fit_parabola
from catchsim_client.predictors.fused import (
    Gaussian,
    MeasurementNoise,
    fused_posterior,
    prior_gate,
    timing_covariance,
)
from catchsim_client.predictors.parabola import Parabola
from catchsim_server.constants import G

FlightFit = Callable[[NDArray[np.float64], NDArray[np.float64]], Parabola]
"""``fit(t (n,) s, positions (n, 3) m) -> Parabola``: a flight fit from the samples so far."""

ReleasePredictor = Callable[[NDArray[np.float64]], NDArray[np.float64]]
"""``predict(phase_a (L, 6)) -> release (6,)``: release position (m) and velocity (m/s)
from the first L phase-A samples ``[x, y, z, vx, vy, vz]``."""

MIN_FIT_SAMPLES = 3
"""The classical fit has three unknowns per axis for z (a parabola)."""

DIFFUSE_SD = 1e3
"""m and m/s: the prior of a fused estimate that has none, so wide that the flight samples
alone decide."""
FIRST_PASS_SD = 0.01
"""m: measurement sigma of the first pass of a fused estimate without a prior, which only
places the flight for the noise model's second pass."""


@dataclass(frozen=True)
class Observations:
    """What the robot has seen by tick ``k``, on the throw clock (t = 0 at phase-A start).

    Parameters
    ----------
    t : float, s
        Time of the tick.
    phase_a : ndarray, shape (n_a, 6), m and m/s
        Noisy ball (in-hand) position and velocity samples of phase A seen so far.
    phase_a_t : ndarray, shape (n_a,), s
    flight : ndarray, shape (n_f, 3), m
        Noisy ball positions of the flight seen so far.
    flight_t : ndarray, shape (n_f,), s
    truth : Parabola
        The true flight. Privileged: only :class:`OraclePredictor` reads it.
    """

    t: float
    phase_a: NDArray[np.float64]
    phase_a_t: NDArray[np.float64]
    flight: NDArray[np.float64]
    flight_t: NDArray[np.float64]
    truth: Parabola


class Strategy(Protocol):
    """Per-tick predictor: ``strategy(k, obs) -> Parabola | None``."""

    def __call__(self, k: int, obs: Observations) -> Parabola | None: ...


class OraclePredictor:
    """The true trajectory from the first tick on: the upper bound of prediction.

    Not of catching success: when no point of the true flight is reachable it never
    moves, while a noisy fit may still bring the arm within the catch radius
    (:class:`~catchsim_client.control.oracle.BoundOracle`, the studies' oracle, adds a
    near-miss rule and is an empirical bound).
    """

    def __call__(self, k: int, obs: Observations) -> Parabola | None:
        return obs.truth


class DelayedOracle:
    """The true trajectory from when a real predictor could first predict: a timing ceiling.

    What a perfect predictor would catch if it could only start when a real one does. It
    predicts once it has seen ``phase_a_samples`` phase-A samples or ``flight_samples``
    flight samples, whichever comes first: ``(L, k)`` is a perfect anticipation network
    (timed as :class:`AnticipationStrategy`, never switching), ``(None, m)`` a perfect
    in-flight fit from the classical start sample.

    Parameters
    ----------
    phase_a_samples : int or None
        Phase-A samples that start the prediction (None: phase A does not).
    flight_samples : int
        Flight samples that start it in any case (>= 1).
    """

    def __init__(self, phase_a_samples: int | None, flight_samples: int) -> None:
        if flight_samples < 1 or (phase_a_samples is not None and phase_a_samples < 1):
            raise ValueError("sample counts must be >= 1")
        self.phase_a_samples = phase_a_samples
        self.flight_samples = flight_samples

    def __call__(self, k: int, obs: Observations) -> Parabola | None:
        if len(obs.flight_t) >= self.flight_samples:
            return obs.truth
        if self.phase_a_samples is not None and len(obs.phase_a_t) >= self.phase_a_samples:
            return obs.truth
        return None


class ClassicalStrategy:
    """The classical method: a least-squares fit of the flight samples seen so far.

    Parameters
    ----------
    start_after_m : int
        Flight samples needed before the first prediction (>= 3); the arm does not move
        before that.
    fit : callable, optional
        ``fit(t, positions) -> Parabola``; by default
        :func:`~catchsim_client.predictors.classical.fit_parabola` (x and y linear, z a
        free quadratic).
    """

    def __init__(self, start_after_m: int, fit: FlightFit = fit_parabola) -> None:
        if start_after_m < MIN_FIT_SAMPLES:
            raise ValueError(f"start_after_m must be >= {MIN_FIT_SAMPLES}, got {start_after_m}")
        self.start_after_m = start_after_m
        self.fit = fit

    def __call__(self, k: int, obs: Observations) -> Parabola | None:
        if len(obs.flight_t) < self.start_after_m:
            return None
        return self.fit(obs.flight_t, obs.flight)


class AnticipationStrategy:
    """The anticipation method: a release-state prediction first, the classical fit later.

    From the ``start_on``-th phase-A sample on, the parabola of the predicted release
    state; from ``switch_after_k`` flight samples on, the classical fit.

    The release-state prediction carries no release time, and only the path in space
    matters to catch-point selection (the points already flown past are near the
    thrower, far outside the arm's reach). Its parabola starts at the first flight sample
    once the release has been seen, and at the current tick before that (the whole
    predicted flight is still ahead).

    Parameters
    ----------
    release_predictor : callable
        ``predict(phase_a (L, 6)) -> (6,)`` release position and velocity.
    switch_after_k : int
        Flight samples after which the classical fit takes over (>= 3).
    start_on : int
        Phase-A samples the release predictor takes, L (20 in the dissertation).
    fit : callable, optional
        The classical fit, as in :class:`ClassicalStrategy`.
    g : float, m/s^2
        Gravity of the predicted parabola.
    """

    def __init__(
        self,
        release_predictor: ReleasePredictor,
        switch_after_k: int,
        start_on: int = 20,
        fit: FlightFit = fit_parabola,
        g: float = G,
    ) -> None:
        if switch_after_k < MIN_FIT_SAMPLES:
            raise ValueError(f"switch_after_k must be >= {MIN_FIT_SAMPLES}, got {switch_after_k}")
        self.release_predictor = release_predictor
        self.switch_after_k = switch_after_k
        self.start_on = start_on
        self.fit = fit
        self.g = g

    def __call__(self, k: int, obs: Observations) -> Parabola | None:
        if len(obs.flight_t) >= self.switch_after_k:
            return self.fit(obs.flight_t, obs.flight)
        if len(obs.phase_a_t) < self.start_on:
            return None
        release = np.asarray(self.release_predictor(obs.phase_a[: self.start_on]), dtype=float)
        t0 = float(obs.flight_t[0]) if len(obs.flight_t) else obs.t
        return Parabola.from_release(release[:3], release[3:], t0, self.g)


class FusedStrategy:
    """The fused method: the network's release state as the prior of a Kalman filter.

    Before the release (from the ``start_on``-th phase-A sample) the prior's parabola,
    exactly as :class:`AnticipationStrategy` before its switch; from the first flight
    sample on, the posterior of :func:`~catchsim_client.predictors.fused.fused_posterior`
    given every flight sample so far. The prior is placed at the middle of the interval
    between the last phase-A sample and the first flight sample, where the release
    happened, with :func:`~catchsim_client.predictors.fused.timing_covariance` of that
    interval added to ``prior_cov``.

    Stateless like the other strategies: each call recomputes the posterior from the
    observations (one 6 x 6 information solve over the flight samples, tens of
    microseconds), so one instance serves every trial with no reset.

    Parameters
    ----------
    release_predictor : callable
        ``predict(phase_a (L, 6)) -> (6,)`` release position (m) and velocity (m/s).
    prior_cov : array_like, shape (6, 6)
        Covariance of the release predictor's error (m^2, m^2/s, m^2/s^2), e.g.
        :func:`~catchsim_client.predictors.fused.residual_covariance` of held-out
        residuals.
    noise : callable
        Measurement noise model ``noise(prior, t, z) -> R (n, 3, 3)``:
        :class:`~catchsim_client.predictors.fused.SnrNoise` (the ideal tracker at its SNR
        and rate), :class:`~catchsim_client.predictors.fused.CameraNoise` (the depth
        camera), :class:`~catchsim_client.predictors.fused.FixedNoise` (given sigmas).
    start_on : int
        Phase-A samples the release predictor takes, L.
    gate_samples : int or None
        None: no gate. Otherwise the first ``gate_samples`` flight samples (fewer while
        fewer exist) test the prior with
        :func:`~catchsim_client.predictors.fused.prior_gate`, which inflates its covariance
        when they disagree with it.
    gate_probability : float
        The gate's chi-square quantile.
    g : float, m/s^2
    without_prior_after : int or None
        A throw whose phase A gave fewer than ``start_on`` samples (hand out of view, a
        short phase A) has no prior: from this many flight samples on the filter then runs
        from a diffuse one (:data:`DIFFUSE_SD`), the flight samples alone. None: no
        estimate without a prior.
    """

    def __init__(
        self,
        release_predictor: ReleasePredictor,
        prior_cov: NDArray[np.float64],
        noise: MeasurementNoise,
        start_on: int = 20,
        gate_samples: int | None = None,
        gate_probability: float = 0.99,
        g: float = G,
        without_prior_after: int | None = None,
    ) -> None:
        cov = np.asarray(prior_cov, dtype=float)
        if cov.shape != (6, 6):
            raise ValueError(f"prior_cov must have shape (6, 6), got {cov.shape}")
        if gate_samples is not None and gate_samples < 1:
            raise ValueError(f"gate_samples must be >= 1 or None, got {gate_samples}")
        if without_prior_after is not None and without_prior_after < 2:
            raise ValueError(
                f"without_prior_after must be >= 2 (a state needs 2 samples) or None, "
                f"got {without_prior_after}"
            )
        self.release_predictor = release_predictor
        self.prior_cov = cov
        self.noise = noise
        self.start_on = start_on
        self.gate_samples = gate_samples
        self.gate_probability = gate_probability
        self.g = g
        self.without_prior_after = without_prior_after

    def prior(self, obs: Observations) -> Gaussian | None:
        """The release-state prior of ``obs`` (None before ``start_on`` phase-A samples).

        Before the first flight sample it is referenced at the current tick ``obs.t``
        with ``prior_cov`` only.
        """
        if len(obs.phase_a_t) < self.start_on:
            return None
        release = np.asarray(self.release_predictor(obs.phase_a[: self.start_on]), dtype=float)
        if not len(obs.flight_t):
            return Gaussian(obs.t, release, self.prior_cov)
        width = float(obs.flight_t[0] - obs.phase_a_t[-1])
        cov = self.prior_cov + timing_covariance(release, width, self.g)
        return Gaussian(float(obs.flight_t[0]) - 0.5 * width, release, cov)

    def posterior(self, obs: Observations) -> Gaussian | None:
        """The state estimate of ``obs``: the prior, updated by every flight sample."""
        prior = self.prior(obs)
        if prior is None:
            n, after = len(obs.flight_t), self.without_prior_after
            if after is None or n < after:
                return None
            t, z = obs.flight_t, obs.flight
            diffuse = Gaussian(float(t[0]), np.zeros(6), DIFFUSE_SD**2 * np.eye(6))
            rough = fused_posterior(diffuse, t, z, np.full(3, FIRST_PASS_SD), self.g)
            return fused_posterior(diffuse, t, z, self.noise(rough, t, z), self.g)
        if not len(obs.flight_t):
            return prior
        R = self.noise(prior, obs.flight_t, obs.flight)
        if self.gate_samples is not None:
            n = min(self.gate_samples, len(obs.flight_t))
            factor = prior_gate(
                prior, obs.flight_t[:n], obs.flight[:n], R[:n], self.gate_probability, self.g
            )
            prior = Gaussian(prior.t, prior.mean, factor * prior.cov)
        return fused_posterior(prior, obs.flight_t, obs.flight, R, self.g)

    def __call__(self, k: int, obs: Observations) -> Parabola | None:
        estimate = self.posterior(obs)
        return None if estimate is None else estimate.parabola(self.g)
