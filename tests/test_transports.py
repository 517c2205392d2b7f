"""Both transports against the real server: same commands, same answers, same physics."""

from __future__ import annotations

import httpx
import pytest

from catchsim_client.client import Client
from catchsim_server.dispatch import REGISTRY


def _run_script(c: Client, seed: int) -> list[dict]:
    c.reset(seed=seed)
    c.start()
    ball = c.handle("ball")
    c.set_pose(ball, [3.2, 0.1, 1.6])
    c.set_velocity(ball, [-4.8, -0.1, 3.1])
    targets = [0.1, -0.35, -0.85, 0.0, -0.4, 0.05]
    out = [c.step(n=3, positions=targets)]
    out += [c.step() for _ in range(40)]
    out.append(c.pose(ball))
    return out


def test_same_seed_and_commands_give_identical_observations(zclient, hclient) -> None:
    zclient.call("release_control")
    a = _run_script(zclient, seed=11)
    zclient.call("release_control")
    b = _run_script(hclient, seed=11)
    hclient.call("release_control")
    assert a == b
    assert a[-1]["position"][0] < 3.2 - 1.0  # the ball really flew


def test_every_command_is_served_on_both_transports(server, zclient, auth) -> None:
    names = sorted(REGISTRY)
    assert httpx.get(f"{server.http_url}/docs", trust_env=False).status_code == 200
    assert httpx.get(f"{server.http_url}/health", trust_env=False).json()["status"] == "ok"
    openapi = httpx.get(f"{server.http_url}/openapi.json", trust_env=False).json()
    step = openapi["paths"]["/v1/step"]["post"]
    assert step["requestBody"]["content"]["application/json"]["schema"]["$ref"].endswith(
        "StepRequest"
    )
    assert "404" in step["responses"] and "StepResponse" in openapi["components"]["schemas"]
    assert (
        sorted(
            p.removeprefix("/v1/")
            for p in openapi["paths"]
            if p.startswith("/v1/") and p != "/v1/stream"
        )
        == names
    )
    for name in names:
        # an unknown field must be refused the same way everywhere: proves the route exists
        with pytest.raises(Exception) as z_err:
            zclient.call(name, bogus_field=1)
        r = httpx.post(
            f"{server.http_url}/v1/{name}", json={"bogus_field": 1}, headers=auth, trust_env=False
        )
        assert r.status_code == 400
        assert r.json()["error"]["code"] == z_err.value.code == "invalid_argument"
        assert r.json()["error"]["field"] == z_err.value.field
        assert r.json()["error"]["message"] == z_err.value.message


def test_info_fields(client: Client) -> None:
    info = client.info(refresh=True)
    for key in ("version", "scene", "physics_dt", "control_dt", "objects"):
        assert key in info
    assert info["scene"] == "catch_6dof"
    assert info["control_dt"] == pytest.approx(0.01)
    round_ratio = info["control_dt"] / info["physics_dt"]
    assert round_ratio == pytest.approx(round(round_ratio))
    names = {o["name"]: o for o in info["objects"]}
    assert names["ball"]["type"] == "body" and names["joint1"]["type"] == "joint"
    assert client.handle("ball") == names["ball"]["handle"]


def test_step_advances_time_and_reports_joints(client: Client) -> None:
    client.reset(seed=1)
    client.start()
    obs = client.step(n=5)
    assert obs["step"] == 5 and obs["time"] == pytest.approx(0.05)
    assert obs["joints"]["handles"] == client.joint_handles
    assert len(obs["joints"]["positions"]) == 6


def test_stepping_while_stopped_or_free_running_is_refused(client: Client) -> None:
    from catchsim_client.wire import RemoteError

    with pytest.raises(RemoteError) as err:
        client.step()
    assert err.value.code == "failed_precondition"
    client.start()
    client.set_synchronous(False)
    with pytest.raises(RemoteError) as err:
        client.step()
    assert err.value.code == "failed_precondition"
    client.set_synchronous(True)


def test_free_running_advances_in_real_time(client: Client) -> None:
    import time

    client.reset(seed=0)
    client.start()
    client.set_synchronous(False)
    time.sleep(0.5)
    client.set_synchronous(True)
    step = client.info(refresh=True)["step"]
    assert 10 <= step <= 80  # ~50 steps at 100 Hz; loose because the machine is shared


def test_ball_launch_ends_in_an_event(client: Client) -> None:
    client.reset(seed=2)
    client.start()
    ball = client.handle("ball")
    client.set_pose(ball, [2.0, 0.8, 1.5])
    client.set_velocity(ball, [0.0, 0.0, 0.0])
    events = []
    for _ in range(100):
        events += client.step()["events"]
        if events:
            break
    assert [e["type"] for e in events] == ["floor"]


def test_signals_round_trip(client: Client) -> None:
    client.set_signal("gain", 2.5)
    client.set_signal("count", 3)
    client.set_signal("label", "left")
    assert client.get_signal("gain") == 2.5
    assert client.get_signal("count") == 3
    assert client.get_signal("label") == "left"
    assert client.clear_signal("gain")["cleared"] is True
    assert client.clear_signal("gain")["cleared"] is False


def test_state_stream_over_both_transports(client: Client) -> None:
    import threading

    got: list[dict] = []
    seen = threading.Event()

    def on_state(state: dict) -> None:
        got.append(state)
        if len(got) >= 3:
            seen.set()

    unsubscribe = client.subscribe_state(on_state)
    try:
        client.reset(seed=0)
        client.start()
        for _ in range(50):
            client.step()
            if seen.wait(0.02):
                break
        assert seen.is_set()
        assert got[-1]["step"] >= got[0]["step"]
        assert str(client.handle("ball")) in got[-1]["objects"]
    finally:
        unsubscribe()


def test_every_command_has_a_client_method_that_sends_it() -> None:
    """One client method per registry command: the table names them all, and each method's
    body sends its command (so a renamed command cannot leave a method calling the old one)."""
    import inspect

    from catchsim_client.client import COMMAND_METHODS, Client

    assert set(COMMAND_METHODS) == set(REGISTRY)
    for command, method in COMMAND_METHODS.items():
        assert f'"{command}"' in inspect.getsource(getattr(Client, method)), (command, method)


def test_the_client_s_perception_and_lease_methods_answer(zclient) -> None:
    zclient.reset(seed=4)
    zclient.start()
    thrown = zclient.throw()
    assert thrown["release_time"] > thrown["start_time"]
    zclient.step(n=30)
    assert zclient.lease()["holder"] == "tester"
    assert zclient.tracker_samples()["samples"]
    assert zclient.ground_truth()["phase"] in ("phase_a", "flight")
    image = zclient.camera_image(depth=False)
    assert image["width"] > 0 and image["depth"] is None
    assert zclient.release_control()["holder"] is None
    assert zclient.acquire_control()["holder"] == "tester"
    zclient.stop()
