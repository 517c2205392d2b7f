"""The scene service: owns the world, the catching task and the tracker.

A :class:`Service` is plain state and methods, with no thread or transport of its own:
:class:`~catchsim_server.service_loop.ServiceLoop` serves its calls and steps it in
free-running mode, all on one thread (PyBullet is not thread-safe).

Lifecycle: ``stopped`` (initial; ``stop`` also restores the scene) -> ``start`` ->
``running`` <-> ``paused``. Synchronous mode (the default): the world advances only on
``step``. Free-running mode: one control step per ``control_dt`` of wall time while
running, with calls served in between.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from catchsim_server import __version__
from catchsim_server.errors import CommandError
from catchsim_server.scene import Scene
from catchsim_server.task import CatchTask
from catchsim_server.thrower import Throw
from catchsim_server.tracker.pipeline import Tracker
from catchsim_server.world import IKSolution, World

RunState = Literal["stopped", "running", "paused"]

FLYING = ("phase_a", "flight")
"""Task phases during which a new throw is refused."""


class StateSink(Protocol):
    """Something that receives the per-step state (a zenoh publisher, a WebSocket hub)."""

    def wants(self) -> bool: ...

    def send(self, state: str) -> None:
        """Take one state, JSON text (fields in docs/api.md, "Streams")."""


@dataclass
class Lease:
    """The control lease: one client at a time may change the simulation.

    A client takes the lease implicitly with its first control command (or with
    ``acquire_control``); every control command renews it; it lapses ``timeout`` seconds
    of wall time after the last one, or on ``release_control``.
    """

    timeout: float
    holder: str | None = None
    expires: float = 0.0

    def check(self, client: str, now: float) -> None:
        """Grant or renew the lease for ``client``; raise if another client holds it."""
        if self.holder not in (None, client) and now < self.expires:
            raise CommandError(
                "permission_denied",
                f"client '{self.holder}' holds the control lease for another "
                f"{self.expires - now:.1f} s",
            )
        self.holder = client
        self.expires = now + self.timeout

    def release(self, client: str) -> None:
        """Give the lease up, if ``client`` holds it."""
        if self.holder == client:
            self.holder = None
            self.expires = 0.0


@dataclass
class Observation:
    """What ``step`` returns, accumulated over the steps it ran."""

    tracker: list[dict] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    ik: IKSolution | None = None
    """The solved end-effector target, when ``step`` was given one."""


@dataclass(frozen=True)
class JointCommand:
    """Targets for some controlled joints: positions (rad) or velocities (rad/s), not both.

    ``slots`` index :attr:`World.joint_handles` (see :meth:`Service.joint_slots`); ``values``
    has shape (len(slots),).
    """

    slots: list[int]
    values: np.ndarray
    kind: Literal["positions", "velocities"]


@dataclass(frozen=True)
class EndEffectorTarget:
    """Where the catch-zone centre should go: ``position`` shape (3,), m, world;
    ``approach`` shape (3,), non-zero, the ball's arriving direction (see
    :meth:`World.solve_ik`), or None."""

    position: np.ndarray
    approach: np.ndarray | None = None


class Service:
    """Owns world, task and tracker; runs prepared calls.

    Parameters
    ----------
    scene : Scene
        The scene to simulate.
    seed : int
        Seed of throws and noise; ``reset`` may replace it.
    token : str, optional
        Shared token every call must present.
    lease_timeout : float, s
        How long the control lease outlives a holder's last control command.
    """

    version = __version__

    def __init__(
        self,
        scene: Scene,
        seed: int = 0,
        token: str | None = None,
        lease_timeout: float = 10.0,
    ) -> None:
        self.scene = scene
        self.token = token
        self.lease = Lease(lease_timeout)
        self.world = World(scene)
        self.signals: dict[str, float | int | str] = {}
        self.state: RunState = "stopped"
        self.synchronous = True
        self.sinks: list[StateSink] = []
        self.sample_listeners: list[Callable[[dict[str, Any]], None]] = []
        self.restore(seed)

    # lifecycle of the simulated scene -------------------------------------------------
    def restore(self, seed: int | None = None) -> None:
        """Rebuild the scene at time 0 (same handles), optionally with a new seed."""
        if seed is not None:
            self.seed = seed
        self.world.rebuild()
        self.world.reset()
        self.task = CatchTask(self.world, self.scene, self.seed)
        self.tracker = Tracker(self.world, self.scene, self.seed)
        self.step_count = 0

    @property
    def time(self) -> float:
        """Simulation time, s (exactly ``step * control_dt``)."""
        return self.step_count * self.scene.physics.control_dt

    # the simulation's verbs ------------------------------------------------------------
    def start(self) -> None:
        """Start (or resume) the simulation."""
        self.state = "running"

    def stop(self) -> None:
        """Stop and restore the scene to time 0 (as V-REP does)."""
        self.state = "stopped"
        self.restore()

    def pause(self) -> None:
        """Pause a running simulation."""
        if self.state != "running":
            raise CommandError("failed_precondition", f"cannot pause while {self.state}")
        self.state = "paused"

    def reset(self, seed: int | None = None) -> None:
        """Restore the scene to time 0, keeping the lifecycle state; optionally reseed."""
        self.restore(seed)

    def set_synchronous(self, enabled: bool) -> None:
        """On: the world advances only on :meth:`step`. Off: the service loop's clock."""
        self.synchronous = enabled

    def joint_slots(self, handles: list[int], field: str) -> list[int]:
        """Control-order slots of controlled-joint handles.

        Raises
        ------
        CommandError
            ``not_found`` or ``invalid_argument`` naming ``{field}.{i}``.
        """
        slots = []
        for i, h in enumerate(handles):
            if self.world.object_by_handle(h) is None:
                raise CommandError("not_found", f"no object with handle {h}", f"{field}.{i}")
            slot = self.world.joint_slot(h)
            if slot is None:
                raise CommandError(
                    "invalid_argument", f"handle {h} is not a controlled joint", f"{field}.{i}"
                )
            slots.append(slot)
        return slots

    def set_joint_targets(self, command: JointCommand) -> np.ndarray:
        """Apply joint targets; return them as applied (clipped to the limits)."""
        if command.kind == "positions":
            return self.world.set_joint_targets(command.values, None, command.slots)
        return self.world.set_joint_targets(None, command.values, command.slots)

    def set_joint_positions(self, command: JointCommand) -> np.ndarray:
        """Teleport joints to positions at rest (clipped to the limits, motors holding them);
        return the positions applied."""
        return self.world.set_joint_positions(command.values, command.slots)

    def solve_ik(
        self,
        targets: np.ndarray,
        seed: np.ndarray | None = None,
        approach: np.ndarray | None = None,
        tolerance: float = 1e-3,
    ) -> list[IKSolution]:
        """Joint positions for catch-zone targets, shape (k, 3), m; changes nothing
        (see :meth:`World.solve_ik`)."""
        return self.world.solve_ik(targets, seed, approach, tolerance)

    def step(
        self,
        n: int,
        command: JointCommand | None = None,
        ee_target: EndEffectorTarget | None = None,
    ) -> Observation:
        """Apply ``command`` or ``ee_target`` (optional), then run ``n`` control steps
        (synchronous mode).

        An end-effector target is solved from the current posture and its joint positions
        applied as position targets, reachable or not (the closest posture found); the
        solution is returned in the observation's ``ik``.

        Raises
        ------
        CommandError
            ``failed_precondition`` unless running in synchronous mode; nothing is applied.
        """
        if self.state != "running":
            raise CommandError("failed_precondition", f"cannot step while {self.state}; send start")
        if not self.synchronous:
            raise CommandError(
                "failed_precondition", "step drives synchronous mode only; send set_synchronous"
            )
        if command is not None and ee_target is not None:
            raise CommandError(
                "invalid_argument",
                "give joint targets or an end-effector target, not both",
                "ee_target",
            )
        if command is not None:
            self.set_joint_targets(command)
        solution = None
        if ee_target is not None:
            solution = self.solve_ik(ee_target.position[None], None, ee_target.approach)[0]
            self.world.set_joint_targets(solution.positions, None)
        observation = self.advance(n)
        observation.ik = solution
        return observation

    def throw(self, throw: Throw | None = None) -> tuple[int, Throw]:
        """Start ``throw`` now (the next of the seed stream if None); return its id and it.

        Raises
        ------
        CommandError
            ``failed_precondition`` unless running with no throw in phase A or flight.
        """
        if self.state != "running":
            raise CommandError(
                "failed_precondition", f"cannot throw while {self.state}; send start"
            )
        if self.task.phase in FLYING:
            raise CommandError(
                "failed_precondition",
                f"throw {self.task.throw_id} is still in {self.task.phase}; "
                "wait for its catch or landing",
            )
        throw = self.task.next_seeded_throw() if throw is None else throw
        return self.task.start_throw(throw, self.time), throw

    def set_object_pose(self, handle: int, position: np.ndarray, orientation: np.ndarray) -> None:
        """Teleport a free body (checked by the caller); the ball is then left to physics."""
        if handle == self.world.ball.handle:
            self.task.free_ball()
        self.world.set_pose(handle, position, orientation)

    def set_object_velocity(self, handle: int, linear: np.ndarray, angular: np.ndarray) -> None:
        """Set a free body's twist; on the ball this launches it (a manual throw)."""
        if handle == self.world.ball.handle:
            self.task.free_ball()
        self.world.set_velocity(handle, linear, angular)

    def advance(self, n: int) -> Observation:
        """Run ``n`` control steps; return the tracker samples and events they produced."""
        substeps = self.scene.physics.substeps
        dt = self.scene.physics.physics_dt
        out = Observation()
        for _ in range(n):
            base = self.step_count * substeps
            for k in range(substeps):
                self.world.step()
                t = (base + k + 1) * dt
                self.task.after_physics_step(t, self.step_count + 1)
                self.tracker.after_physics_step(t, self.step_count + 1)
            self.step_count += 1
            samples = self.tracker.take_samples()
            for sample in samples:
                for listener in self.sample_listeners:
                    listener(sample)
            out.tracker.extend(samples)
            out.events.extend(self.task.take_events())
            if self.sinks:
                self._publish()
        return out

    def joints(self) -> dict[str, list]:
        """Controlled joints' handles, positions (rad) and velocities (rad/s)."""
        q, qd = self.world.joint_state()
        return {
            "handles": self.world.joint_handles,
            "positions": q.tolist(),
            "velocities": qd.tolist(),
        }

    def state_message(self) -> dict[str, Any]:
        """The per-step state published on the streams (fields in docs/api.md, "Streams")."""
        objects = {}
        for obj in self.world.objects():
            if obj.type == "joint" or (obj.name == "floor"):
                continue
            if not self.task.readable(obj.handle):
                continue
            pos, orn = self.world.pose(obj.handle)
            objects[str(obj.handle)] = {"position": pos.tolist(), "orientation": orn.tolist()}
        return {
            "time": self.time,
            "step": self.step_count,
            "state": self.state,
            "joints": self.joints(),
            "objects": objects,
            "signals": dict(self.signals),
        }

    def _publish(self) -> None:
        wanting = [s for s in self.sinks if s.wants()]
        if wanting:
            text = json.dumps(self.state_message(), separators=(",", ":"))
            for sink in wanting:
                sink.send(text)

    def close(self) -> None:
        """Disconnect physics."""
        self.world.close()
