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

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

from pydantic import BaseModel

from catchsim_server import __version__
from catchsim_server.errors import CommandError
from catchsim_server.registry import PreparedCall, load_builtin_commands
from catchsim_server.scene import Scene
from catchsim_server.task import CatchTask
from catchsim_server.tracker.pipeline import Tracker
from catchsim_server.world import World

RunState = Literal["stopped", "running", "paused"]


class StateSink(Protocol):
    """Something that receives the per-step state (a zenoh publisher, a WebSocket hub)."""

    def wants(self) -> bool: ...

    def send(self, state: dict[str, Any]) -> None: ...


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
        load_builtin_commands()
        self.scene = scene
        self.token = token
        self.lease = Lease(lease_timeout)
        self.world = World(scene)
        self.signals: dict[str, float | int | str] = {}
        self.state: RunState = "stopped"
        self.synchronous = True
        self.sinks: list[StateSink] = []
        self.sample_listeners: list[Callable[[dict[str, Any]], None]] = []
        self.caller = "anonymous"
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
            message = self.state_message()
            for sink in wanting:
                sink.send(message)

    # calls --------------------------------------------------------------------------------
    def _execute(self, call: PreparedCall) -> BaseModel:
        self.caller = call.meta.client
        lease = (self.lease.holder, self.lease.expires)
        try:
            if call.command.control:
                self.lease.check(call.meta.client, time.monotonic())
            return call.command.handler(self, call.request)
        except CommandError:
            # a refused command must not even have taken the lease
            self.lease.holder, self.lease.expires = lease
            raise

    def run(self, call: PreparedCall) -> dict[str, Any]:
        """Run a prepared call here and now; return the response dict.

        Raises
        ------
        CommandError
            The command was refused and changed nothing.
        """
        return self._execute(call).model_dump(mode="json")

    def run_json(self, call: PreparedCall) -> tuple[CommandError | None, bytes]:
        """Like :meth:`run`, encoded: ``(None, JSON body)`` or ``(error, error body)``.

        Never raises: a handler bug becomes an ``internal`` error, not a dead thread.
        """
        try:
            return None, self._execute(call).model_dump_json().encode()
        except CommandError as exc:
            return exc, exc.body_json()
        except Exception as exc:
            err = CommandError("internal", f"{type(exc).__name__}: {exc}")
            return err, err.body_json()

    def close(self) -> None:
        """Disconnect physics."""
        self.world.close()
