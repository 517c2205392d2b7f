"""The catch rule and its events.

A throw ends in exactly one outcome: ``catch`` when the ball centre comes within the catch
radius of the end-effector's catch-zone centre, or ``floor`` when the ball reaches the floor
(centre at or below one radius) first. ``release`` marks the end of phase A. The rule is
checked after every physics step, so a fast ball cannot jump over the zone between control
steps: the distance is taken to the segment the ball swept during the step.

The server (:class:`~catchsim_server.task.CatchTask`, one step at a time with
:meth:`CatchRule.check`) and the client's kinematic twin
(``catchsim_client.control.sim3r``, a batch of steps at a time with
:meth:`CatchRule.first_outcome`) apply this one rule, built from the scene by
:meth:`CatchRule.from_scene`. The module needs only numpy.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from catchsim_server.scene import Scene

EventType = Literal["release", "catch", "floor"]


@dataclass(frozen=True)
class Event:
    """One task event.

    Fields: ``type``; ``time`` (s) and ``step`` (control step) when it happened; ``throw``
    (id of the throw); ``position`` (ball centre, world, m); ``distance`` (ball to catch-zone
    centre, m).
    """

    type: EventType
    time: float
    step: int
    throw: int
    position: list[float]
    distance: float

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return asdict(self)


def segment_point_distance(a: ArrayLike, b: ArrayLike, p: ArrayLike) -> NDArray[np.float64]:
    """Distance from points to segments, broadcast over leading axes.

    Parameters
    ----------
    a, b : array_like, shape (..., 3), m
        Segment ends.
    p : array_like, shape (..., 3), m
        Points.

    Returns
    -------
    distance : ndarray, shape (...), m
        A 0-d array for single points.
    """
    a, b, p = np.asarray(a, dtype=float), np.asarray(b, dtype=float), np.asarray(p, dtype=float)
    ab = b - a
    denom = (ab * ab).sum(axis=-1)
    along = ((p - a) * ab).sum(axis=-1)
    # a segment of zero length (a ball at rest) has along = 0, so s = 0: its end point
    s = np.clip(along / np.where(denom > 0.0, denom, 1.0), 0.0, 1.0)
    return np.linalg.norm(a + s[..., None] * ab - p, axis=-1)


class CatchRule:
    """Decides the outcome of the throw in flight.

    Parameters
    ----------
    radius : float, m
        Catch radius around the catch-zone centre.
    ball_radius : float, m
        Ball radius; the floor is reached when the centre is at or below it. A point ball
        (floor at z = 0) is ``ball_radius=0``.
    """

    def __init__(self, radius: float, ball_radius: float) -> None:
        self.radius = radius
        self.ball_radius = ball_radius

    @classmethod
    def from_scene(cls, scene: Scene) -> CatchRule:
        """The rule of a scene: ``catch.radius`` and ``ball.radius``."""
        return cls(scene.catch.radius, scene.ball.radius)

    def check(
        self, ball_before: np.ndarray, ball_after: np.ndarray, catch_point: np.ndarray
    ) -> tuple[EventType | None, float]:
        """Outcome of one physics step of flight, and the ball to catch-zone distance.

        Parameters
        ----------
        ball_before, ball_after : ndarray, shape (3,), m
            Ball centre before and after the step.
        catch_point : ndarray, shape (3,), m
            Catch-zone centre after the step.
        """
        distance = float(segment_point_distance(ball_before, ball_after, catch_point))
        if distance <= self.radius:
            return "catch", distance
        if ball_after[2] <= self.ball_radius:
            return "floor", distance
        return None, distance

    def first_outcome(
        self, ball: ArrayLike, catch_points: ArrayLike
    ) -> tuple[int | None, EventType | None, NDArray[np.float64]]:
        """:meth:`check` over consecutive physics steps, stopping at the first outcome.

        Parameters
        ----------
        ball : array_like, shape (n + 1, 3), m
            Ball centre before the first step, then after each of the ``n`` steps.
        catch_points : array_like, shape (n, 3), m
            Catch-zone centre after each step.

        Returns
        -------
        index : int or None
            The step with the outcome (0-based), None if none of the ``n`` has one.
        outcome : {"catch", "floor"} or None
            What :meth:`check` returns at that step.
        distances : ndarray, shape (m,), m
            Ball to catch-zone distance of each step up to and including ``index`` (all
            ``n`` steps without an outcome).
        """
        ball = np.asarray(ball, dtype=float)
        distances = segment_point_distance(ball[:-1], ball[1:], catch_points)
        ended = (distances <= self.radius) | (ball[1:, 2] <= self.ball_radius)
        hits = np.flatnonzero(ended)
        if hits.size == 0:
            return None, None, distances
        i = int(hits[0])
        outcome: EventType = "catch" if distances[i] <= self.radius else "floor"
        return i, outcome, distances[: i + 1]
