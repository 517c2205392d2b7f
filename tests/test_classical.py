import numpy as np
import pytest

from catchsim_client.predictors.classical import ClassicalPredictor, fit_parabola
from catchsim_client.predictors.parabola import Parabola
from catchsim_server.constants import G


def _flight(n: int = 15) -> tuple[Parabola, np.ndarray, np.ndarray]:
    truth = Parabola.from_release([0.1, -0.2, 1.6], [4.5, 0.3, 2.5], 0.35)
    t = 0.35 + np.arange(n) / 100.0
    return truth, t, truth.position(t)


def test_exact_parabola_is_recovered():
    truth, t, p = _flight()
    fit = fit_parabola(t, p)
    later = np.linspace(0.5, 1.0, 7)
    np.testing.assert_allclose(fit.position(later), truth.position(later), atol=1e-9)
    np.testing.assert_allclose(fit.a, [0.0, 0.0, -G], atol=1e-6)


def test_fixed_gravity_needs_two_samples_and_keeps_g():
    truth, t, p = _flight(2)
    fit = fit_parabola(t, p, gravity=G)
    assert fit.a[2] == -G
    np.testing.assert_allclose(fit.velocity(0.9), truth.velocity(0.9), atol=1e-9)


def test_noisy_fit_is_least_squares():
    truth, t, p = _flight(40)
    rng = np.random.default_rng(3)
    noisy = p + rng.normal(0.0, 2e-3, p.shape)
    fit = fit_parabola(t, noisy)
    residual = np.sum((fit.position(t) - noisy) ** 2)
    perturbed = Parabola(fit.t0, fit.p0 + [0, 0, 1e-4], fit.v0, fit.a)
    assert residual < np.sum((perturbed.position(t) - noisy) ** 2)
    assert np.linalg.norm(fit.position(t[-1]) - truth.position(t[-1])) < 5e-3


def test_too_few_samples_and_bad_shapes_raise():
    _, t, p = _flight(2)
    with pytest.raises(ValueError):
        fit_parabola(t, p)
    with pytest.raises(ValueError):
        fit_parabola(t, p[:, :2])


def test_predictor_wraps_the_fit():
    truth, t, p = _flight()
    predictor = ClassicalPredictor().fit(t, p)
    np.testing.assert_allclose(predictor.predict([0.8]), truth.position([0.8]), atol=1e-9)
    land = predictor.parabola_.time_at_height(0.0)
    assert abs(predictor.predict(land)[2]) < 1e-9
