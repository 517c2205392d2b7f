"""World physics in process: ballistic exactness, joint limits, handles, drag."""

from __future__ import annotations

import numpy as np
import pytest

from catchsim_server.constants import G
from catchsim_server.scene import load_scene
from catchsim_server.world import World


@pytest.fixture(scope="module")
def world() -> World:
    w = World(load_scene("catch_6dof"))
    yield w
    w.close()


def test_ball_follows_the_parabola_at_every_physics_step(world: World) -> None:
    world.rebuild()
    ball = world.ball.handle
    # away from the robot so nothing but gravity acts for 1.2 s
    p0 = np.array([3.5, 1.0, 1.5])
    v0 = np.array([1.5, 0.4, 5.5])
    world.set_pose(ball, p0, np.array([0.0, 0.0, 0.0, 1.0]))
    world.set_velocity(ball, v0, np.zeros(3))
    worst = 0.0
    steps = int(round(1.2 / world.dt))
    for n in range(1, steps + 1):
        world.step()
        t = n * world.dt
        expected = p0 + v0 * t + np.array([0.0, 0.0, -G * t * t / 2])
        worst = max(worst, float(np.abs(world.pose(ball)[0] - expected).max()))
        assert worst < 1e-6, f"step {n}: off the parabola by {worst} m"
    v_expected = v0 + np.array([0.0, 0.0, -G * steps * world.dt])
    np.testing.assert_allclose(world.velocity(ball)[0], v_expected, atol=1e-9)


def test_plain_semi_implicit_euler_would_miss(world: World) -> None:
    """The half-step offset matters: without it the ball drifts by g t dt / 2."""
    import pybullet as pb

    world.rebuild()
    ball = world.ball
    p0 = np.array([3.5, 0.0, 1.5])
    pb.resetBasePositionAndOrientation(
        ball.body, p0.tolist(), [0, 0, 0, 1], physicsClientId=world.client_id
    )
    pb.resetBaseVelocity(ball.body, [1.0, 0.0, 5.0], [0, 0, 0], physicsClientId=world.client_id)
    steps = int(round(1.0 / world.dt))
    for _ in range(steps):
        world.step()
    drift = abs(world.pose(ball.handle)[0][2] - (1.5 + 5.0 - G / 2))
    assert drift == pytest.approx(G * 1.0 * world.dt / 2, rel=0.05)


def test_joint_targets_are_clipped_to_limits(world: World) -> None:
    world.rebuild()
    world.reset()
    upper = world.limits.upper.copy()
    world.set_joint_targets(upper + 5.0, None)
    for _ in range(2000):
        world.step()
    q, _ = world.joint_state()
    assert np.all(q <= upper + 1e-3)


def test_handles_are_stable_across_rebuilds(world: World) -> None:
    before = [(o.name, o.handle, o.type) for o in world.objects()]
    world.rebuild()
    assert [(o.name, o.handle, o.type) for o in world.objects()] == before
    assert world.object_by_name("ball").type == "body"
    assert {"ball", "floor", "hand", "end_effector", "joint1"} <= {n for n, _, _ in before}


def test_drag_slows_the_ball_when_enabled() -> None:
    scene = load_scene("catch_6dof")
    dragged = scene.model_copy(
        update={
            "ball": scene.ball.model_copy(
                update={"drag": scene.ball.drag.model_copy(update={"enabled": True})}
            )
        }
    )
    w = World(dragged)
    try:
        ball = w.ball.handle
        w.set_pose(ball, np.array([3.5, 0, 1.5]), np.array([0, 0, 0, 1.0]))
        w.set_velocity(ball, np.array([-6.0, 0, 3.0]), np.zeros(3))
        for _ in range(200):
            w.step()
        assert w.pose(ball)[0][0] > 3.5 - 6.0 * 200 * w.dt + 1e-3
    finally:
        w.close()


def test_ball_passes_through_the_arm_when_collisions_are_off() -> None:
    for collide, passes in ((True, False), (False, True)):
        scene = load_scene("catch_3r")
        scene = scene.model_copy(
            update={"ball": scene.ball.model_copy(update={"collide_with_robot": collide})}
        )
        w = World(scene)
        try:
            w.reset()
            ball = w.ball.handle
            # straight through the upper arm at the home posture, gravity compensated
            target = np.array([0.12, 0.0, 1.18])
            start = target + np.array([1.0, 0.0, 0.0])
            t = 0.25
            w.set_pose(ball, start, np.array([0, 0, 0, 1.0]))
            w.set_velocity(ball, (target - start) / t + [0, 0, G * t / 2], np.zeros(3))
            steps = int(round(2 * t / w.dt))
            for _ in range(steps):
                w.step()
            free_x = start[0] - 1.0 / t * steps * w.dt
            assert (abs(w.pose(ball)[0][0] - free_x) < 1e-6) == passes
        finally:
            w.close()
