"""CoppeliaSim's ZMQ remote API (protocol version 2), served from the command registry.

The wire is the one CoppeliaSim's own add-on serves, so its published clients (Python's
``coppeliasim-zmqremoteapi-client``, MATLAB, Octave, C++, ...) connect unchanged:

* a ZMQ ``REP`` socket; one CBOR map per request, ``{func, args, uuid, ver?, lang?,
  timeout?, argsL?}`` (``ver``, ``lang`` and ``timeout`` come with a client's first request
  only), and one CBOR map per reply: ``{ret: [...]}`` (the function's return values, one
  item each) or ``{err: "..."}``;
* ``zmqRemoteApi.require(name)`` loads a module and ``zmqRemoteApi.info(name)`` answers
  ``{function: {func: {}}, constant: {const: value}, ...}``, from which the client builds
  its ``sim`` (or ``catchsim``) object; ``sim.*`` may be called without a ``require``;
* an unknown function gets CoppeliaSim's reply ``{err: "No such function: <name>"}``; a
  refused call ``{err: "<code>: <message> (in function '<name>')"}`` with the registry's
  error code; a request without ``uuid`` (protocol version 1) CoppeliaSim's version
  mismatch reply; ``_*end*_`` (sent by the MATLAB client on delete) ``{}``, and the
  client's control lease is released.

Every function is an adapter of :mod:`~catchsim_server.transports.coppeliasim_api` that
runs registry commands through :func:`~catchsim_server.registry.prepare` and the service
loop, like HTTP and zenoh. The client id of the control lease is ``zmq:<uuid>``, the uuid
each client sends with every request. A token (``--token``) is presented once per client
with ``catchsim.login(token)``: the published clients have no field for one. Until then
only ``zmqRemoteApi.require``/``info`` and ``catchsim.login`` are served.

CoppeliaSim answers ``sim.step`` with ``_*wait*_`` until its next simulation step; here
the step runs within the call, so the reply is the result at once (the clients accept
either).

The socket lives on the service loop's thread: its file descriptor is watched by the
event loop (``add_reader``), and while the loop busy-polls after a call (see
:mod:`~catchsim_server.service_loop`) it also looks at the socket, as at zenoh's channel.
"""

from __future__ import annotations

import json
import logging
from collections import OrderedDict
from typing import Any, cast

import cbor2
import zmq

from catchsim_server.errors import CommandError
from catchsim_server.registry import CallMeta, authenticate, check_size, prepare
from catchsim_server.service_loop import ServiceLoop
from catchsim_server.transports.coppeliasim_api import (
    MODULES,
    Api,
    SceneObjects,
    invoke,
    module_info,
)

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 23000
"""CoppeliaSim's port."""
MAX_MESSAGE = 64 << 20
"""Largest message the socket takes at all, bytes (a guard; requests over
:data:`~catchsim_server.registry.MAX_PAYLOAD_BYTES` get an error reply)."""
MAX_LOGINS = 4096
"""Most logged-in clients remembered; the oldest is forgotten beyond."""
VERSION_MISMATCH = {
    "success": False,
    "error": "The client ZeroMQ remote API version does not match CoppeliaSim's version",
}
"""CoppeliaSim's reply to a request without ``uuid`` (protocol version 1)."""
OPEN_FUNCTIONS = {"zmqRemoteApi.require", "zmqRemoteApi.info", "catchsim.login"}
"""Served before a client has logged in to a server with a token."""


def bind(host: str, port: int) -> zmq.Socket:
    """A REP socket bound to ``tcp://host:port``.

    Raises
    ------
    zmq.ZMQError
        The address is busy or not an interface of this host.
    """
    sock: zmq.Socket = zmq.Context.instance().socket(zmq.REP)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE)
    host = host.strip("[]")
    if host == "localhost":
        host = "127.0.0.1"
    if ":" in host:
        sock.setsockopt(zmq.IPV6, 1)
        host = f"[{host}]"
    try:
        sock.bind(f"tcp://{host}:{port}")
    except zmq.ZMQError:
        sock.close(linger=0)
        raise
    return sock


class NoSuchFunction(LookupError):
    """The request names a function no module serves."""


def _error(func: str, exc: CommandError) -> dict[str, str]:
    return {"err": f"{exc.code}: {exc.message} (in function '{func}')"}


class ZmqTransport:
    """Serves CoppeliaSim's ZMQ remote API on ``sock`` (a :func:`bind` socket).

    Parameters
    ----------
    runner : ServiceLoop
        The service loop; the transport is created and closed on its thread, and the
        socket used only there.
    sock : zmq.Socket
        A bound REP socket; the transport closes it.
    """

    def __init__(self, runner: ServiceLoop, sock: zmq.Socket) -> None:
        self.runner = runner
        self.service = runner.service
        self.socket = sock
        self._objects: SceneObjects | None = None
        self._tokens: OrderedDict[str, str] = OrderedDict()
        self._fd = cast(int, sock.getsockopt(zmq.FD))
        runner.loop.add_reader(self._fd, self._readable)
        runner.add_source(self)
        # requests may have queued before the reader was added: the descriptor only
        # signals changes
        runner.loop.call_soon(self._readable)

    # the event loop's side ----------------------------------------------------------------
    def _waiting(self) -> bool:
        return bool(cast(int, self.socket.getsockopt(zmq.EVENTS)) & zmq.POLLIN)

    def poll(self) -> None:
        """Serve the oldest waiting request, if any (loop thread)."""
        if self._waiting():
            self._serve_one()

    def watch(self) -> None:
        """The loop stops polling: serve what is already waiting, since the socket's
        descriptor signals only new arrivals (loop thread)."""
        self.runner.loop.call_soon(self._readable)

    def _readable(self) -> None:
        if self.socket.closed:
            return
        # one request per pass of the event loop, so HTTP and zenoh are served meanwhile
        if self._waiting():
            self._serve_one()
            self.runner.loop.call_soon(self._readable)

    def _serve_one(self) -> None:
        try:
            raw = self.socket.recv(zmq.NOBLOCK)
        except zmq.Again:
            return
        reply = self.handle(raw)
        try:
            encoded = cbor2.dumps(reply)
        except Exception as exc:  # a REP socket must answer, or it takes no more requests
            log.exception("ZMQ reply not encodable")
            encoded = cbor2.dumps({"err": f"internal: the reply is not CBOR ({exc})"})
        try:
            self.socket.send(encoded, zmq.NOBLOCK)
        except zmq.ZMQError:  # the client is gone; the call has run all the same
            log.warning("could not send a ZMQ reply", exc_info=True)

    # one request ------------------------------------------------------------------------
    def handle(self, raw: bytes) -> dict[str, Any]:
        """The reply to one encoded request (never raises)."""
        try:
            check_size(len(raw))
            request = cbor2.loads(raw)
        except CommandError as exc:
            return {"err": f"{exc.code}: {exc.message}"}
        except Exception as exc:
            return {"err": f"invalid_argument: the request is not CBOR ({exc})"}
        if not isinstance(request, dict):
            return {"err": "invalid_argument: the request must be a CBOR map"}
        uuid = request.get("uuid")
        if not isinstance(uuid, str) or not uuid:
            return VERSION_MISMATCH
        func = request.get("func")
        if not isinstance(func, str):
            return {"err": "invalid_argument: the request's func must be a string"}
        args = request.get("args")
        args = [] if args is None else args
        if not isinstance(args, list):
            return {"err": f"invalid_argument: args must be an array (in function '{func}')"}
        if func == "_*end*_":
            self._end(uuid)
            return {}
        try:
            return {"ret": self._call(uuid, func, args)}
        except NoSuchFunction:
            return {"err": f"No such function: {func}"}
        except CommandError as exc:
            return _error(func, exc)
        except Exception as exc:  # a bug in an adapter must not stop the loop
            log.exception("ZMQ call %s failed", func)
            return _error(func, CommandError("internal", f"{type(exc).__name__}: {exc}"))

    def _call(self, uuid: str, func: str, args: list[Any]) -> list[Any]:
        module, _, name = func.partition(".")
        if module not in MODULES and module != "zmqRemoteApi":
            raise NoSuchFunction(func)
        if module == "zmqRemoteApi":
            return self._protocol(name, args)
        if name not in MODULES[module]:
            raise NoSuchFunction(func)
        if (
            self.service.token is not None
            and uuid not in self._tokens
            and func not in OPEN_FUNCTIONS
        ):
            raise CommandError(
                "unauthenticated", "the server needs a token: call catchsim.login(token) first"
            )
        meta = CallMeta(token=self._tokens.get(uuid), client=f"zmq:{uuid}")
        api = Api(
            call=lambda command, req: self._run(meta, command, req),
            login=lambda token: self._login(uuid, token),
            objects=lambda: self._scene(meta),
            caller=meta.client,
        )
        return invoke(api, module, name, args)

    def _protocol(self, name: str, args: list[Any]) -> list[Any]:
        if name not in ("require", "info"):
            raise NoSuchFunction(f"zmqRemoteApi.{name}")
        module = args[0] if args else None
        if module not in MODULES:
            raise CommandError(
                "not_found",
                f"module '{module}' not found: catchsim serves {', '.join(sorted(MODULES))}",
                "name",
            )
        return [] if name == "require" else [module_info(module)]

    def _run(self, meta: CallMeta, command: str, request: dict[str, Any]) -> dict[str, Any]:
        # the same JSON as the other transports, so the same strict parsing applies
        try:
            raw = json.dumps(request).encode()
        except (TypeError, ValueError) as exc:
            raise CommandError("invalid_argument", f"not a JSON value: {exc}") from None
        call = prepare(command, raw, meta, self.service.token)
        return self.runner.execute(call).model_dump()

    def _scene(self, meta: CallMeta) -> SceneObjects:
        if self._objects is None:
            self._objects = SceneObjects.from_info(self._run(meta, "info", {}))
        return self._objects

    def _login(self, uuid: str, token: str) -> None:
        authenticate(token, self.service.token)
        self._tokens[uuid] = token
        self._tokens.move_to_end(uuid)
        while len(self._tokens) > MAX_LOGINS:
            self._tokens.popitem(last=False)

    def _end(self, uuid: str) -> None:
        meta = CallMeta(token=self._tokens.pop(uuid, None), client=f"zmq:{uuid}")
        try:
            self._run(meta, "release_control", {})
        except CommandError:
            pass  # no token: it cannot hold the lease either

    def close(self) -> None:
        """Stop serving and close the socket (loop thread)."""
        self.runner.remove_source(self)
        self.runner.loop.remove_reader(self._fd)
        self.socket.close(linger=0)
