"""CoppeliaSim's ZMQ remote API, driven by the unmodified PyPI client
(``coppeliasim-zmqremoteapi-client``) against a real server over 127.0.0.1."""

from __future__ import annotations

import math
import re
import struct
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cbor2
import numpy as np
import pytest
import zmq
from coppeliasim_zmqremoteapi_client import RemoteAPIClient
from scipy.spatial.transform import Rotation

from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer
from catchsim_server.scene import load_scene

SCENE = load_scene("catch_6dof")
REPLY_TIMEOUT_MS = 30_000
"""A call that gets no reply fails the test instead of hanging it."""


def connect(port: int) -> RemoteAPIClient:
    client = RemoteAPIClient("127.0.0.1", port)
    client.socket.setsockopt(zmq.RCVTIMEO, REPLY_TIMEOUT_MS)
    return client


@pytest.fixture(scope="module")
def srv() -> Iterator[EmbeddedServer]:
    # ideal camera: tracker samples (noisy, seeded) without rendering every frame
    with EmbeddedServer("catch_6dof", seed=3, extra_args=["--camera", "ideal"]) as s:
        yield s


@pytest.fixture(scope="module")
def client(srv: EmbeddedServer) -> RemoteAPIClient:
    return connect(srv.zmq_port)


@pytest.fixture(scope="module")
def sim(client: RemoteAPIClient) -> Any:
    return client.require("sim")


@pytest.fixture(scope="module")
def cs(client: RemoteAPIClient) -> Any:
    return client.require("catchsim")


@pytest.fixture
def stepping(client: RemoteAPIClient, sim: Any, cs: Any) -> Any:
    """A stopped scene (time 0), stepping on, this client holding no lease."""
    client.setStepping(True)
    sim.stopSimulation()
    cs.call("release_control")
    return sim


def raw_request(port: int, message: bytes) -> Any:
    with zmq.Context() as ctx, ctx.socket(zmq.REQ) as sock:
        sock.setsockopt(zmq.RCVTIMEO, REPLY_TIMEOUT_MS)
        sock.setsockopt(zmq.LINGER, 0)
        sock.connect(f"tcp://127.0.0.1:{port}")
        sock.send(message)
        return cbor2.loads(sock.recv())


# the protocol ------------------------------------------------------------------------------
def test_require_builds_sim_with_coppeliasim_constants(sim: Any, cs: Any) -> None:
    assert sim.handle_world == -1 and sim.handle_parent == -11
    assert (sim.simulation_stopped, sim.simulation_paused) == (0, 8)
    assert sim.simulation_advancing_running == 17 and sim.verbosity_scriptinfos == 450
    for name in ("getObject", "setObjectPosition", "step", "getVisionSensorDepth", "addLog"):
        assert callable(getattr(sim, name))
    for name in ("throw", "getTrackerSamples", "getGroundTruth", "solveIk", "login", "call"):
        assert callable(getattr(cs, name))


def test_require_of_an_unknown_module_is_an_error(client: RemoteAPIClient) -> None:
    with pytest.raises(Exception, match="module 'simIK' not found"):
        client.require("simIK")


def test_unknown_function_gets_coppeliasim_s_error_and_the_connection_lives(
    client: RemoteAPIClient, sim: Any
) -> None:
    with pytest.raises(Exception) as err:
        client.call("sim.createDummy", [0.01])
    assert str(err.value) == "No such function: sim.createDummy"
    with pytest.raises(Exception, match="No such function: nosuchmodule.f"):
        client.call("nosuchmodule.f", [])
    assert isinstance(sim.getSimulationTime(), float)


def test_raw_protocol_replies(srv: EmbeddedServer) -> None:
    old = raw_request(srv.zmq_port, cbor2.dumps({"func": "sim.getSimulationTime", "args": []}))
    assert old == {
        "success": False,
        "error": "The client ZeroMQ remote API version does not match CoppeliaSim's version",
    }
    assert "not CBOR" in raw_request(srv.zmq_port, b"\xff\x00garbage")["err"]
    request = {"func": "sim.getSimulationTime", "args": [], "uuid": str(uuid.uuid4())}
    request |= {"ver": 2, "lang": "python", "timeout": 600, "argsL": 0}
    reply = raw_request(srv.zmq_port, cbor2.dumps(request))
    assert set(reply) == {"ret"} and isinstance(reply["ret"][0], float)
    end = {"func": "_*end*_", "args": [], "uuid": request["uuid"], "ver": 2, "lang": "matlab"}
    assert raw_request(srv.zmq_port, cbor2.dumps(end)) == {}
    info = raw_request(
        srv.zmq_port,
        cbor2.dumps({"func": "zmqRemoteApi.info", "args": ["sim"], "uuid": request["uuid"]}),
    )["ret"][0]
    assert info["getObject"] == {"func": {}} and info["handle_world"] == {"const": -1}


def test_bad_arguments_are_typed_errors_that_change_nothing(stepping: Any, cs: Any) -> None:
    sim = stepping
    ball = sim.getObject("/ball")
    before = sim.getObjectPose(ball)
    with pytest.raises(Exception, match=r"invalid_argument: argument 2 \(position\) must be"):
        sim.setObjectPosition(ball, [1.0, 2.0])
    with pytest.raises(Exception, match=r"argument 1 \(objectHandle\) must be an integer"):
        sim.getObjectPosition("ball")
    with pytest.raises(Exception, match="takes at most 2 arguments"):
        sim.getObjectPosition(ball, -1, 7)
    with pytest.raises(
        Exception, match=r"invalid_argument: position\[2\] = 1000000000.0 m exceeds"
    ):
        sim.setObjectPosition(ball, [0.0, 0.0, 1e9])
    with pytest.raises(Exception, match="not_found: no object with handle 999"):
        sim.getObjectPosition(999)
    assert sim.getObjectPose(ball) == before
    assert cs.call("get_lease")["holder"] is None  # refused calls took no lease


# objects -----------------------------------------------------------------------------------
def test_get_object_takes_paths_and_old_names(sim: Any, cs: Any) -> None:
    handles = {o["name"]: o["handle"] for o in cs.info()["objects"]}
    assert sim.getObject("/ball") == handles["ball"]
    assert sim.getObject("/joint1") == handles["joint1"]
    assert sim.getObject("/depth_camera") == handles["depth_camera"]
    assert sim.getObject(f"/{SCENE.robot.name}/joint3") == handles["joint3"]
    assert sim.getObjectHandle("ball") == handles["ball"]
    assert sim.getObjectAlias(handles["ball"]) == "ball"
    assert sim.getObject("/nothing", {"noError": True}) == -1
    with pytest.raises(Exception, match="not_found: object does not exist: '/nothing'"):
        sim.getObject("/nothing")


def test_poses_in_coppeliasim_shapes_and_frames(srv: EmbeddedServer, sim: Any) -> None:
    ball, hand = sim.getObject("/ball"), sim.getObject("/hand")
    with Client.zenoh([srv.zenoh_endpoint], client_id="reader") as z:
        truth = z.pose(ball)
        hand_pose = z.pose(hand)
    assert sim.getObjectPosition(ball) == truth["position"]
    assert sim.getObjectPosition(ball, sim.handle_world) == truth["position"]
    assert sim.getObjectQuaternion(ball) == truth["orientation"]
    assert sim.getObjectPose(ball, -1) == truth["position"] + truth["orientation"]
    euler = sim.getObjectOrientation(ball)
    np.testing.assert_allclose(
        Rotation.from_euler("XYZ", euler).as_quat(), truth["orientation"], atol=1e-12
    )
    # relative to the hand: R_hand^T (p_ball - p_hand)
    r_hand = Rotation.from_quat(hand_pose["orientation"])
    expected = r_hand.inv().apply(np.subtract(truth["position"], hand_pose["position"]))
    np.testing.assert_allclose(sim.getObjectPosition(ball, hand), expected, atol=1e-12)
    linear, angular = sim.getObjectVelocity(ball)
    assert len(linear) == 3 and len(angular) == 3


def test_set_object_position_in_both_argument_orders(stepping: Any) -> None:
    sim = stepping
    ball, hand = sim.getObject("/ball"), sim.getObject("/hand")
    sim.setObjectPosition(ball, [0.5, 0.2, 1.5])  # 4.6+: (handle, position, relativeTo=-1)
    np.testing.assert_allclose(sim.getObjectPosition(ball), [0.5, 0.2, 1.5], atol=1e-12)
    sim.setObjectPosition(ball, -1, [0.6, 0.1, 1.4])  # older: (handle, relativeTo, position)
    np.testing.assert_allclose(sim.getObjectPosition(ball), [0.6, 0.1, 1.4], atol=1e-12)
    sim.setObjectPosition(ball, [0.0, 0.0, 0.3], hand)
    np.testing.assert_allclose(sim.getObjectPosition(ball, hand), [0.0, 0.0, 0.3], atol=1e-12)
    sim.setObjectPosition(ball, hand, [0.1, 0.0, 0.3])
    np.testing.assert_allclose(sim.getObjectPosition(ball, hand), [0.1, 0.0, 0.3], atol=1e-12)
    quarter = Rotation.from_euler("XYZ", [0.3, -0.2, 0.1])
    sim.setObjectOrientation(ball, [0.3, -0.2, 0.1])
    np.testing.assert_allclose(sim.getObjectOrientation(ball), [0.3, -0.2, 0.1], atol=1e-9)
    sim.setObjectQuaternion(ball, -1, [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(sim.getObjectQuaternion(ball), [0, 0, 0, 1], atol=1e-12)
    pose = [0.7, 0.0, 1.2, *quarter.as_quat()]
    sim.setObjectPose(ball, pose)
    np.testing.assert_allclose(sim.getObjectPose(ball), pose, atol=1e-9)
    sim.setObjectPose(ball, -1, [0.8, 0.0, 1.1, 0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(sim.getObjectPose(ball), [0.8, 0, 1.1, 0, 0, 0, 1], atol=1e-12)
    with pytest.raises(Exception, match="cannot be placed"):
        sim.setObjectPosition(sim.getObject("/joint1"), [0.0, 0.0, 1.0])


def test_a_ball_dropped_from_rest_follows_the_parabola(stepping: Any, cs: Any) -> None:
    sim = stepping
    ball = sim.getObject("/ball")
    sim.startSimulation()
    z0 = 3.0
    sim.setObjectPosition(ball, [1.0, 1.0, z0])  # the ball leaves the hand at rest
    g, dt = cs.info()["gravity"], sim.getSimulationTimeStep()
    assert dt == SCENE.physics.control_dt
    worst = 0.0
    for k in range(1, 61):
        sim.step()
        t = sim.getSimulationTime()
        assert t == pytest.approx(k * dt, abs=1e-12)
        x, y, z = sim.getObjectPosition(ball)
        worst = max(worst, abs(z - (z0 - g * t * t / 2)), abs(x - 1.0), abs(y - 1.0))
        assert sim.getObjectVelocity(ball)[0][2] == pytest.approx(-g * t, abs=1e-6)
    assert worst < 1e-6
    assert z < z0 - 1.5  # it really fell (0.6 s)


# joints ------------------------------------------------------------------------------------
def test_joint_targets_are_followed(stepping: Any) -> None:
    sim = stepping
    j1, j2 = sim.getObject("/joint1"), sim.getObject("/joint2")
    sim.startSimulation()
    sim.setJointTargetPosition(j1, 0.4)
    sim.setJointTargetVelocity(j2, -0.3)
    for _ in range(100):
        sim.step()
    assert sim.getJointPosition(j1) == pytest.approx(0.4, abs=2e-3)
    assert sim.getJointVelocity(j1) == pytest.approx(0.0, abs=1e-2)
    assert sim.getJointVelocity(j2) == pytest.approx(-0.3, abs=1e-2)
    # the motor's torque, N m: joint 2 carries the arm against gravity
    torque = sim.getJointForce(j2)
    assert isinstance(torque, float) and 0.1 < abs(torque) <= 50.0
    sim.setJointPosition(j1, -0.25)  # a teleport: no step needed, and held afterwards
    assert sim.getJointPosition(j1) == pytest.approx(-0.25, abs=1e-12)
    sim.step()
    assert sim.getJointPosition(j1) == pytest.approx(-0.25, abs=1e-3)
    with pytest.raises(Exception, match="not a controlled joint"):
        sim.setJointTargetPosition(sim.getObject("/ball"), 0.1)
    with pytest.raises(Exception, match="motionParams are not supported"):
        sim.setJointTargetPosition(j1, 0.1, [1.0, 1.0, 1.0])


# the simulation ------------------------------------------------------------------------------
def test_lifecycle_states_stepping_and_time(client: RemoteAPIClient, stepping: Any) -> None:
    sim = stepping
    assert sim.getSimulationState() == sim.simulation_stopped
    sim.step()  # as in CoppeliaSim: a stopped simulation does not advance
    assert sim.getSimulationTime() == 0.0
    sim.startSimulation()
    assert sim.getSimulationState() == sim.simulation_advancing_running
    for _ in range(5):
        client.step()  # the client's own step calls sim.step
    assert sim.getSimulationTime() == pytest.approx(5 * sim.getSimulationTimeStep())
    sim.pauseSimulation()
    assert sim.getSimulationState() == sim.simulation_paused
    sim.step()
    assert sim.getSimulationTime() == pytest.approx(5 * sim.getSimulationTimeStep())
    sim.startSimulation()
    assert sim.setStepping(False) == 1  # the previous level
    with pytest.raises(Exception, match="free-running; call sim.setStepping"):
        sim.step()
    assert sim.setStepping(True) == 0
    sim.stopSimulation()
    assert sim.getSimulationState() == 0 and sim.getSimulationTime() == 0.0


def test_signals_round_trip(stepping: Any, cs: Any) -> None:
    sim = stepping
    sim.setFloatSignal("zmq_f", 2.5)
    sim.setInt32Signal("zmq_i", -7)
    sim.setStringSignal("zmq_s", "catch me")
    sim.setStringSignal("zmq_b", b"bytes too")
    assert sim.getFloatSignal("zmq_f") == 2.5
    assert sim.getInt32Signal("zmq_i") == -7
    assert sim.getStringSignal("zmq_s") == b"catch me"  # CoppeliaSim 4.6+ answers a buffer
    assert sim.getStringSignal("zmq_b") == b"bytes too"
    assert cs.call("get_signal", {"name": "zmq_i"})["value"] == -7  # the registry's signals
    sim.clearFloatSignal("zmq_f")
    sim.clearInt32Signal("zmq_i")
    sim.clearStringSignal("zmq_s")
    assert sim.getFloatSignal("zmq_f") is None and sim.getInt32Signal("zmq_i") is None
    assert sim.getStringSignal("zmq_s") is None and sim.getFloatSignal("never_set") is None
    with pytest.raises(Exception, match="not a 32-bit integer"):
        sim.setInt32Signal("zmq_i", 2**40)


def test_vision_frames_have_the_scene_s_resolution(sim: Any) -> None:
    cam = sim.getObject("/depth_camera")
    w, h = SCENE.camera.width, SCENE.camera.height
    img, res = sim.getVisionSensorImg(cam)
    assert res == [w, h] and isinstance(img, bytes) and len(img) == w * h * 3
    assert len(set(img)) > 10  # a picture, not a blank
    grey, res = sim.getVisionSensorImg(cam, 1)
    assert res == [w, h] and len(grey) == w * h
    depth, res = sim.getVisionSensorDepth(cam)
    values = np.frombuffer(depth, dtype="<f4")
    assert res == [w, h] and values.size == w * h
    assert 0.0 <= values.min() and values.max() <= 1.0
    metres = np.frombuffer(sim.getVisionSensorDepth(cam, 1)[0], dtype="<f4")
    near, far = SCENE.camera.near, SCENE.camera.far
    np.testing.assert_allclose(metres, near + values * (far - near), rtol=1e-5)
    assert sim.getVisionSensorResolution(cam) == [w, h]
    with pytest.raises(Exception, match="is not a vision sensor"):
        sim.getVisionSensorImg(sim.getObject("/ball"))


def test_helpers(sim: Any) -> None:
    assert sim.addLog(sim.verbosity_scriptinfos, "hello from a CoppeliaSim script") is None
    packed = sim.packFloatTable([1.0, 2.5, -3.0])
    assert packed == struct.pack("<3f", 1.0, 2.5, -3.0)
    assert sim.unpackFloatTable(packed) == [1.0, 2.5, -3.0]


# the catchsim module -------------------------------------------------------------------------
def test_catchsim_module_reaches_throws_tracker_truth_and_ik(stepping: Any, cs: Any) -> None:
    sim = stepping
    cs.reset(11)
    sim.startSimulation()
    thrown = cs.throw()
    assert thrown["throw_id"] >= 1 and thrown["seed"] is not None
    for _ in range(30):
        sim.step()
    samples, step = cs.getTrackerSamples(0)
    assert step == 30 and samples and {"time", "ball", "hand"} <= set(samples[0])
    truth = cs.getGroundTruth()
    assert truth["phase"] in ("phase_a", "flight") and len(truth["ball"]["position"]) == 3
    results, joints = cs.solveIk([[0.45, 0.1, 1.0]])
    assert results[0]["reachable"] and len(joints) == 6
    observed = cs.step(2)
    assert observed["step"] == 32 and len(observed["joints"]["positions"]) == 6
    with pytest.raises(Exception, match="not_found: no command 'fly'"):
        cs.call("fly")


# access ------------------------------------------------------------------------------------
def test_the_lease_refuses_a_second_zmq_client(srv: EmbeddedServer, stepping: Any, cs: Any) -> None:
    sim = stepping
    sim.startSimulation()  # this client now holds the lease
    other = connect(srv.zmq_port)
    sim2 = other.require("sim")
    j1 = sim2.getObject("/joint1")
    with pytest.raises(Exception, match="permission_denied: client 'zmq:.*' holds the control"):
        sim2.setJointTargetPosition(j1, 0.2)
    with pytest.raises(Exception, match="permission_denied"):
        sim2.step()
    assert sim2.getJointPosition(j1) == sim.getJointPosition(j1)  # reads are served
    cs.call("release_control")
    sim2.setJointTargetPosition(j1, 0.2)
    other.require("catchsim").call("release_control")


def test_a_token_is_presented_with_catchsim_login() -> None:
    with EmbeddedServer("catch_6dof", token="s3cret", extra_args=["--camera", "off"]) as s:
        client = connect(s.zmq_port)
        sim = client.require("sim")  # require and info need no token
        with pytest.raises(Exception, match="unauthenticated: .*catchsim.login"):
            sim.getSimulationTime()
        cs = client.require("catchsim")
        with pytest.raises(Exception, match="unauthenticated: .*wrong"):
            cs.login("guess")
        with pytest.raises(Exception, match="unauthenticated"):
            sim.startSimulation()
        cs.login("s3cret")
        sim.startSimulation()
        assert sim.getSimulationState() == sim.simulation_advancing_running


# determinism -----------------------------------------------------------------------------
def _targets(k: int) -> list[float]:
    return [0.3 * math.sin(0.05 * k + j) for j in range(6)]


def test_the_same_seed_gives_the_same_observations_over_zmq_and_zenoh(
    srv: EmbeddedServer, stepping: Any, cs: Any
) -> None:
    sim = stepping
    joints = [sim.getObject(f"/joint{j}") for j in range(1, 7)]
    ball = sim.getObject("/ball")
    cs.reset(21)
    sim.startSimulation()
    cs.throw()
    over_zmq = []
    for k in range(50):
        for h, q in zip(joints, _targets(k), strict=True):
            sim.setJointTargetPosition(h, q)
        sim.step()
        over_zmq.append(([sim.getJointPosition(h) for h in joints], sim.getObjectPosition(ball)))
    zmq_samples = cs.getTrackerSamples(0)[0]
    sim.stopSimulation()
    cs.call("release_control")
    with Client.zenoh([srv.zenoh_endpoint], client_id="twin") as z:
        z.reset(seed=21)
        z.start()
        z.throw()
        over_zenoh = []
        for k in range(50):
            z.set_joint_targets(joints, positions=_targets(k))
            z.step()
            over_zenoh.append((z.joint_state(joints)["positions"], z.pose(ball)["position"]))
        zenoh_samples = z.tracker_samples(0)["samples"]
        z.stop()
    assert zmq_samples and len(zmq_samples) == len(zenoh_samples)
    assert over_zmq == over_zenoh  # bit for bit
    assert zmq_samples == zenoh_samples


# the documented loop -----------------------------------------------------------------------
DOC = Path(__file__).resolve().parents[1] / "docs" / "coppeliasim.md"


def test_the_documented_python_loop_runs_as_written() -> None:
    blocks = re.findall(r"^```python\n(.*?)^```", DOC.read_text(), re.S | re.M)
    assert len(blocks) == 1 and "RemoteAPIClient(" in blocks[0]
    with EmbeddedServer("catch_6dof") as s:
        code = blocks[0].replace('"127.0.0.1", 23000', f'"127.0.0.1", {s.zmq_port}')
        assert "23000" not in code
        done = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
        )
    assert done.returncode == 0, done.stderr
    printed = done.stdout.strip()
    assert printed.endswith("the ball is caught")
    assert f"It prints `{printed}`" in DOC.read_text()  # the page shows what it printed
