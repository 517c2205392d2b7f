"""Noise models match their statistics; the ideal tracker samples, marks and differentiates."""

from __future__ import annotations

import numpy as np
import pytest

from catchsim_server.thrower import ThrowDistribution, throw_from_seed, throw_seed
from catchsim_server.tracker.ideal import causal_slope, ideal_track
from catchsim_server.tracker.noise import (
    KINECT_K,
    KINECT_LATERAL_K,
    awgn,
    camera_rotation,
    depth_noise,
    depth_noise_world,
)


def _measured_snr_db(clean: np.ndarray, noisy: np.ndarray) -> np.ndarray:
    return 10 * np.log10(np.mean(clean**2, axis=0) / np.mean((noisy - clean) ** 2, axis=0))


@pytest.mark.parametrize("snr_db", [35.0, 40.0, 45.0])
def test_awgn_hits_the_asked_snr_per_series(snr_db):
    t = np.linspace(0, 3, 20000)
    # three series of very different power: each gets its own noise level
    clean = np.stack([3.5 - t, 0.05 * np.sin(7 * t), 1.5 + 2 * t - 4.9 * t**2 / 3], axis=1)
    noisy = awgn(clean, snr_db, np.random.default_rng(1), axis=0)
    np.testing.assert_allclose(_measured_snr_db(clean, noisy), snr_db, atol=0.5)


def test_awgn_axis_selects_the_time_axis():
    clean = np.stack([np.full(5000, 1.0), np.full(5000, 10.0)])
    noisy = awgn(clean, 20.0, np.random.default_rng(2), axis=1)
    np.testing.assert_allclose(np.std(noisy - clean, axis=1), [0.1, 1.0], rtol=0.05)


@pytest.mark.parametrize("depth", [1.0, 2.5, 4.0])
def test_depth_noise_sigma_follows_the_kinect_model(depth):
    points = np.tile([0.2, -0.1, depth], (40000, 1))
    noisy = depth_noise(points, np.random.default_rng(3))
    error = noisy - points
    np.testing.assert_allclose(np.std(error[:, 2]), KINECT_K * depth**2, rtol=0.1)
    np.testing.assert_allclose(np.std(error[:, :2], axis=0), KINECT_LATERAL_K * depth, rtol=0.1)
    assert abs(np.mean(error[:, 2])) < 3 * KINECT_K * depth**2 / np.sqrt(40000)


def test_depth_noise_constant_term():
    points = np.tile([0.0, 0.0, 2.0], (40000, 1))
    noisy = depth_noise(points, np.random.default_rng(4), sigma0=0.01, k=0.002, lateral_k=0.0)
    np.testing.assert_allclose(np.std(noisy[:, 2] - 2.0), 0.01 + 0.002 * 4, rtol=0.1)
    np.testing.assert_array_equal(noisy[:, :2], 0.0)


def test_camera_rotation_is_a_rotation_looking_at_the_target():
    rotation = camera_rotation([-0.4, -0.6, 1.5], [3.5, 0.0, 1.4])
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    forward = np.array([3.9, 0.6, -0.1]) / np.linalg.norm([3.9, 0.6, -0.1])
    np.testing.assert_allclose(rotation[:, 2], forward, atol=1e-12)
    assert rotation[2, 1] < 0, "camera y points down"


def test_depth_noise_world_is_largest_along_the_line_of_sight():
    camera, target = np.array([0.0, 0.0, 1.0]), np.array([4.0, 0.0, 1.0])
    points = np.tile([4.0, 0.0, 1.0], (40000, 1))
    error = depth_noise_world(points, camera, target, np.random.default_rng(5)) - points
    np.testing.assert_allclose(
        np.std(error, axis=0), [KINECT_K * 16, *[KINECT_LATERAL_K * 4] * 2], rtol=0.1
    )


THROW = throw_from_seed(throw_seed(1, 0), ThrowDistribution())


def test_ideal_track_samples_the_whole_throw_and_marks_the_seen_object():
    samples = ideal_track(THROW, np.random.default_rng(0), rate_hz=100.0, mode="none")
    np.testing.assert_allclose(np.diff(samples.t), 0.01)
    assert samples.t[0] == 0.0 and samples.t[-1] <= THROW.duration < samples.t[-1] + 0.01
    np.testing.assert_array_equal(samples.hand_valid, samples.t <= THROW.phase_a_duration)
    np.testing.assert_array_equal(samples.ball_valid, ~samples.hand_valid)
    assert samples.hand_valid.sum() >= 30
    assert np.isnan(samples.ball[samples.hand_valid]).all()
    assert np.isnan(samples.hand[samples.ball_valid]).all()
    truth, truth_vel = THROW.ball_state(samples.t)
    np.testing.assert_array_equal(samples.position, truth)
    np.testing.assert_array_equal(samples.velocity, truth_vel)
    np.testing.assert_array_equal(samples.step, np.arange(len(samples)))


def test_ideal_track_is_seeded():
    a = ideal_track(THROW, np.random.default_rng(9), mode="snr", snr_db=40.0)
    b = ideal_track(THROW, np.random.default_rng(9), mode="snr", snr_db=40.0)
    c = ideal_track(THROW, np.random.default_rng(10), mode="snr", snr_db=40.0)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.velocity, b.velocity)
    assert not np.array_equal(a.position, c.position)


def test_ideal_track_snr_noise_level_per_object_series():
    rng = np.random.default_rng(11)
    hand_errors, hand_power = [], []
    for _ in range(300):
        s = ideal_track(THROW, rng, mode="snr", snr_db=40.0)
        hand_errors.append(s.hand[s.hand_valid] - s.ball_true[s.hand_valid])
        hand_power = np.mean(s.ball_true[s.hand_valid] ** 2, axis=0)
    measured = 10 * np.log10(hand_power / np.mean(np.concatenate(hand_errors) ** 2, axis=0))
    np.testing.assert_allclose(measured, 40.0, atol=0.5)


def test_depth_mode_fits_velocities_from_noisy_positions():
    samples = ideal_track(THROW, np.random.default_rng(12), mode="depth")
    assert np.isnan(samples.velocity[0]).all()
    error = samples.position - samples.ball_true
    assert 0 < np.std(error) < 0.05
    with pytest.raises(ValueError):
        ideal_track(THROW, np.random.default_rng(0), mode="depth", velocity="noisy_truth")


def test_causal_slope_is_the_derivative_at_the_window_centre():
    dt, window = 0.01, 5
    samples = ideal_track(THROW, np.random.default_rng(0), mode="none", velocity="fit")
    flight = np.flatnonzero(samples.ball_valid)
    full = flight[window - 1 :]
    _, vel_centre = THROW.ball_state(samples.t[full] - (window - 1) / 2 * dt)
    np.testing.assert_allclose(samples.velocity[full], vel_centre, atol=1e-9)
    line = np.outer(np.arange(10) * dt, [1.0, -2.0]) + 3.0
    np.testing.assert_allclose(causal_slope(line, dt, 4)[1:], [[1.0, -2.0]] * 9, atol=1e-9)


def test_depth_noise_world_with_a_precomputed_rotation_is_the_same() -> None:
    position, target = np.array([2.0, -4.0, 1.5]), np.array([2.0, 0.0, 1.3])
    points = np.random.default_rng(0).uniform(-1.0, 4.0, (7, 3))
    plain = depth_noise_world(points, position, target, np.random.default_rng(5))
    cached = depth_noise_world(
        points,
        position,
        target,
        np.random.default_rng(5),
        rotation=camera_rotation(position, target),
    )
    np.testing.assert_array_equal(plain, cached)
