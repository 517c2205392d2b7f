"""Noise models match their statistics; the ideal tracker samples, marks and differentiates."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from catchsim_server.thrower import (
    ReleaseState,
    Throw,
    ThrowDistribution,
    throw_from_seed,
    throw_seed,
)
from catchsim_server.tracker.ideal import causal_slope, ideal_track
from catchsim_server.tracker.noise import (
    KINECT_K,
    KINECT_LATERAL_K,
    RunningSnrSigma,
    awgn,
    camera_rotation,
    depth_noise,
    depth_noise_world,
    snr_sigma,
)

ORIGIN_SHIFT = np.array([10.0, 10.0, 10.0])
"""m: the world origin moved by 10 m along every axis."""


def _power(clean: np.ndarray, power: str) -> np.ndarray:
    """Per-series power by the definition, not by the code under test."""
    if power == "variation":
        return np.mean((clean - np.mean(clean, axis=0)) ** 2, axis=0)
    return np.mean(clean**2, axis=0)


def _snr_db(clean: np.ndarray, noisy: np.ndarray, power: str) -> np.ndarray:
    return 10 * np.log10(_power(clean, power) / np.mean((noisy - clean) ** 2, axis=0))


@pytest.mark.parametrize("power", ["variation", "measured"])
@pytest.mark.parametrize("snr_db", [35.0, 40.0, 45.0])
def test_awgn_hits_the_asked_snr_per_series(snr_db, power):
    t = np.linspace(0, 3, 20000)
    # three series of very different power: each gets its own noise level
    clean = np.stack([3.5 - t, 0.05 * np.sin(7 * t), 1.5 + 2 * t - 4.9 * t**2 / 3], axis=1)
    noisy = awgn(clean, snr_db, np.random.default_rng(1), axis=0, power=power)
    np.testing.assert_allclose(_snr_db(clean, noisy, power), snr_db, atol=0.5)


def test_awgn_axis_selects_the_time_axis():
    clean = np.stack([np.full(5000, 1.0), np.full(5000, 10.0)])
    noisy = awgn(clean, 20.0, np.random.default_rng(2), axis=1, power="measured")
    np.testing.assert_allclose(np.std(noisy - clean, axis=1), [0.1, 1.0], rtol=0.05)
    swing = clean * np.where(np.arange(5000) % 2, 1.0, -1.0)  # variance 1 and 100
    noisy = awgn(swing, 20.0, np.random.default_rng(2), axis=1)
    np.testing.assert_allclose(np.std(noisy - swing, axis=1), [0.1, 1.0], rtol=0.05)


def test_an_unknown_power_rule_is_refused():
    with pytest.raises(ValueError, match="variation"):
        snr_sigma(np.ones((4, 3)), 40.0, power="peak")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="variation"):
        RunningSnrSigma(40.0, "peak")  # type: ignore[arg-type]


def test_moving_the_origin_leaves_variation_noise_alone_and_changes_measured():
    t = np.arange(60) / 100.0
    clean = np.stack([3.5 - 0.3 * t, 0.02 * t, 1.2 + t**2], axis=1)
    moved = clean + ORIGIN_SHIFT
    sigma = snr_sigma(clean, 40.0)
    np.testing.assert_allclose(snr_sigma(moved, 40.0), sigma, rtol=1e-9)
    np.testing.assert_allclose(sigma[0] ** 2, _power(clean, "variation") / 1e4, rtol=1e-12)
    noise = awgn(clean, 40.0, np.random.default_rng(7)) - clean
    np.testing.assert_allclose(
        awgn(moved, 40.0, np.random.default_rng(7)) - moved, noise, rtol=1e-6, atol=1e-12
    )
    # the dissertation's rule: 10 m out every axis is noisier, y (near zero) over 1000 times
    measured = snr_sigma(clean, 40.0, power="measured")[0]
    assert np.all(snr_sigma(moved, 40.0, power="measured")[0] > 2 * measured)


def test_running_snr_sigma_is_the_prefix_power_and_ignores_the_origin():
    t = np.arange(40) / 30.0
    clean = np.stack([3.5 - 2 * t, 0.1 * np.sin(3 * t), 1.5 + 2 * t - 4.9 * t**2], axis=1)
    for power in ("variation", "measured"):
        here, there = RunningSnrSigma(40.0, power), RunningSnrSigma(40.0, power)
        near = np.array([here.update(x) for x in clean])
        far = np.array([there.update(x) for x in clean + ORIGIN_SHIFT])
        prefix = [np.sqrt(_power(clean[: k + 1], power) / 1e4) for k in range(len(clean))]
        np.testing.assert_allclose(near, prefix, rtol=1e-9, atol=1e-15)
        if power == "variation":
            np.testing.assert_allclose(far, near, rtol=1e-7, atol=1e-15)
        else:
            assert np.all(far > 2 * near)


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


def _moved(throw: Throw, offset: np.ndarray) -> Throw:
    """``throw`` in a world whose origin is ``-offset`` away: every position plus ``offset``."""
    coefficients = throw.hand_coefficients.copy()
    coefficients[0] += offset
    return replace(
        throw,
        release=ReleaseState(throw.release.position + offset, throw.release.velocity),
        wind_up_position=throw.wind_up_position + offset,
        landing_point=throw.landing_point + offset,
        aim_point=throw.aim_point + offset,
        hand_coefficients=coefficients,
    )


@pytest.mark.parametrize("velocity", ["fit", "noisy_truth"])
def test_moving_the_world_origin_leaves_the_trackers_noise_unchanged(velocity):
    """Per-axis sigma of the hand and ball series and the noise itself (same seed) do not
    depend on where the origin is under the default power; under "measured" they do."""
    moved = _moved(THROW, ORIGIN_SHIFT)
    rest = 4 if velocity == "fit" else 0
    kw = {"mode": "snr", "snr_db": 40.0, "velocity": velocity, "rest_samples": rest}
    near = ideal_track(THROW, np.random.default_rng(3), **kw)
    far = ideal_track(moved, np.random.default_rng(3), **kw)
    np.testing.assert_allclose(far.ball_true, near.ball_true + ORIGIN_SHIFT, atol=1e-12)
    for seen in (near.hand_valid, near.ball_valid):
        np.testing.assert_allclose(
            snr_sigma(far.ball_true[seen], 40.0), snr_sigma(near.ball_true[seen], 40.0), rtol=1e-9
        )
    noise = near.position - near.ball_true
    assert 0 < np.std(noise) < 0.01
    np.testing.assert_allclose(far.position - far.ball_true, noise, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(far.velocity, near.velocity, rtol=1e-6, atol=1e-9)
    old = {**kw, "power": "measured"}
    near_m = ideal_track(THROW, np.random.default_rng(3), **old)
    far_m = ideal_track(moved, np.random.default_rng(3), **old)
    hand = near.hand_valid
    ratio = np.std(far_m.hand[hand] - far_m.ball_true[hand], axis=0) / np.std(
        near_m.hand[hand] - near_m.ball_true[hand], axis=0
    )
    assert np.all(ratio > 2)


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


@pytest.mark.parametrize("power", ["variation", "measured"])
def test_ideal_track_snr_noise_level_per_object_series(power):
    rng = np.random.default_rng(11)
    for seen in ("hand_valid", "ball_valid"):
        errors = []
        for _ in range(300):
            s = ideal_track(THROW, rng, mode="snr", snr_db=40.0, power=power)
            mask = getattr(s, seen)
            errors.append(s.position[mask] - s.ball_true[mask])
        signal = _power(s.ball_true[mask], power)
        snr = 10 * np.log10(signal / np.mean(np.concatenate(errors) ** 2, axis=0))
        np.testing.assert_allclose(snr, 40.0, atol=0.5)


def test_rest_samples_give_the_first_phase_a_sample_a_full_fit():
    window = 5
    samples = ideal_track(
        THROW, np.random.default_rng(4), velocity="fit", window=window, rest_samples=window - 1
    )
    assert np.isfinite(samples.velocity).all()
    np.testing.assert_allclose(
        samples.velocity[window - 1 :],
        causal_slope(samples.position, 0.01, window)[window - 1 :],
        atol=1e-9,
    )
    # the hand starts from rest, so the first fit, over the rest and one sample, is near zero
    assert np.linalg.norm(samples.velocity[0]) < 0.2
    with pytest.raises(ValueError, match="rest_samples"):
        ideal_track(THROW, np.random.default_rng(0), velocity="noisy_truth", rest_samples=4)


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
