"""Throws, tracker samples, camera images and ground truth over the real transports."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from catchsim_client import remote_api as vrep
from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.wire import RemoteError


def _throw_and_fly(c: Client, seed: int) -> tuple[dict, list[dict], list[dict]]:
    c.reset(seed=seed)
    c.start()
    throw = c.call("throw")
    samples, events = [], []
    for _ in range(300):
        obs = c.step(n=2)
        samples += obs["tracker"]
        events += obs["events"]
        if any(e["type"] in ("catch", "floor") for e in events):
            break
    return throw, samples, events


def test_a_seeded_throw_is_the_same_over_both_transports(zclient, hclient) -> None:
    zclient.call("release_control")
    a = _throw_and_fly(zclient, seed=21)
    zclient.call("release_control")
    b = _throw_and_fly(hclient, seed=21)
    hclient.call("release_control")
    assert a == b
    throw, samples, events = a
    assert [e["type"] for e in events][0] == "release"
    assert events[-1]["type"] in ("catch", "floor")
    assert events[0]["time"] == pytest.approx(throw["release_time"], abs=0.011)
    seen = [s for s in samples if s["ball_valid"]]
    assert len(seen) > 10
    # 30 Hz camera: samples about 33 ms apart
    gaps = np.diff([s["time"] for s in samples])
    assert np.median(gaps) == pytest.approx(1 / 30, abs=3e-3)


def test_tracker_history_and_ground_truth(client: Client) -> None:
    client.reset(seed=4)
    client.start()
    client.call("throw")
    client.step(n=40)
    history = client.call("get_tracker_samples", since_step=0)
    assert len(history["samples"]) >= 10 and history["step"] == 40
    later = client.call("get_tracker_samples", since_step=20)["samples"]
    assert 0 < len(later) < len(history["samples"])
    truth = client.call("get_ground_truth")
    assert truth["phase"] in ("phase_a", "flight")
    measured = [s for s in history["samples"] if s["hand_valid"]][-1]
    assert np.linalg.norm(np.subtract(measured["hand"], truth["hand"]["position"])) < 1.0


def test_camera_image_over_both_transports(client: Client) -> None:
    import base64

    info = client.info(refresh=True)
    assert any(o["type"] == "camera" for o in info["objects"])
    image = client.call("get_camera_image")
    depth = np.frombuffer(base64.b64decode(image["depth"]), dtype="<f4")
    assert depth.size == image["width"] * image["height"]
    assert np.all((depth >= image["near"] - 1e-3) & (depth <= image["far"] + 1e-3))
    assert base64.b64decode(image["rgb"])[:4] == b"\x89PNG"
    with pytest.raises(RemoteError) as err:
        client.call("get_camera_image", name="kinect2")
    assert err.value.code == "not_found"


def test_simx_vision_sensor_reads(server, zclient, hclient) -> None:
    for c in (zclient, hclient):
        c.call("release_control")
    cid = vrep.simxStart(server.zenoh_endpoint, 0, True, True, 5000, 5, token=server.token)
    try:
        rc, cam = vrep.simxGetObjectHandle(cid, "depth_camera", vrep.simx_opmode_blocking)
        assert rc == 0
        rc, res, img = vrep.simxGetVisionSensorImage2(cid, cam, 0, vrep.simx_opmode_blocking)
        assert rc == 0 and img.shape == (res[1], res[0], 3) and img.dtype == np.uint8
        rc, res, buf = vrep.simxGetVisionSensorDepthBuffer2(cid, cam, vrep.simx_opmode_blocking)
        assert rc == 0 and buf.shape == (res[1], res[0])
        assert 0.0 <= buf.min() and buf.max() <= 1.0 and buf.min() < 1.0  # the floor is seen
        ball = vrep.simxGetObjectHandle(cid, "ball", vrep.simx_opmode_blocking)[1]
        rc, _, _ = vrep.simxGetVisionSensorImage2(cid, ball, 0, vrep.simx_opmode_blocking)
        assert rc == vrep.simx_return_remote_error_flag
    finally:
        vrep.simxFinish(cid)


def test_tracker_samples_are_published_on_zenoh(server, zclient, hclient) -> None:
    hclient.call("release_control")
    zclient.call("release_control")
    got: list[dict] = []
    enough = threading.Event()

    def on_sample(sample: dict) -> None:
        got.append(sample)
        if len(got) >= 5:
            enough.set()

    unsubscribe = zclient.wire.subscribe("tracker", on_sample)
    try:
        zclient.reset(seed=8)
        zclient.start()
        zclient.call("throw")
        stepped = []
        for _ in range(60):
            stepped += zclient.step()["tracker"]
            if enough.wait(0.005):
                break
        assert enough.wait(2.0)
        assert got[: len(stepped)] == stepped[: len(got)]
    finally:
        unsubscribe()


def test_ground_truth_is_refused_when_the_scene_forbids_it(tmp_path) -> None:
    from catchsim_server.scene import load_scene

    text = (
        load_scene("catch_6dof")
        .source.read_text()
        .replace("allow_ground_truth: true", "allow_ground_truth: false")
    )
    path = tmp_path / "blind.yaml"
    path.write_text(text)
    with EmbeddedServer(str(path)) as srv, Client.http(srv.http_url) as c:
        for call in (lambda: c.call("get_ground_truth"), lambda: c.pose(c.handle("ball"))):
            with pytest.raises(RemoteError) as err:
                call()
            assert err.value.code == "permission_denied"
        assert c.pose(c.handle("end_effector"))["position"]


def test_the_3r_scene_serves_the_dissertation_arm() -> None:
    from catchsim_client.control.arm3r import Arm3R

    with EmbeddedServer("catch_3r") as srv, Client.zenoh([srv.zenoh_endpoint]) as c:
        info = c.info()
        assert info["scene"] == "catch_3r" and len(info["joint_handles"]) == 3
        np.testing.assert_allclose(info["joint_upper"], Arm3R().q_max, atol=1e-9)
        c.start()
        q = [0.4, 0.9, -0.6]
        for _ in range(150):
            obs = c.step(positions=q)
        np.testing.assert_allclose(obs["joints"]["positions"], q, atol=2e-3)
        ee = c.pose(c.handle("end_effector"))["position"]
        np.testing.assert_allclose(
            ee, Arm3R().forward(np.array(obs["joints"]["positions"])), atol=1e-6
        )
