"""Closing a client gives the control lease up; refusals keep their message for simx users.

Against a real server whose lease lasts an hour, so a next client that gets control at once
got it because the first one released it, not because the lease lapsed.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Iterator

import pytest

from catchsim_client import remote_api as vrep
from catchsim_client.client import READ_ONLY_COMMANDS, Client
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.wire import RemoteError

SCRIPT_TIMEOUT = 60.0
"""Seconds a short client script may take before it counts as hung (it needs about 1 s)."""


@pytest.fixture(scope="module")
def sticky() -> Iterator[EmbeddedServer]:
    with EmbeddedServer("catch_6dof", extra_args=["--lease-timeout", "3600"]) as s:
        yield s


def _opener(server: EmbeddedServer, transport: str) -> Callable[[str], Client]:
    if transport == "zenoh":
        return lambda cid: Client.zenoh([server.zenoh_endpoint], client_id=cid)
    return lambda cid: Client.http(server.http_url, client_id=cid)


def _holder(server: EmbeddedServer) -> str | None:
    with Client.http(server.http_url, client_id="observer") as c:
        return c.call("get_lease")["holder"]


@pytest.mark.parametrize("transport", ["zenoh", "http"])
def test_a_second_client_takes_control_as_soon_as_the_first_closes(
    sticky: EmbeddedServer, transport: str
) -> None:
    open_client = _opener(sticky, transport)
    first = open_client("first")
    first.stop()
    first.set_synchronous(True)
    first.start()
    step = first.step()["step"]
    with open_client("second") as second, pytest.raises(RemoteError) as err:
        second.step()
    assert err.value.code == "permission_denied" and "first" in err.value.message
    assert _holder(sticky) == "first"
    first.close()
    assert _holder(sticky) is None
    with open_client("third") as third:
        assert third.step()["step"] == step + 1
        assert third.call("get_lease")["holder"] == "third"
    assert _holder(sticky) is None  # the with form released it too


@pytest.mark.parametrize("transport", ["zenoh", "http"])
def test_simx_finish_releases_the_lease(sticky: EmbeddedServer, transport: str) -> None:
    address = sticky.zenoh_endpoint if transport == "zenoh" else sticky.http_url
    first = vrep.simxStart(address, 0, True, True, 5000, 5)
    assert first != -1
    assert vrep.simxStartSimulation(first, vrep.simx_opmode_blocking) == vrep.simx_return_ok
    assert vrep.simxSynchronousTrigger(first) == vrep.simx_return_ok
    second = vrep.simxStart(address, 0, True, True, 5000, 5)
    try:
        assert vrep.simxSynchronousTrigger(second) == vrep.simx_return_remote_error_flag
        vrep.simxFinish(first)
        assert vrep.simxGetConnectionId(first) == -1
        assert vrep.simxSynchronousTrigger(second) == vrep.simx_return_ok
    finally:
        vrep.simxFinish(second)
    assert _holder(sticky) is None


def test_a_refused_simx_call_leaves_its_message_for_get_last_errors(
    sticky: EmbeddedServer,
) -> None:
    cid = vrep.simxStart(sticky.zenoh_endpoint, 0, True, True, 5000, 5)
    try:
        assert vrep.simxGetLastErrors(cid, vrep.simx_opmode_blocking) == (vrep.simx_return_ok, [])
        with Client.http(sticky.http_url, client_id="holder") as holder:
            holder.call("acquire_control")
            rc = vrep.simxStartSimulation(cid, vrep.simx_opmode_blocking)
            assert rc == vrep.simx_return_remote_error_flag
            rc, missing = vrep.simxGetObjectHandle(cid, "no_such_object", vrep.simx_opmode_blocking)
            assert rc == vrep.simx_return_remote_error_flag
            rc, errors = vrep.simxGetLastErrors(cid, vrep.simx_opmode_blocking)
        assert rc == vrep.simx_return_ok
        assert len(errors) == 2
        assert errors[0].startswith("start: permission_denied:") and "'holder'" in errors[0]
        assert errors[1].startswith("get_object_handle: ") and "no_such_object" in errors[1]
        assert vrep.simxGetLastErrors(cid, vrep.simx_opmode_buffer) == (vrep.simx_return_ok, [])
        # the holder closed: control is free again
        assert vrep.simxStartSimulation(cid, vrep.simx_opmode_blocking) == vrep.simx_return_ok
    finally:
        vrep.simxFinish(cid)
    assert vrep.simxGetLastErrors(cid, vrep.simx_opmode_blocking) == (
        vrep.simx_return_initialize_error_flag,
        [],
    )


def test_get_last_errors_keeps_the_last_fifty(sticky: EmbeddedServer) -> None:
    cid = vrep.simxStart(sticky.http_url, 0, True, True, 5000, 5)
    try:
        for k in range(vrep.MAX_ERRORS + 5):
            vrep.simxGetObjectHandle(cid, f"missing{k}", vrep.simx_opmode_blocking)
        _, errors = vrep.simxGetLastErrors(cid, vrep.simx_opmode_blocking)
    finally:
        vrep.simxFinish(cid)
    assert len(errors) == vrep.MAX_ERRORS
    assert "missing5" in errors[0] and f"missing{vrep.MAX_ERRORS + 4}" in errors[-1]


@pytest.mark.parametrize("transport", ["zenoh", "http"])
def test_closing_after_the_server_is_gone_does_not_raise(transport: str) -> None:
    with EmbeddedServer("catch_6dof") as s:
        c = _opener(s, transport)("orphan")
        c.start()
        c.subscribe_state(lambda state: None)
    assert s.process.poll() is not None
    c.close()
    c.close()  # twice is fine too
    with pytest.raises(RemoteError) as err:
        c.info(refresh=True)
    assert err.value.code == "unavailable"


def test_a_script_that_never_closes_its_client_still_exits(sticky: EmbeddedServer) -> None:
    script = (
        "from catchsim_client.client import Client\n"
        f"c = Client.zenoh([{sticky.zenoh_endpoint!r}], client_id='forgetful')\n"
        "c.subscribe_state(lambda state: None)\n"
        "print(c.info()['scene'])\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=SCRIPT_TIMEOUT
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "catch_6dof"


def test_the_read_only_set_is_the_registry_s_non_control_commands() -> None:
    from catchsim_server.registry import load_builtin_commands

    registry = load_builtin_commands()
    assert READ_ONLY_COMMANDS == {name for name, cmd in registry.items() if not cmd.control}
