"""One throw as the catching simulation consumes it, and adapters that build it.

The simulation needs the true flight (to judge the catch and for the oracle) and the
observations a robot would have had, at their times on the throw clock (t = 0 at the
start of phase A).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from catchsim_client.control.strategies import Observations
from catchsim_client.predictors.parabola import Parabola

if TYPE_CHECKING:
    from catchsim_client.dataset import ThrowDataset
    from catchsim_server.thrower import Throw


@dataclass(frozen=True)
class Trial:
    """One throw as the simulation sees it.

    Parameters
    ----------
    truth : Parabola
        True flight on the throw clock; the trial ends when it reaches z = 0.
    release_time : float, s
        End of phase A; the ball can be caught only after it.
    phase_a : ndarray, shape (T, 6), m and m/s
        Observed (noisy) ball position and velocity during phase A.
    phase_a_t : ndarray, shape (T,), s
    flight : ndarray, shape (F, 3), m
        Observed (noisy) ball positions during the flight.
    flight_t : ndarray, shape (F,), s
    seed : int, optional
        Seed of the throw (``throw_from_seed(seed, distribution)``), when it came from a
        dataset; it names the throw in the studies' per-trial records.
    """

    truth: Parabola
    release_time: float
    phase_a: NDArray[np.float64]
    phase_a_t: NDArray[np.float64]
    flight: NDArray[np.float64]
    flight_t: NDArray[np.float64]
    seed: int | None = None

    @property
    def floor_time(self) -> float:
        """Time the true ball reaches the floor, s."""
        return self.truth.time_at_height(0.0)

    def observations(self, t: float) -> Observations:
        """Everything observed up to time ``t`` (s), inclusive."""
        # Tick times are k * dt in floating point; the slack keeps a sample taken at the
        # same nominal instant visible.
        eps = 1e-9
        n_a = int(np.searchsorted(self.phase_a_t, t + eps, side="right"))
        n_f = int(np.searchsorted(self.flight_t, t + eps, side="right"))
        return Observations(
            t=t,
            phase_a=self.phase_a[:n_a],
            phase_a_t=self.phase_a_t[:n_a],
            flight=self.flight[:n_f],
            flight_t=self.flight_t[:n_f],
            truth=self.truth,
        )


def trial_from_throw(throw: Throw, rate_hz: float = 100.0) -> Trial:
    """A noise-free trial from a thrower :class:`~catchsim_server.thrower.Throw`.

    Samples at ``t = n / rate_hz``; those at or before the release are phase A (ball in
    the hand), the later ones until the floor are the flight.

    Parameters
    ----------
    throw : Throw
    rate_hz : float, Hz

    Returns
    -------
    trial : Trial
    """
    truth = Parabola.from_release(
        throw.release.position, throw.release.velocity, throw.phase_a_duration
    )
    t_floor = truth.time_at_height(0.0)
    t = np.arange(int(np.floor(t_floor * rate_hz)) + 1) / rate_hz
    pos, vel = throw.ball_state(t)
    in_hand = t <= throw.phase_a_duration
    return Trial(
        truth=truth,
        release_time=throw.phase_a_duration,
        phase_a=np.concatenate([pos, vel], axis=-1)[in_hand],
        phase_a_t=t[in_hand],
        flight=pos[~in_hand],
        flight_t=t[~in_hand],
    )


def trials_from_dataset(ds: ThrowDataset) -> list[Trial]:
    """One trial per throw of a :class:`~catchsim_client.dataset.ThrowDataset`.

    The dataset's measured phase-A hand states and flight positions are the observations;
    its true release state and time give the true flight, its ``seeds`` the trial's seed.

    Parameters
    ----------
    ds : ThrowDataset

    Returns
    -------
    trials : list of Trial, length ``len(ds)``
    """
    trials = []
    for i in range(len(ds)):
        n_a, n_f = int(ds.phase_a_len[i]), int(ds.flight_len[i])
        trials.append(
            Trial(
                truth=Parabola.from_release(
                    ds.release[i, :3], ds.release[i, 3:], float(ds.release_time[i])
                ),
                release_time=float(ds.release_time[i]),
                phase_a=ds.phase_a[i, :n_a],
                phase_a_t=ds.phase_a_t[i, :n_a],
                flight=ds.flight[i, :n_f],
                flight_t=ds.flight_t[i, :n_f],
                seed=int(ds.seeds[i]),
            )
        )
    return trials
