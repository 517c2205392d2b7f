"""The HTTP API follows HTTP and its OpenAPI document is right, against real servers.

GET is served only for commands that change nothing; the document's request bodies, examples
and security match the models and the server; the docs pages need no other host; integer
fields take integer-valued numbers on both transports.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from test_bad_input import raw_call  # the raw-bytes call over either transport

from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer
from catchsim_server.api_examples import EXAMPLES
from catchsim_server.dispatch import REGISTRY
from catchsim_server.errors import HTTP_STATUS
from catchsim_server.registry import Command
from catchsim_server.transports.http import ErrorBody

CLIENT = {"x-catchsim-client": "tester"}  # the fixtures' client id: GETs could use its lease


def _openapi(url: str) -> dict[str, Any]:
    r = httpx.get(f"{url}/openapi.json", trust_env=False)
    assert r.status_code == 200
    return r.json()


@pytest.fixture(scope="module")
def spec(server) -> dict[str, Any]:
    return _openapi(server.http_url)


def _state(c: Client) -> dict[str, Any]:
    info = c.info(refresh=True)
    return {
        "lifecycle": (info["state"], info["synchronous"], info["step"], info["seed"]),
        "lease": c.call("get_lease")["holder"],
        "throw": c.call("get_ground_truth")["throw_id"],
        "ball": c.pose(c.handle("ball")),
        "signal": c.get_signal("keep"),
    }


def test_only_control_and_lease_changing_commands_are_unsafe() -> None:
    unsafe = {name for name, cmd in REGISTRY.items() if not cmd.safe}
    assert {name for name, cmd in REGISTRY.items() if cmd.control} | {"release_control"} == unsafe
    assert "acquire_control" in unsafe and "get_lease" not in unsafe


def test_every_state_changing_command_refuses_get_and_changes_nothing(server, hclient) -> None:
    hclient.call("release_control")
    hclient.reset(seed=4)
    hclient.start()
    hclient.set_synchronous(True)
    hclient.set_signal("keep", 2.0)
    hclient.step(n=3)  # holds the lease now, so a served GET would run as this client
    before = _state(hclient)
    unsafe = [cmd for cmd in REGISTRY.values() if not cmd.safe]
    for cmd in unsafe:
        r = httpx.get(f"{server.http_url}/v1/{cmd.name}", headers=CLIENT, trust_env=False)
        assert r.status_code == 405, (cmd.name, r.text)
        assert r.headers["allow"] == "POST"
        body = ErrorBody.model_validate(r.json())
        assert body.error.code == "invalid_argument" and "GET" in body.error.message
    assert _state(hclient) == before
    hclient.call("release_control")


def test_safe_commands_answer_get_as_post(server) -> None:
    gettable = [cmd for cmd in REGISTRY.values() if cmd.get]
    assert {c.name for c in gettable} >= {"info", "get_lease", "get_joint_state"}
    for cmd in gettable:
        got = httpx.get(f"{server.http_url}/v1/{cmd.name}", trust_env=False)
        posted = httpx.post(f"{server.http_url}/v1/{cmd.name}", trust_env=False)
        assert got.status_code == posted.status_code, cmd.name
        assert got.json().keys() == posted.json().keys(), cmd.name
        # a query string would be silently ignored otherwise: refused instead
        r = httpx.get(f"{server.http_url}/v1/{cmd.name}?since_step=5", trust_env=False)
        assert r.status_code == 400 and r.json()["error"]["code"] == "invalid_argument"


def test_each_command_is_one_post_operation(spec) -> None:
    paths = {p.removeprefix("/v1/"): ops for p, ops in spec["paths"].items() if p != "/health"}
    assert sorted(paths) == sorted(REGISTRY)
    assert all(list(ops) == ["post"] for ops in paths.values())
    ids = [ops["post"]["operationId"] for ops in paths.values()]
    assert len(set(ids)) == len(ids)


def test_request_body_is_required_exactly_when_the_model_has_required_fields(spec, server) -> None:
    required_somewhere = set()
    for name, cmd in REGISTRY.items():
        body = spec["paths"][f"/v1/{name}"]["post"]["requestBody"]
        fields = [f for f, info in cmd.request.model_fields.items() if info.is_required()]
        assert body["required"] is bool(fields), name
        assert sorted(cmd.request.model_json_schema().get("required", [])) == sorted(fields)
        if fields:
            required_somewhere.add(name)
            # what a client that trusted an optional body would send: refused, naming the field
            r = httpx.post(f"{server.http_url}/v1/{name}", trust_env=False)
            assert r.status_code == 400, name
            assert r.json()["error"]["field"] in fields, name
    assert {"get_object_pose", "set_joint_targets", "set_signal"} <= required_somewhere


def _operation(spec: dict[str, Any], cmd: Command) -> dict[str, Any]:
    return spec["paths"][f"/v1/{cmd.name}"]["post"]


def test_every_example_in_the_spec_validates_against_its_model(spec) -> None:
    for cmd in REGISTRY.values():
        op = _operation(spec, cmd)
        requests = op["requestBody"]["content"]["application/json"]["examples"]
        assert requests, cmd.name
        for example in requests.values():
            # the same strict JSON parsing as a call
            cmd.request.model_validate_json(json.dumps(example["value"]))
        ok = op["responses"]["200"]["content"]["application/json"]["example"]
        cmd.response.model_validate_json(json.dumps(ok))
        errors = {s: r for s, r in op["responses"].items() if s != "200"}
        assert {"400", "500"} <= errors.keys(), cmd.name
        if cmd.control:
            assert "403" in errors, cmd.name
        for status, response in errors.items():
            body = ErrorBody.model_validate(response["content"]["application/json"]["example"])
            assert HTTP_STATUS[body.error.code] == int(status), (cmd.name, status)
            assert response["description"] == body.error.code


def test_step_example_shows_targets_and_real_tracker_fields(spec) -> None:
    op = spec["paths"]["/v1/step"]["post"]
    first = next(iter(op["requestBody"]["content"]["application/json"]["examples"].values()))
    assert first["value"]["joint_targets"] is not None
    sample = op["responses"]["200"]["content"]["application/json"]["example"]["tracker"][0]
    assert "additionalProp1" not in sample
    assert {"time", "available_step", "ball", "ball_valid", "hand", "hand_valid"} <= set(sample)


def test_request_examples_are_accepted_by_the_server(server, hclient) -> None:
    """Well-formed for the real scene too (handles exist, fields fit): state errors only."""
    hclient.call("release_control")
    for cmd in REGISTRY.values():
        for example in EXAMPLES[cmd.name].requests.values():
            r = httpx.post(
                f"{server.http_url}/v1/{cmd.name}", json=example, headers=CLIENT, trust_env=False
            )
            if r.status_code != 200:
                assert r.json()["error"]["code"] != "invalid_argument", (cmd.name, r.text)
    hclient.call("release_control")
    hclient.stop()


def test_no_security_scheme_without_a_token(spec) -> None:
    assert "securitySchemes" not in spec["components"]
    for name in REGISTRY:
        op = spec["paths"][f"/v1/{name}"]["post"]
        assert "security" not in op and "401" not in op["responses"]


@pytest.fixture(scope="module")
def guarded() -> Iterator[EmbeddedServer]:
    with EmbeddedServer("catch_6dof", token="s3cret", extra_args=["--no-zenoh"]) as s:
        yield s


def test_bearer_security_scheme_with_a_token(guarded: EmbeddedServer) -> None:
    spec = _openapi(guarded.http_url)
    schemes = spec["components"]["securitySchemes"]
    assert len(schemes) == 1
    (scheme_name, scheme) = next(iter(schemes.items()))
    assert (scheme["type"], scheme["scheme"]) == ("http", "bearer")
    for name in REGISTRY:
        op = spec["paths"][f"/v1/{name}"]["post"]
        assert op["security"] == [{scheme_name: []}]
        example = op["responses"]["401"]["content"]["application/json"]["example"]
        assert example["error"]["code"] == "unauthenticated"
    assert "security" not in spec["paths"]["/health"]["get"]
    # what the scheme promises is what the server checks
    url = f"{guarded.http_url}/v1/info"
    assert httpx.post(url, trust_env=False).status_code == 401
    ok = httpx.post(url, headers={"authorization": "Bearer s3cret"}, trust_env=False)
    assert ok.status_code == 200


URL = re.compile(r"""(?:https?:)?//[^\s"'<>)]+""", re.IGNORECASE)
ASSET = re.compile(r"""(?:src|href|spec-url)\s*=\s*"([^"]+)"|url:\s*'([^']+)'""")


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_docs_pages_reference_no_other_host(server, page: str) -> None:
    r = httpx.get(f"{server.http_url}{page}", trust_env=False)
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    html = r.text
    outside = [
        u
        for u in URL.findall(html)
        if not u.split("//", 1)[1].startswith(server.http_url.split("//", 1)[1])
    ]
    assert outside == []
    assets = [a or b for a, b in ASSET.findall(html)]
    assert any(a.endswith(".js") for a in assets), html
    for asset in assets:
        got = httpx.get(httpx.URL(server.http_url).join(asset), trust_env=False)
        assert got.status_code == 200, asset
        assert got.content, asset


# integer-valued numbers ---------------------------------------------------------------------
def _int_paths(schema: dict[str, Any], defs: dict[str, Any], path: str = "") -> set[str]:
    """Paths (list items as ``*``) of the integer fields a JSON schema describes."""
    if "$ref" in schema:
        return _int_paths(defs[schema["$ref"].rsplit("/", 1)[-1]], defs, path)
    found = set()
    for option in schema.get("anyOf", []):
        found |= _int_paths(option, defs, path)
    if schema.get("type") == "integer":
        found.add(path)
    for name, prop in schema.get("properties", {}).items():
        found |= _int_paths(prop, defs, f"{path}.{name}")
    if "items" in schema:
        found |= _int_paths(schema["items"], defs, f"{path}.*")
    return found


def _floated(value: Any, path: str = "") -> tuple[Any, set[str]]:
    """``value`` with every int as a float, and the paths of those ints."""
    if isinstance(value, bool):
        return value, set()
    if isinstance(value, int):
        return float(value), {path}
    if isinstance(value, dict):
        out, paths = {}, set()
        for k, v in value.items():
            out[k], p = _floated(v, f"{path}.{k}")
            paths |= p
        return out, paths
    if isinstance(value, list):
        items = [_floated(v, f"{path}.*") for v in value]
        return [v for v, _ in items], set().union(*(p for _, p in items))
    return value, set()


def test_every_integer_field_takes_integer_valued_numbers() -> None:
    for cmd in REGISTRY.values():
        schema = cmd.request.model_json_schema()
        wanted = _int_paths(schema, schema.get("$defs", {}))
        covered: set[str] = set()
        for example in EXAMPLES[cmd.name].requests.values():
            floated, paths = _floated(example)
            covered |= paths
            as_ints = cmd.request.model_validate_json(json.dumps(example))
            as_floats = cmd.request.model_validate_json(json.dumps(floated))
            assert as_floats == as_ints, cmd.name
        # a signal value may be an int, but it is not an integer field
        assert wanted - {".value"} <= covered, f"{cmd.name}: no example has {wanted - covered}"


def test_integer_valued_floats_are_integers_on_both_transports(client: Client) -> None:
    ball = client.handle("ball")
    assert client.call("reset", seed=287.0)["step"] == 0
    assert client.info(refresh=True)["seed"] == 287
    client.start()
    assert client.call("step", n=2.0)["step"] == 2
    assert client.call("get_object_pose", handle=float(ball)) == client.pose(ball)
    assert client.call("get_tracker_samples", since_step=1.0)["step"] == 2
    before = client.info(refresh=True)
    for bad in (b"287.5", b"true", b'"287"', b"NaN", b"Infinity", b"1e300"):
        ok, body = raw_call(client, "reset", b'{"seed": ' + bad + b"}")
        assert not ok, bad
        assert (body["error"]["code"], body["error"]["field"]) == ("invalid_argument", "seed")
    after = client.info(refresh=True)
    assert (after["seed"], after["step"]) == (before["seed"], before["step"])
