"""solve_ik and step with ee_target over zenoh against the server subprocess."""

from __future__ import annotations

import numpy as np
import pytest
from test_world_ik import forward, reachable_targets  # the same reachable-by-construction targets

from catchsim_client.client import Client
from catchsim_server.scene import load_scene
from catchsim_server.world import World


@pytest.fixture(scope="module")
def kinematics() -> World:
    """A world of the server's scene, for forward kinematics on the test's side."""
    w = World(load_scene("catch_6dof"))
    yield w
    w.close()


@pytest.fixture
def zc(zclient: Client) -> Client:
    zclient.call("release_control")
    zclient.reset(seed=4)
    zclient.set_synchronous(True)
    zclient.start()
    return zclient


def test_reachable_targets_within_a_millimetre_and_unreachable_ones_reported(
    zc: Client, kinematics: World
) -> None:
    targets = reachable_targets(kinematics, 30, seed=21)
    lower, upper = np.array(zc.info()["joint_lower"]), np.array(zc.info()["joint_upper"])
    for target in targets:
        (result,) = zc.call("solve_ik", targets=[target.tolist()])["results"]
        assert result["reachable"] and result["residual"] <= 1e-3, (target, result)
        q = np.array(result["positions"])
        assert np.all(q >= lower) and np.all(q <= upper)
        assert np.linalg.norm(forward(kinematics, q) - target) <= 1e-3
    far = zc.call("solve_ik", targets=[[3.0, 0.0, 1.0]])["results"][0]
    assert far["reachable"] is False
    assert far["residual"] > 1.0
    q = far["positions"]
    assert np.linalg.norm(forward(kinematics, q) - [3.0, 0.0, 1.0]) == pytest.approx(
        far["residual"], abs=1e-9
    )


def test_several_targets_give_results_in_order(zc: Client, kinematics: World) -> None:
    targets = reachable_targets(kinematics, 8, seed=22).tolist()
    targets.insert(3, [0.0, 3.0, 1.0])
    reply = zc.call("solve_ik", targets=targets)
    assert reply["joint_handles"] == zc.joint_handles
    results = reply["results"]
    assert len(results) == len(targets)
    assert [r["reachable"] for r in results] == [i != 3 for i in range(len(targets))]
    for target, result in zip(targets, results, strict=True):
        reached = forward(kinematics, result["positions"])
        assert np.linalg.norm(reached - target) == pytest.approx(result["residual"], abs=1e-9)


def test_solving_changes_nothing_bit_for_bit(zc: Client) -> None:
    def run(solve: bool) -> list[dict]:
        zc.reset(seed=6)
        zc.start()
        zc.call("throw")
        replies = [zc.step(n=15, positions=[0.2, -0.1, -1.0, 0.1, -0.3, 0.0])]
        if solve:
            before = zc.joint_state()
            zc.call(
                "solve_ik",
                targets=[[0.4, 0.1, 1.0], [3.0, 0.0, 1.0], [0.3, -0.2, 0.9]],
                approach=[-1.0, 0.0, 0.0],
            )
            assert zc.joint_state() == before
        replies.append(zc.step(n=40))
        replies.append(zc.call("get_ground_truth"))
        return replies

    assert run(solve=True) == run(solve=False)


def test_step_with_ee_target_drives_the_catch_zone_onto_the_target(
    zc: Client, kinematics: World
) -> None:
    start = np.array(zc.step()["ee_position"])
    for seed, target in enumerate(reachable_targets(kinematics, 3, seed=23)):
        zc.reset(seed=seed)
        zc.start()
        position = np.array(zc.step()["ee_position"])
        np.testing.assert_allclose(position, start)  # every reset starts at home
        distances = [np.linalg.norm(position - target)]
        for _ in range(60):
            reply = zc.call("step", n=5, ee_target={"position": target.tolist()})
            assert reply["ik"]["reachable"], reply["ik"]
            distances.append(np.linalg.norm(np.array(reply["ee_position"]) - target))
        assert distances[10] < distances[0]
        assert distances[-1] <= 2e-3, distances[-10:]


def test_step_with_an_unreachable_ee_target_applies_the_closest_posture(zc: Client) -> None:
    target = [3.0, 0.0, 1.2]
    first = zc.call("step", n=1, ee_target={"position": target})
    assert first["ik"]["reachable"] is False
    for _ in range(40):
        reply = zc.call("step", n=5, ee_target={"position": target})
    assert reply["ik"]["reachable"] is False
    reached = np.linalg.norm(np.array(reply["ee_position"]) - target)
    assert reached == pytest.approx(reply["ik"]["residual"], abs=5e-3)
    assert reached < np.linalg.norm(np.array(first["ee_position"]) - target)


def test_plain_steps_carry_ee_position_and_no_ik(zc: Client, kinematics: World) -> None:
    reply = zc.step(n=2)
    assert reply["ik"] is None
    np.testing.assert_allclose(
        reply["ee_position"], forward(kinematics, reply["joints"]["positions"]), atol=1e-9
    )
