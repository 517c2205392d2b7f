"""The human thrower: phase-A hand motion, release and the throw distribution (pure numpy).

A throw has two phases on one clock, ``t = 0`` at the start of phase A:

* phase A, ``0 <= t <= T1``: the hand, holding the ball, follows a quintic polynomial per
  axis from a wind-up pose (at rest, zero acceleration) to the release state; the release
  velocity is an end boundary condition and the release acceleration is zero, so the hand
  reaches its peak speed at release, as in a human throw;
* phase B, ``t > T1``: the ball flies on the drag-free parabola until it reaches the floor
  (z = 0) at ``T1 + flight_time``, and rests at the landing point afterwards.

Flight time is the time from release until the ball's centre reaches z = 0 (phase B of
docs/method.md). Throws are sampled by rejection, see :func:`sample_throw`. Everything is
pure numpy so clients and dataset tools use the same code as the server.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from catchsim_server.constants import G, Vec3

FloatArray = NDArray[np.float64]


def _ordered(value: tuple[float, float]) -> tuple[float, float]:
    if value[0] > value[1]:
        raise ValueError(f"range must be (low, high) with low <= high, got {value}")
    return value


Range = Annotated[tuple[float, float], AfterValidator(_ordered)]


class ThrowDistribution(BaseModel):
    """Where, how fast and how throws are sampled (a scene's ``throws:`` section).

    All ranges are ``(low, high)`` and sampled uniformly; see :func:`sample_throw` for the
    constraints that shape the accepted throws.
    """

    model_config = ConfigDict(
        extra="forbid", allow_inf_nan=False, frozen=True, validate_default=True
    )

    distance: Range = Field(
        (3.0, 4.0), description="horizontal distance of the release point from the robot base, m"
    )
    lateral: Range = Field((-0.5, 0.5), description="y of the release point, m")
    release_height: Range = Field((1.2, 1.9), description="z of the release point, m")
    speed: Range = Field((4.0, 7.0), description="release speed, m/s")
    flight_time: Range = Field(
        (0.5, 1.2), description="time from release until the ball reaches z = 0, s"
    )
    aim_center: Vec3 = Field(
        [0.35, 0.0, 1.1], description="centre of the aim sphere (arm's reachable space), m"
    )
    aim_radius: float = Field(0.45, gt=0, description="radius of the aim sphere, m")
    outside_fraction: float = Field(
        0.2, ge=0, le=1, description="fraction of throws aimed into the shell outside the sphere"
    )
    outside_radius: float = Field(
        0.9, gt=0, description="outer radius of the shell for outside aims, m"
    )
    aim_min_height: float = Field(0.2, ge=0, description="lowest z of an aim point, m")
    high_arc_fraction: float = Field(
        0.5, ge=0, le=1, description="probability of trying the high-arc launch solution"
    )
    phase_a_duration: Range = Field(
        (0.4, 0.7), description="duration of the hand motion before release, s"
    )
    wind_up_back: Range = Field(
        (0.1, 0.4), description="wind-up offset behind the release point, against the throw, m"
    )
    wind_up_lateral: Range = Field(
        (-0.1, 0.1), description="wind-up offset sideways (left of the throw direction), m"
    )
    wind_up_vertical: Range = Field((-0.3, 0.1), description="wind-up offset in z, m")
    max_attempts: int = Field(
        10_000, ge=1, description="rejection-sampling attempts per throw before giving up"
    )

    @model_validator(mode="after")
    def _consistent(self) -> ThrowDistribution:
        if self.outside_radius < self.aim_radius:
            raise ValueError("outside_radius must be >= aim_radius")
        if self.distance[0] <= max(abs(self.lateral[0]), abs(self.lateral[1])):
            raise ValueError("distance low must exceed the largest |lateral|")
        if self.speed[0] <= 0 or self.flight_time[0] <= 0 or self.phase_a_duration[0] <= 0:
            raise ValueError("speed, flight_time and phase_a_duration must be positive")
        if self.release_height[0] <= 0:
            raise ValueError("release_height must be above the floor")
        return self


@dataclass(frozen=True, eq=False)
class ReleaseState:
    """The ball's state at release, world frame.

    Parameters
    ----------
    position : ndarray, shape (3,), m
    velocity : ndarray, shape (3,), m/s
    """

    position: FloatArray
    velocity: FloatArray

    def __post_init__(self) -> None:
        for name in ("position", "velocity"):
            value = np.array(getattr(self, name), dtype=float).reshape(3)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    def as_array(self) -> FloatArray:
        """Return ``[x, y, z, vx, vy, vz]``, shape (6,), m and m/s."""
        return np.concatenate([self.position, self.velocity])


def ballistic(
    p0: ArrayLike, v0: ArrayLike, t: ArrayLike, g: float = G
) -> tuple[FloatArray, FloatArray]:
    """Drag-free parabola.

    Parameters
    ----------
    p0 : array_like, shape (3,), m
    v0 : array_like, shape (3,), m/s
    t : array_like, shape (...), s since launch
    g : float, m/s^2

    Returns
    -------
    pos : ndarray, shape (..., 3), m
    vel : ndarray, shape (..., 3), m/s
    """
    t = np.asarray(t, dtype=float)[..., None]
    gvec = np.array([0.0, 0.0, -g])
    p0 = np.asarray(p0, dtype=float)
    v0 = np.asarray(v0, dtype=float)
    return p0 + v0 * t + 0.5 * gvec * t**2, v0 + gvec * t


def time_to_floor(z0: float, vz0: float, g: float = G) -> float:
    """Time, s, for a ball launched at ``z0`` m with vertical speed ``vz0`` m/s to reach z = 0."""
    if z0 < 0:
        raise ValueError(f"launch height must be >= 0, got {z0}")
    return float((vz0 + np.sqrt(vz0**2 + 2.0 * g * z0)) / g)


def quintic_coefficients(
    p0: ArrayLike,
    v0: ArrayLike,
    a0: ArrayLike,
    p1: ArrayLike,
    v1: ArrayLike,
    a1: ArrayLike,
    duration: float,
) -> FloatArray:
    """Coefficients of the quintic matching position, velocity and acceleration at both ends.

    Parameters
    ----------
    p0, v0, a0 : array_like, shape (3,), m, m/s, m/s^2 at t = 0
    p1, v1, a1 : array_like, shape (3,), m, m/s, m/s^2 at t = duration
    duration : float, s

    Returns
    -------
    coefficients : ndarray, shape (6, 3); row i multiplies t**i (t in s)
    """
    p0, v0, a0, p1, v1, a1 = (np.asarray(x, dtype=float) for x in (p0, v0, a0, p1, v1, a1))
    T = float(duration)
    dp = p1 - p0
    c3 = (20 * dp - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
    c4 = (-30 * dp + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
    c5 = (12 * dp - 6 * (v1 + v0) * T - (a0 - a1) * T**2) / (2 * T**5)
    return np.stack([p0, v0, a0 / 2, c3, c4, c5])


_POWERS = np.arange(6)


def _polyval(coefficients: FloatArray, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    tp = t[..., None] ** _POWERS
    pos = tp @ coefficients
    vel = (tp[..., :5] * _POWERS[1:]) @ coefficients[1:]
    acc = (tp[..., :4] * (_POWERS[2:] * _POWERS[1:5])) @ coefficients[2:]
    return pos, vel, acc


@dataclass(frozen=True, eq=False)
class Throw:
    """One throw: phase-A hand motion, release, flight.

    Attributes
    ----------
    seed : int or None
        Reproduces the throw with ``throw_from_seed(seed, dist)``; None for an explicit
        release state.
    release : ReleaseState
    wind_up_position : ndarray, shape (3,), m
        Hand position at t = 0 (at rest).
    phase_a_duration : float, s
        Release time T1 on the throw clock.
    flight_time : float, s
        From release until the ball reaches z = 0.
    landing_point : ndarray, shape (3,), m
        Ball position at ``T1 + flight_time`` (z = 0).
    aim_point : ndarray, shape (3,), m
        The point the throw was aimed at; the flight passes through it. For an explicit
        release, the flight point nearest ``aim_center``.
    inside_aim : bool
        Whether ``aim_point`` lies in the aim sphere.
    hand_coefficients : ndarray, shape (6, 3)
        Quintic coefficients of the hand, row i multiplies t**i.
    """

    seed: int | None
    release: ReleaseState
    wind_up_position: FloatArray
    phase_a_duration: float
    flight_time: float
    landing_point: FloatArray
    aim_point: FloatArray
    inside_aim: bool
    hand_coefficients: FloatArray = field(repr=False)

    @property
    def release_time(self) -> float:
        """T1, s on the throw clock."""
        return self.phase_a_duration

    @property
    def duration(self) -> float:
        """Phase A plus flight, s."""
        return self.phase_a_duration + self.flight_time

    def hand_state(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Hand position, velocity and acceleration.

        The hand is only modelled over phase A: before t = 0 it rests at the wind-up pose,
        after release it is frozen at the release point (velocity and acceleration zero).

        Parameters
        ----------
        t : array_like, shape (...), s on the throw clock

        Returns
        -------
        pos : ndarray, shape (..., 3), m
        vel : ndarray, shape (..., 3), m/s
        acc : ndarray, shape (..., 3), m/s^2
        """
        t = np.asarray(t, dtype=float)
        pos, vel, acc = _polyval(self.hand_coefficients, np.clip(t, 0.0, self.phase_a_duration))
        moving = ((t >= 0) & (t <= self.phase_a_duration))[..., None]
        return pos, np.where(moving, vel, 0.0), np.where(moving, acc, 0.0)

    def ball_state(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Ball position and velocity for any t.

        In the hand for t <= T1, on the parabola until it reaches the floor, then at rest at
        the landing point (no bounce).

        Parameters
        ----------
        t : array_like, shape (...), s on the throw clock

        Returns
        -------
        pos : ndarray, shape (..., 3), m
        vel : ndarray, shape (..., 3), m/s
        """
        t = np.asarray(t, dtype=float)
        hand_pos, hand_vel, _ = self.hand_state(t)
        tau = np.clip(t - self.phase_a_duration, 0.0, self.flight_time)
        fly_pos, fly_vel = ballistic(self.release.position, self.release.velocity, tau)
        in_hand = (t <= self.phase_a_duration)[..., None]
        landed = (t > self.duration)[..., None]
        pos = np.where(in_hand, hand_pos, np.where(landed, self.landing_point, fly_pos))
        vel = np.where(in_hand, hand_vel, np.where(landed, 0.0, fly_vel))
        return pos, vel


def _unit(v: FloatArray) -> FloatArray:
    return v / np.linalg.norm(v)


def _phase_a(
    release: ReleaseState, dist: ThrowDistribution, rng: np.random.Generator
) -> tuple[FloatArray, float, FloatArray]:
    """Wind-up pose, duration and quintic coefficients ending at ``release``."""
    horizontal = release.velocity * np.array([1.0, 1.0, 0.0])
    forward = _unit(horizontal) if np.linalg.norm(horizontal) > 1e-9 else np.array([-1.0, 0, 0])
    left = np.cross([0.0, 0.0, 1.0], forward)
    back = rng.uniform(*dist.wind_up_back)
    side = rng.uniform(*dist.wind_up_lateral)
    up = rng.uniform(*dist.wind_up_vertical)
    wind_up = release.position - back * forward + side * left + np.array([0.0, 0.0, up])
    duration = float(rng.uniform(*dist.phase_a_duration))
    zero = np.zeros(3)
    coefficients = quintic_coefficients(
        wind_up, zero, zero, release.position, release.velocity, zero, duration
    )
    return wind_up, duration, coefficients


def _sample_aim(rng: np.random.Generator, dist: ThrowDistribution, inside: bool) -> FloatArray:
    """Uniform in the aim sphere, or uniform in the shell between it and ``outside_radius``."""
    r_in, r_out = dist.aim_radius, dist.outside_radius
    u = rng.uniform()
    radius = r_in * np.cbrt(u) if inside else np.cbrt(r_in**3 + u * (r_out**3 - r_in**3))
    return np.asarray(dist.aim_center) + radius * _unit(rng.standard_normal(3))


def _launch_velocity(
    start: FloatArray, target: FloatArray, speed: float, high: bool
) -> FloatArray | None:
    """Velocity of this speed whose parabola passes through ``target``; None if out of reach."""
    delta = target - start
    reach = float(np.hypot(delta[0], delta[1]))
    if reach < 1e-6:
        return None
    disc = speed**4 - G * (G * reach**2 + 2.0 * delta[2] * speed**2)
    if disc < 0:
        return None
    tan_theta = (speed**2 + (1.0 if high else -1.0) * np.sqrt(disc)) / (G * reach)
    theta = np.arctan(tan_theta)
    heading = delta[:2] / reach
    return np.array(
        [*(speed * np.cos(theta) * heading), speed * np.sin(theta)],
    )


def throw_from_seed(seed: int, dist: ThrowDistribution) -> Throw:
    """Sample the throw that ``seed`` names (the server's ``throw {seed}`` path).

    Rejection sampling, with one ``np.random.default_rng(seed)``:

    1. inside or outside the aim sphere, once (Bernoulli ``outside_fraction``), so the
       fraction of uncatchable aims is exactly the one asked in expectation;
    2. repeat until accepted: release point (distance, lateral y, height), aim point
       (rejected below ``aim_min_height``), speed uniform in ``speed``, launch branch (high
       arc with ``high_arc_fraction``); the launch angle is solved in closed form so the
       parabola passes through the aim point; rejected if the speed cannot reach the aim
       or the flight time (release to z = 0) falls outside ``flight_time``;
    3. phase A: wind-up offsets and duration.

    Accepted speeds are the uniform speed conditioned on reaching the aim in the allowed
    flight time (with the defaults, below ~5 m/s rarely reaches a 3 to 4 m aim).

    Raises
    ------
    RuntimeError
        If ``max_attempts`` candidates are all rejected (an infeasible distribution).
    """
    rng = np.random.default_rng(seed)
    inside = bool(rng.uniform() >= dist.outside_fraction)
    for _ in range(dist.max_attempts):
        distance = rng.uniform(*dist.distance)
        y = rng.uniform(*dist.lateral)
        start = np.array([np.sqrt(distance**2 - y**2), y, rng.uniform(*dist.release_height)])
        aim = _sample_aim(rng, dist, inside)
        speed = rng.uniform(*dist.speed)
        high = bool(rng.uniform() < dist.high_arc_fraction)
        if aim[2] < dist.aim_min_height:
            continue
        velocity = _launch_velocity(start, aim, speed, high)
        if velocity is None:
            continue
        flight_time = time_to_floor(start[2], velocity[2])
        if dist.flight_time[0] <= flight_time <= dist.flight_time[1]:
            break
    else:
        raise RuntimeError(
            f"no throw accepted in {dist.max_attempts} attempts: the distribution is infeasible"
        )
    release = ReleaseState(start, velocity)
    wind_up, duration, coefficients = _phase_a(release, dist, rng)
    landing, _ = ballistic(start, velocity, flight_time)
    return Throw(
        seed=int(seed),
        release=release,
        wind_up_position=wind_up,
        phase_a_duration=duration,
        flight_time=flight_time,
        landing_point=landing * np.array([1.0, 1.0, 0.0]),
        aim_point=aim,
        inside_aim=inside,
        hand_coefficients=coefficients,
    )


def sample_throw(rng: np.random.Generator, dist: ThrowDistribution) -> Throw:
    """Draw a throw seed from ``rng`` and sample that throw (see :func:`throw_from_seed`)."""
    return throw_from_seed(int(rng.integers(2**63)), dist)


def throw_seed(seed: int, index: int) -> int:
    """Seed of throw ``index`` in the stream ``seed``: ``SeedSequence((seed, index))``'s first word.

    Throw i of seed s does not depend on how many throws are drawn.
    """
    return int(np.random.SeedSequence((seed, index)).generate_state(1, np.uint64)[0])


def sample_throws(n: int, seed: int, dist: ThrowDistribution) -> list[Throw]:
    """``n`` throws; throw i is ``throw_from_seed(throw_seed(seed, i), dist)``."""
    return [throw_from_seed(throw_seed(seed, i), dist) for i in range(n)]


def _nearest_flight_point(
    release: ReleaseState, flight_time: float, target: FloatArray
) -> FloatArray:
    """Point of the flight nearest ``target``: roots of d/dt |p(t) - target|^2, a cubic."""
    d = release.position - target
    v = release.velocity
    a = np.array([0.0, 0.0, -G])
    cubic = [a @ a / 2, 1.5 * (a @ v), v @ v + a @ d, v @ d]
    roots = np.roots(cubic)
    candidates = [0.0, flight_time] + [
        r.real for r in roots if abs(r.imag) < 1e-9 and 0 <= r.real <= flight_time
    ]
    points, _ = ballistic(release.position, release.velocity, np.array(candidates))
    return points[np.argmin(np.linalg.norm(points - target, axis=1))]


def throw_from_release(
    release: ReleaseState, dist: ThrowDistribution, rng: np.random.Generator | None = None
) -> Throw:
    """A throw with an explicit release state; phase A is sampled from ``dist`` with ``rng``.

    Parameters
    ----------
    release : ReleaseState
        Must be above the floor. The distribution's speed and flight-time ranges are not
        enforced.
    dist : ThrowDistribution
        Phase-A ranges and the aim sphere (for ``aim_point`` and ``inside_aim``).
    rng : numpy.random.Generator, optional
        Defaults to ``np.random.default_rng(0)`` so the call is deterministic.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    flight_time = time_to_floor(float(release.position[2]), float(release.velocity[2]))
    wind_up, duration, coefficients = _phase_a(release, dist, rng)
    landing, _ = ballistic(release.position, release.velocity, flight_time)
    center = np.asarray(dist.aim_center, dtype=float)
    aim = _nearest_flight_point(release, flight_time, center)
    return Throw(
        seed=None,
        release=release,
        wind_up_position=wind_up,
        phase_a_duration=duration,
        flight_time=flight_time,
        landing_point=landing * np.array([1.0, 1.0, 0.0]),
        aim_point=aim,
        inside_aim=bool(np.linalg.norm(aim - center) <= dist.aim_radius),
        hand_coefficients=coefficients,
    )
