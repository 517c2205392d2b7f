"""The command registry and the one dispatch path every transport uses.

A :class:`Command` is a name, a request model, a response model and a handler taking the
service. Transports never see handlers: they hand raw JSON bytes and call metadata (token,
client id) to :func:`prepare`, which authenticates, bounds the size, parses and validates,
and have the returned call run by :mod:`catchsim_server.dispatch` on the service loop's
thread. The command modules (:mod:`catchsim_server.commands`) import this one to register;
this module imports none of them, nor the service.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, ValidationError

from catchsim_server.errors import CommandError

MAX_PAYLOAD_BYTES = 1 << 20
"""Largest request accepted, bytes; larger ones are refused before parsing."""


class Request(BaseModel):
    """Base of request models: strict JSON types, no unknown fields, no NaN or infinity."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class Response(BaseModel):
    """Base of response models."""

    model_config = ConfigDict(extra="forbid")


Handler = Callable[..., BaseModel]
"""``handler(service, request)``, or ``handler(service, request, caller)`` for commands that
need the caller's client id (the lease's own commands); the service is a
:class:`~catchsim_server.service.Service`."""


@dataclass(frozen=True)
class Command:
    """One entry of the registry.

    ``control`` commands change the simulation and need the control lease; the others only
    read. ``get`` marks commands whose request has no required field, served by HTTP GET too.
    """

    name: str
    request: type[Request]
    response: type[BaseModel]
    handler: Handler
    control: bool
    summary: str
    takes_caller: bool

    @property
    def get(self) -> bool:
        return not any(f.is_required() for f in self.request.model_fields.values())


REGISTRY: dict[str, Command] = {}


def command(
    name: str, request: type[Request], response: type[BaseModel], *, control: bool = False
) -> Callable[[Handler], Handler]:
    """Register ``handler`` under ``name``; its docstring's first line is the summary."""

    def register(handler: Handler) -> Handler:
        if name in REGISTRY:
            raise ValueError(f"command '{name}' registered twice")
        summary = (handler.__doc__ or "").strip().splitlines()[0] if handler.__doc__ else ""
        takes_caller = "caller" in inspect.signature(handler).parameters
        REGISTRY[name] = Command(name, request, response, handler, control, summary, takes_caller)
        return handler

    return register


@dataclass(frozen=True)
class CallMeta:
    """Who is calling: the shared token they presented and their client id."""

    token: str | None = None
    client: str = "anonymous"


@dataclass(frozen=True)
class PreparedCall:
    """A validated request, ready to run on the service loop's thread."""

    command: Command
    request: Request
    meta: CallMeta


def _field(loc: tuple) -> str | None:
    return ".".join(str(p) for p in loc) or None


def validation_error(exc: ValidationError) -> CommandError:
    """The first pydantic error as an ``invalid_argument`` naming its field."""
    err = exc.errors()[0]
    field = _field(tuple(err["loc"]))
    return CommandError("invalid_argument", f"{field or 'request'}: {err['msg']}", field)


def prepare(name: str, raw: bytes, meta: CallMeta, token: str | None) -> PreparedCall:
    """Check the token, the size and the JSON of a call.

    Parameters
    ----------
    name : str
        Command name.
    raw : bytes
        Request JSON; empty means ``{}``.
    meta : CallMeta
        Caller's token and client id.
    token : str or None
        The server's shared token; None when calls need none.

    Raises
    ------
    CommandError
        ``unauthenticated``, ``not_found`` (no such command) or ``invalid_argument``.
    """
    if token is not None and meta.token != token:
        why = "missing" if meta.token is None else "wrong"
        raise CommandError("unauthenticated", f"the server needs a token; the one given is {why}")
    cmd = REGISTRY.get(name)
    if cmd is None:
        raise CommandError("not_found", f"no command '{name}'", "command")
    if len(raw) > MAX_PAYLOAD_BYTES:
        raise CommandError(
            "invalid_argument",
            f"payload of {len(raw)} bytes exceeds the limit of {MAX_PAYLOAD_BYTES}",
        )
    try:
        request = cmd.request.model_validate_json(raw or b"{}")
    except ValidationError as exc:
        raise validation_error(exc) from None
    return PreparedCall(cmd, request, meta)
