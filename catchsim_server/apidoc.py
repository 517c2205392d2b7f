"""The command reference, generated from the registry (``docs/api.md``).

    python -m catchsim_server.apidoc > docs/api.md

A test regenerates it and compares, so the page cannot drift from the code.
"""

from __future__ import annotations

import json
from typing import Any

from pydantic import BaseModel

import catchsim_server.commands  # noqa: F401  (importing it fills the registry)
from catchsim_server.api_examples import EXAMPLES
from catchsim_server.registry import REGISTRY


def _type(schema: dict[str, Any], defs: dict[str, Any]) -> str:
    if "$ref" in schema:
        return schema["$ref"].rsplit("/", 1)[-1]
    if "anyOf" in schema:
        return " or ".join(_type(s, defs) for s in schema["anyOf"])
    kind = schema.get("type", "any")
    if kind == "array":
        item = _type(schema.get("items", {}), defs)
        n = schema.get("minItems")
        size = f"[{n}]" if n is not None and n == schema.get("maxItems") else "[]"
        return f"{item}{size}"
    return {
        "number": "float",
        "integer": "int",
        "boolean": "bool",
        "string": "str",
        "null": "null",
        "object": "object",
    }.get(kind, kind)


def _fields(model: type[BaseModel]) -> list[str]:
    schema = model.model_json_schema()
    defs = schema.get("$defs", {})
    required = set(schema.get("required", []))
    rows = []
    for name, prop in schema.get("properties", {}).items():
        default = (
            "" if name in required else f" = {prop.get('default')!r}" if ("default" in prop) else ""
        )
        desc = prop.get("description", "")
        rows.append(f"`{name}`: {_type(prop, defs)}{default}" + (f" ({desc})" if desc else ""))
    return rows


def command_table() -> str:
    """Markdown table: command, what it does, whether it needs the control lease."""
    lines = ["| command | does | control |", "|---|---|---|"]
    for cmd in REGISTRY.values():
        lines.append(f"| `{cmd.name}` | {cmd.summary} | {'yes' if cmd.control else ''} |")
    return "\n".join(lines)


def reference() -> str:
    """The whole ``docs/api.md`` page."""
    out = [
        "# Command reference",
        "",
        "Generated from the command registry by `python -m catchsim_server.apidoc`; do not",
        "edit by hand. Every command is served as `POST /v1/<command>` (HTTP) and as the",
        "zenoh query on `catchsim/<scene>/cmd/<command>`, with the same JSON fields. Units",
        "are SI (m, s, rad, m/s, rad/s), frames are world, quaternions are (x, y, z, w).",
        "Commands marked *control* need the control lease (taken implicitly by the first",
        "such command of a client, renewed by each, lapsing after `--lease-timeout` s).",
        "Integer fields take any JSON number with a zero fractional part (`287` or `287.0`,",
        'as in JSON Schema) and refuse others (`287.5`, `true`, `"287"`).',
        "",
        "HTTP: commands that change nothing (marked *GET* below) are also served by",
        "`GET /v1/<command>` without a body or query string; every other command refuses",
        "GET with 405 and `Allow: POST` and changes nothing, since browsers, prefetchers and",
        "crawlers send GET freely. With `--token`, every command needs",
        "`Authorization: Bearer <token>` (the OpenAPI document then declares an HTTP bearer",
        "security scheme). `/openapi.json` carries request, response and error examples of",
        "every command; `/docs` (Swagger UI) and `/redoc` are served from local files.",
        "",
        'Errors: `{"error": {"code", "message", "field"}}` with codes `invalid_argument`',
        "(HTTP 400), `unauthenticated` (401), `permission_denied` (403), `not_found` (404),",
        "`failed_precondition` (409), `internal` (500); on zenoh, an error reply with the",
        "same body. A refused command changes nothing. On HTTP, an unknown command is",
        "`not_found` (404) and a method the command does not take is `invalid_argument`",
        "with status 405 and an `Allow` header.",
        "",
        command_table(),
        "",
        "## Streams",
        "",
        "State, every control step (zenoh `catchsim/<scene>/state`, WebSocket `/v1/stream`),",
        "published only while someone listens; slow readers skip states rather than queue:",
        "",
        "| field | type | unit | meaning |",
        "|---|---|---|---|",
        "| `time` | float | s | simulation time after the step |",
        "| `step` | int | 1 | control steps since start |",
        "| `state` | str | | `stopped`, `running` or `paused` |",
        "| `joints` | object | rad, rad/s | `handles`, `positions`, `velocities` |",
        "| `objects` | object | m, 1 | handle (as a string) -> `position`, `orientation` |",
        "| `signals` | object | | name -> value |",
        "",
        "Tracker samples (zenoh `catchsim/<scene>/tracker`, blocking congestion control so",
        "none is lost; also in each `step` reply and from `get_tracker_samples`): see",
        "[tracker.md](tracker.md) for the fields.",
        "",
    ]
    for cmd in REGISTRY.values():
        marks = " *(control)*" if cmd.control else " *(GET)*" if cmd.get else ""
        example = json.dumps(next(iter(EXAMPLES[cmd.name].requests.values())))
        out += [f"## `{cmd.name}`", "", cmd.summary + marks, ""]
        if cmd.description:
            out += [cmd.description, ""]
        out += [f"Example: `{example}`", "", "Request:"]
        out += [f"- {row}" for row in _fields(cmd.request)] or ["- (no fields)"]
        out += ["", "Response:"]
        out += [f"- {row}" for row in _fields(cmd.response)] or ["- (no fields)"]
        out.append("")
    return "\n".join(out)


def main() -> None:
    print(reference(), end="")


if __name__ == "__main__":
    main()
