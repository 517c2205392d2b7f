"""Property-based run of the HTTP API against its own OpenAPI document (schemathesis).

A real server subprocess with a token (so the document declares the bearer scheme), its
document fetched over HTTP like any client would. Each operation gets a bounded number of
generated cases, valid and invalid, with the token and without, so the run fits CI.
Checks: no server error, and every response conforms to the document (status code,
content type, body schema).

The cases are driven with hypothesis directly rather than through schemathesis' pytest
plugin, whose fixture-loaded schemas do not run under pytest 9.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from catchsim_client.embedded import EmbeddedServer

TOKEN = "schemathesis-token"
MAX_EXAMPLES = 20
"""Cases per operation and run: bounded for CI; deeper runs raise it."""
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]
POSITIVE = schemathesis.GenerationMode.POSITIVE
NEGATIVE = schemathesis.GenerationMode.NEGATIVE


@pytest.fixture(scope="module")
def fuzzed() -> Iterator[EmbeddedServer]:
    # its own server: generated calls take the control lease and change the world
    with EmbeddedServer("catch_6dof", seed=5, token=TOKEN, extra_args=["--no-zenoh"]) as s:
        yield s


@pytest.fixture(scope="module")
def document(fuzzed: EmbeddedServer) -> dict[str, Any]:
    r = httpx.get(f"{fuzzed.http_url}/openapi.json", trust_env=False)
    r.raise_for_status()
    return r.json()


def _run_operation(
    operation: schemathesis.APIOperation,
    url: str,
    mode: schemathesis.GenerationMode,
    headers: dict[str, str],
    max_examples: int,
) -> int:
    """Run up to ``max_examples`` generated cases of one operation; return how many ran
    (0: it has no invalid input to send). Raises the first failure."""
    ran = 0

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(
        max_examples=max_examples,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    def run(case: schemathesis.Case) -> None:
        nonlocal ran
        ran += 1
        case.call_and_validate(base_url=url, headers=headers, checks=CHECKS)

    try:
        run()
    except Unsatisfiable:
        # an operation without parameters or body has no invalid input to send
        if mode is POSITIVE or ran:
            raise
    return ran


def _run(
    schema: schemathesis.BaseSchema,
    url: str,
    mode: schemathesis.GenerationMode,
    headers: dict[str, str],
    max_examples: int = MAX_EXAMPLES,
) -> tuple[dict[str, int], dict[str, str]]:
    """Cases run and failures (operation label: first failure) of every operation."""
    cases: dict[str, int] = {}
    failures: dict[str, str] = {}
    for result in schema.get_all_operations():
        operation = result.ok()
        try:
            cases[operation.label] = _run_operation(operation, url, mode, headers, max_examples)
        # every operation runs and all failures are reported; schemathesis raises a
        # check's failures as a BaseExceptionGroup
        except (Exception, BaseExceptionGroup) as exc:
            parts = exc.exceptions if isinstance(exc, BaseExceptionGroup) else (exc,)
            cases[operation.label] = -1
            failures[operation.label] = "; ".join(f"{type(e).__name__}: {e}" for e in parts)
    return cases, failures


@pytest.mark.parametrize(
    ("mode", "token"),
    [(POSITIVE, True), (NEGATIVE, True), (POSITIVE, False)],
    ids=["valid", "invalid", "valid-no-token"],
)
def test_the_api_keeps_to_its_openapi_document(
    fuzzed: EmbeddedServer,
    document: dict[str, Any],
    mode: schemathesis.GenerationMode,
    token: bool,
) -> None:
    schema = schemathesis.openapi.from_dict(document)
    headers = {"authorization": f"Bearer {TOKEN}"} if token else {}
    cases, failures = _run(schema, fuzzed.http_url, mode, headers)
    print(f"{mode.value} token={token}: {sum(cases.values())} cases, {len(cases)} operations")
    assert failures == {}
    assert len(cases) > 20
    assert sum(n > 0 for n in cases.values()) >= len(cases) - 1  # all but /health if invalid


def test_the_checks_catch_a_response_the_document_does_not_describe(
    fuzzed: EmbeddedServer, document: dict[str, Any]
) -> None:
    """The same run against a document whose info response needs a field the server never
    sends fails that operation, and only that one."""
    wrong = copy.deepcopy(document)
    info = wrong["components"]["schemas"]["InfoResponse"]
    info["properties"]["uptime"] = {"type": "number"}
    info["required"] = [*info.get("required", []), "uptime"]
    schema = schemathesis.openapi.from_dict(wrong).include(path="/v1/info")
    headers = {"authorization": f"Bearer {TOKEN}"}
    cases, failures = _run(schema, fuzzed.http_url, POSITIVE, headers, max_examples=3)
    assert list(cases) == ["POST /v1/info"]
    assert list(failures) == ["POST /v1/info"]
    assert "uptime" in failures["POST /v1/info"]
