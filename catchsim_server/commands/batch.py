"""``batch``: several control commands applied together, all or none (V-REP's paused
communication: the calls made while it was paused reach the simulator in one message)."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import BaseModel, Field, ValidationError

from catchsim_server.errors import CommandError
from catchsim_server.registry import REGISTRY, Request, Response, command

if TYPE_CHECKING:
    from collections.abc import Callable

    from catchsim_server.service import Service

MAX_BATCH = 64
"""Most commands one batch may hold."""


class BatchEntry(Request):
    command: Annotated[str, Field(min_length=1, max_length=64)] = Field(
        description="a batchable command's name"
    )
    request: dict[str, Any] = Field(
        default_factory=dict, description="its request, as the command alone would take it"
    )


class BatchRequest(Request):
    commands: Annotated[list[BatchEntry], Field(min_length=1, max_length=MAX_BATCH)] = Field(
        description="applied in this order"
    )


class BatchResponse(Response):
    replies: list[dict[str, Any]] = Field(description="each command's reply, in order")


def batchable() -> list[str]:
    """Names of the commands a batch may hold, in registry order."""
    return [name for name, cmd in REGISTRY.items() if cmd.plan is not None]


def _parse(where: str, entry: BatchEntry) -> Callable[[Service], Callable[[], BaseModel]]:
    cmd = REGISTRY.get(entry.command)
    if cmd is None or cmd.plan is None:
        raise CommandError(
            "invalid_argument",
            f"{where}.command: '{entry.command}' cannot be batched "
            f"(batchable: {', '.join(batchable())})",
            f"{where}.command",
        )
    plan = cmd.plan
    try:
        # the same strict JSON parsing as the command alone gets
        request = cmd.request.model_validate_json(json.dumps(entry.request, allow_nan=False))
    except ValueError as exc:
        errors = exc.errors() if isinstance(exc, ValidationError) else []
        loc = ".".join(str(p) for p in errors[0]["loc"]) if errors else ""
        field = f"{where}.request" + (f".{loc}" if loc else "")
        msg = errors[0]["msg"] if errors else str(exc)
        raise CommandError("invalid_argument", f"{field}: {msg}", field) from None
    return lambda s: plan(s, request)


@command("batch", BatchRequest, BatchResponse, control=True)
def batch(s: Service, req: BatchRequest) -> BatchResponse:
    """Apply several control commands together, in order, all or none.

    Every entry is parsed and checked, against the scene as it is before the batch, before
    any is applied, so a refused entry (its error names ``commands.<i>``) changes nothing.
    Then all are applied with no step in between, under one check of the control lease.
    Batchable: ``set_joint_targets``, ``set_joint_positions``, ``set_object_pose``,
    ``set_object_velocity``, ``set_signal``, ``clear_signal``.
    """
    changes = []
    for i, entry in enumerate(req.commands):
        where = f"commands.{i}"
        planned = _parse(where, entry)
        try:
            changes.append(planned(s))
        except CommandError as exc:
            field = f"{where}.request.{exc.field}" if exc.field else where
            message = f"{where} ({entry.command}): {exc.message}"
            raise CommandError(exc.code, message, field) from None
    return BatchResponse(replies=[apply().model_dump(mode="json") for apply in changes])
