"""One 6-DOF catching trial over the wire: tracker samples in, end-effector targets out.

The 3R loop of :mod:`~catchsim_client.experiments.server_trial` (same throw start, sample
book, release detection, strategies and events) with the 6-DOF controller of
:mod:`~catchsim_client.control.catch6` in place of the 3R catch point and IK step. Per
100 Hz control step ``k``, after the reply of step ``k``:

1. if the reply brought new tracker samples, the strategy predicts the flight and the
   controller re-plans (catch point by one ``solve_ik`` round trip, the DMP re-targeted);
2. the DMP advances one step and its position goes out as ``step {joint_targets}`` (or
   ``step {ee_target}`` for a Cartesian primitive; a plain ``step`` while there is no
   catch point yet: the arm holds its home posture).

With the scene's 30 Hz camera a prediction changes every third or fourth step only, so
re-planning on new samples gives every update its plan and no step a redundant one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from catchsim_client.client import Client
from catchsim_client.control.catch6 import (
    Catch6Controller,
    CatchTarget,
    IKBatch,
    Reach,
    Region,
    path_samples,
)
from catchsim_client.control.strategies import Strategy
from catchsim_client.experiments.server_trial import (
    MAX_STEPS,
    ReleaseDetector,
    SampleBook,
    TrialLog,
    record_events,
    record_perception,
    start_throw,
)
from catchsim_client.predictors.parabola import Parabola

if TYPE_CHECKING:
    from catchsim_client.view import RerunView
    from catchsim_server.scene import Scene

IK_TOLERANCE = 0.01
"""m: a target counts as reachable when the catch-zone centre gets within 1 cm of it,
leaving 4 of the 5 cm catch radius to prediction and tracking errors."""


@dataclass
class Catch6Log(TrialLog):
    """A 6-DOF trial: :class:`TrialLog` plus the end-effector and the plans.

    Attributes
    ----------
    ee : ndarray, shape (K, 3), m
        Measured catch-zone centre at ``t`` (the step replies' ``ee_position``).
    command : ndarray, shape (K, 3), m, or (K, n_joints), rad
        DMP position sent for the step after ``t`` (the catch-zone centre, or the joints
        for a joint-space primitive; NaN while holding).
    plan_t : ndarray, shape (P,), s
        Times of the re-plans.
    goals : ndarray, shape (P, 3), m
        Catch point in force after each re-plan.
    goal_times : ndarray, shape (P,), s
        Its predicted catch time.
    on_time : ndarray of bool, shape (P,)
    target : CatchTarget or None
        The last catch point.
    client_step_s : ndarray, shape (K,), s
        Client wall time per step: strategy, catch-point choice and DMP, without the
        ``solve_ik`` round trips.
    wire_step_s : ndarray, shape (K,), s
        Wall time of each ``step`` call.
    ik_call_s : ndarray, shape (P,), s
        Wall time of each ``solve_ik`` call.
    flight_reachable : int
        Samples of the true flight the arm can reach (:func:`reachable_samples`; -1: not
        counted).
    """

    ee: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    command: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    plan_t: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    goals: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    goal_times: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    on_time: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    target: CatchTarget | None = None
    client_step_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    wire_step_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    ik_call_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    flight_reachable: int = -1

    def closest_approach(self) -> float:
        """Least distance (m) between the true ball and the catch-zone centre.

        The relative position is taken as linear between control steps (the ball moves
        4 to 7 cm per step, more than the catch radius, so step samples alone would miss
        it), over the flight up to the outcome event; the event's own distance counts too.
        """
        if self.truth is None or len(self.t) < 2:
            return float("nan")
        t_end = self.event_time if math.isfinite(self.event_time) else self.t[-1]
        keep = (self.t >= self.truth.t0) & (self.t <= t_end + 1e-9)
        rel = self.truth.position(self.t[keep]) - self.ee[keep]
        best = float(np.min(np.linalg.norm(rel, axis=1))) if len(rel) else float("inf")
        if len(rel) >= 2:
            a, d = rel[:-1], np.diff(rel, axis=0)
            s = np.clip(-(a * d).sum(1) / np.maximum((d * d).sum(1), 1e-12), 0.0, 1.0)
            best = min(best, float(np.min(np.linalg.norm(a + s[:, None] * d, axis=1))))
        if math.isfinite(self.event_distance):
            best = min(best, self.event_distance)
        return best

    def prediction_error(self) -> float:
        """Distance (m) from the last catch point to the true ball at its catch time."""
        if self.target is None or self.truth is None:
            return float("nan")
        return float(np.linalg.norm(self.truth.position(self.target.time) - self.target.position))


def server_reach(client: Client, tolerance: float = IK_TOLERANCE) -> tuple[Reach, list[float]]:
    """The server's ``solve_ik`` as a :data:`~catchsim_client.control.catch6.Reach`.

    Returns
    -------
    reach : Reach
    calls : list of float
        Wall time (s) of every call, appended as they happen.
    """
    calls: list[float] = []
    info = client.info()
    lower, upper = np.asarray(info["joint_lower"]), np.asarray(info["joint_upper"])

    def reach(targets: NDArray[np.float64], seed: NDArray[np.float64], approach: Any) -> IKBatch:
        tic = time.perf_counter()
        reply = client.call(
            "solve_ik",
            targets=targets.tolist(),
            # measured positions sit on a limit give or take rounding, which the server
            # refuses in a seed
            seed=np.clip(seed, lower, upper).tolist(),
            approach=None if approach is None else [float(v) for v in approach],
            tolerance=tolerance,
        )
        calls.append(time.perf_counter() - tic)
        results = reply["results"]
        return IKBatch(
            positions=np.array([r["positions"] for r in results], dtype=float),
            reachable=np.array([r["reachable"] for r in results], dtype=bool),
            residual=np.array([r["residual"] for r in results], dtype=float),
        )

    return reach, calls


def reachable_samples(
    reach: Reach, region: Region, truth: Parabola, q_home: NDArray[np.float64]
) -> int:
    """How many 10 ms samples of the true flight the arm can reach: those inside ``region``,
    solved by ``solve_ik`` as a path from ``q_home`` within the IK tolerance (one round
    trip). A throw whose count is 0 never enters the reachable catch zone.
    """
    _, p = path_samples(truth, truth.t0, region)
    if len(p) == 0:
        return 0
    return int(np.count_nonzero(reach(p, q_home, None).reachable))


def run_catch6_trial(
    client: Client,
    strategy: Strategy,
    controller: Catch6Controller,
    seed: int,
    idle_steps: int,
    detector: ReleaseDetector | None = None,
    ik_calls: list[float] | None = None,
    view: RerunView | None = None,
) -> Catch6Log:
    """Play one throw on the server with ``strategy`` predicting and ``controller`` moving.

    Parameters
    ----------
    client : Client
        Connected to a running ``catch_6dof`` server in synchronous mode.
    strategy : Strategy
    controller : Catch6Controller
        Fresh for this throw (it keeps the throw's plan).
    seed : int
        Reset seed.
    idle_steps : int
        Steps at rest before the throw (cover the tracker's velocity window).
    detector : ReleaseDetector, optional
        Fresh release detector for this throw (default settings if omitted).
    ik_calls : list of float, optional
        The wall-time list :func:`server_reach` fills for ``controller.reach``; the trial's
        share is moved to the log.
    view : RerunView, optional
        Gets every step reply and each re-plan's predicted path and catch point (outside
        the timed parts of the loop).

    Returns
    -------
    log : Catch6Log
    """
    start = start_throw(client, seed, idle_steps)
    reply, t_start, truth = start.reply, start.t_start, start.truth
    if view is not None:
        view.new_throw()
    log = Catch6Log(
        seed=seed, throw_seed=start.throw_seed, inside_aim=start.inside_aim, truth=truth
    )
    first_call = 0 if ik_calls is None else len(ik_calls)
    book = SampleBook(t_start, detector)
    q = np.asarray(reply["joints"]["positions"], dtype=float)
    ee = np.asarray(reply["ee_position"], dtype=float)
    t = float(reply["time"]) - t_start
    width = 3 if controller.space == "cartesian" else len(q)
    handles = None if controller.space == "cartesian" else client.info()["joint_handles"]
    seen = 0
    times, qs, ees, commands, client_s, wire_s = [], [], [], [], [], []
    plan_t, goals, goal_times, on_time = [], [], [], []
    for k in range(MAX_STEPS):
        tic = time.perf_counter()
        ik_before = 0.0 if ik_calls is None else sum(ik_calls[first_call:])
        if len(book) > seen:
            seen = len(book)
            prediction = strategy(k, book.observations(t, truth))
            if prediction is not None:
                target = controller.plan(prediction, t, q, ee)
                if target is not None:
                    plan_t.append(t)
                    goals.append(target.position)
                    goal_times.append(target.time)
                    on_time.append(target.on_time)
        position = controller.command()
        if position is not None and math.isnan(log.start_time):
            log.start_time = t
        toc = time.perf_counter()
        ik_spent = (0.0 if ik_calls is None else sum(ik_calls[first_call:])) - ik_before
        times.append(t)
        qs.append(q)
        ees.append(ee)
        commands.append(np.full(width, np.nan) if position is None else position)
        if position is None:
            reply = client.call("step", n=1)
        elif handles is not None:
            targets = {"handles": handles, "positions": [float(v) for v in position]}
            reply = client.call("step", n=1, joint_targets=targets)
        else:
            reply = client.call("step", n=1, ee_target=_ee_target(position, controller))
        wire = time.perf_counter() - toc
        client_s.append(toc - tic - ik_spent)
        wire_s.append(wire)
        book.add(reply["tracker"])
        if view is not None:
            view.log_step(reply)
            if plan_t and plan_t[-1] == t:
                ahead = np.linspace(t, t + 1.2, 121)
                path = prediction.position(ahead) if prediction is not None else None
                if path is not None:
                    view.log_prediction(path[path[:, 2] > 0.0], goals[-1])
        q = np.asarray(reply["joints"]["positions"], dtype=float)
        ee = np.asarray(reply["ee_position"], dtype=float)
        t = float(reply["time"]) - t_start
        if record_events(log, reply["events"], t_start):
            times.append(t)
            qs.append(q)
            ees.append(ee)
            commands.append(np.full(width, np.nan))
            break
    log.t, log.q, log.ee, log.command = (
        np.array(times),
        np.array(qs),
        np.array(ees),
        np.array(commands),
    )
    log.qdot = np.gradient(log.q, log.t, axis=0) if len(log.t) > 1 else np.zeros_like(log.q)
    log.plan_t, log.goals = np.array(plan_t), np.array(goals).reshape(-1, 3)
    log.goal_times, log.on_time = np.array(goal_times), np.array(on_time, dtype=bool)
    log.target = controller.target
    log.client_step_s, log.wire_step_s = np.array(client_s), np.array(wire_s)
    log.compute_s, log.wire_s = float(np.sum(client_s)), float(np.sum(wire_s))
    if ik_calls is not None:
        log.ik_call_s = np.array(ik_calls[first_call:])
    record_perception(log, book, t, truth)
    return log


def _ee_target(position: NDArray[np.float64], controller: Catch6Controller) -> dict[str, Any]:
    """``step``'s ``ee_target``: the DMP position, facing the ball when a target is known."""
    target: dict[str, Any] = {"position": [float(v) for v in position]}
    if controller.target is not None and controller.use_approach:
        v = controller.target.ball_velocity
        target["approach"] = [float(c) for c in v / max(float(np.linalg.norm(v)), 1e-9)]
    return target


class Catch6Trial(NamedTuple):
    """One trial of the study: ``method`` on the throw of reset seed ``seed``; with
    ``count_reachable`` the trial also counts the true flight's reachable samples (one per
    throw: the first method's trial of each seed)."""

    method: str
    seed: int
    count_reachable: bool = False


@dataclass
class Catch6Worker:
    """The 6-DOF study on one server (a :data:`~catchsim_client.experiments.shards.TrialWorker`).

    Each trial gets a fresh controller and release detector; the strategies keep nothing
    between calls, so a trial's result depends on its method and seed only.

    Parameters
    ----------
    methods : dict of str to Strategy
    scene : Scene
        The ``catch_6dof`` scene (robot base, camera rate, control step).
    view_to : tuple of (str or None, bool)
        ``.rrd`` path or None, spawn a viewer: with either, every step goes to a
        :class:`~catchsim_client.view.RerunView` (throws one after another on its
        ``frame`` timeline).
    """

    methods: dict[str, Strategy]
    scene: Scene
    view_to: tuple[str | None, bool] = (None, False)

    @contextmanager
    def __call__(self, client: Client) -> Iterator[Callable[[Catch6Trial], Catch6Log]]:
        from catchsim_client.control.catch6 import demonstration_dmp, xarm6_region
        from catchsim_client.experiments.catch6 import idle_steps

        region = xarm6_region(self.scene.robot.base_position)
        idle = idle_steps(self.scene)
        client.set_synchronous(True)
        info = client.info()
        dt, qdot_max = float(info["control_dt"]), info["joint_max_velocity"]
        reach, calls = server_reach(client)
        dmp = demonstration_dmp(n_dims=len(qdot_max))
        view = None
        if self.view_to[0] is not None or self.view_to[1]:
            from catchsim_client.view import RerunView

            view = RerunView(client, record=self.view_to[0], spawn=self.view_to[1], camera_every=5)

        def run(trial: Catch6Trial) -> Catch6Log:
            controller = Catch6Controller(dmp, reach, qdot_max, region, dt)
            # at 30 Hz phase A has 12 to 21 frames, some out of view: 5 give the median
            detector = ReleaseDetector(min_samples=5)
            strategy = self.methods[trial.method]
            log = run_catch6_trial(
                client, strategy, controller, trial.seed, idle, detector, calls, view
            )
            if trial.count_reachable and log.truth is not None and len(log.q):
                log.flight_reachable = reachable_samples(reach, region, log.truth, log.q[0])
            return log

        try:
            yield run
        finally:
            if view is not None:
                view.close()
        client.stop()
