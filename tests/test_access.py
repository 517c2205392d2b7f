"""Shared token and control lease, over both transports, against real servers."""

from __future__ import annotations

import httpx
import pytest

from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.wire import HttpWire, RemoteError, ZenohWire


@pytest.fixture(scope="module")
def guarded():
    with EmbeddedServer("catch_6dof", token="s3cret", extra_args=["--lease-timeout", "30"]) as s:
        yield s


def test_calls_without_the_right_token_are_refused(guarded: EmbeddedServer) -> None:
    for token in (None, "wrong"):
        headers = {"authorization": f"Bearer {token}"} if token else {}
        for command in ("info", "no_such_command"):  # no hint of which names exist
            r = httpx.post(
                f"{guarded.http_url}/v1/{command}", json={}, headers=headers, trust_env=False
            )
            assert r.status_code == 401
            assert r.json()["error"]["code"] == "unauthenticated"
        # zenoh refuses such a session at the transport (tests/test_zenoh_auth.py)
        with pytest.raises(RemoteError) as err:
            ZenohWire([guarded.zenoh_endpoint], "catch_6dof", token=token, timeout=1).call(
                "info", {}
            )
        assert err.value.code == "unavailable"
    ok = HttpWire(guarded.http_url, token="s3cret")
    assert ok.call("info", {})["scene"] == "catch_6dof"
    ok.close()


def test_one_client_holds_control_others_may_read(guarded: EmbeddedServer) -> None:
    a = Client.zenoh([guarded.zenoh_endpoint], token="s3cret", client_id="alice")
    b = Client.http(guarded.http_url, token="s3cret", client_id="bob")
    try:
        a.start()
        assert a.call("get_lease")["holder"] == "alice"
        step = a.step()["step"]
        with pytest.raises(RemoteError) as err:
            b.step()
        assert err.value.code == "permission_denied"
        with pytest.raises(RemoteError):
            b.set_signal("x", 1.0)
        with pytest.raises(RemoteError):
            b.call("get_signal", name="x")  # refused write did not create it
        assert b.info(refresh=True)["step"] == step  # reads are fine and nothing moved
        assert b.joint_state()["handles"] == a.joint_handles
        b.call("release_control")  # not the holder: no effect
        assert a.call("get_lease")["holder"] == "alice"
        a.call("release_control")
        assert b.step()["step"] == step + 1
        with pytest.raises(RemoteError) as err:
            a.step()
        assert err.value.code == "permission_denied"
        b.call("release_control")
    finally:
        a.close()
        b.close()


def test_the_lease_lapses_after_its_timeout() -> None:
    with EmbeddedServer("catch_6dof", extra_args=["--lease-timeout", "0.3"]) as s:
        a = Client.http(s.http_url, client_id="alice")
        b = Client.http(s.http_url, client_id="bob")
        a.start()
        with pytest.raises(RemoteError):
            b.step()
        import time

        time.sleep(0.5)
        assert b.step()["step"] == 1
        a.close()
        b.close()


def test_websocket_stream_needs_the_token(guarded: EmbeddedServer) -> None:
    from websockets.exceptions import InvalidStatus, WebSocketException
    from websockets.sync.client import connect

    url = guarded.http_url.replace("http", "ws") + "/v1/stream"
    with pytest.raises((InvalidStatus, WebSocketException, OSError)):
        with connect(url) as ws:
            ws.recv(timeout=2)
