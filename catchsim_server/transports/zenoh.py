"""zenoh transport, generated from the command registry.

* queryable ``catchsim/<scene>/cmd/<command>`` per command: JSON request payload, JSON reply,
  or an error reply whose payload is the error body;
* ``catchsim/<scene>/state``: the per-step state, published every control step while a
  subscriber matches (dropped, not queued, under congestion: latest state wins);
* ``catchsim/<scene>/tracker``: each tracker sample as it is produced (blocking congestion
  control, since samples must not be lost).

Call metadata travels in the query attachment as JSON: ``{"token": ..., "client": ...}``.
The zenoh callback parses and validates in zenoh's thread; the call itself runs on the
service thread, which replies and finishes the query.
"""

from __future__ import annotations

import json
from typing import Any

import zenoh

from catchsim_server.errors import CommandError
from catchsim_server.registry import REGISTRY, CallMeta, prepare
from catchsim_server.service import Service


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
        self._queryables = [
            session.declare_queryable(
                f"{prefix}/cmd/{name}", self._handler(name, f"{prefix}/cmd/{name}")
            )
            for name in REGISTRY
        ]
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

    def _publish_sample(self, sample: dict[str, Any]) -> None:
        if self._tracker.matching_status.matching:
            self._tracker.put(json.dumps(sample, separators=(",", ":")))

    def _handler(self, name: str, key: str):
        service = self.service

        def on_query(query: zenoh.Query) -> None:
            payload = query.payload
            raw = payload.to_bytes() if payload is not None else b""
            try:
                call = prepare(name, raw, meta_from_attachment(query.attachment), service.token)
            except CommandError as exc:
                query.reply_err(json.dumps(exc.body()))
                query.drop()
                return

            def job() -> None:
                error, body = service.run_json(call)
                try:
                    if error is None:
                        query.reply(key, body)
                    else:
                        query.reply_err(body)
                finally:
                    query.drop()

            service.post(job)

        return on_query

    def close(self) -> None:
        """Undeclare the transport's entities (the session stays open)."""
        if self.state_sink in self.service.sinks:
            self.service.sinks.remove(self.state_sink)
        if self._publish_sample in self.service.sample_listeners:
            self.service.sample_listeners.remove(self._publish_sample)
        for q in self._queryables:
            q.undeclare()
        self.state_sink.publisher.undeclare()
        self._tracker.undeclare()
