"""The catch rule and its events.

A throw ends in exactly one outcome: ``catch`` when the ball centre comes within the catch
radius of the end-effector's catch-zone centre, or ``floor`` when the ball reaches the floor
(centre at or below one radius) first. ``release`` marks the end of phase A. The rule is
checked after every physics step, so a fast ball cannot jump over the zone between control
steps: the distance is taken to the segment the ball swept during the step.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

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


def segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    """Distance (m) from point ``p`` to the segment ``a``-``b``, all shape (3,)."""
    ab = b - a
    denom = float(ab @ ab)
    s = 0.0 if denom == 0.0 else float(np.clip((p - a) @ ab / denom, 0.0, 1.0))
    return float(np.linalg.norm(a + s * ab - p))


class CatchRule:
    """Decides the outcome of the throw in flight.

    Parameters
    ----------
    radius : float, m
        Catch radius around the catch-zone centre.
    ball_radius : float, m
        Ball radius; the floor is reached when the centre is at or below it.
    """

    def __init__(self, radius: float, ball_radius: float) -> None:
        self.radius = radius
        self.ball_radius = ball_radius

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
        distance = segment_point_distance(ball_before, ball_after, catch_point)
        if distance <= self.radius:
            return "catch", distance
        if ball_after[2] <= self.ball_radius:
            return "floor", distance
        return None, distance
