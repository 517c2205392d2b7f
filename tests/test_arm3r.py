import numpy as np
import pytest

from catchsim_client.control.arm3r import Arm3R

ARM = Arm3R()


def random_postures(n, seed=0):
    return np.random.default_rng(seed).uniform(ARM.q_min, ARM.q_max, size=(n, 3))


def test_zero_posture_points_at_the_thrower():
    np.testing.assert_allclose(ARM.forward(np.zeros(3)), [0.6, 0.0, 1.1])
    np.testing.assert_allclose(ARM.shoulder, [0.0, 0.0, 1.1])


@pytest.mark.parametrize("q", random_postures(20))
def test_jacobian_matches_finite_differences(q):
    h = 1e-6
    numeric = np.stack(
        [(ARM.forward(q + h * e) - ARM.forward(q - h * e)) / (2 * h) for e in np.eye(3)], axis=-1
    )
    np.testing.assert_allclose(ARM.jacobian(q), numeric, atol=1e-8)


@pytest.mark.parametrize("q", random_postures(20, seed=1))
def test_closed_form_inverse_inverts_the_jacobian(q):
    jac = ARM.jacobian(q)
    assert abs(ARM.jacobian_det(q) - np.linalg.det(jac)) < 1e-12
    np.testing.assert_allclose(ARM.jacobian_inverse(q) @ jac, np.eye(3), atol=1e-8)
    np.testing.assert_allclose(jac @ ARM.jacobian_inverse(q), np.eye(3), atol=1e-8)


def test_manipulability_is_yoshikawas_measure():
    q = random_postures(50, seed=2)
    jac = ARM.jacobian(q)
    yoshikawa = np.sqrt(np.abs(np.linalg.det(jac @ np.swapaxes(jac, -1, -2))))
    np.testing.assert_allclose(ARM.manipulability(q), yoshikawa, atol=1e-12)


def test_best_manipulability_posture():
    q = ARM.best_manipulability_posture()
    # For l2 = l3 the maximum of sin q3 (cos q2 + cos(q2 + q3)) within 0 <= q2 has
    # q2 = -q3 / 2 = atan(1 / sqrt(2)).
    expected = np.array([0.0, np.arctan(1 / np.sqrt(2)), -2 * np.arctan(1 / np.sqrt(2))])
    np.testing.assert_allclose(q, expected, atol=1e-5)
    assert ARM.within_limits(q)
    assert np.all(ARM.manipulability(random_postures(2000, seed=3)) <= ARM.manipulability(q))


def test_inverse_kinematics_round_trip():
    q = random_postures(500, seed=4)
    p = ARM.forward(q)
    sols = ARM.inverse_kinematics(p)
    np.testing.assert_allclose(ARM.forward(sols), np.repeat(p[:, None], 4, axis=1), atol=1e-12)
    error = np.abs(np.angle(np.exp(1j * (sols - q[:, None]))))
    # Joint 1 is undefined for points on the shoulder's vertical; none are drawn here.
    assert np.all(np.min(np.max(error, axis=-1), axis=-1) < 1e-9)
    assert np.all(ARM.is_reachable(p))


def test_reachability_respects_reach_and_limits():
    s = ARM.shoulder
    assert not ARM.is_reachable(s + [0.61, 0.0, 0.0])
    assert ARM.is_reachable(s + [0.59, 0.0, 0.0])
    # In front and well below the shoulder needs q2 < 0 (the elbow-down solution has
    # q2 = -21.6 deg).
    assert not ARM.is_reachable(s + [0.2, 0.0, -0.4])
    # Behind the shoulder, leaning back over the vertical: q1 = 0, q2 = 131.8 deg.
    assert ARM.is_reachable(s + [-0.4, 0.0, 0.0])
    # Behind and low would need q2 beyond 150 deg or q1 beyond 105 deg.
    assert not ARM.is_reachable(s + [-0.4, 0.0, -0.3])


def test_clip_and_limits():
    q = np.array([2.0, -0.1, 3.5])
    assert not ARM.within_limits(q)
    clipped = ARM.clip(q)
    assert ARM.within_limits(clipped)
    np.testing.assert_allclose(clipped, [np.deg2rad(105), 0.0, np.pi])
