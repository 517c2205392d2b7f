import numpy as np
import pytest

from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.sim3r import (
    results_table,
    run_trials,
    simulate_trial,
    success_rate,
)
from catchsim_client.control.strategies import (
    AnticipationStrategy,
    ClassicalStrategy,
    OraclePredictor,
)
from catchsim_client.control.trial import Trial, trials_from_dataset
from catchsim_client.dataset import generate
from catchsim_client.predictors.parabola import Parabola

ARM = Arm3R()
T_RELEASE = 0.5


def aimed_trial(target, flight=0.6):
    """Noise-free trial whose flight passes through ``target`` ``flight`` s after release."""
    a = np.array([0.0, 0.0, -9.810665])
    p0 = np.array([3.5, 0.2, 1.6])
    v0 = (np.asarray(target) - p0 - 0.5 * a * flight**2) / flight
    truth = Parabola(t0=T_RELEASE, p0=p0, v0=v0, a=a)
    t = np.arange(int(truth.time_at_height(0.0) * 100) + 1) / 100
    in_hand = t <= T_RELEASE
    hand = p0 + np.outer(t[in_hand] - T_RELEASE, v0)
    return Trial(
        truth=truth,
        release_time=T_RELEASE,
        phase_a=np.hstack([hand, np.tile(v0, (in_hand.sum(), 1))]),
        phase_a_t=t[in_hand],
        flight=truth.position(t[~in_hand]),
        flight_t=t[~in_hand],
    )


def test_oracle_catches_a_throw_aimed_at_a_reachable_point():
    trial = aimed_trial(ARM.shoulder + [0.35, 0.15, 0.1])
    result = simulate_trial(trial, OraclePredictor(), ARM)
    assert result.success
    assert result.min_distance <= 0.05
    assert T_RELEASE < result.catch_time <= result.floor_time
    assert result.start_time == 0.0
    assert np.all(ARM.within_limits(result.q))
    assert result.t.shape == (result.q.shape[0],) == (result.ee.shape[0],)
    assert result.target.shape == (result.q.shape[0] - 1, 3)


def test_an_out_of_reach_throw_fails_and_the_arm_stays():
    trial = aimed_trial(ARM.shoulder + [0.0, 1.2, 0.0])
    result = simulate_trial(trial, OraclePredictor(), ARM)
    assert not result.success
    assert np.isnan(result.catch_time) and np.isnan(result.start_time)
    assert result.min_distance > 0.5
    np.testing.assert_array_equal(result.q, np.tile(result.q[0], (len(result.q), 1)))


@pytest.mark.parametrize("m", [3, 10])
def test_classical_moves_only_after_m_flight_samples(m):
    trial = aimed_trial(ARM.shoulder + [0.35, 0.15, 0.1])
    result = simulate_trial(trial, ClassicalStrategy(start_after_m=m), ARM)
    assert result.start_time == pytest.approx(trial.flight_t[m - 1])
    assert result.success


def test_anticipation_moves_from_the_lth_phase_a_sample_and_switches():
    trial = aimed_trial(ARM.shoulder + [0.35, 0.15, 0.1])
    calls = []

    def release_predictor(phase_a):
        calls.append(phase_a.shape)
        # A wrong release state: the arm heads for a point 20 cm off until the switch.
        return np.concatenate([trial.truth.p0 + [0.0, 0.2, 0.0], trial.truth.v0])

    strategy = AnticipationStrategy(release_predictor, switch_after_k=5, start_on=20)
    result = simulate_trial(trial, strategy, ARM)
    assert result.start_time == pytest.approx(trial.phase_a_t[19])
    assert set(calls) == {(20, 6)}
    switch = np.searchsorted(result.t, trial.flight_t[4] - 1e-9)
    assert result.target[switch - 1, 1] > result.target[switch, 1] + 0.1
    assert result.success


def test_strategies_reject_fits_with_too_few_samples():
    with pytest.raises(ValueError):
        ClassicalStrategy(start_after_m=2)
    with pytest.raises(ValueError):
        AnticipationStrategy(lambda pa: np.zeros(6), switch_after_k=2)


def test_fixed_seed_run_is_reproducible_bit_for_bit():
    def run():
        trials = trials_from_dataset(generate(4, seed=7, snr_db=40.0, progress=False))
        return run_trials(trials, ClassicalStrategy(start_after_m=5), ARM, progress=False)

    first, second = run(), run()
    for a, b in zip(first, second, strict=True):
        for name in ("t", "q", "ee", "target"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    table_a, table_b = results_table(first), results_table(second)
    assert table_a.keys() == table_b.keys()
    for name in table_a:
        np.testing.assert_array_equal(table_a[name], table_b[name])
    assert table_a["success"].shape == (4,)
    assert success_rate(first) == np.mean(table_a["success"])
