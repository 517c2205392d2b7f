"""zenoh transport, generated from the command registry.

* queries on ``catchsim/<scene>/cmd/<command>``: JSON request payload, JSON reply, or an
  error reply whose payload is the error body;
* ``catchsim/<scene>/state``: the per-step state, published every control step while a
  subscriber matches (dropped, not queued, under congestion: latest state wins);
* ``catchsim/<scene>/tracker``: each tracker sample as it is produced (blocking congestion
  control, since samples must not be lost);
* the liveliness token ``catchsim/<scene>/<zenoh id>/alive`` while it serves, by which
  clients find the servers of a zenoh network (``catchsim servers``).

Call metadata travels in the query attachment as JSON: ``{"token": ..., "client": ...}``.
One queryable on ``catchsim/<scene>/cmd/*`` queues queries in a channel that the service
loop polls (a :class:`~catchsim_server.service_loop.CallSource`): the loop's thread parses,
runs, replies and finishes each query itself. While the loop does not poll, a watcher
thread blocks in the channel and hands the next query over. A Python callback in zenoh's
thread for every query would have to take the GIL and wake the loop, which together cost
more than the step it carries.
"""

from __future__ import annotations

import functools
import json
import logging
import threading
from typing import Any

import zenoh

from catchsim_server.errors import CommandError
from catchsim_server.registry import REGISTRY, CallMeta, prepare
from catchsim_server.service_loop import ServiceLoop
from catchsim_server.transports.zenoh_config import liveliness_key

log = logging.getLogger(__name__)

QUERY_QUEUE = 256
"""Queries waiting for the service loop; more make zenoh hold back the senders."""
WAKE = "_wake"
"""Command name of the session-local query that ends the watcher's wait at close (not a
command: a client sending it is told so)."""


def key_prefix(scene_id: str) -> str:
    """``catchsim/<scene>``."""
    return f"catchsim/{scene_id}"


def meta_from_attachment(attachment: zenoh.ZBytes | None) -> CallMeta:
    """Token and client id from a query attachment (absent or unreadable: anonymous)."""
    if attachment is None:
        return CallMeta()
    try:
        data = json.loads(attachment.to_bytes())
    except ValueError:
        return CallMeta()
    if not isinstance(data, dict):
        return CallMeta()
    token = data.get("token")
    client = data.get("client")
    return CallMeta(
        token=token if isinstance(token, str) else None,
        client=client if isinstance(client, str) and client else "anonymous",
    )


class _Publisher:
    """A state sink over a zenoh publisher, serialising only while someone listens."""

    def __init__(self, publisher: zenoh.Publisher) -> None:
        self.publisher = publisher

    def wants(self) -> bool:
        # the stub says bool; zenoh 1.x returns a MatchingStatus
        return self.publisher.matching_status.matching  # type: ignore[attr-defined]

    def send(self, state: str) -> None:
        self.publisher.put(state)


class ZenohTransport:
    """Serves every registered command on ``session`` and publishes state and samples.

    Parameters
    ----------
    runner : ServiceLoop
        The service loop; the transport is created and closed on its thread.
    session : zenoh.Session
        An open session; the transport declares its entities on it.
    """

    def __init__(self, runner: ServiceLoop, session: zenoh.Session) -> None:
        self.runner = runner
        self.service = service = runner.service
        self.session = session
        prefix = key_prefix(service.scene.id)
        self._queries = session.declare_queryable(
            f"{prefix}/cmd/*", zenoh.handlers.FifoChannel(QUERY_QUEUE)
        )
        self._reply_keys = {name: zenoh.KeyExpr(f"{prefix}/cmd/{name}") for name in REGISTRY}
        self._wake_key = zenoh.KeyExpr(f"{prefix}/cmd/{WAKE}")
        self.state_sink = _Publisher(
            session.declare_publisher(
                f"{prefix}/state", congestion_control=zenoh.CongestionControl.DROP
            )
        )
        self._tracker = session.declare_publisher(
            f"{prefix}/tracker", congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._watching = threading.Event()
        self._closed = False
        self._watcher = threading.Thread(target=self._watch, name="catchsim-zenoh", daemon=True)
        self._watcher.start()
        service.sinks.append(self.state_sink)
        service.sample_listeners.append(self._publish_sample)
        runner.add_source(self)
        self._alive = session.liveliness().declare_token(
            liveliness_key(service.scene.id, str(session.zid()))
        )

    def _publish_sample(self, sample: dict[str, Any]) -> None:
        if self._tracker.matching_status.matching:  # type: ignore[attr-defined]
            self._tracker.put(json.dumps(sample, separators=(",", ":")))

    def poll(self) -> None:
        """Serve the oldest waiting query, if any (loop thread)."""
        query = self._queries.try_recv()
        if query is not None:
            self._serve(query)

    def watch(self) -> None:
        """Have the watcher thread wait for the next query and hand it over (loop thread)."""
        self._watching.set()

    def _watch(self) -> None:
        while True:
            self._watching.wait()
            query = self._queries.recv()
            if self._closed:
                query.drop()
                return
            self._watching.clear()
            try:
                self.runner.hand_over(functools.partial(self._serve, query))
            except RuntimeError:  # the loop has ended without closing the transport
                query.drop()
                return

    def _serve(self, query: zenoh.Query) -> None:
        with query:
            name = str(query.key_expr).rsplit("/", 1)[-1]
            payload = query.payload
            raw = payload.to_bytes() if payload is not None else b""
            try:
                call = prepare(
                    name, raw, meta_from_attachment(query.attachment), self.service.token
                )
                error, body = self.runner.run_json(call)
            except CommandError as exc:
                error, body = exc, exc.body_json()
            try:
                if error is None:
                    query.reply(self._reply_keys[name], body)
                else:
                    query.reply_err(body)
            except zenoh.ZError:  # the caller is gone; the call has run all the same
                log.warning("could not reply to '%s'", name, exc_info=True)

    def close(self) -> None:
        """Stop serving and undeclare the transport's entities (loop thread; the session
        stays open)."""
        self._alive.undeclare()
        if self.state_sink in self.service.sinks:
            self.service.sinks.remove(self.state_sink)
        if self._publish_sample in self.service.sample_listeners:
            self.service.sample_listeners.remove(self._publish_sample)
        self.runner.remove_source(self)
        self._closed = True
        self._watching.set()
        # the watcher may be blocked in the channel: a query only this session sees ends it
        self.session.get(self._wake_key, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        self._watcher.join(timeout=2.0)
        if not self._watcher.is_alive():  # else it still holds the channel: the session's
            self._queries.undeclare()  # close will undeclare it
        self.state_sink.publisher.undeclare()
        self._tracker.undeclare()
