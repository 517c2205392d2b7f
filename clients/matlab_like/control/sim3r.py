"""The kinematic catching simulation of the 3R arm (dissertation section 3.4), no server.

One trial, on the throw clock (t = 0 at the start of phase A, 100 Hz ticks
``t_k = k dt``), until the true ball reaches the floor:

1. the observations with time ``<= t_k`` are handed to the strategy, which returns a
   predicted flight or None;
2. the catch point is the reachable point of the prediction nearest the end-effector;
   with no prediction or no reachable point the arm keeps going to its last catch
   point, or stays if it never had one;
3. one :func:`~catchsim_client.control.ik.ik_step` toward the catch point (it stands still
   within 2 mm);
4. over the tick, the ball (true parabola) and the end-effector (joints interpolated
   linearly, i.e. constant joint velocity over the tick) are compared every
   ``dt / substeps``; the ball is caught the first time it is within ``catch_radius``
   during its flight.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm import tqdm

from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.catch_point import SAMPLE_DT, select_catch_point
from catchsim_client.control.ik import STOP_TOLERANCE, ik_step
from catchsim_client.control.strategies import Strategy
from catchsim_client.control.trial import Trial

CONTROL_DT = 0.01
CATCH_RADIUS = 0.05
SUBSTEPS = 10


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one trial. Times are on the throw clock, NaN when the event never came.

    Parameters
    ----------
    success : bool
        The ball came within the catch radius before the floor.
    min_distance : float, m
        Closest ball to end-effector distance during the flight (up to the catch).
    catch_time : float, s
    start_time : float, s
        First tick at which the arm moved.
    release_time, floor_time : float, s
    t : ndarray, shape (K + 1,), s
        Start times of the K simulated ticks, then the end of the last one (the catch
        time or the floor time).
    q : ndarray, shape (K + 1, 3), rad
        Joint angles at ``t``.
    ee : ndarray, shape (K + 1, 3), m
        End-effector positions at ``t``.
    target : ndarray, shape (K, 3), m
        Catch point pursued during each tick, NaN while the arm had none.
    """

    success: bool
    min_distance: float
    catch_time: float
    start_time: float
    release_time: float
    floor_time: float
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    ee: NDArray[np.float64]
    target: NDArray[np.float64]


def simulate_trial(
    trial: Trial,
    strategy: Strategy,
    arm: Arm3R | None = None,
    q0: ArrayLike | None = None,
    dt: float = CONTROL_DT,
    catch_radius: float = CATCH_RADIUS,
    qdot_max: ArrayLike | None = None,
    tol: float = STOP_TOLERANCE,
    sample_dt: float = SAMPLE_DT,
    substeps: int = SUBSTEPS,
) -> TrialResult:
    """Run one trial.

    Parameters
    ----------
    trial : Trial
    strategy : Strategy
        ``strategy(k, obs) -> Parabola | None``, see
        :mod:`catchsim_client.control.strategies`.
    arm : Arm3R, optional
        Default arm if omitted.
    q0 : array_like, shape (3,), rad, optional
        Initial posture; the best-manipulability posture by default.
    dt : float, s
        Control period.
    catch_radius : float, m
    qdot_max : float or array_like, shape (3,), rad/s, optional
        Joint speed limits; the arm's own by default.
    tol : float, m
        Stop distance of the inverse kinematics.
    sample_dt : float, s
        Trajectory sampling of the catch-point search.
    substeps : int
        Distance checks per tick.

    Returns
    -------
    result : TrialResult
    """
    arm = Arm3R() if arm is None else arm
    q = arm.best_manipulability_posture() if q0 is None else np.asarray(q0, dtype=float)
    t_release, t_floor = trial.release_time, trial.floor_time
    n_ticks = int(np.ceil(t_floor / dt - 1e-9))
    frac = np.linspace(0.0, 1.0, substeps + 1)

    qs, times, targets = [q], [0.0], []
    last_target: NDArray[np.float64] | None = None
    start_time = catch_time = float("nan")
    min_distance = float("inf")
    for k in range(n_ticks):
        t = k * dt
        ee = arm.forward(q)
        prediction = strategy(k, trial.observations(t))
        if prediction is not None:
            catch_point = select_catch_point(arm, prediction, t, ee, sample_dt)
            if catch_point is not None:
                last_target = catch_point.position
        if last_target is None:
            q_next = q
            targets.append(np.full(3, np.nan))
        else:
            q_next = ik_step(arm, q, last_target, dt, qdot_max, tol)
            targets.append(last_target)
        if np.isnan(start_time) and not np.array_equal(q_next, q):
            start_time = t

        ts = t + dt * frac
        in_flight = (ts >= t_release) & (ts <= t_floor)
        if np.any(in_flight):
            ts, f = ts[in_flight], frac[in_flight]
            hand = arm.forward(q + f[:, None] * (q_next - q))
            dist = np.linalg.norm(trial.truth.position(ts) - hand, axis=-1)
            hit = np.flatnonzero(dist <= catch_radius)
            if hit.size:
                catch_time = float(ts[hit[0]])
                min_distance = min(min_distance, float(dist[: hit[0] + 1].min()))
                qs.append(q + f[hit[0]] * (q_next - q))
                times.append(catch_time)
                break
            min_distance = min(min_distance, float(dist.min()))
        q = q_next
        qs.append(q)
        times.append(min(t + dt, t_floor))

    q_path = np.array(qs)
    return TrialResult(
        success=not np.isnan(catch_time),
        min_distance=min_distance,
        catch_time=catch_time,
        start_time=start_time,
        release_time=t_release,
        floor_time=t_floor,
        t=np.array(times),
        q=q_path,
        ee=arm.forward(q_path),
        target=np.array(targets).reshape(-1, 3),
    )


def run_trials(
    trials: Iterable[Trial],
    strategy: Strategy,
    arm: Arm3R | None = None,
    progress: bool = True,
    **options: float | ArrayLike | None,
) -> list[TrialResult]:
    """Run :func:`simulate_trial` on every trial, in order, with one strategy.

    The simulation has no randomness: the same trials give the same results bit for bit.

    Parameters
    ----------
    trials : iterable of Trial
    strategy : Strategy
    arm : Arm3R, optional
    progress : bool
        Show a tqdm progress bar.
    **options
        Passed to :func:`simulate_trial` (``dt``, ``catch_radius``, ``qdot_max``, ...).

    Returns
    -------
    results : list of TrialResult
    """
    arm = Arm3R() if arm is None else arm
    options.setdefault("q0", arm.best_manipulability_posture())
    trials = list(trials)
    return [
        simulate_trial(trial, strategy, arm, **options)
        for trial in tqdm(trials, desc="3R trials", disable=not progress)
    ]


def results_table(results: Sequence[TrialResult]) -> dict[str, NDArray[np.generic]]:
    """Per-trial scalars as columns, ready for a DataFrame or ``np.savez``.

    Parameters
    ----------
    results : sequence of TrialResult

    Returns
    -------
    table : dict of str to ndarray, shape (n,)
        ``success`` (bool), ``min_distance`` (m), ``catch_time``, ``start_time``,
        ``release_time``, ``floor_time`` (s, NaN where the event never came).
    """
    columns = (
        "success",
        "min_distance",
        "catch_time",
        "start_time",
        "release_time",
        "floor_time",
    )
    return {name: np.array([getattr(r, name) for r in results]) for name in columns}


def success_rate(results: Sequence[TrialResult]) -> float:
    """Fraction of trials caught."""
    return float(np.mean([r.success for r in results])) if results else float("nan")
