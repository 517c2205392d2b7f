"""HTTP transport (FastAPI), generated from the command registry.

* ``POST /v1/<command>`` with the request model as JSON; ``GET /v1/<command>`` as an alias
  for safe commands (changing nothing) without required fields, 405 on the others; errors
  are 4xx (5xx only for ``internal``) with the error body, including an unknown command
  (404) and another method (405);
* ``GET /health``; OpenAPI at ``/openapi.json`` (a bearer security scheme when the server
  has a token), Swagger UI at ``/docs`` and ReDoc at ``/redoc``, from local files;
* ``WS /v1/stream``: the per-step state as JSON text messages (slow readers skip states).

Call metadata: ``Authorization: Bearer <token>`` (or ``?token=`` on the WebSocket) and
``X-Catchsim-Client: <client id>``. Requests are parsed and validated by the same
:func:`~catchsim_server.registry.prepare` as on zenoh, then run in the handler: the app
runs on the service loop's thread (:mod:`catchsim_server.service_loop`).
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable, Sequence
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, WebSocket, WebSocketDisconnect
from fastapi.openapi.utils import get_openapi
from fastapi_offline import FastAPIOffline
from pydantic import BaseModel, Field, ValidationError
from starlette.datastructures import Headers
from starlette.requests import ClientDisconnect
from starlette.types import Receive, Scope, Send

from catchsim_server import __version__, api_examples
from catchsim_server.errors import HTTP_STATUS, CommandError, ErrorCode
from catchsim_server.registry import (
    REGISTRY,
    CallMeta,
    Command,
    authenticate,
    check_size,
    prepare,
    validation_error,
)
from catchsim_server.service_loop import ServiceLoop

CLIENT_HEADER = "x-catchsim-client"
COMMAND_PREFIX = "/v1/"
STREAM_QUEUE = 64
"""States buffered per WebSocket reader before the oldest are dropped."""
DESCRIPTION = (
    "Headless PyBullet ball-catching scenes; one `POST /v1/<command>` per registry command, "
    "the same commands as zenoh's `catchsim/<scene>/cmd/<command>`. Commands that change "
    "nothing are also served by `GET` without a body; the others refuse GET (405). Units "
    "are SI, frames world, quaternions (x, y, z, w). Errors are `ErrorBody` with the status "
    "of their code. Reference: docs/api.md."
)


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

    ``POST`` serves every command; ``GET`` only the safe ones callable without a body, since
    browsers, prefetchers and crawlers send GET freely: on any other command it is refused
    (405) before anything runs.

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
        # command name -> served by GET; a POST then costs one lookup here, nothing more
        self.gettable = {name: cmd.get for name, cmd in REGISTRY.items()}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["path"].startswith(COMMAND_PREFIX):
            await self._serve(scope["path"][len(COMMAND_PREFIX) :], scope, receive, send)
        else:
            await self.fallback(scope, receive, send)

    async def _serve(self, name: str, scope: Scope, receive: Receive, send: Send) -> None:
        method = scope["method"]
        known = name in self.gettable
        if method != "POST" and known:
            refused = self._method_refusal(name, method, scope["query_string"])
            if refused is not None:
                status, exc, extra = refused
                await _respond(send, status, exc.body_json(), extra)
                return
        headers = Headers(scope=scope)
        try:
            raw = await _read_body(headers, receive) if known and method == "POST" else b""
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

    def _method_refusal(
        self, name: str, method: str, query: bytes
    ) -> tuple[int, CommandError, list[tuple[bytes, bytes]]] | None:
        """Why ``method`` may not call the registered command ``name``; None if it may."""
        gettable = self.gettable[name]
        if method == "GET" and gettable:
            if not query:
                return None
            return (
                400,
                CommandError(
                    "invalid_argument",
                    f"GET /v1/{name} takes no query string; POST its fields as a JSON body",
                ),
                [],
            )
        cmd = REGISTRY[name]
        if method != "GET":
            why = f"'{name}' takes {'POST or GET' if gettable else 'POST'}, not {method}"
        elif not cmd.safe:
            what = "the simulation" if cmd.control else "server state"
            why = f"'{name}' changes {what}, so it takes POST, not GET (GET must be safe)"
        else:
            why = f"'{name}' needs a JSON body, so it takes POST, not GET"
        allow = [(b"allow", b"POST, GET" if gettable else b"POST")]
        return 405, CommandError("invalid_argument", why), allow


async def _read_body(headers: Headers, receive: Receive) -> bytes:
    declared = headers.get("content-length")
    if declared is not None and declared.isdigit():
        check_size(int(declared))
    chunks, size = [], 0
    while True:
        message = await receive()
        if message["type"] == "http.disconnect":
            raise ClientDisconnect
        chunk = message.get("body", b"")
        size += len(chunk)
        check_size(size, known=False)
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

    # Swagger UI and ReDoc from the files fastapi-offline ships, so /docs works offline;
    # no online validator badge either (Swagger UI would fetch it from its host)
    app = FastAPIOffline(
        title="catchsim scene server",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        swagger_ui_parameters={"validatorUrl": None},
    )

    @app.get("/health", tags=["service"])
    async def health() -> dict[str, Any]:
        return {"status": "ok", "scene": service.scene.id, "version": __version__}

    @app.websocket("/v1/stream")
    async def stream(ws: WebSocket) -> None:
        token = _token(ws.headers.get("authorization")) or ws.query_params.get("token")
        try:
            authenticate(token, service.token)
        except CommandError:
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

    # FastAPI's documented way to supply a hand-built schema
    app.openapi = lambda: _openapi(app, secured=service.token is not None)  # type: ignore[method-assign]
    return CommandRoutes(runner, app)


class ErrorDetail(BaseModel):
    code: ErrorCode
    message: str = Field(description="what was wrong, for a person")
    field: str | None = Field(description="dotted path of the offending request field")


class ErrorBody(BaseModel):
    """The body of every refused call, on both transports."""

    error: ErrorDetail


BEARER = "bearer"
"""Name of the security scheme in the OpenAPI document (when the server has a token)."""


def _component(model: type[BaseModel], components: dict[str, Any]) -> dict[str, str]:
    schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
    components.update(schema.pop("$defs", {}))
    components[model.__name__] = schema
    return {"$ref": f"#/components/schemas/{model.__name__}"}


def _refusal(attempt: Callable[[], object]) -> CommandError:
    try:
        attempt()
    except ValidationError as exc:
        return validation_error(exc)
    except CommandError as exc:
        return exc
    raise AssertionError("the example call was accepted")


def error_examples(cmd: Command) -> dict[ErrorCode, CommandError]:
    """The errors a command may give, one example each, in status order.

    ``invalid_argument`` and ``unauthenticated`` are produced by the real validation (a
    missing required field, else an unknown one; a missing token); ``permission_denied``
    is the lease for control commands; the rest come from :data:`api_examples.EXAMPLES`.
    """
    bad = b"{}" if cmd.body_required else b'{"bogus_field": 1}'
    found: dict[ErrorCode, CommandError] = {
        "invalid_argument": _refusal(lambda: cmd.request.model_validate_json(bad)),
        "unauthenticated": _refusal(lambda: prepare(cmd.name, b"", CallMeta(), "s3cret")),
        "internal": api_examples.INTERNAL,
    }
    if cmd.control:
        found["permission_denied"] = api_examples.LEASE_HELD
    found.update(api_examples.EXAMPLES[cmd.name].errors)
    return dict(sorted(found.items(), key=lambda item: HTTP_STATUS[item[0]]))


def _json(example: Any) -> dict[str, Any]:
    return {"content": {"application/json": {"example": example}}}


def _operation(cmd: Command, components: dict[str, Any], secured: bool) -> dict[str, Any]:
    examples = api_examples.EXAMPLES[cmd.name]
    notes = [cmd.description] if cmd.description else []
    if cmd.control:
        notes.append("Needs the control lease (taken by the first control command).")
    if cmd.get:
        notes.append(f"Changes nothing; `GET /v1/{cmd.name}` (no body, no query) is the same.")
    error_ref = {"$ref": "#/components/schemas/ErrorBody"}
    operation: dict[str, Any] = {
        "summary": cmd.summary,
        "description": "\n\n".join(notes),
        "operationId": cmd.name,
        "tags": ["control" if cmd.control else "read"],
        "requestBody": {
            "required": cmd.body_required,
            "content": {
                "application/json": {
                    "schema": _component(cmd.request, components),
                    "examples": {k: {"value": v} for k, v in examples.requests.items()},
                }
            },
        },
        "responses": {
            "200": {
                "description": "the response",
                "content": {
                    "application/json": {
                        "schema": _component(cmd.response, components),
                        "example": examples.response,
                    }
                },
            },
            **{
                str(HTTP_STATUS[code]): {
                    "description": code,
                    "content": {"application/json": {"schema": error_ref, "example": exc.body()}},
                }
                for code, exc in error_examples(cmd).items()
            },
        },
    }
    if not secured:
        del operation["responses"]["401"]
    else:
        operation["security"] = [{BEARER: []}]
    return operation


def _openapi(app: FastAPI, secured: bool) -> dict[str, Any]:
    """OpenAPI: one POST operation per registry command (its models, examples and errors);
    with ``secured``, the bearer token on each."""
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(
        title=app.title, version=app.version, description=app.description, routes=app.routes
    )
    components = schema.setdefault("components", {})
    schemas = components.setdefault("schemas", {})
    _component(ErrorBody, schemas)
    if secured:
        components["securitySchemes"] = {
            BEARER: {
                "type": "http",
                "scheme": "bearer",
                "description": "the server's --token, on every command",
            }
        }
    for cmd in REGISTRY.values():
        schema["paths"][f"/v1/{cmd.name}"] = {"post": _operation(cmd, schemas, secured)}
    app.openapi_schema = schema
    return schema
