"""Catch-point selection: the reachable point of a predicted flight nearest the hand.

The dissertation intersects the predicted trajectory with the reachable space and takes
the intersection point nearest the current end-effector. Here the trajectory is sampled
densely in time from now until it reaches the floor and each sample is tested with the
analytic reachability test of :class:`~catchsim_client.control.arm3r.Arm3R`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from catchsim_client.control.arm3r import Arm3R
from catchsim_client.predictors.parabola import Parabola

SAMPLE_DT = 2e-3
# A free least-squares fit can bend upward and never reach the floor; 2 s is longer than
# any flight of the throw distribution (0.5 to 1.2 s).
HORIZON = 2.0


@dataclass(frozen=True)
class CatchPoint:
    """A target for the end-effector.

    Parameters
    ----------
    position : ndarray, shape (3,), m
        World position on the predicted trajectory.
    time : float, s
        Predicted time at which the ball is there.
    """

    position: NDArray[np.float64]
    time: float


def flight_window(
    parabola: Parabola, t_now: float, horizon: float = HORIZON
) -> tuple[float, float] | None:
    """Time interval from ``t_now`` until the predicted ball reaches the floor (z = 0).

    Parameters
    ----------
    parabola : Parabola
    t_now : float, s
    horizon : float, s
        Upper bound on the window length.

    Returns
    -------
    window : tuple of 2 float (s) or None
        ``(t_now, t_floor)``, or None if the predicted ball is already below the floor.
    """
    t_floor = parabola.time_at_height(0.0)
    if np.isnan(t_floor):
        t_floor = t_now + horizon
    t_floor = min(t_floor, t_now + horizon)
    if t_floor <= t_now:
        return None
    return t_now, t_floor


def select_catch_point(
    arm: Arm3R,
    parabola: Parabola,
    t_now: float,
    ee: ArrayLike,
    sample_dt: float = SAMPLE_DT,
    horizon: float = HORIZON,
) -> CatchPoint | None:
    """The reachable point of the predicted flight nearest the end-effector.

    Parameters
    ----------
    arm : Arm3R
    parabola : Parabola
        Predicted ball flight.
    t_now : float, s
        Current time; earlier parts of the trajectory are ignored.
    ee : array_like, shape (3,), m
        Current end-effector position.
    sample_dt : float, s
        Time step of the trajectory samples (2 ms is under 1.5 cm of flight at 7 m/s).
    horizon : float, s
        Longest look-ahead, see :func:`flight_window`.

    Returns
    -------
    catch_point : CatchPoint or None
        None when no sample of the window is reachable.
    """
    window = flight_window(parabola, t_now, horizon)
    if window is None:
        return None
    t_start, t_end = window
    n = int(np.ceil((t_end - t_start) / sample_dt)) + 1
    t = np.linspace(t_start, t_end, n)
    p = parabola.position(t)
    reachable = arm.is_reachable(p)
    if not np.any(reachable):
        return None
    t, p = t[reachable], p[reachable]
    i = int(np.argmin(np.linalg.norm(p - np.asarray(ee, dtype=float), axis=-1)))
    return CatchPoint(position=p[i], time=float(t[i]))
