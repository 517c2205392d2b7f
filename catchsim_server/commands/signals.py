"""Named int, float and string values, as V-REP's signals."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Annotated

from pydantic import Field

from catchsim_server.errors import CommandError
from catchsim_server.registry import Request, Response, command

if TYPE_CHECKING:
    from catchsim_server.service import Service

SignalName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.:/-]{1,64}$")]
SignalValue = int | float | Annotated[str, Field(max_length=4096)]
MAX_SIGNALS = 1024
"""Most signals a server keeps; setting a new one beyond is refused."""


class SetSignalRequest(Request):
    name: SignalName
    value: SignalValue


class SignalResponse(Response):
    name: str
    value: SignalValue | None = None
    cleared: bool | None = None


class SignalNameRequest(Request):
    name: SignalName


@command("set_signal", SetSignalRequest, SignalResponse, control=True, batchable=True)
def set_signal(s: Service, req: SetSignalRequest) -> Callable[[], SignalResponse]:
    """Set a named int, float or string value (V-REP signals).

    In a ``batch`` the limit on the number of signals is checked against the signals before
    the batch, so a batch of new names may pass it by fewer than its length.
    """
    if req.name not in s.signals and len(s.signals) >= MAX_SIGNALS:
        raise CommandError("failed_precondition", f"at most {MAX_SIGNALS} signals", "name")

    def apply() -> SignalResponse:
        s.signals[req.name] = req.value
        return SignalResponse(name=req.name, value=req.value)

    return apply


@command("get_signal", SignalNameRequest, SignalResponse)
def get_signal(s: Service, req: SignalNameRequest) -> SignalResponse:
    """Read a named signal."""
    if req.name not in s.signals:
        raise CommandError("not_found", f"no signal '{req.name}'", "name")
    return SignalResponse(name=req.name, value=s.signals[req.name])


@command("clear_signal", SignalNameRequest, SignalResponse, control=True, batchable=True)
def clear_signal(s: Service, req: SignalNameRequest) -> Callable[[], SignalResponse]:
    """Remove a named signal (no error if it was not set)."""

    def apply() -> SignalResponse:
        return SignalResponse(name=req.name, cleared=s.signals.pop(req.name, None) is not None)

    return apply
