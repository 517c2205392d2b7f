"""World.solve_ik in process: accuracy over reachable targets, limits, unreachable targets,
the approach axis, and that solving leaves the simulation as it was."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from catchsim_server.scene import load_scene
from catchsim_server.world import World


@pytest.fixture(scope="module")
def world() -> World:
    w = World(load_scene("catch_6dof"))
    yield w
    w.close()


def forward(world: World, q) -> np.ndarray:
    """Catch-zone centre at posture ``q`` (rad, any sequence; leaves the robot at ``q``)."""
    world.reset_joints(np.asarray(q, dtype=float))
    return world.catch_point()


def reachable_targets(world: World, n: int, seed: int) -> np.ndarray:
    """Catch-zone centres of random in-limit postures in front of the arm, shape (n, 3)."""
    rng = np.random.default_rng(seed)
    lim = world.limits
    out = []
    while len(out) < n:
        p = forward(world, rng.uniform(lim.lower, lim.upper))
        if p[0] > 0.1 and p[2] > 0.3:
            out.append(p)
    world.reset()
    return np.array(out)


def test_reachable_targets_are_solved_within_a_millimetre_inside_the_limits(world: World):
    targets = reachable_targets(world, 60, seed=11)
    lim = world.limits
    for target in targets:
        (solution,) = world.solve_ik(target[None])
        assert solution.reachable, (target, solution)
        assert solution.residual <= 1e-3
        assert np.all(solution.positions >= lim.lower) and np.all(solution.positions <= lim.upper)
        # the reported residual is the forward kinematics of the reported positions
        reached = forward(world, solution.positions)
        assert np.linalg.norm(reached - target) == pytest.approx(solution.residual, abs=1e-9)
    world.reset()


def test_a_path_is_solved_in_order_each_seeded_with_the_one_before(world: World):
    targets = reachable_targets(world, 20, seed=12)
    solutions = world.solve_ik(targets)
    assert len(solutions) == len(targets)
    for target, solution in zip(targets, solutions, strict=True):
        assert np.linalg.norm(forward(world, solution.positions) - target) <= 1e-3
    world.reset()
    # seeding the second target with the first one's solution gives the same answer
    second = world.solve_ik(targets[1:2], seed=solutions[0].positions)[0]
    np.testing.assert_array_equal(second.positions, solutions[1].positions)


def test_an_unreachable_target_is_reported_with_its_residual(world: World):
    target = np.array([3.0, 0.0, 1.0])
    (solution,) = world.solve_ik(target[None])
    assert not solution.reachable
    base = np.array(world.scene.robot.base_position)
    # the arm reaches well under a metre: the best posture is still metres away
    assert solution.residual > np.linalg.norm(target - base) - 1.0
    reached = forward(world, solution.positions)
    assert np.linalg.norm(reached - target) == pytest.approx(solution.residual, abs=1e-9)
    world.reset()


def test_the_approach_turns_the_tool_axis_and_keeps_the_position(world: World):
    targets = reachable_targets(world, 20, seed=13)
    approach = np.array([-1.0, 0.0, -0.3])
    plain = world.solve_ik(targets, approach=None)
    turned = world.solve_ik(targets, approach=approach)
    assert all(s.approach_angle is None for s in plain)
    for solution in turned:
        assert solution.residual <= 1e-3
    angles = np.array([s.approach_angle for s in turned])
    # a 6-DOF arm has a spare degree of freedom for the axis at most of these targets
    assert np.median(angles) < 1e-3
    world.reset()


def full_state(world: World) -> list:
    cid = world.client_id
    indices = list(range(pb.getNumJoints(world.robot, physicsClientId=cid)))
    joints = pb.getJointStates(world.robot, indices, physicsClientId=cid)
    links = [
        pb.getLinkState(
            world.robot, j, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=cid
        )
        for j in indices
    ]
    ball = [v.tolist() for v in world.pose(world.ball.handle) + world.velocity(world.ball.handle)]
    return [joints, links, ball]


def test_solving_changes_no_joint_state_link_pose_or_later_step(world: World):
    def run(solve: bool) -> list:
        world.rebuild()
        world.reset()
        world.set_velocity(world.ball.handle, np.array([-1.0, 0.0, 2.0]), np.zeros(3))
        world.set_joint_targets(world.home + 0.3, None)
        for _ in range(40):
            world.step()
        before = full_state(world)
        if solve:
            world.solve_ik(np.array([[0.4, 0.1, 1.0], [3.0, 0.0, 1.0]]), approach=np.ones(3))
            assert full_state(world) == before
        for _ in range(40):
            world.step()
        return full_state(world)

    assert run(solve=True) == run(solve=False)
