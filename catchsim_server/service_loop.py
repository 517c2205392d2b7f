"""The service's event loop: one thread serves every call and steps a free-running world.

A :class:`ServiceLoop` runs a :class:`~catchsim_server.service.Service` on an asyncio event
loop, the same loop that serves HTTP: an HTTP call runs in its request handler, with no
hand-over to another thread (PyBullet must stay on one thread). zenoh queries wait in a
channel that the loop polls (:class:`CallSource`).

After every call the loop keeps polling for ``busy_poll`` seconds, one look at the sources
per pass of the event loop, so sockets and timers are served meanwhile. A client stepping
the server thus finds it awake: a step served by a loop that slept since the last call
cost twice as much (cold caches), and waking a loop blocked in ``epoll`` costs more again.
When the window ends, the sources are asked to watch for their next call from a thread of
their own (:meth:`CallSource.watch`) and hand it over (:meth:`ServiceLoop.hand_over`): idle,
the server uses no CPU.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from typing import Protocol

from pydantic import BaseModel

from catchsim_server.dispatch import execute, run_json
from catchsim_server.errors import CommandError
from catchsim_server.registry import PreparedCall
from catchsim_server.service import Service

log = logging.getLogger(__name__)


class CallSource(Protocol):
    """A transport's queue of calls that the loop pulls and serves itself (zenoh)."""

    def poll(self) -> None:
        """Serve the oldest waiting call, if any (loop thread)."""
        ...

    def watch(self) -> None:
        """The loop stops polling: pass the next call to :meth:`ServiceLoop.hand_over` as it
        arrives (called on the loop thread; idempotent)."""
        ...


class ServiceLoop:
    """Serves ``service``'s calls and steps it in free-running mode, on ``loop``'s thread.

    Parameters
    ----------
    service : Service
        The service; from now on touched only on ``loop``'s thread.
    loop : asyncio.AbstractEventLoop
        The running event loop (HTTP's, when served).
    busy_poll : float, s
        How long the loop keeps polling the sources, without sleeping, after each call
        (0: never; every zenoh call is then handed over). It costs one core while a client
        calls faster than this.
    """

    def __init__(
        self, service: Service, loop: asyncio.AbstractEventLoop, busy_poll: float = 2e-3
    ) -> None:
        self.service = service
        self.loop = loop
        self.busy_poll = busy_poll
        self._sources: list[CallSource] = []
        self._busy_until = 0.0
        self._spinning = False
        self._tick: asyncio.TimerHandle | None = None
        self._deadline = 0.0

    def add_source(self, source: CallSource) -> None:
        """Pull calls from ``source`` from now on (loop thread)."""
        self._sources.append(source)
        if not self._spinning:
            source.watch()

    def remove_source(self, source: CallSource) -> None:
        """Stop pulling from ``source`` (loop thread)."""
        if source in self._sources:
            self._sources.remove(source)

    def run_json(self, call: PreparedCall) -> tuple[CommandError | None, bytes]:
        """Run ``call`` now (loop thread): :func:`~catchsim_server.dispatch.run_json`, then
        :meth:`served`."""
        result = run_json(self.service, call)
        self.served()
        return result

    def execute(self, call: PreparedCall) -> BaseModel:
        """Run ``call`` now (loop thread) and return its typed response:
        :func:`~catchsim_server.dispatch.execute`, then :meth:`served`.

        Raises
        ------
        CommandError
            The command was refused and changed nothing.
        """
        try:
            return execute(self.service, call)
        finally:
            self.served()

    def served(self) -> None:
        """A call was served (loop thread): poll on for ``busy_poll`` s; start the
        free-running clock if the call made the world free-running."""
        now = time.monotonic()
        self._busy_until = now + self.busy_poll
        if not self._spinning:
            if self.busy_poll > 0 and self._sources:
                self._spinning = True
                self.loop.call_soon(self._spin)
            else:
                self._watch()
        if self._tick is None and self._free():
            self._deadline = self.loop.time() + self.service.scene.physics.control_dt
            self._tick = self.loop.call_at(self._deadline, self._step)

    def hand_over(self, serve: Callable[[], None]) -> None:
        """Run ``serve`` (one call) on the loop thread; any thread may call this."""
        self.loop.call_soon_threadsafe(self._run_handed, serve)

    def close(self) -> None:
        """Stop the free-running clock and the polling (loop thread)."""
        if self._tick is not None:
            self._tick.cancel()
            self._tick = None
        self._sources.clear()

    def _run_handed(self, serve: Callable[[], None]) -> None:
        try:
            serve()
        except Exception:  # a failed reply (caller gone) must not stop the loop
            log.exception("handed-over call failed")
        if not self._spinning:
            self._watch()

    def _spin(self) -> None:
        for source in tuple(self._sources):
            try:
                source.poll()
            except Exception:  # a broken source must not stop the service, nor spin it
                log.exception("call source failed; no longer pulling from it")
                self.remove_source(source)
        if self._sources and time.monotonic() < self._busy_until:
            self.loop.call_soon(self._spin)
        else:
            self._spinning = False
            self._watch()

    def _watch(self) -> None:
        for source in self._sources:
            source.watch()

    def _free(self) -> bool:
        return self.service.state == "running" and not self.service.synchronous

    def _step(self) -> None:
        if not self._free():
            self._tick = None
            return
        self.service.advance(1)
        control_dt = self.service.scene.physics.control_dt
        # after a stall, run on from now instead of racing to catch up
        self._deadline = max(self._deadline + control_dt, self.loop.time() - control_dt)
        self._tick = self.loop.call_at(self._deadline, self._step)
