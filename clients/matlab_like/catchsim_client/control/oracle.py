"""An oracle meant to bound every method's success: an empirical bound, not one by construction.

:class:`~catchsim_client.control.strategies.OraclePredictor` hands the true flight to the
dissertation's catch-point rule (reachable points of the trajectory only). When no point
of the true flight is reachable it never moves, yet a noisy fit of the same flight can
land inside the reachable space and the arm can pass within the catch radius of the true
ball. :class:`BoundOracle` adds one rule for that case: it goes to the reachable point
nearest the true flight, if that point is within the catch radius (less the IK stop
tolerance) of it. When the true flight does meet the reachable space, it is exactly the
dissertation's rule on the true flight.

Nothing guarantees that no method catches a throw this oracle misses:

* the nearest reachable point is found by a local search (an 8-degree joint grid,
  :data:`GRID_DEG`, against the :data:`NEAR_SAMPLES` flight samples nearest the shoulder,
  then L-BFGS-B from the :data:`STARTS` = 4 best grid points), which can miss the global
  nearest point;
* flights whose nearest reachable point lies between ``catch_radius - tol`` (4.8 cm by
  default) and ``catch_radius`` (5 cm) are never targeted, though the arm may still
  brush them within the radius;
* neither rule checks timing: the catch point is the reachable flight point nearest the
  hand, or the near-miss point, whether or not the arm can get there before the ball,
  while a method with another target may get to its own in time.

So it is an empirical bound: the studies count, throw by throw, the trials a method
caught and the oracle missed (``docs/results.md``, each study's "Oracle (empirical
bound)").

The extra target is handed to the simulation as a ball at rest at that point (a
:class:`Parabola` with zero velocity and acceleration), which the catch-point rule then
selects, so the simulation loop itself is unchanged.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.catch_point import SAMPLE_DT
from catchsim_client.control.ik import STOP_TOLERANCE
from catchsim_client.control.sim3r import CATCH_RADIUS
from catchsim_client.control.strategies import Observations
from catchsim_client.predictors.parabola import Parabola

GRID_DEG = 8.0
"""Joint-grid step of the coarse nearest-point search, deg (refined by L-BFGS-B)."""
NEAR_SAMPLES = 40
"""Flight samples nearest the shoulder that the coarse search compares against."""
STARTS = 4
"""Coarse-grid optima refined by the local search."""


def nearest_reachable(
    arm: Arm3R, flight: Parabola, t_start: float, t_end: float
) -> tuple[NDArray[np.float64], float]:
    """The reachable point nearest a flight segment, and its distance.

    Minimises ``|FK(q) - flight(t)|`` over joint angles within the limits and
    ``t in [t_start, t_end]``: a coarse joint grid against the flight samples nearest the
    shoulder, then bounded L-BFGS-B from the best few grid points.

    Parameters
    ----------
    arm : Arm3R
    flight : Parabola
    t_start, t_end : float, s
        The part of the flight to consider (release to floor).

    Returns
    -------
    point : ndarray, shape (3,), m
        End-effector position of the best posture.
    distance : float, m
    """
    axes = [
        np.linspace(lo, hi, max(2, int(np.degrees(hi - lo) / GRID_DEG) + 1))
        for lo, hi in zip(arm.q_min, arm.q_max, strict=True)
    ]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    hand = arm.forward(grid)
    t = np.linspace(t_start, t_end, max(2, int(np.ceil((t_end - t_start) / SAMPLE_DT)) + 1))
    ball = flight.position(t)
    # Only the part of the flight passing the arm can be near its reach; the rest would
    # make the grid-by-samples distance table large for nothing.
    near = np.argsort(np.linalg.norm(ball - arm.shoulder, axis=-1))[:NEAR_SAMPLES]
    t, ball = t[near], ball[near]
    d2 = ((hand[:, None, :] - ball[None, :, :]) ** 2).sum(-1)
    best_t = d2.argmin(axis=1)
    order = np.argsort(d2[np.arange(len(grid)), best_t])[:STARTS]
    bounds = [*zip(arm.q_min, arm.q_max, strict=True), (t_start, t_end)]

    def cost(x: NDArray[np.float64]) -> float:
        return float(np.sum((arm.forward(x[:3]) - flight.position(x[3])) ** 2))

    best_x, best_cost = None, np.inf
    for i in order:
        x0 = np.append(grid[i], t[best_t[i]])
        res = minimize(cost, x0, method="L-BFGS-B", bounds=bounds)
        if res.fun < best_cost:
            best_x, best_cost = res.x, float(res.fun)
    if best_x is None:
        raise ValueError("no start of the search reached a finite distance (is the flight finite?)")
    return arm.forward(best_x[:3]), float(np.sqrt(best_cost))


class BoundOracle:
    """The true flight, plus a near-miss target when none of it is reachable.

    An empirical upper bound on the methods' success (see the module docstring for why
    it is not one by construction): the studies count the trials that break it.

    Parameters
    ----------
    arm : Arm3R, optional
        The simulated arm (default geometry and limits if omitted).
    catch_radius : float, m
        The simulation's catch radius.
    tol : float, m
        IK stop tolerance: the arm halts within ``tol`` of its target, so a near-miss
        target is used only if it lies within ``catch_radius - tol`` of the true flight.

    Notes
    -----
    Stateless in effect: the near-miss target is a function of the true flight only and
    is memoised per flight, so one instance serves every trial.
    """

    def __init__(
        self,
        arm: Arm3R | None = None,
        catch_radius: float = CATCH_RADIUS,
        tol: float = STOP_TOLERANCE,
    ) -> None:
        self.arm = Arm3R() if arm is None else arm
        self.catch_radius = catch_radius
        self.tol = tol
        self._targets: dict[tuple[float, ...], Parabola | None] = {}

    def _near_miss(self, truth: Parabola, t_release: float) -> Parabola | None:
        key = (truth.t0, *truth.p0, *truth.v0, *truth.a)
        if key not in self._targets:
            t_floor = truth.time_at_height(0.0)
            t = np.arange(t_release, t_floor, SAMPLE_DT)
            target = None
            if not np.any(self.arm.is_reachable(truth.position(t))):
                point, distance = nearest_reachable(self.arm, truth, t_release, t_floor)
                if distance <= self.catch_radius - self.tol:
                    target = Parabola(t_release, point, np.zeros(3), np.zeros(3))
            self._targets[key] = target
        return self._targets[key]

    def __call__(self, k: int, obs: Observations) -> Parabola | None:
        # The true flight starts at its release time t0; the near-miss rule only applies
        # when that flight has no reachable sample at all.
        near_miss = self._near_miss(obs.truth, obs.truth.t0)
        return obs.truth if near_miss is None else near_miss
