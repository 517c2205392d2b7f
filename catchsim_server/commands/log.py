"""``add_log``: a client's message in the server's log (V-REP's status bar)."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import Field

from catchsim_server.registry import Request, Response, command

if TYPE_CHECKING:
    from catchsim_server.service import Service

log = logging.getLogger("catchsim_server.client_log")

_LEVELS = {"info": logging.INFO, "warning": logging.WARNING, "error": logging.ERROR}


class LogRequest(Request):
    message: Annotated[str, Field(max_length=1024)]
    level: Literal["info", "warning", "error"] = "info"


class LogResponse(Response):
    logged: bool


@command("add_log", LogRequest, LogResponse)
def add_log(s: Service, req: LogRequest) -> LogResponse:
    """Write a line in the server's log (V-REP's status-bar messages); changes no state."""
    log.log(_LEVELS[req.level], "%s", req.message)
    return LogResponse(logged=True)
