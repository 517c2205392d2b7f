"""The simx* functions port a dissertation-style stepping loop, over zenoh and HTTP."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

import pytest

from catchsim_client import remote_api as vrep
from catchsim_client.cli import main as catchsim_main
from catchsim_client.wire import RemoteError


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


# pause/resume communication ---------------------------------------------------------------
class CountingWire:
    """The connection's real wire, counting the calls that go through it."""

    def __init__(self, wire) -> None:
        self.wire = wire
        self.calls: list[str] = []
        self.scene = wire.scene

    def call(self, command, request, timeout=None):
        self.calls.append(command)
        return self.wire.call(command, request, timeout)

    def subscribe(self, topic, callback):
        return self.wire.subscribe(topic, callback)

    def close(self) -> None:
        self.wire.close()


def _counting(cid: int) -> CountingWire:
    client = vrep._connections[cid].client
    wire = CountingWire(client.wire)
    client.wire = wire
    return wire


def _run_targets(cid: int, joints: list[int], paused: bool) -> tuple[list[float], int]:
    """From time 0, set six targets and a signal (paused or not), step 10 times."""
    blocking, oneshot = vrep.simx_opmode_blocking, vrep.simx_opmode_oneshot
    assert vrep.simxStopSimulation(cid, blocking) == 0
    assert vrep.simxStartSimulation(cid, blocking) == 0
    wire = _counting(cid)
    if paused:
        assert vrep.simxPauseCommunication(cid, 1) == 0
    for k, handle in enumerate(joints):
        rc = vrep.simxSetJointTargetPosition(cid, handle, 0.1 * (k + 1), oneshot)
        assert rc == (vrep.simx_return_novalue_flag if paused else vrep.simx_return_ok)
    vrep.simxSetIntegerSignal(cid, "phase", 4, oneshot)
    if paused:
        assert wire.calls == []  # held, nothing sent yet
        assert vrep.simxPauseCommunication(cid, 0) == 0
    sent = len(wire.calls)
    for _ in range(10):
        assert vrep.simxSynchronousTrigger(cid) == 0
    positions = [vrep.simxGetJointPosition(cid, h, blocking)[1] for h in joints]
    assert vrep.simxGetIntegerSignal(cid, "phase", blocking) == (0, 4)
    return positions, sent


def test_paused_setters_go_in_one_round_trip_with_the_same_effect(cid: int) -> None:
    joints = [vrep.simxGetObjectHandle(cid, f"joint{k}", 0)[1] for k in range(1, 7)]
    unbatched, sent_alone = _run_targets(cid, joints, paused=False)
    batched, sent_paused = _run_targets(cid, joints, paused=True)
    assert sent_alone == 7 and sent_paused == 1
    assert batched == unbatched  # bit for bit: the same targets before the same steps
    assert batched[0] > 0.05


def test_a_refused_paused_call_applies_none(cid: int) -> None:
    blocking, oneshot = vrep.simx_opmode_blocking, vrep.simx_opmode_oneshot
    _, joint = vrep.simxGetObjectHandle(cid, "joint1", blocking)
    _, ball = vrep.simxGetObjectHandle(cid, "ball", blocking)
    assert vrep.simxStopSimulation(cid, blocking) == 0
    vrep.simxGetLastErrors(cid, blocking)
    assert vrep.simxPauseCommunication(cid, True) == 0
    vrep.simxSetFloatSignal(cid, "gain", 2.0, oneshot)
    vrep.simxSetJointTargetPosition(cid, joint, 0.4, oneshot)
    vrep.simxSetObjectPosition(cid, ball, -1, [0.5, 0.0, 1.0], oneshot)
    vrep.simxSetJointTargetPosition(cid, ball, 0.4, oneshot)  # the ball is no joint
    assert vrep.simxPauseCommunication(cid, False) == vrep.simx_return_remote_error_flag
    _, errors = vrep.simxGetLastErrors(cid, blocking)
    assert len(errors) == 1 and "commands.3 (set_joint_targets)" in errors[0]
    assert vrep.simxGetFloatSignal(cid, "gain", blocking)[0] != 0  # not set
    _, p = vrep.simxGetObjectPosition(cid, ball, -1, blocking)
    assert p != pytest.approx([0.5, 0.0, 1.0])
    assert vrep.simxPauseCommunication(cid, False) == 0  # nothing held any more


def test_batch_command_checks_every_entry_first(zclient) -> None:
    zclient.stop()
    ball = zclient.handle("ball")
    joints = zclient.joint_handles
    before = zclient.pose(ball)["position"]
    bad = [
        ("set_object_pose", {"handle": ball, "position": [0.5, 0.0, 1.0]}),
        ("set_joint_targets", {"handles": [joints[0]], "positions": [0.3, 0.2]}),
    ]
    with pytest.raises(RemoteError) as info:
        zclient.batch(bad)
    assert info.value.code == "invalid_argument"
    assert info.value.field == "commands.1.request"
    with pytest.raises(RemoteError) as info:
        zclient.batch([("step", {})])
    assert info.value.field == "commands.0.command" and "cannot be batched" in info.value.message
    with pytest.raises(RemoteError) as info:
        zclient.batch(
            [("set_signal", {"name": "a", "value": 1}), ("clear_signal", {"name": "a", "nom": 1})]
        )
    assert info.value.field == "commands.1.request.nom"
    assert zclient.pose(ball)["position"] == before
    with pytest.raises(RemoteError):
        zclient.get_signal("a")
    replies = zclient.batch(
        [
            ("set_object_pose", {"handle": ball, "position": [0.5, 0.0, 1.0]}),
            ("set_object_pose", {"handle": ball, "position": [0.6, 0.0, 1.0]}),
            ("set_signal", {"name": "a", "value": 1}),
            ("clear_signal", {"name": "a"}),
        ]
    )
    assert [r.get("position") for r in replies[:2]] == [[0.5, 0.0, 1.0], [0.6, 0.0, 1.0]]
    assert replies[3]["cleared"] is True
    assert zclient.pose(ball)["position"] == pytest.approx([0.6, 0.0, 1.0])
    zclient.call("release_control")


def test_batch_respects_the_lease(server, zclient) -> None:
    from catchsim_client.client import Client

    zclient.acquire_control()
    with Client.zenoh([server.zenoh_endpoint], client_id="other", token=server.token) as other:
        with pytest.raises(RemoteError) as info:
            other.batch([("set_signal", {"name": "x", "value": 1})])
        assert info.value.code == "permission_denied"
    zclient.call("release_control")


# vision -------------------------------------------------------------------------------------
def test_vision_buffer_reads_serve_the_streamed_frame(cid: int) -> None:
    import numpy as np

    blocking = vrep.simx_opmode_blocking
    _, camera = vrep.simxGetObjectHandle(cid, "depth_camera", blocking)
    assert vrep.simxStopSimulation(cid, blocking) == 0
    assert vrep.simxStartSimulation(cid, blocking) == 0
    rc, res, image = vrep.simxGetVisionSensorImage(cid, camera, 0, vrep.simx_opmode_buffer)
    assert rc == vrep.simx_return_novalue_flag and (res, image) == ([], [])
    rc, res, image = vrep.simxGetVisionSensorImage(cid, camera, 0, vrep.simx_opmode_streaming)
    assert rc == 0 and res == [160, 120] and len(image) == 160 * 120 * 3
    assert min(image) >= -128 and max(image) <= 127 and min(image) < 0  # signed bytes
    wire = _counting(cid)
    for _ in range(20):
        rc, res2, again = vrep.simxGetVisionSensorImage(cid, camera, 0, vrep.simx_opmode_buffer)
        assert rc == 0 and res2 == res and again == image
    rc, _, grey = vrep.simxGetVisionSensorImage(cid, camera, 1, vrep.simx_opmode_buffer)
    assert rc == 0 and len(grey) == 160 * 120
    rc, res3, depth = vrep.simxGetVisionSensorDepthBuffer(cid, camera, vrep.simx_opmode_buffer)
    assert rc == 0 and res3 == res and len(depth) == 160 * 120
    assert 0.0 <= min(depth) and max(depth) <= 1.0 and min(depth) < max(depth)
    assert wire.calls == []  # buffer reads: no round trip, so no render
    # the V-REP form is the array form flipped (bottom row first) and flattened
    _, _, array = vrep.simxGetVisionSensorImage2(cid, camera, 0, vrep.simx_opmode_buffer)
    assert (np.asarray(image, dtype=np.int8).view(np.uint8) == array[::-1].ravel()).all()
    _, _, darray = vrep.simxGetVisionSensorDepthBuffer2(cid, camera, vrep.simx_opmode_buffer)
    assert np.allclose(depth, darray[::-1].ravel())
    # triggers render anew at the camera's ticks k / 30 s: 1/30, 2/30 and 3/30 in 0.1 s
    for _ in range(10):
        assert vrep.simxSynchronousTrigger(cid) == 0
    assert wire.calls.count("get_camera_image") == 3 and wire.calls.count("step") == 10
    assert vrep.simxGetVisionSensorImage(cid, camera, 0, vrep.simx_opmode_discontinue)[0] == 1
    assert vrep.simxGetVisionSensorImage(cid, camera, 0, vrep.simx_opmode_buffer)[0] == 1
    rc, res, image = vrep.simxGetVisionSensorImage(cid, camera, 0, blocking)
    assert rc == 0 and len(image) == 160 * 120 * 3
    _, ball = vrep.simxGetObjectHandle(cid, "ball", blocking)
    rc, res, image = vrep.simxGetVisionSensorImage(cid, ball, 0, blocking)
    assert rc == vrep.simx_return_remote_error_flag and image == []


# objects, joints, messages ------------------------------------------------------------------
def test_object_tree_force_statusbar_and_server_state(cid: int) -> None:
    blocking = vrep.simx_opmode_blocking
    handle = {
        name: vrep.simxGetObjectHandle(cid, name, blocking)[1]
        for name in ("xarm6", "joint1", "joint2", "joint6", "end_effector", "ball", "hand")
    }
    rc, everything = vrep.simxGetObjects(cid, vrep.sim_handle_all, blocking)
    assert rc == 0 and set(handle.values()) <= set(everything)
    rc, joints = vrep.simxGetObjects(cid, vrep.sim_object_joint_type, blocking)
    assert rc == 0 and len(joints) == 6 and handle["joint1"] in joints
    _, cameras = vrep.simxGetObjects(cid, vrep.sim_object_visionsensor_type, blocking)
    assert len(cameras) == 1
    assert vrep.simxGetObjectParent(cid, handle["joint2"], blocking) == (0, handle["joint1"])
    assert vrep.simxGetObjectParent(cid, handle["joint1"], blocking) == (0, handle["xarm6"])
    assert vrep.simxGetObjectParent(cid, handle["end_effector"], 0) == (0, handle["joint6"])
    assert vrep.simxGetObjectParent(cid, handle["ball"], blocking) == (0, -1)
    assert vrep.simxGetObjectParent(cid, 999, blocking)[0] == vrep.simx_return_remote_error_flag
    assert vrep.simxGetObjectChild(cid, handle["joint1"], 0, blocking) == (0, handle["joint2"])
    assert vrep.simxGetObjectChild(cid, handle["joint1"], 1, blocking) == (0, -1)
    roots = []
    while (child := vrep.simxGetObjectChild(cid, -1, len(roots), blocking)[1]) != -1:
        roots.append(child)
    assert handle["ball"] in roots and handle["joint1"] not in roots

    assert vrep.simxStopSimulation(cid, blocking) == 0
    assert vrep.simxGetInMessageInfo(cid, vrep.simx_headeroffset_server_state) == (1, 0)
    assert vrep.simxStartSimulation(cid, blocking) == 0
    assert vrep.simxGetInMessageInfo(cid, vrep.simx_headeroffset_server_state) == (1, 1)
    assert vrep.simxGetInMessageInfo(cid, 12345) == (-1, 0)
    _, joint2 = vrep.simxGetObjectHandle(cid, "joint2", blocking)
    assert vrep.simxSetJointTargetPosition(cid, joint2, 0.5, blocking) == 0
    for _ in range(3):
        vrep.simxSynchronousTrigger(cid)
    rc, force = vrep.simxGetJointForce(cid, joint2, blocking)
    assert rc == 0 and abs(force) > 0.1  # the motor works against gravity and the target
    assert vrep.simxGetInMessageInfo(cid, vrep.simx_headeroffset_server_time) == (1, 30)
    assert vrep.simxAddStatusbarMessage(cid, "throw 3: aiming", blocking) == 0
    assert vrep.simxAddStatusbarMessage(cid, "x" * 5000, blocking) == 0  # cut to 1024


def test_set_object_position_relative_to_another_object(cid: int) -> None:
    blocking = vrep.simx_opmode_blocking
    _, ball = vrep.simxGetObjectHandle(cid, "ball", blocking)
    _, ee = vrep.simxGetObjectHandle(cid, "end_effector", blocking)
    assert vrep.simxStopSimulation(cid, blocking) == 0
    assert vrep.simxSetObjectPosition(cid, ball, ee, [0.0, 0.0, 0.1], blocking) == 0
    rc, relative = vrep.simxGetObjectPosition(cid, ball, ee, blocking)
    assert rc == 0 and relative == pytest.approx([0.0, 0.0, 0.1], abs=1e-9)
    rc = vrep.simxSetObjectPosition(cid, ball, 999, [0.0, 0.0, 0.1], blocking)
    assert rc == vrep.simx_return_remote_error_flag


# the documented legacy script ---------------------------------------------------------------
DOC = Path(__file__).resolve().parents[1] / "docs" / "remote_api.md"


def test_the_documented_legacy_script_runs_with_only_its_import_changed() -> None:
    from catchsim_client.embedded import EmbeddedServer

    text = DOC.read_text()
    blocks = re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)
    assert len(blocks) == 1
    script = blocks[0]
    assert script.startswith("import catchsim_client.remote_api as vrep  # the V-REP script")
    with EmbeddedServer("catch_6dof") as s:
        port = s.zenoh_endpoint.rsplit(":", 1)[1]
        code = script.replace('"127.0.0.1", 7447', f'"127.0.0.1", {port}')
        assert code != script
        done = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
        )
    assert done.returncode == 0, done.stderr
    printed = done.stdout.strip()
    assert printed.startswith("ball fell 0.4410 m; phase 1; joint1 at 0.30 rad")
    assert f"It prints `{printed}`" in text
