"""The one dispatch path: a prepared call runs on the service, under the control lease.

Transports parse a call with :func:`~catchsim_server.registry.prepare` and hand it to the
service loop, which runs it here. Importing this module imports :mod:`catchsim_server.commands`,
so the registry is full wherever calls are dispatched.
"""

from __future__ import annotations

import time
from typing import Any

from pydantic import BaseModel

import catchsim_server.commands  # noqa: F401  (importing it fills the registry)
from catchsim_server.errors import CommandError
from catchsim_server.registry import REGISTRY, PreparedCall

__all__ = ["REGISTRY", "execute", "run", "run_json"]
from catchsim_server.service import Service


def execute(service: Service, call: PreparedCall) -> BaseModel:
    """Run ``call`` on ``service``: check (and take or renew) the lease, then the handler.

    Raises
    ------
    CommandError
        The command was refused and changed nothing, not even the lease.
    """
    lease = service.lease
    held = (lease.holder, lease.expires)
    try:
        if call.command.control:
            lease.check(call.meta.client, time.monotonic())
        if call.command.takes_caller:
            return call.command.handler(service, call.request, call.meta.client)
        return call.command.handler(service, call.request)
    except CommandError:
        lease.holder, lease.expires = held
        raise


def run(service: Service, call: PreparedCall) -> dict[str, Any]:
    """Like :func:`execute`, the response as a JSON-ready dict."""
    return execute(service, call).model_dump(mode="json")


def run_json(service: Service, call: PreparedCall) -> tuple[CommandError | None, bytes]:
    """Like :func:`execute`, encoded: ``(None, JSON body)`` or ``(error, error body)``.

    Never raises: a handler bug becomes an ``internal`` error, not a dead loop.
    """
    try:
        return None, execute(service, call).model_dump_json().encode()
    except CommandError as exc:
        return exc, exc.body_json()
    except Exception as exc:
        err = CommandError("internal", f"{type(exc).__name__}: {exc}")
        return err, err.body_json()
