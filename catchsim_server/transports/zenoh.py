"""zenoh transport, generated from the command registry.

* queries on ``catchsim/<scene>/cmd/<command>``: JSON request payload, JSON reply, or an
  error reply whose payload is the error body;
* ``catchsim/<scene>/state``: the per-step state, published every control step while a
  subscriber matches (dropped, not queued, under congestion: latest state wins);
* ``catchsim/<scene>/tracker``: each tracker sample as it is produced (blocking congestion
  control, since samples must not be lost).

Call metadata travels in the query attachment as JSON: ``{"token": ..., "client": ...}``.
One queryable on ``catchsim/<scene>/cmd/*`` queues queries in a channel that the service
thread pulls from (:meth:`Service.add_source`): it parses, runs, replies and finishes each
query itself, and blocks in the channel when idle; an HTTP call wakes it with a query only
this session sees. A Python callback in zenoh's thread would have to take the GIL and wake the
service thread, which together cost more than the step they carry.
"""

from __future__ import annotations

import json
import logging
from typing import Any

import zenoh

from catchsim_server.errors import CommandError
from catchsim_server.registry import REGISTRY, CallMeta, prepare
from catchsim_server.service import Service

log = logging.getLogger(__name__)

QUERY_QUEUE = 256
"""Queries waiting for the service thread; more make zenoh hold back the senders."""
WAKE = "_wake"
"""Command name of the session-local query that wakes the service thread (not a command)."""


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
        return self.publisher.matching_status.matching

    def send(self, state: dict[str, Any]) -> None:
        self.publisher.put(json.dumps(state, separators=(",", ":")))


class ZenohTransport:
    """Serves every registered command on ``session`` and publishes state and samples.

    Parameters
    ----------
    service : Service
        The running service.
    session : zenoh.Session
        An open session; the transport declares its entities on it.
    """

    def __init__(self, service: Service, session: zenoh.Session) -> None:
        self.service = service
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
        service.sinks.append(self.state_sink)
        service.sample_listeners.append(self._publish_sample)
        service.add_source(self)

    def _publish_sample(self, sample: dict[str, Any]) -> None:
        if self._tracker.matching_status.matching:
            self._tracker.put(json.dumps(sample, separators=(",", ":")))

    def poll(self) -> bool:
        """Serve the oldest waiting query, if any (service thread only)."""
        query = self._queries.try_recv()
        return query is not None and self._serve(query)

    def wait(self) -> bool:
        """Block until a query arrives and serve it (service thread only)."""
        return self._serve(self._queries.recv())

    def wake(self) -> None:
        """Make :meth:`wait` return: a query only this session sees (refused as no command)."""
        self.session.get(self._wake_key, allowed_destination=zenoh.Locality.SESSION_LOCAL)

    def _serve(self, query: zenoh.Query) -> bool:
        with query:
            name = str(query.key_expr).rsplit("/", 1)[-1]
            payload = query.payload
            raw = payload.to_bytes() if payload is not None else b""
            service = self.service
            try:
                call = prepare(name, raw, meta_from_attachment(query.attachment), service.token)
                error, body = service.run_json(call)
            except CommandError as exc:
                error, body = exc, json.dumps(exc.body()).encode()
            try:
                if error is None:
                    query.reply(self._reply_keys[name], body)
                else:
                    query.reply_err(body)
            except zenoh.ZError:  # the caller is gone; the call has run all the same
                log.warning("could not reply to '%s'", name, exc_info=True)
        return name != WAKE

    def close(self) -> None:
        """Undeclare the transport's entities (the session stays open)."""
        if self.state_sink in self.service.sinks:
            self.service.sinks.remove(self.state_sink)
        if self._publish_sample in self.service.sample_listeners:
            self.service.sample_listeners.remove(self._publish_sample)
        self.service.remove_source(self)
        self._queries.undeclare()
        self.state_sink.publisher.undeclare()
        self._tracker.undeclare()
