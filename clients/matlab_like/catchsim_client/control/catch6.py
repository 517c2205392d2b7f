"""Catching with the 6-DOF arm: a catch point and time on the predicted flight, a Cartesian DMP.

Per prediction update (a new tracker sample, 30 Hz with the scene's camera):

1. The predicted flight (a :class:`~catchsim_client.predictors.parabola.Parabola`) is
   sampled from now to the floor (:func:`path_samples`); samples outside a sphere the arm
   surely cannot leave are dropped on the client, the rest go to the server's IK in one
   ``solve_ik`` round trip (each target seeded with the previous one's solution, so the
   path is solved as a path).
2. The catch point is a sample that is reachable (IK residual within tolerance) *in
   time*: ``margin * max_j |q_j - q_now_j| / qdot_max_j`` is at most the time the ball
   takes to get there; of those, the one needing the least joint time
   (:func:`choose_catch`, rule ``nearest``).
3. The arm's path to it is a :class:`~catchsim_client.control.dmp.FinalVelocityDMP` over
   the six joints towards the point's IK posture, learned once from one minimum-jerk
   demonstration (:func:`demonstration_dmp`), re-targeted (goal, tau, final velocity) at
   every update; its joint positions go to the server every 10 ms control step as
   ``step {joint_targets}`` (:class:`Catch6Controller`).

Why joint space: each joint's speed is then the primitive's own, so the time check at the
catch point covers the whole move. A Cartesian primitive through the server's per-step IK
(``space="cartesian"``, kept for comparison) asks for several times the joints' limits
above the shoulder, where a 15 cm move of the hand takes up to 1.4 rad on joint 3, and the
arm lags it by tens of centimetres (docs/catch6.md). The postures come from the server's
IK (one ``solve_ik`` round trip per update), so the client holds no copy of the
kinematics; the final joint velocity is the finite difference of neighbouring path
postures (:func:`path_joint_velocity`), so it needs no Jacobian either.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from catchsim_client.control.catch_point import flight_window
from catchsim_client.control.dmp import DMPStepper, FinalVelocityDMP
from catchsim_client.control.min_jerk import min_jerk
from catchsim_client.predictors.parabola import Parabola

Array = NDArray[np.float64]

MAX_TARGETS = 256
"""Most targets one ``solve_ik`` request takes (the wire contract)."""
PATH_SPACING = 0.01
"""s between path samples: one control step, 4 to 7 cm of flight. The chosen point lies on
the predicted path whatever the spacing; the spacing only sets how finely the earliest
reachable instant is found."""
TIME_MARGIN = 1.5
"""Factor on the joint-limited travel time of the Cartesian primitive: the server's motors
accelerate at finite torque and the DMP's Cartesian path is not the joint-space straight
line, so a point that the fastest joint reaches exactly in time at full speed is reached
late."""
JOINT_TIME_MARGIN = 2.0
"""Factor on the joint-limited travel time of the joint-space primitive: a minimum-jerk
move from rest peaks at 1.875 times its mean speed, and the re-targeted primitive starts
each correction from the speed it already has (about 7 % more)."""
MAX_FINAL_JOINT_SPEED = 0.5
"""Fraction of each joint's speed limit the joint-space final velocity may ask for, so the
primitive's end stays inside what the motors follow."""
BRANCH_JUMP = 0.3
"""rad: neighbouring path postures farther apart than this on some joint lie on different
IK branches; no final velocity is taken from such a difference."""
VELOCITY_FRACTION = 0.2
"""Final hand velocity as a fraction of the ball's velocity at the catch point (see
:meth:`Catch6Controller.final_velocity`)."""
MAX_FINAL_SPEED = 1.0
"""m/s: cap on the final hand speed, about half the speed the xArm6's wrist reaches with
every joint at 3.14 rad/s near full reach, so the arm can still follow the primitive."""
LOCK_TIME = 0.03
"""s: within this of the catch the goal is no longer moved. A re-planned quintic over the
last few steps asks for accelerations the motors cannot give, so the hand would lag the
primitive exactly when it matters."""
MIN_PHASE_LEFT = 0.1
"""Fraction of its duration a primitive must have left to be re-timed; past that, a new
catch time starts a new primitive from the current state (``tau = left / fraction`` would
blow up)."""


@dataclass(frozen=True)
class Region:
    """A ball around the arm's shoulder outside which no catch point is looked for.

    Parameters
    ----------
    center : ndarray, shape (3,), m
        World position of the shoulder (the second joint's axis).
    radius : float, m
        More than the arm's reach plus the catch offset, so the IK alone decides reach.
    """

    center: Array
    radius: float

    comfort: float = 0.9
    """Fraction of ``radius`` within which a point counts as comfortably reachable."""

    def contains(self, p: Array) -> NDArray[np.bool_]:
        """Which of the points ``p`` (n, 3) lie inside, shape (n,)."""
        return np.linalg.norm(p - self.center, axis=-1) <= self.radius

    def comfortable(self, p: Array) -> NDArray[np.bool_]:
        """Which of the points ``p`` (n, 3) lie within ``comfort * radius``, shape (n,)."""
        return np.linalg.norm(p - self.center, axis=-1) <= self.comfort * self.radius


XARM6_SHOULDER_HEIGHT = 0.267
"""m: joint 2 of the xArm6 above its base (URDF)."""
XARM6_REGION_RADIUS = 0.82
"""m: measured with ``solve_ik`` along 10 random forward rays from joint 2, the catch-zone
centre reaches 0.80 m everywhere and misses 0.82 m by 1.5 cm (more than the 1 cm
tolerance) everywhere. The bound matters for speed: the server spends about 50 ms on
every unreachable target (all its restarts run out), against under 1 ms for a reachable
one."""


def xarm6_region(base_position: ArrayLike) -> Region:
    """The search region of an xArm6 whose base sits at ``base_position`` (3,), m."""
    center = np.asarray(base_position, dtype=float) + [0.0, 0.0, XARM6_SHOULDER_HEIGHT]
    return Region(center, XARM6_REGION_RADIUS)


@dataclass(frozen=True)
class IKBatch:
    """The server's IK of a list of targets (one ``solve_ik`` reply).

    Parameters
    ----------
    positions : ndarray, shape (n, n_joints), rad
    reachable : ndarray of bool, shape (n,)
        Residual within the request's tolerance.
    residual : ndarray, shape (n,), m
    """

    positions: Array
    reachable: NDArray[np.bool_]
    residual: Array


Reach = Callable[[Array, Array, Array | None], IKBatch]
"""``reach(targets (n, 3) m, seed (n_joints,) rad, approach (3,) or None) -> IKBatch``;
``approach`` is the ball's direction of travel (the wire contract's ``approach``)."""


@dataclass(frozen=True)
class CatchTarget:
    """Where and when the hand meets the ball.

    Parameters
    ----------
    position : ndarray, shape (3,), m
        On the predicted flight.
    time : float, s
        Predicted time the ball is there (throw clock).
    ball_velocity : ndarray, shape (3,), m/s
        Predicted ball velocity there.
    joints : ndarray, shape (n_joints,), rad
        The IK posture of the point.
    time_needed : float, s
        Joint-limited travel time from the posture at planning, with the margin.
    on_time : bool
        The ball arrives after ``time_needed``; False for a best-effort target.
    joint_velocity : ndarray, shape (n_joints,), rad/s
        Joint velocity that moves the catch zone along with the ball there (finite
        differences of the path's IK postures; zero across an IK branch change).
    """

    position: Array
    time: float
    ball_velocity: Array
    joints: Array
    time_needed: float
    on_time: bool
    joint_velocity: Array


def path_samples(
    prediction: Parabola,
    t_now: float,
    region: Region,
    spacing: float = PATH_SPACING,
    max_targets: int = MAX_TARGETS,
) -> tuple[Array, Array]:
    """Samples of the predicted flight from ``t_now`` to the floor, inside ``region``.

    Parameters
    ----------
    prediction : Parabola
    t_now : float, s
    region : Region
    spacing : float, s
    max_targets : int
        The earliest this many are kept.

    Returns
    -------
    t : ndarray, shape (n,), s
    p : ndarray, shape (n, 3), m
        Empty when the path never enters the region before the floor.
    """
    window = flight_window(prediction, t_now)
    if window is None:
        return np.zeros(0), np.zeros((0, 3))
    t = np.arange(window[0], window[1], spacing)
    p = prediction.position(t)
    inside = region.contains(p)
    return t[inside][:max_targets], p[inside][:max_targets]


def time_needed(
    q_now: ArrayLike, q: ArrayLike, qdot_max: ArrayLike, margin: float = TIME_MARGIN
) -> Array:
    """Joint-limited travel time to each posture: ``margin * max_j |q_j - q_now_j| / qdot_max_j``.

    Parameters
    ----------
    q_now : array_like, shape (n_joints,), rad
    q : array_like, shape (n, n_joints), rad
    qdot_max : array_like, shape (n_joints,), rad/s
    margin : float

    Returns
    -------
    t : ndarray, shape (n,), s
    """
    dq = np.abs(np.asarray(q, dtype=float) - np.asarray(q_now, dtype=float))
    return margin * np.max(dq / np.asarray(qdot_max, dtype=float), axis=-1)


def choose_catch(
    t: Array,
    p: Array,
    ball_velocity: Array,
    ik: IKBatch,
    q_now: ArrayLike,
    qdot_max: ArrayLike,
    t_now: float,
    margin: float = TIME_MARGIN,
    comfortable: NDArray[np.bool_] | None = None,
    joint_velocity: Array | None = None,
    rule: Literal["earliest", "nearest"] = "earliest",
) -> CatchTarget | None:
    """The path sample the arm reaches in time: the earliest, or the nearest in joint time.

    Samples flagged ``comfortable`` come first: near the edge of the reach the arm is
    stretched out, each centimetre costs large joint motions and a later, corrected
    prediction may move the point out of reach, so the earliest on-time sample inside the
    comfortable part of the reachable set is taken when there is one.

    When no reachable sample can be reached in time, the reachable one with the least
    shortfall (time needed minus time left) is returned, flagged ``on_time=False``: the
    ball still passes near it, and the swept catch check may still see it within the
    radius.

    Parameters
    ----------
    t : ndarray, shape (n,), s
    p : ndarray, shape (n, 3), m
    ball_velocity : ndarray, shape (n, 3), m/s
    ik : IKBatch
        For the targets ``p``, in order.
    q_now : array_like, shape (n_joints,), rad
    qdot_max : array_like, shape (n_joints,), rad/s
    t_now : float, s
    margin : float
    comfortable : ndarray of bool, shape (n,), optional
        Samples well inside the reach (all if omitted).
    joint_velocity : ndarray, shape (n, n_joints), rad/s, optional
        Joint velocity moving with the ball at each sample (zero if omitted).
    rule : {"earliest", "nearest"}
        ``earliest``: the first on-time sample (comfortable ones first). ``nearest``: the
        on-time sample needing the least joint time, the most slack for a later correction
        and the least motion.

    Returns
    -------
    target : CatchTarget or None
        None when no sample is reachable at all.
    """
    if not np.any(ik.reachable):
        return None
    need = time_needed(q_now, ik.positions, qdot_max, margin)
    slack = (t - t_now) - need
    on_time = ik.reachable & (slack >= 0.0)
    preferred = on_time if comfortable is None else on_time & comfortable
    if rule == "nearest" and np.any(on_time):
        i = int(np.argmin(np.where(on_time, need, np.inf)))
    elif np.any(preferred):
        i = int(np.argmax(preferred))
    elif np.any(on_time):
        i = int(np.argmax(on_time))
    else:
        i = int(np.argmax(np.where(ik.reachable, slack, -np.inf)))
    return CatchTarget(
        position=p[i].copy(),
        time=float(t[i]),
        ball_velocity=ball_velocity[i].copy(),
        joints=ik.positions[i].copy(),
        time_needed=float(need[i]),
        on_time=bool(on_time[i]),
        joint_velocity=np.zeros(ik.positions.shape[1])
        if joint_velocity is None
        else joint_velocity[i].copy(),
    )


def path_joint_velocity(t: Array, q: Array, jump: float = BRANCH_JUMP) -> Array:
    """Joint velocities along a path of IK postures, by finite differences.

    Parameters
    ----------
    t : ndarray, shape (n,), s
    q : ndarray, shape (n, n_joints), rad
        Postures of consecutive path samples (solved as a path).
    jump : float, rad
        A neighbour farther than this on any joint is on another IK branch: that side's
        difference is not used (zero velocity when both sides jump).

    Returns
    -------
    qd : ndarray, shape (n, n_joints), rad/s
    """
    n = len(t)
    if n < 2:
        return np.zeros_like(q)
    dq = np.diff(q, axis=0) / np.diff(t)[:, None]
    ok = np.max(np.abs(np.diff(q, axis=0)), axis=1) <= jump
    fwd = np.vstack([np.where(ok[:, None], dq, np.nan), np.full((1, q.shape[1]), np.nan)])
    bwd = np.vstack([np.full((1, q.shape[1]), np.nan), np.where(ok[:, None], dq, np.nan)])
    both = np.stack([fwd, bwd])
    count = np.sum(np.isfinite(both[..., 0]), axis=0)
    total = np.nansum(both, axis=0)
    return np.where(count[:, None] > 0, total / np.maximum(count, 1)[:, None], 0.0)


def demonstration_dmp(
    n_basis: int = 50, duration: float = 1.0, dt: float = 0.01, n_dims: int = 3
) -> FinalVelocityDMP:
    """The primitive, learned once from a minimum-jerk demonstration.

    A straight minimum-jerk move of 1 unit (m, or rad for a joint-space primitive) along
    each of ``n_dims`` axes in ``duration`` s, from rest to rest. Goals, durations and
    final velocities of the catches are the primitive's spatial and temporal scaling and
    its final-velocity adaptation, not new demonstrations.

    Returns
    -------
    dmp : FinalVelocityDMP
        Fitted.
    """
    t = np.arange(round(duration / dt) + 1) * dt
    y, yd, ydd = min_jerk(t, np.zeros(n_dims), np.ones(n_dims))
    return FinalVelocityDMP(n_dims=n_dims, n_basis=n_basis).fit(t, y, yd, ydd)


Space = Literal["joint", "cartesian"]
"""Where the primitive runs: over the six joints towards the catch point's IK posture, or
over the catch-zone centre's position through the server's IK every step."""


class Catch6Controller:
    """Catch point selection and the re-targeted DMP of one throw.

    Parameters
    ----------
    dmp : FinalVelocityDMP
        Fitted primitive (:func:`demonstration_dmp`): ``n_dims = n_joints`` for
        ``space="joint"``, 3 for ``"cartesian"``; shared, never modified.
    reach : Reach
        The IK of a list of targets (the server's ``solve_ik``).
    qdot_max : array_like, shape (n_joints,), rad/s
    region : Region
    dt : float, s
        Control step.
    margin, velocity_fraction, max_final_speed, lock_time : float
        See :data:`TIME_MARGIN` (:data:`JOINT_TIME_MARGIN` for the joint space, the
        default when None), :data:`VELOCITY_FRACTION`, :data:`MAX_FINAL_SPEED`,
        :data:`LOCK_TIME`.
    use_approach : bool
        Also ask the IK to open the catch zone against the ball. Off by default: on six
        oracle throws with the ideal tracker it made ``solve_ik`` 3 to 5 times slower
        (300 against 60 ms median per re-plan) and caught 1 of 6 against 3 of 6.
    space : {"joint", "cartesian"}
        ``joint`` (default): the primitive runs over the joints to the catch point's IK
        posture, sent as joint position targets; each joint's speed need is then what the
        time check sees. ``cartesian``: the primitive runs over the catch-zone centre and
        the server solves each step's IK (the arm lags where that path needs more than the
        joints' limits).
    rule : {"earliest", "nearest"}
        Catch-point rule of :func:`choose_catch`; by default ``nearest`` in joint space,
        ``earliest`` in Cartesian space.

    Attributes
    ----------
    target : CatchTarget or None
        The current catch point.
    stepper : DMPStepper or None
        The running primitive (None until the first catch point).
    """

    def __init__(
        self,
        dmp: FinalVelocityDMP,
        reach: Reach,
        qdot_max: ArrayLike,
        region: Region,
        dt: float = 0.01,
        margin: float | None = None,
        velocity_fraction: float = VELOCITY_FRACTION,
        max_final_speed: float = MAX_FINAL_SPEED,
        lock_time: float = LOCK_TIME,
        use_approach: bool = False,
        space: Space = "joint",
        rule: Literal["earliest", "nearest"] | None = None,
    ) -> None:
        self.qdot_max = np.asarray(qdot_max, dtype=float)
        if space not in ("joint", "cartesian"):
            raise ValueError(f"space must be 'joint' or 'cartesian', got {space!r}")
        wanted = len(self.qdot_max) if space == "joint" else 3
        if dmp.n_dims != wanted:
            raise ValueError(f"a {space}-space primitive must be {wanted}-D, got {dmp.n_dims}")
        self.dmp = dmp
        self.reach = reach
        self.region = region
        self.dt = float(dt)
        self.space: Space = space
        default_margin = JOINT_TIME_MARGIN if space == "joint" else TIME_MARGIN
        self.margin = float(default_margin if margin is None else margin)
        self.rule = rule if rule is not None else "nearest" if space == "joint" else "earliest"
        self.velocity_fraction = float(velocity_fraction)
        self.max_final_speed = float(max_final_speed)
        self.lock_time = float(lock_time)
        self.use_approach = bool(use_approach)
        self.target: CatchTarget | None = None
        self.stepper: DMPStepper | None = None
        # goal, tau and final velocity for the next step of the running primitive
        self._change: tuple[Array, float, Array] | None = None

    def final_velocity(self, ball_velocity: Array) -> Array:
        """The hand's velocity at the catch: a fraction of the ball's, capped.

        Moving along with the ball lowers the speed at which it meets the hand (a softer
        catch with a real gripper) and keeps the catch zone near the ball's line for
        longer, so a small timing error costs less distance. Only a fraction: the ball
        moves at 4 to 7 m/s, the hand can follow at about 2 m/s, and more would carry the
        hand towards the robot's own base after the catch.
        """
        v = self.velocity_fraction * np.asarray(ball_velocity, dtype=float)
        speed = float(np.linalg.norm(v))
        if speed > self.max_final_speed:
            v *= self.max_final_speed / speed
        return v

    def final_joint_velocity(self, joint_velocity: Array) -> Array:
        """The joint-space final velocity: the same fraction of the ball-following joint
        velocity, scaled down so no joint is asked more than :data:`MAX_FINAL_JOINT_SPEED`
        of its limit."""
        v = self.velocity_fraction * np.asarray(joint_velocity, dtype=float)
        worst = float(np.max(np.abs(v) / self.qdot_max))
        if worst > MAX_FINAL_JOINT_SPEED:
            v *= MAX_FINAL_JOINT_SPEED / worst
        return v

    def plan(
        self, prediction: Parabola, t_now: float, q_now: ArrayLike, ee_now: ArrayLike
    ) -> CatchTarget | None:
        """Choose the catch point on ``prediction`` and re-target the primitive to it.

        One call of ``reach`` (one ``solve_ik`` round trip) when the path enters the
        region; none otherwise. Within :data:`LOCK_TIME` of the current catch the plan is
        kept as it is.

        Parameters
        ----------
        prediction : Parabola
        t_now : float, s
        q_now : array_like, shape (n_joints,), rad
            Measured joint positions (the joint-space primitive's start if not running).
        ee_now : array_like, shape (3,), m
            Measured catch-zone centre (the Cartesian primitive's start if not running).

        Returns
        -------
        target : CatchTarget or None
            The catch point in force after the call.
        """
        if self.target is not None and self.target.time - t_now < self.lock_time:
            return self.target
        t, p = path_samples(prediction, t_now, self.region)
        if len(t) == 0:
            return self.target
        v = prediction.velocity(t)
        q_now = np.asarray(q_now, dtype=float)
        # the server turns the catch zone's opening against the ball's direction of travel
        approach = v[0] / max(float(np.linalg.norm(v[0])), 1e-9) if self.use_approach else None
        ik = self.reach(p, q_now, approach)
        target = choose_catch(
            t,
            p,
            v,
            ik,
            q_now,
            self.qdot_max,
            t_now,
            self.margin,
            self.region.comfortable(p),
            path_joint_velocity(t, ik.positions),
            self.rule,
        )
        if target is None:
            return self.target
        self.target = target
        start = q_now if self.space == "joint" else ee_now
        self._retarget(target, t_now, start)
        return target

    def _retarget(self, target: CatchTarget, t_now: float, start: ArrayLike) -> None:
        left = max(target.time - t_now, self.dt)
        if self.space == "joint":
            goal, goal_velocity = target.joints, self.final_joint_velocity(target.joint_velocity)
        else:
            goal, goal_velocity = target.position, self.final_velocity(target.ball_velocity)
        if self.stepper is not None:
            fraction = 1.0 + np.log(max(self.stepper.x, 1e-300)) / self.dmp.alpha_x
            if fraction >= MIN_PHASE_LEFT:
                self._change = (goal, left / fraction, goal_velocity)
                return
            y0, yd0, ydd0 = self.stepper.y, self.stepper.yd, self.stepper.ydd
        else:
            y0 = np.asarray(start, dtype=float)
            yd0, ydd0 = np.zeros_like(y0), np.zeros_like(y0)
        self.stepper = self.dmp.start(
            y0=y0, yd0=yd0, ydd0=ydd0, goal=goal, tau=left, goal_velocity=goal_velocity
        )
        self._change = None

    def command(self) -> Array | None:
        """Advance the primitive by one control step; its position or None.

        Joint positions (n_joints,), rad, in joint space; the catch-zone centre (3,), m, in
        Cartesian space. None until the first catch point: the arm holds its posture.
        """
        if self.stepper is None:
            return None
        if self._change is not None:
            goal, tau, goal_velocity = self._change
            self._change = None
            y, _, _ = self.stepper.step(self.dt, goal=goal, tau=tau, goal_velocity=goal_velocity)
        else:
            y, _, _ = self.stepper.step(self.dt)
        return y
