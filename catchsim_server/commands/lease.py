"""The control lease: one client at a time may change the simulation."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from pydantic import Field

from catchsim_server.commands.models import Empty
from catchsim_server.registry import Response, command

if TYPE_CHECKING:
    from catchsim_server.service import Service


class LeaseResponse(Response):
    holder: str | None
    expires_in: float = Field(description="s of wall time, 0 if nobody holds it")


def _lease(s: Service) -> LeaseResponse:
    left = max(0.0, s.lease.expires - time.monotonic()) if s.lease.holder else 0.0
    return LeaseResponse(holder=s.lease.holder if left > 0 else None, expires_in=left)


@command("acquire_control", Empty, LeaseResponse, control=True)
def acquire_control(s: Service, req: Empty) -> LeaseResponse:
    """Take (or renew) the control lease; other clients' control commands are then refused."""
    return _lease(s)


@command("release_control", Empty, LeaseResponse, safe=False)
def release_control(s: Service, req: Empty, caller: str) -> LeaseResponse:
    """Give the control lease up (if this client holds it)."""
    s.lease.release(caller)
    return _lease(s)


@command("get_lease", Empty, LeaseResponse)
def get_lease(s: Service, req: Empty) -> LeaseResponse:
    """Who holds the control lease and for how long."""
    return _lease(s)
