"""The kinematic catching simulation of the 3R arm (dissertation section 3.4), no server.

The kinematic twin of the served ``catch_3r`` scene. One trial, on the throw clock
(t = 0 at the start of phase A, 100 Hz ticks ``t_k = k dt``), until the catch or the floor:

1. the observations with time ``<= t_k`` are handed to the strategy, which returns a
   predicted flight or None;
2. the catch point is the reachable point of the prediction nearest the end-effector;
   with no prediction or no reachable point the arm keeps going to its last catch
   point, or stays if it never had one;
3. one :func:`~catchsim_client.control.ik.ik_step` toward the catch point (it stands still
   within 2 mm);
4. the tick is cut into ``substeps`` steps (the scene's physics steps, 2.5 ms) and the
   server's catch rule, :class:`catchsim_server.catching.CatchRule` with the scene's catch
   and ball radii, judges each step of flight as the server does: the segment the true
   ball (parabola) swept during the step against the end-effector after it (joints
   interpolated linearly, i.e. constant joint velocity over the tick). As on the server,
   the first step judged is the one after the release step, and the trial ends at
   ``catch`` or at ``floor`` (ball centre at or below one ball radius).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TypedDict, Unpack

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm import tqdm

from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.catch_point import SAMPLE_DT, select_catch_point
from catchsim_client.control.ik import STOP_TOLERANCE, ik_step
from catchsim_client.control.strategies import Strategy
from catchsim_client.control.trial import Trial
from catchsim_server.catching import CatchRule
from catchsim_server.scene import load_scene

_SCENE = load_scene("catch_3r")
CATCH_RULE = CatchRule.from_scene(_SCENE)
"""The served scene's catch rule: ``catch.radius`` (5 cm) and ``ball.radius`` (3.5 cm)."""
CATCH_RADIUS = CATCH_RULE.radius
BALL_RADIUS = CATCH_RULE.ball_radius
CONTROL_DT = _SCENE.physics.control_dt
SUBSTEPS = _SCENE.physics.substeps
"""Rule checks per tick: the scene's physics steps per control step (4)."""


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one trial. Times are on the throw clock, NaN when the event never came.

    Parameters
    ----------
    success : bool
        The rule's outcome was ``catch`` (not ``floor``).
    min_distance : float, m
        Closest ball-segment to end-effector distance of the steps judged (up to the
        outcome).
    catch_time : float, s
    start_time : float, s
        First tick at which the arm moved.
    release_time : float, s
    floor_time : float, s
        Time the true ball centre comes down to one ball radius (the rule's floor).
    t : ndarray, shape (K + 1,), s
        Start times of the K simulated ticks, then the time of the outcome (the catch
        time or the physics step of the floor).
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
    ball_radius: float = BALL_RADIUS,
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
        Catch radius of the rule (the scene's by default).
    ball_radius : float, m
        Floor height of the ball centre (the scene's ball radius by default; 0 for a
        point ball).
    qdot_max : float or array_like, shape (3,), rad/s, optional
        Joint speed limits; the arm's own by default.
    tol : float, m
        Stop distance of the inverse kinematics.
    sample_dt : float, s
        Trajectory sampling of the catch-point search.
    substeps : int
        Rule checks per tick (the scene's physics steps per control step by default).

    Returns
    -------
    result : TrialResult
    """
    arm = Arm3R() if arm is None else arm
    q = arm.best_manipulability_posture() if q0 is None else np.asarray(q0, dtype=float)
    rule = CatchRule(catch_radius, ball_radius)
    t_release = trial.release_time
    t_floor = trial.truth.time_at_height(ball_radius)
    # the floor step lies in tick ceil(t_floor / dt) - 1 up to rounding; the loop ends there
    n_ticks = int(np.ceil(t_floor / dt)) + 1
    steps = np.arange(substeps + 1)
    frac = steps / substeps
    h = dt / substeps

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

        # physics instants of the tick on the throw clock, as the server counts them
        ts = (k * substeps + steps) * h
        judged = ts[:-1] >= t_release
        if np.any(judged):
            first = int(np.argmax(judged))
            f = frac[first + 1 :]
            hand = arm.forward(q + f[:, None] * (q_next - q))
            i, outcome, distances = rule.first_outcome(trial.truth.position(ts[first:]), hand)
            min_distance = min(min_distance, float(distances.min()))
            if i is not None:
                end_time = float(ts[first + 1 + i])
                if outcome == "catch":
                    catch_time = end_time
                qs.append(q + f[i] * (q_next - q))
                times.append(end_time)
                break
        q = q_next
        qs.append(q)
        times.append(t + dt)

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


class TrialOptions(TypedDict, total=False):
    """The keyword arguments of :func:`simulate_trial` that :func:`run_trials` passes on."""

    q0: ArrayLike | None
    dt: float
    catch_radius: float
    ball_radius: float
    qdot_max: ArrayLike | None
    tol: float
    sample_dt: float
    substeps: int


def run_trials(
    trials: Iterable[Trial],
    strategy: Strategy,
    arm: Arm3R | None = None,
    progress: bool = True,
    **options: Unpack[TrialOptions],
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
