"""The fused estimator: consistency, agreement of its two forms, limits, the strategy."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from catchsim_client.cli import main
from catchsim_client.control.strategies import (
    AnticipationStrategy,
    FusedStrategy,
    Observations,
)
from catchsim_client.predictors.classical import fit_parabola
from catchsim_client.predictors.fused import (
    CameraNoise,
    FixedNoise,
    FusedFilter,
    Gaussian,
    SnrNoise,
    fused_posterior,
    prior_gate,
    residual_covariance,
    timing_covariance,
)
from catchsim_client.predictors.parabola import Parabola
from catchsim_server.constants import G

RATE = 100.0
PRIOR_SD = np.array([0.05, 0.03, 0.04, 0.3, 0.15, 0.25])
SIGMA = np.array([0.02, 0.003, 0.013])


def _true_state(rng: np.random.Generator) -> np.ndarray:
    p = np.array([3.5, 0.0, 1.5]) + rng.uniform(-0.3, 0.3, 3)
    v = np.array([-5.0, 0.0, 2.0]) + rng.uniform(-0.5, 0.5, 3)
    return np.concatenate([p, v])


def _samples(state: np.ndarray, t_ref: float, t: np.ndarray, rng: np.random.Generator):
    truth = Parabola.from_release(state[:3], state[3:], t_ref)
    return truth.position(t) + SIGMA * rng.standard_normal((t.size, 3))


def test_nees_within_chi_square_bounds() -> None:
    """Prior drawn from its own covariance, samples with their own noise: the average
    normalised estimation error squared over 300 throws lies in its 99 % chi-square band,
    for the prior alone and after 1, 5 and 30 samples."""
    rng = np.random.default_rng(3)
    cov = np.diag(PRIOR_SD**2)
    n_throws, dof = 300, 6
    low, high = (chi2.ppf(q, dof * n_throws) / n_throws for q in (0.005, 0.995))
    for n in (0, 1, 5, 30):
        nees = []
        for _ in range(n_throws):
            x = _true_state(rng)
            prior = Gaussian(0.5, x + PRIOR_SD * rng.standard_normal(6), cov)
            t = 0.505 + np.arange(n) / RATE
            post = fused_posterior(prior, t, _samples(x, 0.5, t, rng), SIGMA)
            e = post.mean - x
            nees.append(e @ np.linalg.solve(post.cov, e))
        assert low <= np.mean(nees) <= high, (n, np.mean(nees), low, high)


def test_overconfident_prior_fails_nees() -> None:
    """The check above can fail: a prior claiming a tenth of its real spread is caught."""
    rng = np.random.default_rng(4)
    nees = []
    for _ in range(200):
        x = _true_state(rng)
        prior = Gaussian(0.5, x + PRIOR_SD * rng.standard_normal(6), np.diag((PRIOR_SD / 10) ** 2))
        e = prior.mean - x
        nees.append(e @ np.linalg.solve(prior.cov, e))
    assert np.mean(nees) > chi2.ppf(0.995, 6 * 200) / 200


def test_recursive_filter_equals_batch_posterior() -> None:
    rng = np.random.default_rng(5)
    x = _true_state(rng)
    prior = Gaussian(0.5, x + PRIOR_SD * rng.standard_normal(6), np.diag(PRIOR_SD**2))
    t = 0.505 + np.arange(40) / RATE
    z = _samples(x, 0.5, t, rng)
    kf = FusedFilter(prior)
    for k in range(t.size):
        kf.update(t[k], z[k], np.diag(SIGMA**2))
        batch = fused_posterior(prior, t[: k + 1], z[: k + 1], SIGMA)
        np.testing.assert_allclose(kf.state.mean, batch.mean, rtol=0, atol=1e-9)
        np.testing.assert_allclose(kf.state.cov, batch.cov, rtol=1e-6, atol=1e-12)
    kf.reset(prior)
    np.testing.assert_array_equal(kf.state.mean, prior.mean)


def test_posterior_converges_to_the_gravity_fit() -> None:
    """With many samples the prior's weight vanishes: the posterior tends to the
    least-squares fit with gravity known, and both to the truth."""
    rng = np.random.default_rng(6)
    x = _true_state(rng)
    prior = Gaussian(0.5, x + 3 * PRIOR_SD, np.diag(PRIOR_SD**2))
    gaps = []
    for n in (3, 10, 100, 1000):
        t = 0.505 + np.linspace(0.0, 0.6, n)
        z = _samples(x, 0.5, t, rng)
        post = fused_posterior(prior, t, z, SIGMA).parabola()
        fit = fit_parabola(t, z, gravity=G)
        gaps.append(np.linalg.norm(post.position(1.0) - fit.position(1.0)))
    assert gaps[-1] < 1e-3 and gaps[-1] < gaps[1] < gaps[0]


def test_no_samples_gives_the_prior() -> None:
    prior = Gaussian(0.5, np.arange(6.0), np.eye(6))
    assert fused_posterior(prior, np.zeros(0), np.zeros((0, 3)), SIGMA) is prior


def _observations(n_a: int, n_f: int) -> tuple[Observations, np.ndarray]:
    """A throw released at 0.503 s, and phase-A states whose mean is its release plus an error."""
    rng = np.random.default_rng(8)
    release = np.array([3.4, 0.1, 1.6, -5.2, -0.1, 2.1])
    truth = Parabola.from_release(release[:3], release[3:], 0.503)
    t_a = np.arange(51) / RATE
    t_f = 0.51 + np.arange(n_f) / RATE
    # The mean of phase A, which the test's release predictor returns, is off by about
    # one prior standard deviation.
    phase_a = release + PRIOR_SD * [1, -1, 1, -1, 1, 1] + 0.01 * rng.standard_normal((51, 6))
    flight = truth.position(t_f) + SIGMA * rng.standard_normal((n_f, 3))
    t_now = float(t_f[-1]) if n_f else float(t_a[n_a - 1])
    obs = Observations(t_now, phase_a[:n_a], t_a[:n_a], flight, t_f, truth)
    return obs, release


def _mean_release(phase_a: np.ndarray) -> np.ndarray:
    return phase_a.mean(axis=0)


def test_strategy_before_release_is_the_anticipation_parabola() -> None:
    fused = FusedStrategy(_mean_release, np.diag(PRIOR_SD**2), FixedNoise(tuple(SIGMA)))
    anticipation = AnticipationStrategy(_mean_release, switch_after_k=10)
    assert fused(0, _observations(10, 0)[0]) is None
    obs, _ = _observations(40, 0)
    a, f = anticipation(0, obs), fused(0, obs)
    assert a is not None and f is not None
    assert f.t0 == a.t0
    for name in ("p0", "v0", "a"):
        np.testing.assert_array_equal(getattr(f, name), getattr(a, name))


def test_strategy_prior_sits_mid_release_interval_and_improves() -> None:
    fused = FusedStrategy(_mean_release, np.diag(PRIOR_SD**2), FixedNoise(tuple(SIGMA)))
    obs, release = _observations(51, 0)
    obs_f, _ = _observations(51, 20)
    prior = fused.prior(obs_f)
    assert prior is not None
    assert prior.t == pytest.approx(0.505)
    np.testing.assert_allclose(
        prior.cov - np.diag(PRIOR_SD**2), timing_covariance(prior.mean, 0.01), atol=1e-15
    )
    post = fused.posterior(obs_f)
    assert post is not None
    truth_at = Parabola.from_release(release[:3], release[3:], 0.503)
    err_prior = np.linalg.norm(prior.parabola().position(0.9) - truth_at.position(0.9))
    err_post = np.linalg.norm(post.parabola().position(0.9) - truth_at.position(0.9))
    assert err_post < err_prior


def test_without_a_prior_the_flight_samples_alone_decide_from_the_given_count() -> None:
    """Too few phase-A samples for the network (start_on = 20, 10 seen): no estimate until
    ``without_prior_after`` flight samples, then the known-gravity fit of those samples,
    whatever the phase-A states say; without the option, never an estimate."""
    noise = FixedNoise(tuple(SIGMA))
    fused = FusedStrategy(_mean_release, np.diag(PRIOR_SD**2), noise, without_prior_after=5)
    assert fused(0, _observations(10, 4)[0]) is None
    obs, release = _observations(10, 30)
    estimate = fused.posterior(obs)
    assert estimate is not None and estimate.t == obs.flight_t[0]
    truth = Parabola.from_release(release[:3], release[3:], 0.503)
    np.testing.assert_allclose(estimate.mean[:3], truth.position(obs.flight_t[0]), atol=0.02)
    np.testing.assert_allclose(estimate.mean[3:], truth.velocity(obs.flight_t[0]), atol=0.3)
    # the same samples with other phase-A states: the same estimate (the prior is diffuse)
    shifted = dataclasses.replace(obs, phase_a=obs.phase_a + 1.0)
    other = fused.posterior(shifted)
    assert other is not None
    np.testing.assert_allclose(other.mean, estimate.mean, rtol=1e-9, atol=1e-9)
    plain = FusedStrategy(_mean_release, np.diag(PRIOR_SD**2), noise)
    assert plain(0, obs) is None
    with pytest.raises(ValueError, match="without_prior_after"):
        FusedStrategy(_mean_release, np.eye(6), noise, without_prior_after=1)


def test_gate_inflates_only_a_prior_the_samples_reject() -> None:
    rng = np.random.default_rng(9)
    x = _true_state(rng)
    t = 0.505 + np.arange(5) / RATE
    z = _samples(x, 0.5, t, rng)
    cov = np.diag(PRIOR_SD**2)
    assert prior_gate(Gaussian(0.5, x, cov), t, z, SIGMA) == 1.0
    far = x + np.array([0.5, 0.3, 0.4, 0, 0, 0])
    assert prior_gate(Gaussian(0.5, far, cov), t, z, SIGMA) > 10.0


def _flight_grid(release: np.ndarray) -> tuple[Parabola, float, np.ndarray]:
    flight = Parabola.from_release(release[:3], release[3:], 0.5)
    t_first = 0.505
    t_floor = flight.time_at_height(0.0)
    return flight, t_first, t_first + np.arange(int((t_floor - t_first) * RATE) + 1) / RATE


def test_snr_noise_matches_the_dissertation_definition() -> None:
    """Per axis sigma^2 = mean(x^2) / 10^(snr/10) over the flight samples to the floor, for
    a certain prior; an uncertain one adds its spread to the expected power."""
    release = np.array([3.4, 0.2, 1.6, -5.0, 0.0, 2.0])
    flight, t_first, t = _flight_grid(release)
    expected = np.sqrt(np.mean(flight.position(t) ** 2, axis=0) / 1e4)
    measured = SnrNoise(40.0, RATE, power="measured")
    certain = Gaussian(0.5, release, np.zeros((6, 6)))
    np.testing.assert_allclose(measured.sigma(certain, t_first), expected)
    sigmas = measured(certain, t[:4], flight.position(t[:4]))
    np.testing.assert_allclose(sigmas, np.tile(expected, (4, 1)))
    spread = Gaussian(0.5, release, np.diag([0.0, 0.04**2, 0, 0, 0, 0]))
    widened = measured.sigma(spread, t_first)
    assert widened[1] == pytest.approx(np.sqrt(expected[1] ** 2 + 0.04**2 / 1e4))
    np.testing.assert_allclose(widened[[0, 2]], expected[[0, 2]])


def test_snr_noise_matches_the_tracker_definition() -> None:
    """Default rule: per axis sigma^2 = var(x) / 10^(snr/10) over the flight samples to the
    floor. A position spread shifts the whole flight and leaves the variance; a velocity
    spread adds var(v) mean((t - mean t)^2). Moving the prior 10 m sideways changes nothing,
    where the dissertation's rule grows."""
    release = np.array([3.4, 0.2, 1.6, -5.0, 0.0, 2.0])
    flight, t_first, t = _flight_grid(release)
    expected = np.sqrt(np.var(flight.position(t), axis=0) / 1e4)
    noise = SnrNoise(40.0, RATE)
    assert noise.power == "variation"
    certain = Gaussian(0.5, release, np.zeros((6, 6)))
    np.testing.assert_allclose(noise.sigma(certain, t_first), expected)
    offset = Gaussian(0.5, release, np.diag([0.0, 0.04**2, 0, 0, 0, 0]))
    np.testing.assert_allclose(noise.sigma(offset, t_first), expected)
    spread = Gaussian(0.5, release, np.diag([0, 0, 0, 0, 0.3**2, 0]))
    widened = noise.sigma(spread, t_first)
    assert widened[1] == pytest.approx(np.sqrt(expected[1] ** 2 + 0.3**2 * np.var(t) / 1e4))
    np.testing.assert_allclose(widened[[0, 2]], expected[[0, 2]])
    moved = Gaussian(0.5, release + np.array([10.0, 10.0, 0, 0, 0, 0]), np.zeros((6, 6)))
    np.testing.assert_allclose(noise.sigma(moved, t_first), expected, rtol=1e-9, atol=1e-12)
    measured = SnrNoise(40.0, RATE, power="measured")
    assert np.all(measured.sigma(moved, t_first)[:2] > 2 * measured.sigma(certain, t_first)[:2])
    with pytest.raises(ValueError, match="variation"):
        SnrNoise(40.0, RATE, power="rms")  # type: ignore[arg-type]


def test_camera_noise_is_axial_along_the_optical_axis() -> None:
    noise = CameraNoise((2.0, -4.0, 1.5), (2.0, 0.0, 1.5), k=1e-3, lateral_k=2e-3)
    R = noise(None, np.zeros(1), np.array([[2.0, 0.0, 1.5]]))  # type: ignore[arg-type]
    np.testing.assert_allclose(R[0], np.diag([(8e-3) ** 2, (16e-3) ** 2, (8e-3) ** 2]), atol=1e-12)


def test_residual_covariance_is_about_zero() -> None:
    r = np.tile([1.0, 0, 0, 0, 0, 0], (10, 1))
    assert residual_covariance(r)[0, 0] == 1.0
    with pytest.raises(ValueError, match="residuals"):
        residual_covariance(np.zeros((3, 6)))


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(ValueError, match="prior_cov"):
        FusedStrategy(_mean_release, np.eye(5), FixedNoise(tuple(SIGMA)))
    with pytest.raises(ValueError, match="gate_samples"):
        FusedStrategy(_mean_release, np.eye(6), FixedNoise(tuple(SIGMA)), gate_samples=0)
    prior = Gaussian(0.5, np.zeros(6), np.eye(6))
    with pytest.raises(ValueError, match="noise"):
        fused_posterior(prior, np.zeros(2), np.zeros((2, 3)), np.ones(4))
    with pytest.raises(ValueError, match="z:"):
        fused_posterior(prior, np.zeros(2), np.zeros((3, 3)), SIGMA)


def test_full_covariance_path_equals_the_diagonal_one() -> None:
    rng = np.random.default_rng(10)
    x = _true_state(rng)
    prior = Gaussian(0.5, x + PRIOR_SD, np.diag(PRIOR_SD**2))
    t = 0.505 + np.arange(12) / RATE
    z = _samples(x, 0.5, t, rng)
    diagonal = fused_posterior(prior, t, z, SIGMA)
    full = fused_posterior(prior, t, z, np.tile(np.diag(SIGMA**2), (12, 1, 1)))
    np.testing.assert_allclose(full.mean, diagonal.mean, atol=1e-12)
    np.testing.assert_allclose(full.cov, diagonal.cov, rtol=1e-9, atol=1e-15)


def test_quick_fused_study_writes_its_tables(tmp_path: Path) -> None:
    out = tmp_path / "fused"
    argv = ["experiment", "fused", "--quick", "--out", str(out), "--trials", "8"]
    assert main([*argv, "--cache", str(tmp_path / "cache"), "--workers", "1"]) == 0
    with (out / "error_at_0.1s.csv").open() as fh:
        methods = [r["method"] for r in csv.DictReader(fh)]
    assert methods == [
        "classical",
        "anticipation (network only)",
        "switching (anticipation, switch k)",
        "fused",
    ]
    with (out / "posterior_nees.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["flight_samples"]) for r in rows] == [1, 3, 5, 10, 30]
    assert all(float(r["mean_nees"]) > 0 for r in rows)
    assert (out / "catch_point_error.png").stat().st_size > 0


def test_held_out_rows_are_the_selected_folds_validation_rows(tmp_path: Path) -> None:
    """The recomputed split reproduces the sweep's recorded validation error of each
    selected sub-network on exactly those rows (and not on the training rows)."""
    from dataclasses import replace

    from catchsim_client.dataset import anticipation_arrays
    from catchsim_client.experiments.cache import cached_dataset, cached_training
    from catchsim_client.experiments.fused_method import held_out_rows
    from catchsim_client.experiments.study_config import QUICK, StudyConfig, throw_distribution
    from catchsim_client.predictors.fnn import flatten_inputs

    cfg = replace(StudyConfig(), **QUICK)
    dist, _ = throw_distribution()
    cv = cached_dataset(tmp_path, cfg.n_cv, 1, dist, cfg.train_snr_db)
    test = cached_dataset(tmp_path, cfg.n_test, 2, dist, cfg.train_snr_db)
    training = cached_training(tmp_path, cv, test, "two", cfg.L, cfg.sweep(), 1)
    rows = held_out_rows(training, cfg.n_cv, cfg)
    X, Y = anticipation_arrays(cv, cfg.L)
    X = flatten_inputs(X)
    for net in training.model.subnets:
        name = "position" if net.columns == (0, 1, 2) else "velocity"
        record = next(r for r in training.selected_rows() if r["subnet"] == name)
        scaled = net.y_scale.transform(net.predict(X)) - net.y_scale.transform(Y[:, net.columns])
        held = np.zeros(cfg.n_cv, dtype=bool)
        held[rows[name]] = True
        assert held.sum() == cfg.n_cv // 4
        assert np.mean(scaled[held] ** 2) == pytest.approx(record["val_mse"], rel=1e-3)
        assert np.mean(scaled[~held] ** 2) != pytest.approx(record["val_mse"], rel=1e-2)
