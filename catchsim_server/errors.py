"""Typed command errors, the same on every transport.

The wire body is ``{"error": {"code": ..., "message": ..., "field": ...}}``; HTTP maps each
code to a status below, zenoh sends the same body as an error reply.
"""

from __future__ import annotations

import json
from typing import Literal

ErrorCode = Literal[
    "invalid_argument",
    "not_found",
    "failed_precondition",
    "unauthenticated",
    "permission_denied",
    "internal",
]

HTTP_STATUS: dict[str, int] = {
    "invalid_argument": 400,
    "unauthenticated": 401,
    "permission_denied": 403,
    "not_found": 404,
    "failed_precondition": 409,
    "internal": 500,
}


class CommandError(Exception):
    """A rejected command. Raising it guarantees the command changed nothing.

    Parameters
    ----------
    code : ErrorCode
        Error class.
    message : str
        What was wrong, for a person.
    field : str, optional
        Dotted path of the offending request field (``joint_targets.positions.2``).
    """

    def __init__(self, code: ErrorCode, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.field = field

    def body(self) -> dict:
        """The wire body."""
        return {"error": {"code": self.code, "message": self.message, "field": self.field}}

    def body_json(self) -> bytes:
        """The wire body, JSON-encoded."""
        return json.dumps(self.body()).encode()

    @property
    def http_status(self) -> int:
        """HTTP status for this code."""
        return HTTP_STATUS[self.code]
