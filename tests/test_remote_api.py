"""The simx* functions port a dissertation-style stepping loop, over zenoh and HTTP."""

from __future__ import annotations

import csv

import pytest

from catchsim_client import remote_api as vrep
from catchsim_client.cli import main as catchsim_main


@pytest.fixture(params=["zenoh", "http"])
def cid(request: pytest.FixtureRequest, server, zclient, hclient):
    for c in (zclient, hclient):
        c.call("release_control")
    if request.param == "zenoh":
        client_id = vrep.simxStart(
            server.zenoh_endpoint, 0, True, True, 5000, 5, token=server.token
        )
    else:
        client_id = vrep.simxStart(server.http_url, 0, True, True, 5000, 5, token=server.token)
    assert client_id != -1
    yield client_id
    vrep.simxStopSimulation(client_id, vrep.simx_opmode_blocking)
    vrep.simxFinish(client_id)


def test_stepping_loop(cid: int) -> None:
    blocking = vrep.simx_opmode_blocking
    rc, ball = vrep.simxGetObjectHandle(cid, "ball", blocking)
    assert rc == vrep.simx_return_ok
    rc, missing = vrep.simxGetObjectHandle(cid, "Ball#3", blocking)
    assert rc == vrep.simx_return_remote_error_flag
    _, joint = vrep.simxGetObjectHandle(cid, "joint1", blocking)
    assert vrep.simxSynchronous(cid, True) == vrep.simx_return_ok
    assert vrep.simxStopSimulation(cid, blocking) == vrep.simx_return_ok  # back to time 0
    assert vrep.simxStartSimulation(cid, blocking) == vrep.simx_return_ok
    assert vrep.simxSetObjectPosition(cid, ball, -1, [2.5, 0.5, 1.8], blocking) == 0
    rc, p = vrep.simxGetObjectPosition(cid, ball, -1, vrep.simx_opmode_streaming)
    assert rc in (vrep.simx_return_ok, vrep.simx_return_novalue_flag)
    rc, _ = vrep.simxGetJointPosition(cid, joint, vrep.simx_opmode_streaming)
    heights = []
    for k in range(20):
        assert vrep.simxSetJointTargetPosition(cid, joint, 0.02 * k, vrep.simx_opmode_oneshot) == 0
        assert vrep.simxSynchronousTrigger(cid) == vrep.simx_return_ok
        rc, p = vrep.simxGetObjectPosition(cid, ball, -1, vrep.simx_opmode_buffer)
        assert rc == vrep.simx_return_ok
        heights.append(p[2])
        rc, q = vrep.simxGetJointPosition(cid, joint, vrep.simx_opmode_buffer)
        assert rc == vrep.simx_return_ok
    # a falling ball, read from the stream without round trips, one fresh value per step
    assert all(b < a for a, b in zip(heights, heights[1:], strict=False))
    assert heights[-1] == pytest.approx(1.8 - 9.810665 * 0.2**2 / 2, abs=2e-3)
    assert vrep.simxGetLastCmdTime(cid) == 200
    rc, q = vrep.simxGetJointPosition(cid, joint, blocking)
    assert rc == 0 and q > 0.05
    _, v, w = vrep.simxGetObjectVelocity(cid, ball, blocking)
    assert v[2] == pytest.approx(-9.810665 * 0.2, abs=1e-6)


def test_signals_and_ping(cid: int) -> None:
    blocking = vrep.simx_opmode_blocking
    assert vrep.simxSetFloatSignal(cid, "catchX", 0.75, vrep.simx_opmode_oneshot) == 0
    assert vrep.simxGetFloatSignal(cid, "catchX", blocking) == (0, 0.75)
    assert vrep.simxClearFloatSignal(cid, "catchX", blocking) == 0
    rc, _ = vrep.simxGetFloatSignal(cid, "catchX", blocking)
    assert rc == vrep.simx_return_remote_error_flag
    rc, ms = vrep.simxGetPingTime(cid)
    assert rc == 0 and ms > 0


def test_orientation_joint_position_string_signals_and_parameters(cid: int) -> None:
    blocking = vrep.simx_opmode_blocking
    _, ball = vrep.simxGetObjectHandle(cid, "ball", blocking)
    _, hand = vrep.simxGetObjectHandle(cid, "hand", blocking)
    _, joint = vrep.simxGetObjectHandle(cid, "joint2", blocking)
    assert vrep.simxStopSimulation(cid, blocking) == 0
    assert vrep.simxSetObjectOrientation(cid, ball, -1, [0.3, -0.2, 0.1], blocking) == 0
    rc, euler = vrep.simxGetObjectOrientation(cid, ball, -1, blocking)
    assert rc == 0 and euler == pytest.approx([0.3, -0.2, 0.1], abs=1e-9)
    rc, quat = vrep.simxGetObjectQuaternion(cid, ball, -1, blocking)
    assert rc == 0 and sum(v * v for v in quat) == pytest.approx(1.0)
    rc, relative = vrep.simxGetObjectQuaternion(cid, ball, hand, blocking)
    assert rc == 0 and len(relative) == 4
    assert vrep.simxSetObjectOrientation(cid, ball, hand, [0, 0, 0], blocking) != 0
    assert vrep.simxSetJointPosition(cid, joint, -0.4, blocking) == 0
    assert vrep.simxGetJointPosition(cid, joint, blocking) == (0, pytest.approx(-0.4))
    assert vrep.simxSetStringSignal(cid, "note", "hello", blocking) == 0
    assert vrep.simxGetStringSignal(cid, "note", blocking) == (0, "hello")
    assert vrep.simxGetAndClearStringSignal(cid, "note", blocking) == (0, "hello")
    rc, _ = vrep.simxGetStringSignal(cid, "note", blocking)
    assert rc == vrep.simx_return_remote_error_flag
    assert vrep.simxSetIntegerSignal(cid, "count", 3, blocking) == 0
    assert vrep.simxClearIntegerSignal(cid, "count", blocking) == 0
    rc, dt = vrep.simxGetFloatingParameter(cid, vrep.sim_floatparam_simulation_time_step, 0)
    assert rc == 0 and dt == 0.01
    packed = vrep.simxPackFloats([1.0, -2.5, 3.25])
    assert vrep.simxUnpackFloats(packed) == [1.0, -2.5, 3.25]


def test_buffer_without_streaming_has_no_value(cid: int) -> None:
    _, ball = vrep.simxGetObjectHandle(cid, "ball", vrep.simx_opmode_blocking)
    rc, value = vrep.simxGetObjectPosition(cid, ball, -1, vrep.simx_opmode_buffer)
    assert rc == vrep.simx_return_novalue_flag and value is None


def test_unreachable_server_gives_minus_one() -> None:
    from catchsim_client.embedded import free_port

    assert vrep.simxStart(f"http://127.0.0.1:{free_port()}", 0, True, True, 500, 5) == -1


def test_demo_catches_over_the_remote_api(server, zclient, hclient, capsys, tmp_path) -> None:
    for c in (zclient, hclient):
        c.call("release_control")
    out_dir = tmp_path / "demo"
    token = ["--token", server.token] if server.token else []
    argv = ["demo", "--connect", server.zenoh_endpoint, "--out", str(out_dir), *token]
    assert catchsim_main(argv) == 0
    out = capsys.readouterr().out
    assert "outcome: caught" in out
    with (out_dir / "steps.csv").open() as f:
        steps = list(csv.DictReader(f))
    times = [float(row["time_s"]) for row in steps]
    assert len(steps) > 10 and times == sorted(times) and len(set(times)) == len(times)
    assert steps[-1]["events"].startswith("catch at")
    assert "outcome: caught" in (out_dir / "summary.md").read_text()
    assert (out_dir / "demo.png").read_bytes().startswith(b"\x89PNG")
