"""The catching task: plays the thrower's throws in the world and applies the catch rule.

Knows the world only through its public methods and the thrower only through
:class:`~catchsim_server.thrower.Throw`. Phases of the ball:

* ``idle``: resting in the thrower's hand at the wind-up pose of the next throw;
* ``phase_a``: in the hand, both moved kinematically along the throw's quintic;
* ``flight``: free; launched at the first physics step at or after release with the analytic
  state of that instant, so the integrated flight is the parabola at every step;
* ``caught``: held at the catch-zone centre; ``landed``: on the floor, left to physics.

A ball placed or pushed by ``set_object_pose`` / ``set_object_velocity`` becomes free and is
judged by the catch rule like a throw (``manual`` throws).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from catchsim_server.catching import CatchRule, Event
from catchsim_server.scene import Scene
from catchsim_server.thrower import Throw, throw_from_seed, throw_seed
from catchsim_server.world import World

Phase = Literal["idle", "phase_a", "flight", "caught", "landed"]
_IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


class CatchTask:
    """Throw playback and catch rule for one world.

    Parameters
    ----------
    world : World
    scene : Scene
    seed : int
        Throw ``i`` drawn without its own seed is ``throw_from_seed(throw_seed(seed, i))``.
    """

    def __init__(self, world: World, scene: Scene, seed: int) -> None:
        self.world = world
        self.scene = scene
        self.seed = seed
        self.rule = CatchRule.from_scene(scene)
        self.throw_count = 0
        self.throw: Throw | None = None
        self.throw_id = 0
        self.t0 = 0.0
        self.phase: Phase = "idle"
        self._events: list[Event] = []
        self._last_ball: np.ndarray | None = None
        self._idle_throw = self.next_seeded_throw(peek=True)
        self._hold_in_hand(self._idle_throw.wind_up_position, np.zeros(3))
        # at rest in the hand the ball is made kinematic, so idle steps cost no pinning
        world.set_kinematic(world.ball.handle, True)

    # throws ---------------------------------------------------------------------------------
    def next_seeded_throw(self, peek: bool = False) -> Throw:
        """The next throw of this task's seed stream (``peek`` leaves the stream as it is)."""
        throw = throw_from_seed(throw_seed(self.seed, self.throw_count), self.scene.throws)
        if not peek:
            self.throw_count += 1
        return throw

    def start_throw(self, throw: Throw, now: float) -> int:
        """Begin phase A of ``throw`` at simulation time ``now`` (s); return the throw id."""
        self.throw = throw
        self.throw_id += 1
        self.t0 = now
        self.phase = "phase_a"
        self.world.set_kinematic(self.world.ball.handle, False)
        self._hold_in_hand(*throw.hand_state(0.0)[:2])
        return self.throw_id

    def free_ball(self) -> None:
        """Hand the ball to physics before a user places or pushes it (a manual throw).

        The catch rule restarts from wherever the ball is at the next step, so a teleport
        does not count as a sweep through the catch zone.
        """
        if self.phase in ("idle", "phase_a", "caught"):
            self.throw = None
            self.throw_id += 1
            self.phase = "flight"
        self.world.set_kinematic(self.world.ball.handle, False)
        self._last_ball = None

    # stepping -------------------------------------------------------------------------------
    def after_physics_step(self, t: float, step: int) -> None:
        """Advance the task to simulation time ``t`` (s), inside control step ``step``."""
        world = self.world
        if self.phase == "phase_a":
            throw = self.throw
            assert throw is not None, "phase A plays a throw"
            tau = t - self.t0
            if tau < throw.release_time:
                pos, vel, _ = throw.hand_state(tau)
                self._hold_in_hand(pos, vel)
            else:
                pos, vel = throw.ball_state(tau)
                world.set_pose(world.ball.handle, pos, _IDENTITY)
                world.set_velocity(world.ball.handle, vel, np.zeros(3))
                world.set_pose(
                    world.hand.handle, throw.release.position + world.hand_offset, _IDENTITY
                )
                self.phase = "flight"
                self._last_ball = pos
                self._event("release", t, step, pos, world.catch_point())
        elif self.phase == "flight":
            ball = world.pose(world.ball.handle)[0]
            catch_point = world.catch_point()
            before = ball if self._last_ball is None else self._last_ball
            outcome, distance = self.rule.check(before, ball, catch_point)
            self._last_ball = ball
            if outcome is not None:
                self.phase = "caught" if outcome == "catch" else "landed"
                self._events.append(Event(outcome, t, step, self.throw_id, ball.tolist(), distance))
        elif self.phase == "caught":
            world.set_pose(world.ball.handle, world.catch_point(), _IDENTITY)
            world.set_velocity(world.ball.handle, np.zeros(3), np.zeros(3))

    def _hold_in_hand(self, ball_pos: np.ndarray, ball_vel: np.ndarray) -> None:
        world = self.world
        world.set_pose(world.ball.handle, ball_pos, _IDENTITY)
        world.set_velocity(world.ball.handle, ball_vel, np.zeros(3))
        world.set_pose(world.hand.handle, ball_pos + world.hand_offset, _IDENTITY)

    def _event(self, type_, t: float, step: int, pos: np.ndarray, catch_point: np.ndarray) -> None:
        distance = float(np.linalg.norm(pos - catch_point))
        self._events.append(Event(type_, t, step, self.throw_id, pos.tolist(), distance))

    def take_events(self) -> list[dict]:
        """Events since the last call, as dicts."""
        events, self._events = self._events, []
        return [e.to_dict() for e in events]

    # privileges -----------------------------------------------------------------------------
    def readable(self, handle: int) -> bool:
        """Whether a client may read this object's true state under the scene's privileges."""
        if self.scene.privileges.allow_ground_truth:
            return True
        return handle not in (self.world.ball.handle, self.world.hand.handle)
