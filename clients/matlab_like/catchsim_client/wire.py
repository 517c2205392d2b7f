"""The wire: one call = a command name and a JSON object, over zenoh or HTTP.

Both wires raise :class:`RemoteError` with the server's typed error (``code``, ``message``,
``field``) and offer a state subscription (zenoh subscriber / WebSocket) that calls back with
each per-step state dict. Subscriptions run their callbacks on daemon threads, so a script
that ends without closing its wire still exits.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import uuid
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    # Annotations only: ZenohWire imports zenoh when it is opened, not at module import.
    import zenoh

StateCallback = Callable[[dict[str, Any]], None]

_zenoh_pid: int | None = None
"""Process that opened this module's first zenoh session. zenoh's runtime threads do not
survive ``fork``: a session opened in a forked child of that process can hang (seen on
open and on close), so :class:`ZenohWire` refuses to open one there."""


class RemoteError(Exception):
    """A command the server refused (or could not be reached for: code ``unavailable``)."""

    def __init__(self, code: str, message: str, field: str | None = None) -> None:
        super().__init__(f"{code}: {message}" + (f" (field {field})" if field else ""))
        self.code = code
        self.message = message
        self.field = field

    @classmethod
    def from_body(cls, body: bytes | str) -> RemoteError:
        try:
            err = json.loads(body)["error"]
            return cls(err["code"], err["message"], err.get("field"))
        except (ValueError, KeyError, TypeError):
            return cls("internal", f"unreadable error reply: {body[:200]!r}")


class Wire(Protocol):
    """What :class:`~catchsim_client.client.Client` needs from a transport."""

    scene: str

    def call(
        self, command: str, request: dict[str, Any], timeout: float | None = None
    ) -> dict[str, Any]: ...

    def subscribe(self, topic: str, callback: StateCallback) -> Callable[[], None]: ...

    def close(self) -> None: ...


_log = logging.getLogger(__name__)


def _dumps(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def _error_payload(reply: zenoh.Reply) -> bytes:
    """The body of a reply that has no ``ok`` sample."""
    err = reply.err
    assert err is not None, "zenoh gives every reply either an ok sample or an error"
    return err.payload.to_bytes()


def _deliver(callback: StateCallback, payload: bytes | str) -> None:
    # One bad state or a bug in the callback must not end the subscription.
    try:
        callback(json.loads(payload))
    except Exception:
        _log.exception("state callback failed")


class ZenohWire:
    """Calls over a zenoh session (queries to ``catchsim/<scene>/cmd/<command>``).

    Parameters
    ----------
    connect : sequence of str
        Endpoints of the server, e.g. ``["tcp/127.0.0.1:7447"]``.
    scene : str, optional
        Scene id; found by querying ``catchsim/*/cmd/info`` when omitted.
    token : str, optional
        The server's token: the session authenticates with it (zenoh user/password, as
        the server started with ``--token`` requires) and each query carries it in its
        attachment, which the server checks as well.
    client_id : str, optional
        Sent in each query's attachment.
    mode : {"peer", "client"}
    timeout : float, s

    Attributes
    ----------
    server_id : str or None
        zenoh id of the server, learned from its first reply; replies from any other zenoh
        instance are ignored, so a wire that outlives its server must be reopened.
    """

    def __init__(
        self,
        connect: Sequence[str],
        scene: str | None = None,
        token: str | None = None,
        client_id: str | None = None,
        mode: str = "peer",
        listen: Sequence[str] = (),
        timeout: float = 10.0,
    ) -> None:
        import zenoh

        from catchsim_server.transports.zenoh_config import open_session

        global _zenoh_pid
        if _zenoh_pid is not None and _zenoh_pid != os.getpid():
            raise RuntimeError(
                "zenoh was used in the parent of this forked process and cannot be used "
                "here; start subprocesses with the 'spawn' or 'forkserver' method (for "
                "gymnasium.make_vec: vector_kwargs={'context': 'spawn'})"
            )
        self._zenoh = zenoh
        self.session = open_session(mode, listen, connect, token=token)
        _zenoh_pid = os.getpid()
        self.timeout = timeout
        self.client_id = client_id or f"zenoh-{uuid.uuid4().hex[:8]}"
        self._attachment = _dumps({"token": token, "client": self.client_id})
        self.server_id: str | None = None
        try:
            # also with a known scene: a peer session connects in the background, and a
            # query sent before the route exists ends at once with no reply
            self.scene = self._discover(scene)
        except RemoteError:
            self.session.close()
            raise
        self._prefix = f"catchsim/{self.scene}"
        self._queriers: dict[str, Any] = {}
        self._subscribers: list[Any] = []
        self._closed = False

    def _discover(self, scene: str | None) -> str:
        """The scene id of the first server that answers ``info`` (of ``scene`` if given)."""
        deadline_tries = max(1, int(self.timeout / 0.25))
        for _ in range(deadline_tries):
            for reply in self.session.get(
                f"catchsim/{scene or '*'}/cmd/info",
                payload=b"{}",
                attachment=self._attachment,
                timeout=0.5,
            ):
                self._from_server(reply)
                if reply.ok is not None:
                    return json.loads(reply.ok.payload.to_bytes())["scene"]
                raise RemoteError.from_body(_error_payload(reply))
            threading.Event().wait(0.25)
        raise RemoteError(
            "unavailable",
            "no catchsim server answered on zenoh (one started with --token admits only "
            "sessions that present its token)",
        )

    def _from_server(self, reply: zenoh.Reply) -> bool:
        """Whether ``reply`` comes from the server this wire talks to: the zenoh instance
        that gave the first reply (whose id then becomes :attr:`server_id`)."""
        replier = reply.replier_id
        zid = str(replier.zid) if replier is not None else None
        if self.server_id is None:
            self.server_id = zid
        if zid == self.server_id:
            return True
        _log.warning(
            "ignored a reply from zenoh instance %s, not the server %s", zid, self.server_id
        )
        return False

    def call(
        self, command: str, request: dict[str, Any], timeout: float | None = None
    ) -> dict[str, Any]:
        """One query; ``timeout`` (s) overrides the wire's for this call.

        Only the server's reply counts (see :meth:`_from_server`): another session that
        declares a queryable on the command keys can neither answer in its place nor, by
        replying first, hide its answer. Queries go to every matching queryable, with no
        consolidation, so that the server's reply is among those that arrive.
        """
        if self._closed:
            raise RemoteError("unavailable", "the zenoh wire is closed")
        key = f"{self._prefix}/cmd/{command}"
        try:
            if timeout is not None:
                replies = self.session.get(
                    key,
                    payload=_dumps(request),
                    attachment=self._attachment,
                    timeout=timeout,
                    target=self._zenoh.QueryTarget.ALL,
                    consolidation=self._zenoh.ConsolidationMode.NONE,
                )
            else:
                querier = self._queriers.get(command)
                if querier is None:
                    querier = self.session.declare_querier(
                        key,
                        timeout=self.timeout,
                        target=self._zenoh.QueryTarget.ALL,
                        consolidation=self._zenoh.ConsolidationMode.NONE,
                    )
                    self._queriers[command] = querier
                replies = querier.get(payload=_dumps(request), attachment=self._attachment)
            for reply in replies:
                if not self._from_server(reply):
                    continue
                if reply.ok is not None:
                    return json.loads(reply.ok.payload.to_bytes())
                raise RemoteError.from_body(_error_payload(reply))
        except self._zenoh.ZError as exc:
            raise RemoteError("unavailable", f"zenoh: {exc}") from exc
        wait = self.timeout if timeout is None else timeout
        raise RemoteError("unavailable", f"no reply to '{command}' within {wait} s")

    def subscribe(self, topic: str, callback: StateCallback) -> Callable[[], None]:
        """Call ``callback(state)`` for each sample of ``catchsim/<scene>/<topic>``.

        zenoh's own Python callbacks run on a non-daemon thread that keeps the interpreter
        alive until the subscriber is undeclared, so a script that forgot to close would
        never exit; the samples go through zenoh's channel to a daemon thread instead. That
        channel is a bounded FIFO: a callback slower than the step rate holds zenoh's
        receiving thread back once it is full, so callbacks should only store the state.
        """
        sub = self.session.declare_subscriber(f"{self._prefix}/{topic}")

        def pump() -> None:
            for sample in sub:  # ends when the subscriber is undeclared
                _deliver(callback, sample.payload.to_bytes())

        threading.Thread(target=pump, daemon=True, name=f"catchsim-{topic}").start()
        self._subscribers.append(sub)

        def unsubscribe() -> None:
            if sub in self._subscribers:
                self._subscribers.remove(sub)
                sub.undeclare()

        return unsubscribe

    def close(self) -> None:
        """Undeclare the subscribers and queriers and close the session (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for sub in self._subscribers:
            sub.undeclare()
        self._subscribers.clear()
        for q in self._queriers.values():
            q.undeclare()
        self._queriers.clear()
        self.session.close()


class HttpWire:
    """Calls over HTTP (``POST /v1/<command>``), one keep-alive connection.

    Parameters
    ----------
    url : str
        Server base URL, e.g. ``http://127.0.0.1:8000``.
    token, client_id : str, optional
        Sent as ``Authorization: Bearer`` and ``X-Catchsim-Client``.
    timeout : float, s
    """

    def __init__(
        self,
        url: str,
        token: str | None = None,
        client_id: str | None = None,
        timeout: float = 10.0,
    ) -> None:
        import httpx

        self._httpx = httpx
        self.url = url.rstrip("/")
        self.client_id = client_id or f"http-{uuid.uuid4().hex[:8]}"
        self.token = token
        headers = {"content-type": "application/json", "x-catchsim-client": self.client_id}
        if token:
            headers["authorization"] = f"Bearer {token}"
        self.http = httpx.Client(
            base_url=self.url, headers=headers, timeout=timeout, trust_env=False
        )
        self._sockets: list[Any] = []
        self.scene = self.call("info", {})["scene"]

    def call(
        self, command: str, request: dict[str, Any], timeout: float | None = None
    ) -> dict[str, Any]:
        """One POST; ``timeout`` (s) overrides the wire's for this call."""
        if self.http.is_closed:
            raise RemoteError("unavailable", "the HTTP wire is closed")
        wait = self._httpx.USE_CLIENT_DEFAULT if timeout is None else timeout
        try:
            r = self.http.post(f"/v1/{command}", content=_dumps(request), timeout=wait)
        except self._httpx.TransportError as exc:
            raise RemoteError("unavailable", f"{self.url}: {exc}") from exc
        if r.status_code != 200:
            raise RemoteError.from_body(r.content)
        return r.json()

    def subscribe(self, topic: str, callback: StateCallback) -> Callable[[], None]:
        if topic != "state":
            raise ValueError("the HTTP wire streams 'state' only; use zenoh for 'tracker'")
        from websockets.sync.client import connect

        ws_url = "ws" + self.url[len("http") :] + "/v1/stream"
        headers = {"authorization": f"Bearer {self.token}"} if self.token else None
        opened = threading.Event()
        holder: list[Any] = []

        def pump() -> None:
            try:
                with connect(ws_url, additional_headers=headers) as ws:
                    holder.append(ws)
                    opened.set()
                    for message in ws:
                        _deliver(callback, message)
            except Exception as exc:  # closing the socket ends the loop
                holder.append(exc)
            finally:
                opened.set()

        threading.Thread(target=pump, daemon=True, name="catchsim-ws").start()
        opened.wait(self.http.timeout.connect or 10.0)
        if not holder or isinstance(holder[0], Exception):
            raise RemoteError("unavailable", f"cannot open the state stream at {ws_url}")

        ws = holder[0]
        self._sockets.append(ws)

        def unsubscribe() -> None:
            if ws in self._sockets:
                self._sockets.remove(ws)
            ws.close()

        return unsubscribe

    def close(self) -> None:
        """Close the state streams and the connection (idempotent)."""
        for ws in self._sockets:
            ws.close()
        self._sockets.clear()
        self.http.close()
