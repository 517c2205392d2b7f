"""The scene service: owns the world, the catching task and the tracker, on one thread.

Every simulation change happens on the service thread (PyBullet is not thread-safe).
Transports hand it prepared calls (:func:`catchsim_server.registry.prepare`) in one of two
ways: pushed with :meth:`Service.submit` (HTTP), or pulled by the thread itself from a
:class:`CallSource` (:meth:`Service.add_source`, zenoh). Pulling lets a zenoh query reach
the thread without a Python callback in another thread, and lets the thread stay awake
while a client steps it: a zenoh step round trip costs about half as much.

Lifecycle: ``stopped`` (initial; ``stop`` also restores the scene) -> ``start`` ->
``running`` <-> ``paused``. Synchronous mode (the default): the world advances only on
``step``. Free-running mode: the thread advances one control step per ``control_dt`` of wall
time while running, and serves calls in between.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

from pydantic import BaseModel

from catchsim_server import __version__
from catchsim_server.errors import CommandError
from catchsim_server.registry import PreparedCall, load_builtin_commands
from catchsim_server.scene import Scene
from catchsim_server.task import CatchTask
from catchsim_server.tracker import Tracker
from catchsim_server.world import World

RunState = Literal["stopped", "running", "paused"]
log = logging.getLogger(__name__)

IDLE_POLL = 5e-4
"""s between looks at the call sources while the thread waits on its queue instead."""
PUSH_WINDOW = 1.0
"""s after a submitted (HTTP) call during which the thread waits on its queue, where the
next submitted call wakes it for free, rather than in a call source, where it would need
a wake-up message (about 150 us)."""


class StateSink(Protocol):
    """Something that receives the per-step state (a zenoh publisher, a WebSocket hub)."""

    def wants(self) -> bool: ...

    def send(self, state: dict[str, Any]) -> None: ...


class CallSource(Protocol):
    """A transport's queue of calls that the service thread pulls and serves itself (zenoh).

    Every method runs on the service thread except :meth:`wake`.
    """

    def poll(self) -> bool:
        """Serve the oldest waiting call, if any; return whether there was one."""
        ...

    def wait(self) -> bool:
        """Block until a call or a :meth:`wake` arrives; serve the call; return whether one
        was served."""
        ...

    def wake(self) -> None:
        """Make a :meth:`wait` in progress return soon (any thread)."""
        ...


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
    """Owns world, task and tracker; serves prepared calls on its own thread.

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
    busy_poll : float, s
        How long the thread keeps polling without sleeping after a polled call (0: never
        spin). It costs one core while a client steps the server faster than this.
    """

    version = __version__

    def __init__(
        self,
        scene: Scene,
        seed: int = 0,
        token: str | None = None,
        lease_timeout: float = 10.0,
        busy_poll: float = 2e-3,
    ) -> None:
        load_builtin_commands()
        self.scene = scene
        self.token = token
        self.lease = Lease(lease_timeout)
        self.busy_poll = busy_poll
        self.world = World(scene)
        self.signals: dict[str, float | int | str] = {}
        self.state: RunState = "stopped"
        self.synchronous = True
        self.sinks: list[StateSink] = []
        self.sample_listeners: list[Callable[[dict[str, Any]], None]] = []
        self.caller = "anonymous"
        self._queue: queue.SimpleQueue[Callable[[], None] | None] = queue.SimpleQueue()
        self._sources: tuple[CallSource, ...] = ()
        self._blocked_in: CallSource | None = None
        self._thread: threading.Thread | None = None
        self._closed = False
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
        """Run a prepared call here and now (service thread only); return the response dict.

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
            return exc, json.dumps(exc.body()).encode()
        except Exception as exc:
            err = CommandError("internal", f"{type(exc).__name__}: {exc}")
            return err, json.dumps(err.body()).encode()

    def submit(self, fn: Callable[[], Any]) -> Future:
        """Run ``fn`` on the service thread; its result or exception lands in the future."""
        future: Future = Future()

        def job() -> None:
            if future.set_running_or_notify_cancel():
                try:
                    future.set_result(fn())
                except BaseException as exc:
                    future.set_exception(exc)

        self._queue.put(job)
        if self._blocked_in is not None:
            self._blocked_in.wake()
        return future

    def add_source(self, source: CallSource) -> None:
        """Have the service thread pull calls from ``source`` between its other jobs.

        After a pulled call the thread keeps polling, without sleeping, for ``busy_poll``
        seconds. Then, with a single source in synchronous mode and no submitted call in the
        last :data:`PUSH_WINDOW` seconds, it blocks in ``source.wait()`` (:meth:`submit`
        wakes it); otherwise it waits on its queue and looks at the sources every
        :data:`IDLE_POLL` seconds. A source that raises is logged and no longer pulled from
        (the source handles failures of single calls itself).
        """
        self._sources = (*self._sources, source)
        self._queue.put(None)  # a thread blocked on the queue alone must start pulling

    def remove_source(self, source: CallSource) -> None:
        """Stop pulling from ``source``; return once the thread no longer waits in it."""
        self._sources = tuple(s for s in self._sources if s is not source)
        deadline = time.monotonic() + 1.0
        while self._blocked_in is source and time.monotonic() < deadline:
            source.wake()
            time.sleep(1e-3)

    # the thread ---------------------------------------------------------------------------
    def start_thread(self) -> None:
        """Start the service thread (idempotent)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name="catchsim-service", daemon=True)
            self._thread.start()

    def close(self) -> None:
        """Stop the thread and disconnect physics."""
        self._closed = True
        self._queue.put(None)
        for source in self._sources:
            try:
                source.wake()
            except Exception:  # its transport is already gone: the thread is not inside
                log.debug("could not wake a call source", exc_info=True)
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.world.close()

    def _pull(self, source: CallSource, pull: Callable[[], bool]) -> bool:
        try:
            return pull()
        except Exception:  # a broken source must not stop the service, nor spin it
            log.exception("call source failed; no longer pulling from it")
            self._sources = tuple(s for s in self._sources if s is not source)
            return False

    def _run_job(self, job: Callable[[], None]) -> None:
        try:
            job()
        except Exception:  # a failed reply (client gone) must not stop the service
            log.exception("service job failed")

    def _take(self, timeout: float | None) -> Callable[[], None] | None:
        try:
            if timeout == 0.0:
                return self._queue.get_nowait()
            return self._queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def _block(self, source: CallSource) -> tuple[bool, Callable[[], None] | None]:
        """Wait in ``source`` unless a job is queued: (whether it served a call, the job)."""
        self._blocked_in = source
        try:
            # submit() puts, then looks at _blocked_in: a job put before we set it is here
            job = self._take(0.0)
            return (False, job) if job is not None else (self._pull(source, source.wait), None)
        finally:
            self._blocked_in = None

    def _loop(self) -> None:
        control_dt = self.scene.physics.control_dt
        deadline = time.monotonic()
        busy_until = pushed_until = 0.0
        while not self._closed:
            now = time.monotonic()
            free = self.state == "running" and not self.synchronous
            if free and now >= deadline:
                self.advance(1)
                # after a stall, run on from now instead of racing to catch up
                deadline = max(deadline + control_dt, now - control_dt)
                continue
            sources = self._sources
            pulled = any([self._pull(source, source.poll) for source in sources])
            if not pulled:
                if now < busy_until:
                    job = self._take(0.0)
                elif len(sources) == 1 and not free and now >= pushed_until:
                    pulled, job = self._block(sources[0])
                else:
                    timeout = IDLE_POLL if sources else None
                    if free:
                        timeout = min(timeout or control_dt, deadline - now)
                    job = self._take(timeout)
                if job is not None:
                    self._run_job(job)
                    pushed_until = time.monotonic() + PUSH_WINDOW
            if pulled:
                busy_until = time.monotonic() + self.busy_poll
            if not free:
                deadline = time.monotonic() + control_dt
