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
from typing import Any, TypeVar, cast

from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationError

from catchsim_server.errors import CommandError

MAX_PAYLOAD_BYTES = 1 << 20
"""Largest request accepted, bytes; larger ones are refused before parsing."""


class Request(BaseModel):
    """Base of request models: strict JSON types, no unknown fields, no NaN or infinity.

    Their ``int`` fields carry :data:`Integral`, so an integer-valued number (``287.0``)
    counts as an integer, as in JSON Schema.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


def _integral(value: object) -> object:
    # JSON Schema's "integer" is any number with a zero fractional part, and clients that
    # keep every number as a double (MATLAB, JavaScript) send 287.0; strict mode would
    # refuse it, lax mode would also take true and "287". NaN and infinity are not
    # integral, so they stay floats and the int check refuses them.
    return int(value) if type(value) is float and value.is_integer() else value


Integral = BeforeValidator(_integral)
"""Annotation for every ``int`` field of a request, after its ``Field`` constraints:
``Annotated[int, Field(ge=0), Integral]`` takes 287 and 287.0, refuses 287.5, true, "287"."""


class Response(BaseModel):
    """Base of response models."""

    model_config = ConfigDict(extra="forbid")


Handler = Callable[..., BaseModel]
"""``handler(service, request)``, or ``handler(service, request, caller)`` for commands that
need the caller's client id (the lease's own commands); the service is a
:class:`~catchsim_server.service.Service`."""

Planner = Callable[..., Callable[[], BaseModel]]
"""``planner(service, request)``: checks the whole request, raising
:class:`~catchsim_server.errors.CommandError` if it is refused, and changes nothing; returns
the change itself, a call that cannot be refused. Batchable commands are written so."""


@dataclass(frozen=True)
class Command:
    """One entry of the registry.

    ``control`` commands change the simulation and need the control lease. ``safe``
    commands change nothing at all (HTTP's safe methods): every non-control command but
    those that change other state, such as ``release_control`` (the lease). ``plan`` is set
    for the commands a ``batch`` may hold: their check, apart from their change.
    """

    name: str
    request: type[Request]
    response: type[BaseModel]
    handler: Handler
    control: bool
    safe: bool
    summary: str
    description: str
    takes_caller: bool
    plan: Planner | None = None

    @property
    def body_required(self) -> bool:
        """The request has a required field, so an empty body is refused."""
        return any(f.is_required() for f in self.request.model_fields.values())

    @property
    def get(self) -> bool:
        """Served by HTTP GET too: safe, and callable without a body."""
        return self.safe and not self.body_required


REGISTRY: dict[str, Command] = {}

_F = TypeVar("_F", bound=Callable[..., Any])


def command(
    name: str,
    request: type[Request],
    response: type[BaseModel],
    *,
    control: bool = False,
    safe: bool | None = None,
    batchable: bool = False,
) -> Callable[[_F], _F]:
    """Register ``handler`` under ``name``; its docstring's first line is the summary, the
    rest the description.

    ``safe`` defaults to ``not control``; pass ``safe=False`` for a non-control command that
    still changes something. A control command is never safe. With ``batchable`` the
    decorated function is a :data:`Planner`, and the command's handler runs its plan at once.
    """
    is_safe = not control if safe is None else safe
    if control and is_safe:
        raise ValueError(f"command '{name}': a control command changes the simulation")

    def register(handler: _F) -> _F:
        if name in REGISTRY:
            raise ValueError(f"command '{name}' registered twice")
        doc = inspect.cleandoc(handler.__doc__ or "")
        summary, _, description = doc.partition("\n")
        takes_caller = "caller" in inspect.signature(handler).parameters
        if batchable and takes_caller:
            raise ValueError(f"command '{name}': a batchable command cannot take the caller")
        plan = cast(Planner, handler) if batchable else None
        REGISTRY[name] = Command(
            name,
            request,
            response,
            _planned(plan) if plan is not None else handler,
            control,
            is_safe,
            summary,
            description.strip(),
            takes_caller,
            plan,
        )
        return handler

    return register


def _planned(plan: Planner) -> Handler:
    def run(service: object, request: Request) -> BaseModel:
        return plan(service, request)()

    return run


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


def authenticate(presented: str | None, token: str | None) -> None:
    """Refuse (``unauthenticated``) unless ``presented`` is the server's ``token`` (None:
    no token needed). Every transport's entry point calls this, commands and streams alike."""
    if token is not None and presented != token:
        why = "missing" if presented is None else "wrong"
        raise CommandError("unauthenticated", f"the server needs a token; the one given is {why}")


def check_size(size: int, known: bool = True) -> None:
    """Refuse a payload over :data:`MAX_PAYLOAD_BYTES`; ``known=False`` for a body still
    being read (its size so far is already over)."""
    if size > MAX_PAYLOAD_BYTES:
        what = f"payload of {size} bytes" if known else "payload"
        raise CommandError(
            "invalid_argument", f"{what} exceeds the limit of {MAX_PAYLOAD_BYTES} bytes"
        )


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
    authenticate(meta.token, token)
    cmd = REGISTRY.get(name)
    if cmd is None:
        raise CommandError("not_found", f"no command '{name}'", "command")
    check_size(len(raw))
    try:
        request = cmd.request.model_validate_json(raw or b"{}")
    except ValidationError as exc:
        raise validation_error(exc) from None
    return PreparedCall(cmd, request, meta)
