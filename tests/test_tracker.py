"""The depth-camera tracker: geometry, deprojection, detection recall, noise, determinism."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from scipy.spatial.transform import Rotation

from catchsim_server.scene import Scene, load_scene
from catchsim_server.service import Service
from catchsim_server.tracker.camera import PinholeCamera, pixel_sample_points
from catchsim_server.tracker.config import NoiseConfig
from catchsim_server.tracker.ideal import causal_slope
from catchsim_server.tracker.pipeline import line_slope
from catchsim_server.tracker.render import render_scene

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def _scene(**camera) -> Scene:
    scene = load_scene("catch_6dof")
    return scene.model_copy(update={"camera": scene.camera.model_copy(update=camera)})


def _throw(service: Service, extra: float = 0.1) -> list[dict]:
    service.start()
    throw = service.task.next_seeded_throw()
    service.task.start_throw(throw, service.time)
    dt = service.scene.physics.control_dt
    return service.advance(int((throw.duration + extra) / dt)).tracker


def _park_hand(service: Service) -> None:
    world = service.world
    world.set_pose(world.hand.handle, np.array([0.0, 0.0, 30.0]), IDENTITY)


def test_matrices_match_pybullet() -> None:
    config = load_scene("catch_6dof").camera
    camera = PinholeCamera(config)
    cid = pb.connect(pb.DIRECT)
    try:
        view = pb.computeViewMatrix(config.position, config.target, config.up, physicsClientId=cid)
        proj = pb.computeProjectionMatrixFOV(
            config.fov_deg,
            config.width / config.height,
            config.near,
            config.far,
            physicsClientId=cid,
        )
    finally:
        pb.disconnect(physicsClientId=cid)
    np.testing.assert_allclose(camera.view_list, view, atol=1e-6)
    np.testing.assert_allclose(camera.projection_list, proj, atol=1e-6)


def test_project_inverts_deproject() -> None:
    camera = PinholeCamera(load_scene("catch_6dof").camera)
    u, v, z = np.array([3.0, 80.0, 151.5]), np.array([7.0, 60.0, 110.0]), np.array([1.0, 3.0, 7.5])
    pu, pv, pz = camera.project(camera.deproject(u, v, z))
    np.testing.assert_allclose(np.stack([pu, pv, pz]), np.stack([u, v, z]), atol=1e-9)


def test_wall_at_three_metres_deprojects_onto_its_plane() -> None:
    service = Service(load_scene("catch_6dof"))
    camera, renderer = service.tracker.camera, service.tracker.renderer
    cid = renderer.client
    centre = camera.position + 3.0 * camera.axis
    # a wall facing the camera: its local z is the optical axis
    rotation = np.stack([np.cross([0.0, 0.0, 1.0], camera.axis), [0, 0, 1.0], camera.axis], 1)
    rotation[:, 1] = np.cross(camera.axis, rotation[:, 0])
    rotation /= np.linalg.norm(rotation, axis=0)
    quat = Rotation.from_matrix(rotation).as_quat().tolist()
    visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[1.0, 1.0, 0.01], physicsClientId=cid)
    wall = pb.createMultiBody(0.0, -1, visual, centre.tolist(), quat, physicsClientId=cid)
    frame = renderer.render()
    rows, cols = np.nonzero(frame.segmentation == wall)
    assert rows.size > 0.5 * camera.width * camera.height
    points = camera.deproject(*pixel_sample_points(cols, rows), frame.depth[rows, cols])
    front = centre - 0.01 * camera.axis
    distance = (points - front) @ camera.axis
    assert np.max(np.abs(distance)) < 0.01
    service.close()


def test_floor_pixels_deproject_to_the_floor() -> None:
    service = Service(load_scene("catch_6dof"))
    camera = service.tracker.camera
    _, depth = render_scene(service.world.client_id, camera)
    rows, cols = np.nonzero(depth < camera.far - 1e-3)
    # the lowest rows right of the arm (which shows in the bottom-left corner) see the floor
    bottom = (rows >= camera.height - 8) & (cols >= camera.width // 2)
    points = camera.deproject(
        *pixel_sample_points(cols[bottom], rows[bottom]), depth[rows, cols][bottom]
    )
    assert bottom.sum() > 100
    assert np.max(np.abs(points[:, 2])) < 0.01
    service.close()


def test_ball_at_three_metres_within_one_centimetre() -> None:
    service = Service(_scene(noise=NoiseConfig(model="none")))
    world, tracker, camera = service.world, service.tracker, service.tracker.camera
    _park_hand(service)
    rng = np.random.default_rng(1)
    errors = []
    for _ in range(60):
        centre = camera.deproject(rng.uniform(8, 152), rng.uniform(8, 112), 3.0)
        world.set_pose(world.ball.handle, centre, IDENTITY)
        measured = tracker.measure(tracker.true_points())["ball"]
        assert measured is not None
        errors.append(np.linalg.norm(measured - centre))
    assert max(errors) < 0.01
    service.close()


def test_dropouts_out_of_view_and_occluded() -> None:
    service = Service(_scene(noise=NoiseConfig(model="none")))
    world, tracker, camera = service.world, service.tracker, service.tracker.camera
    _park_hand(service)
    world.set_pose(world.ball.handle, camera.position - camera.axis, IDENTITY)
    assert tracker.measure(tracker.true_points())["ball"] is None
    # under the floor: rendered (the camera world has no floor) but occluded by it
    hidden = camera.deproject(80.0, 110.0, 6.0)
    assert hidden[2] < -0.2
    world.set_pose(world.ball.handle, hidden, IDENTITY)
    assert tracker.measure(tracker.true_points())["ball"] is not None
    assert tracker._occluded("ball", hidden)
    tracker.after_physics_step(0.0025, 1)  # the first tick, without moving the world
    (sample,) = tracker.take_samples()
    assert not sample["ball_valid"] and sample["ball"] is None and sample["hand_valid"] is False
    service.close()


def test_recall_in_view_and_unoccluded() -> None:
    service = Service(_scene(noise=NoiseConfig(model="none")), seed=11)
    tracker, camera = service.tracker, service.tracker.camera
    radius_px = camera.intrinsics.fy * service.scene.ball.radius
    seen = expected = 0
    errors = []
    for _ in range(3):
        samples = _throw(service)
        truth = {f["frame"]: np.array(f["ball"]) for f in tracker.truth}
        for sample in samples:
            true = truth[sample["frame"]]
            u, v, z = camera.project(true)
            margin = radius_px / z + 1.0
            if camera.in_view(true, margin) and not tracker._occluded("ball", true):
                expected += 1
                seen += sample["ball_valid"]
            if sample["ball_valid"]:
                errors.append(np.linalg.norm(np.array(sample["ball"]) - true))
    assert expected > 60
    assert seen / expected >= 0.99
    assert np.median(errors) < 0.01
    service.close()


@pytest.mark.parametrize("model", ["depth", "snr"])
def test_noise_statistics_match_the_model(model: str) -> None:
    # at rest a series has no variance, so the SNR model is checked by its mean-square rule
    noise = NoiseConfig(model=model, snr_db=40.0, power="measured")
    service = Service(_scene(mode="ideal", noise=noise), seed=2)
    service.start()
    samples = service.advance(2000).tracker  # 20 s at rest in the hand: 600 frames
    truth = np.array(service.tracker.truth[-1]["ball"])
    ball = np.array([s["ball"] for s in samples if s["ball_valid"]])
    assert len(ball) > 550
    residual = ball - truth
    if model == "depth":
        camera = service.tracker.camera
        z = float((truth - camera.position) @ camera.axis)
        axial = residual @ camera.axis
        lateral = residual - np.outer(axial, camera.axis)
        expected_axial, expected_lateral = noise.k * z**2, noise.lateral_k * z
        assert np.std(axial) == pytest.approx(expected_axial, rel=0.1)
        assert np.sqrt(np.mean(np.sum(lateral**2, axis=1)) / 2) == pytest.approx(
            expected_lateral, rel=0.1
        )
    else:
        expected = np.abs(truth) / 10 ** (noise.snr_db / 20)
        np.testing.assert_allclose(np.std(residual, axis=0), expected, rtol=0.1)
    assert np.all(np.abs(np.mean(residual, axis=0)) < 3 * np.std(residual, axis=0) / np.sqrt(30))
    service.close()


def test_snr_noise_follows_the_running_variance_of_each_track() -> None:
    """Default SNR rule online: each sample's noise has the sigma of the variance of that
    object's true positions so far (not of their mean square, which hangs on the origin)."""
    noise = NoiseConfig(model="snr", snr_db=30.0)
    assert noise.power == "variation"
    service = Service(_scene(mode="ideal", noise=noise), seed=4)
    samples = _throw(service)
    truth = {entry["frame"]: entry for entry in service.tracker.truth}
    scaled = []
    for name in ("hand", "ball"):
        seen = [s for s in samples if s[f"{name}_valid"]]
        assert len(seen) > 10
        true = np.array([truth[s["frame"]][name] for s in seen])
        measured = np.array([s[name] for s in seen])
        n = np.arange(1, len(true) + 1)[:, None]
        mean = np.cumsum(true, axis=0) / n
        variance = np.cumsum(true**2, axis=0) / n - mean**2
        sigma = np.sqrt(np.maximum(variance, 0.0) / 10 ** (noise.snr_db / 10))
        moving = sigma > 1e-4  # from the first movement on (a resting track has no variance)
        assert moving.sum() > 30
        scaled.append((measured - true)[moving] / sigma[moving])
    z = np.concatenate(scaled)
    assert np.std(z) == pytest.approx(1.0, rel=0.15)
    assert abs(np.mean(z)) < 4 / np.sqrt(z.size)
    service.close()


def test_same_seed_same_samples_other_seed_other_noise() -> None:
    runs = []
    for seed in (5, 5, 6):
        service = Service(_scene(), seed=seed)
        service.start()
        service.task.start_throw(service.task.next_seeded_throw(), 0.0)
        runs.append(service.advance(60).tracker)
        service.close()
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_latency_holds_samples_back() -> None:
    service = Service(_scene(mode="ideal", latency=0.05))
    service.start()
    first = service.advance(4).tracker
    assert first == []  # the frame at t = 0 is due at 0.05 s
    samples = service.advance(30).tracker
    dt = service.scene.physics.control_dt
    assert samples
    for sample in samples:
        assert sample["available_step"] * dt >= sample["time"] + 0.05 - 1e-9
        assert sample["available_step"] * dt < sample["time"] + 0.05 + dt + 1e-9
    frames = [s["frame"] for s in samples]
    assert frames == list(range(frames[0], frames[0] + len(frames)))
    assert service.tracker.samples_since(samples[-1]["available_step"]) == [samples[-1]]
    service.close()


def test_frames_at_the_camera_rate() -> None:
    service = Service(_scene(mode="ideal"))
    service.start()
    samples = service.advance(100).tracker  # 1 s: ticks 0, 1/30, ..., 1
    times = np.array([s["time"] for s in samples])
    assert len(samples) == 31
    ticks = np.arange(31) / 30.0
    assert np.all(times >= ticks - 1e-12)
    assert np.all(times < ticks + service.scene.physics.physics_dt + 1e-12)
    service.close()


def test_line_slope_is_causal_slope_on_even_ticks() -> None:
    rng = np.random.default_rng(0)
    x = rng.standard_normal((12, 3))
    dt = 1 / 30
    expected = causal_slope(x, dt, 5)[-1]
    np.testing.assert_allclose(line_slope(np.arange(7, 12) * dt, x[7:]), expected, atol=1e-12)
