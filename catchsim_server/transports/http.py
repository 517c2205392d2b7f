"""HTTP transport (FastAPI), generated from the command registry.

* ``POST /v1/<command>`` with the request model as JSON; ``GET /v1/<command>`` as an alias
  for commands without required fields; errors are 4xx (5xx only for ``internal``) with
  the error body, including an unknown command (404) and another method (405);
* ``GET /health``; OpenAPI at ``/openapi.json``, docs at ``/docs``;
* ``WS /v1/stream``: the per-step state as JSON text messages (slow readers skip states).

Call metadata: ``Authorization: Bearer <token>`` (or ``?token=`` on the WebSocket) and
``X-Catchsim-Client: <client id>``. Requests are parsed and validated by the same
:func:`~catchsim_server.registry.prepare` as on zenoh, then run in the handler: the app
runs on the service loop's thread (:mod:`catchsim_server.service_loop`).
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, WebSocket, WebSocketDisconnect
from fastapi.openapi.utils import get_openapi
from starlette.datastructures import Headers
from starlette.requests import ClientDisconnect
from starlette.types import Receive, Scope, Send

from catchsim_server import __version__
from catchsim_server.errors import HTTP_STATUS, CommandError
from catchsim_server.registry import MAX_PAYLOAD_BYTES, REGISTRY, CallMeta, prepare
from catchsim_server.service_loop import ServiceLoop

CLIENT_HEADER = "x-catchsim-client"
COMMAND_PREFIX = "/v1/"
STREAM_QUEUE = 64
"""States buffered per WebSocket reader before the oldest are dropped."""


def _token(authorization: str | None) -> str | None:
    if authorization and authorization.lower().startswith("bearer "):
        return authorization[7:].strip()
    return None


class CommandRoutes:
    """ASGI app serving ``/v1/<command>`` itself and everything else through ``fallback``.

    The command routes are the hot path of a stepping client: through FastAPI's
    middleware, router and telemetry check (and the former hand-over to a service thread) a
    ``step`` cost 149 us in process, here 82-86 us, bare 77 us, for a body that
    :func:`~catchsim_server.registry.prepare` validates anyway. Unknown names go to
    ``prepare`` too, so they get the same error as on zenoh.

    Parameters
    ----------
    runner : ServiceLoop
        The service loop running the calls; this app runs on its event loop.
    fallback : ASGI app
        Serves the other paths (``/health``, ``/docs``, the WebSocket stream).
    """

    def __init__(self, runner: ServiceLoop, fallback: FastAPI) -> None:
        self.runner = runner
        self.fallback = fallback

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["path"].startswith(COMMAND_PREFIX):
            await self._serve(scope["path"][len(COMMAND_PREFIX) :], scope, receive, send)
        else:
            await self.fallback(scope, receive, send)

    async def _serve(self, name: str, scope: Scope, receive: Receive, send: Send) -> None:
        cmd = REGISTRY.get(name)
        method = scope["method"]
        if cmd is not None:
            allowed = ("POST", "GET") if cmd.get else ("POST",)
            if method not in allowed:
                exc = CommandError(
                    "invalid_argument", f"'{name}' takes {' or '.join(allowed)}, not {method}"
                )
                allow = [(b"allow", ", ".join(allowed).encode())]
                await _respond(send, 405, exc.body_json(), allow)
                return
        headers = Headers(scope=scope)
        try:
            raw = await _read_body(headers, receive) if cmd and method == "POST" else b""
            meta = CallMeta(
                token=_token(headers.get("authorization")),
                client=headers.get(CLIENT_HEADER) or "anonymous",
            )
            call = prepare(name, raw, meta, self.runner.service.token)
        except CommandError as exc:
            await _respond(send, exc.http_status, exc.body_json())
            return
        except ClientDisconnect:
            return
        error, body = self.runner.run_json(call)
        await _respond(send, 200 if error is None else error.http_status, body)


async def _read_body(headers: Headers, receive: Receive) -> bytes:
    declared = headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > MAX_PAYLOAD_BYTES:
        raise CommandError(
            "invalid_argument",
            f"payload of {declared} bytes exceeds the limit of {MAX_PAYLOAD_BYTES}",
        )
    chunks, size = [], 0
    while True:
        message = await receive()
        if message["type"] == "http.disconnect":
            raise ClientDisconnect
        chunk = message.get("body", b"")
        size += len(chunk)
        if size > MAX_PAYLOAD_BYTES:
            raise CommandError(
                "invalid_argument", f"payload exceeds the limit of {MAX_PAYLOAD_BYTES} bytes"
            )
        chunks.append(chunk)
        if not message.get("more_body", False):
            return b"".join(chunks)


async def _respond(
    send: Send, status: int, body: bytes, extra: Sequence[tuple[bytes, bytes]] = ()
) -> None:
    headers = [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(body)).encode()),
        *extra,
    ]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


class StreamHub:
    """Fans the per-step state out to WebSocket readers (a service state sink; the service
    steps on the readers' event loop)."""

    def __init__(self) -> None:
        self.readers: set[asyncio.Queue[str]] = set()

    def wants(self) -> bool:
        return bool(self.readers)

    def send(self, state: str) -> None:
        for q in self.readers:
            if q.full():
                q.get_nowait()
            q.put_nowait(state)


def create_app(runner: ServiceLoop) -> CommandRoutes:
    """The ASGI app serving the registry on ``runner``'s loop: the command routes, and
    FastAPI for the rest (health, OpenAPI, docs, stream)."""
    service = runner.service
    hub = StreamHub()
    service.sinks.append(hub)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        service.sinks.remove(hub)

    app = FastAPI(
        title="catchsim scene server",
        version=__version__,
        description="Headless PyBullet ball-catching scenes; one route per registry command.",
        lifespan=lifespan,
    )

    @app.get("/health", tags=["service"])
    async def health() -> dict[str, Any]:
        return {"status": "ok", "scene": service.scene.id, "version": __version__}

    @app.websocket("/v1/stream")
    async def stream(ws: WebSocket) -> None:
        token = _token(ws.headers.get("authorization")) or ws.query_params.get("token")
        if service.token is not None and token != service.token:
            await ws.close(code=4401, reason="unauthenticated")
            return
        await ws.accept()
        q: asyncio.Queue[str] = asyncio.Queue(maxsize=STREAM_QUEUE)
        hub.readers.add(q)
        try:
            while True:
                await ws.send_text(await q.get())
        except WebSocketDisconnect:
            pass
        finally:
            hub.readers.discard(q)

    app.openapi = lambda: _openapi(app)
    return CommandRoutes(runner, app)


ERROR_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "error": {
            "type": "object",
            "properties": {
                "code": {"type": "string", "enum": list(HTTP_STATUS)},
                "message": {"type": "string"},
                "field": {"type": ["string", "null"]},
            },
        }
    },
}


def _component(model: type, components: dict[str, Any]) -> dict[str, str]:
    schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
    components.update(schema.pop("$defs", {}))
    components[model.__name__] = schema
    return {"$ref": f"#/components/schemas/{model.__name__}"}


def _openapi(app: FastAPI) -> dict[str, Any]:
    """OpenAPI: one path per registry command, its request and response models, the errors."""
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(
        title=app.title, version=app.version, description=app.description, routes=app.routes
    )
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    components["Error"] = ERROR_SCHEMA
    error = {"content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}}
    for cmd in REGISTRY.values():
        operation = {
            "summary": cmd.summary,
            "operationId": cmd.name,
            "tags": ["control" if cmd.control else "read"],
            "requestBody": {
                "required": False,
                "content": {"application/json": {"schema": _component(cmd.request, components)}},
            },
            "responses": {
                "200": {
                    "description": "the response",
                    "content": {
                        "application/json": {"schema": _component(cmd.response, components)}
                    },
                },
                **{
                    str(status): {"description": code, **error}
                    for code, status in HTTP_STATUS.items()
                },
            },
        }
        path = {"post": operation}
        if cmd.get:
            path["get"] = {k: v for k, v in operation.items() if k != "requestBody"}
            path["get"]["operationId"] = f"{cmd.name}_get"
        schema["paths"][f"/v1/{cmd.name}"] = path
    app.openapi_schema = schema
    return schema
