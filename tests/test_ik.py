import numpy as np
import pytest

from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.ik import ik_step, joint_velocity, scale_joint_velocity

ARM = Arm3R()
DT = 0.01


@pytest.mark.parametrize("gain", [1e-3, 1.0, 1e3])
@pytest.mark.parametrize("qdot_max", [3.0, np.array([1.0, 2.0, 4.0])])
def test_scaling_keeps_direction_and_saturates_the_fastest_joint(gain, qdot_max):
    qdot = gain * np.array([0.3, -1.2, 0.7])
    scaled = scale_joint_velocity(qdot, qdot_max)
    assert np.max(np.abs(scaled) / qdot_max) == pytest.approx(1.0)
    assert np.all(np.abs(scaled) <= qdot_max * (1 + 1e-12))
    np.testing.assert_allclose(np.cross(scaled, qdot), 0.0, atol=1e-9 * np.linalg.norm(qdot))
    assert scaled @ qdot > 0


def test_scaling_zero_velocity_stays_zero():
    np.testing.assert_array_equal(scale_joint_velocity(np.zeros(3), 3.0), np.zeros(3))


def front_targets(n, seed=0):
    rng = np.random.default_rng(seed)
    p = ARM.shoulder + rng.uniform([0.0, -0.6, -0.6], [0.6, 0.6, 0.6], size=(20 * n, 3))
    return p[ARM.is_reachable(p)][:n]


@pytest.mark.parametrize("target", front_targets(40))
def test_ik_converges_within_limits_and_speeds(target):
    q = ARM.best_manipulability_posture()
    for _ in range(300):
        q_next = ik_step(ARM, q, target, DT)
        assert ARM.within_limits(q_next)
        assert np.all(np.abs(q_next - q) <= np.asarray(ARM.qdot_max) * DT * (1 + 1e-9))
        if np.array_equal(q_next, q):
            break
        q = q_next
    assert np.linalg.norm(ARM.forward(q) - target) < 2e-3


def test_ik_step_does_not_overshoot_a_near_target():
    q = ARM.best_manipulability_posture()
    target = ARM.forward(q) + np.array([0.004, -0.003, 0.002])
    q_next = ik_step(ARM, q, target, DT)
    # A full-speed step would move the hand by centimetres; the capped one lands on it.
    assert np.linalg.norm(ARM.forward(q_next) - target) < 1e-4


def test_ik_step_stands_still_within_tolerance():
    q = ARM.best_manipulability_posture()
    target = ARM.forward(q) + np.array([0.001, 0.0, 0.0])
    np.testing.assert_array_equal(ik_step(ARM, q, target, DT), q)


@pytest.mark.parametrize("q", [np.zeros(3), np.array([0.0, np.pi / 2, 0.0])])
def test_singular_postures_give_finite_bounded_steps(q):
    assert ARM.manipulability(q) < 1e-12
    target = ARM.shoulder + np.array([0.3, 0.1, 0.2])
    assert np.all(np.isfinite(joint_velocity(ARM, q, target - ARM.forward(q))))
    q_next = ik_step(ARM, q, target, DT)
    assert np.all(np.isfinite(q_next))
    assert np.linalg.norm(ARM.forward(q_next) - target) < np.linalg.norm(ARM.forward(q) - target)
