"""Perception commands in process: throw, get_tracker_samples, get_camera_image,
get_ground_truth."""

from __future__ import annotations

import base64
import json

import cv2
import numpy as np
import pytest

from catchsim_server.dispatch import run
from catchsim_server.errors import CommandError
from catchsim_server.registry import CallMeta, prepare
from catchsim_server.scene import load_scene
from catchsim_server.service import Service


@pytest.fixture
def service():
    s = Service(load_scene("catch_6dof"), seed=3)
    yield s
    s.close()


def call(s: Service, name: str, body: dict | None = None) -> dict:
    raw = json.dumps(body).encode() if body is not None else b""
    return run(s, prepare(name, raw, CallMeta(), None))


def refused(s: Service, name: str, body: dict | None = None) -> CommandError:
    with pytest.raises(CommandError) as info:
        call(s, name, body)
    return info.value


def test_throw_needs_running_and_no_throw_in_the_air(service: Service) -> None:
    assert refused(service, "throw").code == "failed_precondition"
    call(service, "start")
    first = call(service, "throw")
    assert first["throw_id"] == 1 and first["start_time"] == 0.0
    assert first["release_time"] == pytest.approx(first["throw"]["phase_a_duration"])
    assert refused(service, "throw", {"seed": 4}).code == "failed_precondition"
    steps = int(first["release_time"] / 0.01) + 5
    call(service, "step", {"n": steps})
    assert service.task.phase == "flight"
    assert refused(service, "throw").code == "failed_precondition"
    call(service, "step", {"n": 150})
    assert service.task.phase in ("caught", "landed")
    assert call(service, "throw", {"seed": 4})["throw_id"] == 2


def test_bad_throw_requests_name_the_field_and_change_nothing(service: Service) -> None:
    call(service, "start")
    before = (service.task.throw_id, service.task.throw_count, service.task.phase)
    release = {"position": [3.0, 0.0, 1.5], "velocity": [-5.0, 0.0, 2.0]}
    cases = [
        ({"seed": 1, "release": release}, "release"),
        ({"release": {**release, "position": [3.0, 0.0, 0.01]}}, "release.position.2"),
        ({"release": {**release, "velocity": [-500.0, 0.0, 2.0]}}, "release.velocity.0"),
        ({"seed": -1}, "seed"),
        ({"release": {"position": [3.0, 0.0]}}, "release.position"),
    ]
    for body, field in cases:
        with pytest.raises(CommandError) as info:
            run(service, prepare("throw", json.dumps(body).encode(), CallMeta(), None))
        assert info.value.code == "invalid_argument"
        assert info.value.field == field
    assert (service.task.throw_id, service.task.throw_count, service.task.phase) == before


def test_explicit_release_is_played(service: Service) -> None:
    call(service, "start")
    release = {"position": [3.0, 0.1, 1.5], "velocity": [-5.0, 0.0, 2.0]}
    reply = call(service, "throw", {"release": release})
    assert reply["seed"] is None
    np.testing.assert_allclose(reply["throw"]["release_velocity"], release["velocity"])
    call(service, "step", {"n": int(reply["release_time"] / 0.01) + 2})
    truth = call(service, "get_ground_truth")
    assert truth["phase"] == "flight"
    tau = truth["time"] - reply["release_time"]
    expected = np.array(release["position"]) + np.array(release["velocity"]) * tau
    expected[2] -= 0.5 * service.scene.physics.gravity * tau**2
    np.testing.assert_allclose(truth["ball"]["position"], expected, atol=1e-9)


def test_same_seed_same_throw_and_samples() -> None:
    replies = []
    for _ in range(2):
        s = Service(load_scene("catch_6dof"), seed=9)
        call(s, "start")
        thrown = call(s, "throw")
        stepped = call(s, "step", {"n": 40})
        replies.append((thrown, stepped["tracker"]))
        s.close()
    assert replies[0] == replies[1]
    assert replies[0][1]


def test_get_tracker_samples_since_step(service: Service) -> None:
    call(service, "start")
    stepped = call(service, "step", {"n": 30})
    everything = call(service, "get_tracker_samples")
    assert everything["samples"] == stepped["tracker"] and everything["step"] == 30
    later = call(service, "get_tracker_samples", {"since_step": 15})["samples"]
    assert later and all(s["available_step"] >= 15 for s in later)
    assert later == [s for s in stepped["tracker"] if s["available_step"] >= 15]
    assert refused(service, "get_tracker_samples", {"since_step": -1}).field == "since_step"


def test_camera_image_decodes_and_its_depth_finds_the_ball(service: Service) -> None:
    reply = call(service, "get_camera_image")
    h, w = reply["height"], reply["width"]
    rgb = cv2.imdecode(np.frombuffer(base64.b64decode(reply["rgb"]), np.uint8), cv2.IMREAD_COLOR)
    assert rgb.shape == (h, w, 3)
    depth = np.frombuffer(base64.b64decode(reply["depth"]), "<f4").reshape(h, w)
    assert reply["near"] <= depth.min() and depth.max() <= reply["far"] + 1e-3
    camera = service.tracker.camera
    ball = np.array(call(service, "get_ground_truth")["ball"]["position"])
    u, v, z = camera.project(ball)
    k = reply["intrinsics"]
    assert (k["fx"], k["cx"]) == (camera.intrinsics.fx, camera.intrinsics.cx)
    # the pixel sampled nearest the ball's centre shows its front surface
    seen = depth[int(round(v - 1.0)), int(round(u))]
    assert seen == pytest.approx(z - service.scene.ball.radius, abs=0.01)
    assert call(service, "get_camera_image", {"depth": False})["depth"] is None
    assert refused(service, "get_camera_image", {"name": "nope"}).code == "not_found"


def test_ground_truth_refused_without_privileges() -> None:
    scene = load_scene("catch_6dof")
    scene = scene.model_copy(
        update={"privileges": scene.privileges.model_copy(update={"allow_ground_truth": False})}
    )
    s = Service(scene)
    err = refused(s, "get_ground_truth")
    assert err.code == "permission_denied"
    call(s, "start")
    assert call(s, "throw")["throw"] is None
    s.close()


def test_ground_truth_hand_moves_with_the_ball_in_phase_a(service: Service) -> None:
    call(service, "start")
    call(service, "throw")
    call(service, "step", {"n": 20})
    truth = call(service, "get_ground_truth")
    assert truth["phase"] == "phase_a" and truth["throw_id"] == 1
    np.testing.assert_allclose(truth["hand"]["position"], truth["ball"]["position"], atol=1e-9)
    np.testing.assert_allclose(truth["hand"]["velocity"], truth["ball"]["velocity"], atol=1e-6)


OBSERVER = {"width": 640, "height": 480, "eye": [-0.8, -3.2, 2.0], "target": [1.6, 0.0, 1.1]}


def test_observer_image_from_a_users_viewpoint_sees_the_ball(service: Service) -> None:
    call(service, "start")
    call(service, "throw", {"seed": 5})
    call(service, "step", {"n": 70})
    reply = call(service, "get_camera_image", OBSERVER)
    assert (reply["width"], reply["height"]) == (640, 480)
    rgb = cv2.imdecode(np.frombuffer(base64.b64decode(reply["rgb"]), np.uint8), cv2.IMREAD_COLOR)
    assert rgb.shape == (480, 640, 3)
    depth = np.frombuffer(base64.b64decode(reply["depth"]), "<f4").reshape(480, 640)
    # the reply's matrices are the observer's: projecting the true ball through them
    # lands on a pixel whose depth is the ball's front surface
    view = np.array(reply["view_matrix"]).reshape(4, 4).T
    proj = np.array(reply["projection_matrix"]).reshape(4, 4).T
    ball = np.array(call(service, "get_ground_truth")["ball"]["position"])
    eye = view @ np.append(ball, 1.0)
    clip = proj @ eye
    u = (clip[0] / clip[3] + 1.0) / 2.0 * 640
    v = (1.0 - clip[1] / clip[3]) / 2.0 * 480
    assert 0 <= u < 640 and 0 <= v < 480
    seen = depth[int(v), int(u)]
    assert seen == pytest.approx(-eye[2] - service.scene.ball.radius, abs=0.02)
    # a resolution alone keeps the scene camera's pose
    small = call(service, "get_camera_image", {"width": 80, "height": 60, "depth": False})
    assert small["view_matrix"] == service.tracker.camera.view_list
    assert (small["width"], small["height"]) == (80, 60)


def test_observer_images_change_nothing(service: Service) -> None:
    runs = []
    for observe in (False, True):
        call(service, "reset", {"seed": 8})
        call(service, "start")
        call(service, "throw", {})
        samples = []
        for _ in range(40):
            if observe:
                call(service, "get_camera_image", {**OBSERVER, "depth": False})
            samples += call(service, "step", {"n": 1})["tracker"]
        runs.append(samples)
    assert runs[0] == runs[1] and runs[0]


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"eye": [0.0, -2.0, 1.0]}, "target"),
        ({"target": [0.0, 0.0, 1.0]}, "eye"),
        ({"eye": [0.0, 0.0, 2.0], "target": [0.0, 0.0, 1.0]}, "up"),
        ({"eye": [1.0, 1.0, 1.0], "target": [1.0, 1.0, 1.0]}, "target"),
        ({"eye": [1e6, 0.0, 1.0], "target": [0.0, 0.0, 1.0]}, "eye.0"),
        ({"up": [0.0, 1.0, 0.0]}, "up"),
        ({"width": 4000}, "width"),
        ({"height": 5}, "height"),
        ({"fov_deg": 180.0}, "fov_deg"),
    ],
)
def test_bad_observer_requests_name_their_field(service: Service, body: dict, field: str) -> None:
    err = refused(service, "get_camera_image", body)
    assert (err.code, err.field) == ("invalid_argument", field)
