"""The thrower: quintic boundary conditions, throw ranges, flight, seeded determinism."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from catchsim_server.constants import G
from catchsim_server.thrower import (
    ReleaseState,
    ThrowDistribution,
    ballistic,
    quintic_coefficients,
    sample_throw,
    sample_throws,
    throw_from_release,
    throw_from_seed,
    throw_seed,
)

DIST = ThrowDistribution()


@pytest.fixture(scope="module")
def throws():
    return sample_throws(400, seed=7, dist=DIST)


def test_quintic_meets_all_six_boundary_conditions():
    rng = np.random.default_rng(0)
    p0, v0, a0, p1, v1, a1 = rng.normal(size=(6, 3))
    c = quintic_coefficients(p0, v0, a0, p1, v1, a1, 0.6)
    for t, p, v, a in ((0.0, p0, v0, a0), (0.6, p1, v1, a1)):
        powers = t ** np.arange(6)
        np.testing.assert_allclose(powers @ c, p, atol=1e-12)
        np.testing.assert_allclose((np.arange(1, 6) * powers[:5]) @ c[1:], v, atol=1e-12)
        acc = (np.arange(2, 6) * np.arange(1, 5) * powers[:4]) @ c[2:]
        np.testing.assert_allclose(acc, a, atol=1e-10)


def test_hand_starts_at_rest_and_ends_at_the_release_state(throws):
    for throw in throws[:20]:
        pos, vel, acc = throw.hand_state([0.0, throw.phase_a_duration])
        np.testing.assert_allclose(pos[0], throw.wind_up_position, atol=1e-12)
        np.testing.assert_allclose(vel[0], 0.0, atol=1e-12)
        np.testing.assert_allclose(acc[0], 0.0, atol=1e-12)
        np.testing.assert_allclose(pos[1], throw.release.position, atol=1e-9)
        np.testing.assert_allclose(vel[1], throw.release.velocity, atol=1e-9)
        np.testing.assert_allclose(acc[1], 0.0, atol=1e-7)


def test_hand_velocity_is_the_derivative_of_its_position(throws):
    throw = throws[0]
    t = np.linspace(0.01, throw.phase_a_duration - 0.01, 50)
    h = 1e-6
    pos_plus, vel, _ = throw.hand_state(t + h)
    pos_minus, _, _ = throw.hand_state(t - h)
    _, vel, _ = throw.hand_state(t)
    np.testing.assert_allclose((pos_plus - pos_minus) / (2 * h), vel, atol=1e-5)


def test_sampled_throws_respect_the_ranges(throws):
    release = np.array([t.release.position for t in throws])
    speed = np.array([np.linalg.norm(t.release.velocity) for t in throws])
    flight = np.array([t.flight_time for t in throws])
    duration = np.array([t.phase_a_duration for t in throws])
    distance = np.hypot(release[:, 0], release[:, 1])
    assert np.all((speed >= 4.0) & (speed <= 7.0))
    assert np.all((flight >= 0.5) & (flight <= 1.2))
    assert np.all((distance >= 3.0) & (distance <= 4.0))
    assert np.all(release[:, 0] > 0) and np.all(np.abs(release[:, 1]) <= 0.5)
    assert np.all((release[:, 2] >= 1.2) & (release[:, 2] <= 1.9))
    assert np.all((duration >= 0.4) & (duration <= 0.7))
    assert np.all(np.array([t.release.velocity[0] for t in throws]) < 0), "thrown toward -x"
    # the speed distribution spans the range and is not piled up at one end
    assert speed.min() < 4.8 and speed.max() > 6.8
    assert 0.3 < np.mean(speed > 5.5) < 0.8


def test_flight_passes_through_the_aim_point_and_lands_on_the_floor(throws):
    for throw in throws[:50]:
        p0, v0 = throw.release.position, throw.release.velocity
        reach = np.hypot(*(throw.aim_point - p0)[:2])
        t_aim = reach / np.hypot(*v0[:2])
        pos, _ = ballistic(p0, v0, t_aim)
        np.testing.assert_allclose(pos, throw.aim_point, atol=1e-9)
        landing, _ = throw.ball_state(throw.duration)
        np.testing.assert_allclose(landing, throw.landing_point, atol=1e-9)
        assert abs(throw.landing_point[2]) < 1e-12
        before, _ = throw.ball_state(throw.duration - 1e-3)
        assert before[2] > 0


def test_outside_fraction_is_respected(throws):
    inside = np.array([t.inside_aim for t in throws])
    assert abs(np.mean(~inside) - DIST.outside_fraction) < 0.07
    center = np.array(DIST.aim_center)
    r = np.array([np.linalg.norm(t.aim_point - center) for t in throws])
    assert np.all(r[inside] <= DIST.aim_radius + 1e-12)
    assert np.all((r[~inside] >= DIST.aim_radius) & (r[~inside] <= DIST.outside_radius + 1e-12))


def test_ball_rides_in_the_hand_then_follows_the_parabola(throws):
    throw = throws[3]
    t1 = throw.phase_a_duration
    t = np.linspace(0, t1, 30)
    np.testing.assert_array_equal(throw.ball_state(t)[0], throw.hand_state(t)[0])
    tau = np.linspace(1e-3, throw.flight_time, 30)
    pos, vel = throw.ball_state(t1 + tau)
    p0, v0 = throw.release.position, throw.release.velocity
    np.testing.assert_allclose(pos[:, 2], p0[2] + v0[2] * tau - G * tau**2 / 2, atol=1e-12)
    np.testing.assert_allclose(vel[:, 0], v0[0], atol=1e-12)
    rest_pos, rest_vel = throw.ball_state(throw.duration + 0.5)
    np.testing.assert_allclose(rest_pos, throw.landing_point)
    np.testing.assert_array_equal(rest_vel, 0.0)


def test_same_seed_same_throw_and_index_independent_of_n():
    short = sample_throws(3, seed=11, dist=DIST)
    long = sample_throws(6, seed=11, dist=DIST)
    other = sample_throws(3, seed=12, dist=DIST)
    for a, b, c in zip(short, long, other, strict=False):
        np.testing.assert_array_equal(a.release.as_array(), b.release.as_array())
        np.testing.assert_array_equal(a.hand_coefficients, b.hand_coefficients)
        assert a.seed == b.seed == throw_seed(11, short.index(a))
        assert not np.array_equal(a.release.as_array(), c.release.as_array())
    again = throw_from_seed(short[1].seed, DIST)
    np.testing.assert_array_equal(again.hand_coefficients, short[1].hand_coefficients)


def test_sample_throw_is_reproducible_from_its_reported_seed():
    throw = sample_throw(np.random.default_rng(5), DIST)
    again = sample_throw(np.random.default_rng(5), DIST)
    np.testing.assert_array_equal(throw.release.as_array(), again.release.as_array())
    replay = throw_from_seed(throw.seed, DIST)
    np.testing.assert_array_equal(replay.release.as_array(), throw.release.as_array())


def test_explicit_release_builds_a_hand_motion_ending_there():
    release = ReleaseState([3.5, 0.1, 1.5], [-5.0, -0.1, 2.0])
    throw = throw_from_release(release, DIST)
    pos, vel, _ = throw.hand_state(throw.phase_a_duration)
    np.testing.assert_allclose(pos, release.position, atol=1e-9)
    np.testing.assert_allclose(vel, release.velocity, atol=1e-9)
    assert throw.seed is None
    z, vz = 1.5, 2.0
    assert throw.flight_time == pytest.approx((vz + np.sqrt(vz**2 + 2 * G * z)) / G)
    center = np.array(DIST.aim_center)
    t = np.linspace(0, throw.flight_time, 20001)
    path, _ = ballistic(release.position, release.velocity, t)
    nearest = path[np.argmin(np.linalg.norm(path - center, axis=1))]
    np.testing.assert_allclose(throw.aim_point, nearest, atol=1e-3)
    repeat = throw_from_release(release, DIST)
    np.testing.assert_array_equal(repeat.hand_coefficients, throw.hand_coefficients)


def test_distribution_from_a_plain_dict_and_validation():
    dist = ThrowDistribution.model_validate({"speed": [5, 6], "outside_fraction": 0.0})
    assert dist.speed == (5.0, 6.0)
    assert all(t.inside_aim for t in sample_throws(20, 0, dist))
    with pytest.raises(ValidationError):
        ThrowDistribution.model_validate({"speeds": [5, 6]})
    with pytest.raises(ValidationError):
        ThrowDistribution(speed=(7.0, 4.0))
    with pytest.raises(ValidationError):
        ThrowDistribution(outside_fraction=1.5)
    with pytest.raises(ValidationError):
        ThrowDistribution(aim_radius=0.5, outside_radius=0.4)


def test_infeasible_distribution_raises():
    dist = ThrowDistribution(speed=(1.0, 1.5), max_attempts=200)
    with pytest.raises(RuntimeError, match="infeasible"):
        throw_from_seed(0, dist)
