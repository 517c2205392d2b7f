"""The common result of every ball-trajectory predictor: a ballistic parabola.

Classical fits, learned release-state predictions and (later) filters all return a
:class:`Parabola`, so catch-point selection and control consume one type whatever
produced the prediction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from catchsim_server.constants import G


@dataclass(frozen=True)
class Parabola:
    """Drag-free ball flight ``p(t) = p0 + v0 (t - t0) + a (t - t0)^2 / 2``.

    Parameters
    ----------
    t0 : float
        Reference time (s) at which ``p0`` and ``v0`` hold.
    p0 : ndarray, shape (3,)
        Position (m) at ``t0``, world frame.
    v0 : ndarray, shape (3,)
        Velocity (m/s) at ``t0``.
    a : ndarray, shape (3,)
        Constant acceleration (m/s^2); ``(0, 0, -g)`` for a ballistic flight, but a
        free least-squares fit may give any vertical value and a horizontal one of zero.
    """

    t0: float
    p0: NDArray[np.float64]
    v0: NDArray[np.float64]
    a: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name in ("p0", "v0", "a"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,):
                raise ValueError(f"{name} must have shape (3,), got {value.shape}")
            # Frozen dataclass: normalise in place once so every caller sees float arrays.
            object.__setattr__(self, name, value)

    @classmethod
    def from_release(
        cls,
        release_pos: ArrayLike,
        release_vel: ArrayLike,
        t_release: float,
        g: float = G,
    ) -> Parabola:
        """Ballistic flight from a release state.

        Parameters
        ----------
        release_pos : array_like, shape (3,)
            Ball position (m) at release.
        release_vel : array_like, shape (3,)
            Ball velocity (m/s) at release.
        t_release : float
            Release time (s).
        g : float
            Gravitational acceleration (m/s^2), acting along -z.
        """
        return cls(
            t0=float(t_release),
            p0=np.asarray(release_pos, dtype=float),
            v0=np.asarray(release_vel, dtype=float),
            a=np.array([0.0, 0.0, -g]),
        )

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """Ball position (m) at time(s) ``t`` (s); shape ``t.shape + (3,)``."""
        dt = np.asarray(t, dtype=float)[..., None] - self.t0
        return self.p0 + self.v0 * dt + 0.5 * self.a * dt**2

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Ball velocity (m/s) at time(s) ``t`` (s); shape ``t.shape + (3,)``."""
        dt = np.asarray(t, dtype=float)[..., None] - self.t0
        return self.v0 + self.a * dt

    def time_at_height(self, z: float = 0.0) -> float:
        """Latest time (s) at which the ball is at height ``z`` (m), NaN if never.

        With the floor at ``z = 0`` this is the landing time, the end of phase B.
        """
        az, vz, pz = self.a[2], self.v0[2], self.p0[2] - z
        if az == 0.0:
            return self.t0 - pz / vz if vz != 0.0 else float("nan")
        disc = vz**2 - 2.0 * az * pz
        if disc < 0.0:
            return float("nan")
        roots = (-vz + np.array([-1.0, 1.0]) * np.sqrt(disc)) / az
        return float(self.t0 + roots.max())
