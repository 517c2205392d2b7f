"""Every bad input gets its typed error over both transports and changes nothing."""

from __future__ import annotations

import json

import httpx
import pytest

from catchsim_client.client import Client

BALL, JOINT1, FLOOR, ROBOT = "ball", "joint1", "floor", "xarm6"


def raw_call(client: Client, command: str, payload: bytes) -> tuple[bool, dict]:
    """Send raw bytes as a command over the client's transport: (ok, body)."""
    wire = client.wire
    if hasattr(wire, "session"):
        replies = list(
            wire.session.get(
                f"catchsim/{wire.scene}/cmd/{command}",
                payload=payload,
                attachment=wire._attachment,
                timeout=10,
            )
        )
        assert len(replies) == 1, "exactly one reply per query"
        reply = replies[0]
        if reply.ok is not None:
            return True, json.loads(reply.ok.payload.to_bytes())
        return False, json.loads(reply.err.payload.to_bytes())
    r = wire.http.post(f"/v1/{command}", content=payload)
    if r.status_code == 200:
        return True, r.json()
    assert 400 <= r.status_code < 500, r.text
    return False, r.json()


def snapshot(c: Client) -> dict:
    h = {n: c.handle(n) for n in (BALL, "hand")}
    info = c.info(refresh=True)
    return {
        "state": (info["state"], info["synchronous"], info["step"], info["time"], info["seed"]),
        "joints": c.joint_state(),
        "ball": (c.pose(h[BALL]), c.velocity(h[BALL])),
        "hand": c.pose(h["hand"]),
        "signal": c.get_signal("keep"),
    }


@pytest.fixture
def prepared(client: Client) -> Client:
    client.reset(seed=5)
    client.start()
    client.set_signal("keep", 1.5)
    client.step(n=3, positions=[0.05, -0.3, -0.9, 0.0, -0.4, 0.0])
    return client


def cases(c: Client) -> list[tuple[str, str, bytes, str, str | None]]:
    ball, joint1 = c.handle(BALL), c.handle(JOINT1)
    floor, robot = c.handle(FLOOR), c.handle(ROBOT)
    j = c.joint_handles
    big = b'{"name": "' + b"x" * (1 << 20) + b'"}'
    return [
        ("unknown handle", "get_object_pose", b'{"handle": 9999}', "not_found", "handle"),
        ("unknown name", "get_object_handle", b'{"name": "Ball#0"}', "not_found", "name"),
        ("unknown signal", "get_signal", b'{"name": "nope"}', "not_found", "name"),
        (
            "short position",
            "set_object_pose",
            json.dumps({"handle": ball, "position": [1, 2]}).encode(),
            "invalid_argument",
            "position",
        ),
        (
            "long position",
            "set_object_pose",
            json.dumps({"handle": ball, "position": [1, 2, 3, 4]}).encode(),
            "invalid_argument",
            "position",
        ),
        (
            "NaN position",
            "set_object_pose",
            f'{{"handle": {ball}, "position": [1, NaN, 1]}}'.encode(),
            "invalid_argument",
            "position.1",
        ),
        (
            "infinite velocity",
            "set_object_velocity",
            f'{{"handle": {ball}, "linear": [1, 1, Infinity]}}'.encode(),
            "invalid_argument",
            "linear.2",
        ),
        (
            "huge velocity",
            "set_object_velocity",
            json.dumps({"handle": ball, "linear": [1e9, 0, 0]}).encode(),
            "invalid_argument",
            "linear.0",
        ),
        (
            "far position",
            "set_object_pose",
            json.dumps({"handle": ball, "position": [0, 0, 1e7]}).encode(),
            "invalid_argument",
            "position.2",
        ),
        (
            "zero quaternion",
            "set_object_pose",
            json.dumps(
                {"handle": ball, "position": [1, 1, 1], "orientation": [0, 0, 0, 0]}
            ).encode(),
            "invalid_argument",
            "orientation",
        ),
        (
            "robot not movable",
            "set_object_pose",
            json.dumps({"handle": robot, "position": [1, 1, 1]}).encode(),
            "invalid_argument",
            "handle",
        ),
        (
            "floor not pushable",
            "set_object_velocity",
            json.dumps({"handle": floor, "linear": [1, 1, 1]}).encode(),
            "invalid_argument",
            "handle",
        ),
        (
            "string for number",
            "set_object_pose",
            json.dumps({"handle": ball, "position": [1, "2", 3]}).encode(),
            "invalid_argument",
            "position.1",
        ),
        ("float handle", "get_object_pose", b'{"handle": 25.0}', "invalid_argument", "handle"),
        ("bool for int", "step", b'{"n": true}', "invalid_argument", "n"),
        ("negative steps", "step", b'{"n": -1}', "invalid_argument", "n"),
        ("too many steps", "step", b'{"n": 1000000}', "invalid_argument", "n"),
        (
            "targets length",
            "step",
            json.dumps({"joint_targets": {"handles": j[:2], "positions": [0.1]}}).encode(),
            "invalid_argument",
            "joint_targets",
        ),
        (
            "targets both kinds",
            "set_joint_targets",
            json.dumps({"handles": [joint1], "positions": [0.1], "velocities": [0.1]}).encode(),
            "invalid_argument",
            None,
        ),
        (
            "target on a body",
            "set_joint_targets",
            json.dumps({"handles": [ball], "positions": [0.1]}).encode(),
            "invalid_argument",
            "handles.0",
        ),
        (
            "target unknown handle",
            "step",
            json.dumps(
                {"joint_targets": {"handles": [j[0], 4242], "positions": [0.2, 0.1]}}
            ).encode(),
            "not_found",
            "joint_targets.handles.1",
        ),
        (
            "NaN joint target",
            "step",
            f'{{"joint_targets": {{"handles": [{joint1}], "positions": [NaN]}}}}'.encode(),
            "invalid_argument",
            "joint_targets.positions.0",
        ),
        (
            "joint state of a body",
            "get_joint_state",
            json.dumps({"handles": [j[0], ball]}).encode(),
            "invalid_argument",
            "handles.1",
        ),
        ("unknown field", "reset", b'{"seed": 1, "sneaky": 2}', "invalid_argument", "sneaky"),
        ("negative seed", "reset", b'{"seed": -4}', "invalid_argument", "seed"),
        ("not JSON", "step", b"{n: 1", "invalid_argument", None),
        ("JSON list", "step", b"[1, 2]", "invalid_argument", None),
        (
            "bad signal name",
            "set_signal",
            b'{"name": "a b", "value": 1}',
            "invalid_argument",
            "name",
        ),
        (
            "signal object value",
            "set_signal",
            b'{"name": "keep", "value": {"a": 1}}',
            "invalid_argument",
            None,
        ),
        ("oversized payload", "get_object_handle", big, "invalid_argument", None),
        *ik_cases(j),
        ("pause while paused twice", "pause", b"{}", None, None),
    ]


def ik_cases(j: list[int]) -> list[tuple[str, str, bytes, str, str | None]]:
    """solve_ik and step's ee_target."""
    ok = [0.4, 0.0, 1.0]
    bad = "invalid_argument"

    def ik(**request) -> bytes:
        return json.dumps({"targets": [ok], **request}).encode()

    def ee(**target) -> bytes:
        return json.dumps({"n": 2, "ee_target": {"position": ok, **target}}).encode()

    return [
        ("IK short target", "solve_ik", ik(targets=[ok, [1, 2]]), bad, "targets.1"),
        ("IK NaN target", "solve_ik", b'{"targets": [[0.4, NaN, 1]]}', bad, "targets.0.1"),
        ("IK no targets", "solve_ik", ik(targets=[]), bad, "targets"),
        ("IK too many targets", "solve_ik", ik(targets=[ok] * 257), bad, "targets"),
        ("IK far target", "solve_ik", ik(targets=[ok, [0, 0, 1e7]]), bad, "targets.1.2"),
        ("IK short seed", "solve_ik", ik(seed=[0.0] * (len(j) - 1)), bad, "seed"),
        ("IK seed off limits", "solve_ik", ik(seed=[0, 0, 3.0, 0, 0, 0]), bad, "seed.2"),
        ("IK zero approach", "solve_ik", ik(approach=[0, 0, 0]), bad, "approach"),
        ("IK zero tolerance", "solve_ik", ik(tolerance=0.0), bad, "tolerance"),
        ("ee short position", "step", ee(position=[1, 2]), bad, "ee_target.position"),
        (
            "ee NaN position",
            "step",
            b'{"ee_target": {"position": [0.4, NaN, 1]}}',
            bad,
            "ee_target.position.1",
        ),
        ("ee far position", "step", ee(position=[1e7, 0, 1]), bad, "ee_target.position.0"),
        ("ee zero approach", "step", ee(approach=[0, 0, 0]), bad, "ee_target.approach"),
        (
            "ee and joint targets",
            "step",
            json.dumps(
                {
                    "ee_target": {"position": ok},
                    "joint_targets": {"handles": j, "positions": [0.1] * len(j)},
                }
            ).encode(),
            bad,
            "ee_target",
        ),
    ]


CASE_COUNT = 45


def test_every_case_is_run(prepared: Client) -> None:
    assert len(cases(prepared)) == CASE_COUNT


@pytest.mark.parametrize("index", range(CASE_COUNT))
def test_bad_input_is_refused_and_changes_nothing(prepared: Client, index: int) -> None:
    name, command, payload, code, field = cases(prepared)[index]
    if code is None:
        prepared.pause()
        code, field = "failed_precondition", None
    before = snapshot(prepared)
    ok, body = raw_call(prepared, command, payload)
    assert not ok, f"{name}: accepted {body}"
    assert body["error"]["code"] == code, f"{name}: {body}"
    if field is not None:
        assert body["error"]["field"] == field, f"{name}: {body}"
    assert body["error"]["message"]
    assert snapshot(prepared) == before, f"{name}: state changed"


def test_no_nan_reaches_the_simulation(prepared: Client) -> None:
    prepared.step(n=5)
    state = prepared.joint_state()
    assert all(v == v for v in state["positions"] + state["velocities"])


def test_http_errors_use_4xx_with_the_body(server) -> None:
    r = httpx.post(f"{server.http_url}/v1/get_object_pose", json={"handle": 9999}, trust_env=False)
    assert r.status_code == 404
    assert r.json() == {
        "error": {"code": "not_found", "message": "no object with handle 9999", "field": "handle"}
    }


def test_http_unknown_command_and_wrong_method_get_the_error_body(server, zclient) -> None:
    url = server.http_url
    r = httpx.post(f"{url}/v1/no_such_command", json={}, trust_env=False)
    assert r.status_code == 404
    assert r.json() == raw_call(zclient, "no_such_command", b"{}")[1]  # zenoh's, field and all
    assert r.json()["error"]["field"] == "command"
    assert "no_such_command" in r.json()["error"]["message"]
    before = httpx.get(f"{url}/v1/info", trust_env=False).json()
    r = httpx.get(f"{url}/v1/get_object_pose", trust_env=False)
    assert r.status_code == 405 and r.headers["allow"] == "POST"
    assert r.json()["error"]["code"] == "invalid_argument"
    r = httpx.put(f"{url}/v1/info", json={}, trust_env=False)
    assert r.status_code == 405 and r.headers["allow"] == "POST, GET"
    after = httpx.get(f"{url}/v1/info", trust_env=False).json()
    assert (after["step"], after["state"]) == (before["step"], before["state"])
