"""HTTP transport (FastAPI), generated from the command registry.

* ``POST /v1/<command>`` with the request model as JSON; ``GET /v1/<command>`` as an alias
  for commands without required fields; errors are 4xx (5xx only for ``internal``) with
  the error body;
* ``GET /health``; OpenAPI at ``/openapi.json``, docs at ``/docs``;
* ``WS /v1/stream``: the per-step state as JSON text messages (slow readers skip states).

Call metadata: ``Authorization: Bearer <token>`` (or ``?token=`` on the WebSocket) and
``X-Catchsim-Client: <client id>``. Requests are parsed and validated by the same
:func:`~catchsim_server.registry.prepare` as on zenoh, then run on the service thread.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, WebSocket, WebSocketDisconnect
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse, Response
from starlette.requests import Request as HttpRequest

from catchsim_server import __version__
from catchsim_server.errors import HTTP_STATUS, CommandError
from catchsim_server.registry import MAX_PAYLOAD_BYTES, REGISTRY, CallMeta, Command, prepare
from catchsim_server.service import Service

CLIENT_HEADER = "x-catchsim-client"
STREAM_QUEUE = 64
"""States buffered per WebSocket reader before the oldest are dropped."""


def _token(authorization: str | None) -> str | None:
    if authorization and authorization.lower().startswith("bearer "):
        return authorization[7:].strip()
    return None


def _meta(headers) -> CallMeta:
    return CallMeta(
        token=_token(headers.get("authorization")),
        client=headers.get(CLIENT_HEADER) or "anonymous",
    )


def _error(exc: CommandError) -> Response:
    return JSONResponse(exc.body(), status_code=exc.http_status)


async def _read_body(request: HttpRequest) -> bytes:
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > MAX_PAYLOAD_BYTES:
        raise CommandError(
            "invalid_argument",
            f"payload of {declared} bytes exceeds the limit of {MAX_PAYLOAD_BYTES}",
        )
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_PAYLOAD_BYTES:
            raise CommandError(
                "invalid_argument", f"payload exceeds the limit of {MAX_PAYLOAD_BYTES} bytes"
            )
        chunks.append(chunk)
    return b"".join(chunks)


class StreamHub:
    """Fans the per-step state out to WebSocket readers (a service state sink)."""

    def __init__(self) -> None:
        self.loop: asyncio.AbstractEventLoop | None = None
        self.readers: set[asyncio.Queue[str]] = set()

    def wants(self) -> bool:
        return bool(self.readers)

    def send(self, state: dict[str, Any]) -> None:
        if self.loop is None:
            return
        text = json.dumps(state, separators=(",", ":"))
        self.loop.call_soon_threadsafe(self._fan_out, text)

    def _fan_out(self, text: str) -> None:
        for q in self.readers:
            if q.full():
                q.get_nowait()
            q.put_nowait(text)


def create_app(service: Service) -> FastAPI:
    """The FastAPI app serving ``service``'s registry."""
    hub = StreamHub()
    service.sinks.append(hub)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        hub.loop = asyncio.get_running_loop()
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

    for cmd in REGISTRY.values():
        _add_route(app, service, cmd)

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
    return app


def _add_route(app: FastAPI, service: Service, cmd: Command) -> None:
    # A plain Starlette route: FastAPI's parameter machinery would add tens of microseconds
    # per call for a body that prepare() validates anyway; the OpenAPI entry is built below.
    async def endpoint(request: HttpRequest) -> Response:
        try:
            raw = await _read_body(request) if request.method == "POST" else b""
            call = prepare(cmd.name, raw, _meta(request.headers), service.token)
        except CommandError as exc:
            return _error(exc)
        error, body = await asyncio.wrap_future(service.submit(lambda: service.run_json(call)))
        status = 200 if error is None else error.http_status
        return Response(body, status_code=status, media_type="application/json")

    methods = ["POST", "GET"] if cmd.get else ["POST"]
    app.add_route(
        f"/v1/{cmd.name}", endpoint, methods=methods, name=cmd.name, include_in_schema=False
    )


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
