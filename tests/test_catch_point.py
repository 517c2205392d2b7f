import numpy as np

from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.catch_point import flight_window, select_catch_point
from catchsim_client.predictors.parabola import Parabola

ARM = Arm3R()
EE = ARM.forward(ARM.best_manipulability_posture())


def aimed(target, release=(3.5, 0.2, 1.6), t_release=0.5, flight=0.6):
    """Ballistic flight from ``release`` at ``t_release`` through ``target`` after ``flight`` s."""
    a = np.array([0.0, 0.0, -9.810665])
    p0 = np.asarray(release, dtype=float)
    v0 = (np.asarray(target) - p0 - 0.5 * a * flight**2) / flight
    return Parabola(t0=t_release, p0=p0, v0=v0, a=a)


def test_catch_point_is_the_nearest_reachable_point():
    parabola = aimed(ARM.shoulder + [0.3, 0.1, 0.1])
    cp = select_catch_point(ARM, parabola, 0.5, EE)
    assert cp is not None
    assert ARM.is_reachable(cp.position)
    np.testing.assert_allclose(parabola.position(cp.time), cp.position)
    t = np.linspace(0.5, parabola.time_at_height(0.0), 20001)
    p = parabola.position(t)
    p = p[ARM.is_reachable(p)]
    best = np.min(np.linalg.norm(p - EE, axis=-1))
    # Within the 2 ms sampling of the search (at most ~7 mm of flight apart).
    assert np.linalg.norm(cp.position - EE) - best < 7e-3


def test_catch_point_depends_on_the_end_effector():
    parabola = aimed(ARM.shoulder + [0.2, 0.0, 0.0])
    near_entry = select_catch_point(ARM, parabola, 0.5, ARM.shoulder + [0.6, 0.0, 0.0])
    near_exit = select_catch_point(ARM, parabola, 0.5, ARM.shoulder + [-0.3, 0.0, 0.0])
    assert near_entry.time < near_exit.time


def test_no_catch_point_out_of_reach():
    assert select_catch_point(ARM, aimed(ARM.shoulder + [0.0, 1.5, 0.0]), 0.5, EE) is None


def test_no_catch_point_once_the_ball_has_passed():
    parabola = aimed(ARM.shoulder + [0.3, 0.0, 0.0])
    assert select_catch_point(ARM, parabola, 1.15, EE) is None
    assert flight_window(parabola, parabola.time_at_height(0.0) + 0.1) is None


def test_flight_window_is_capped_for_a_fit_that_never_lands():
    upward = Parabola(t0=0.0, p0=np.array([1.0, 0, 1]), v0=np.zeros(3), a=np.array([0, 0, 1.0]))
    assert flight_window(upward, 0.3) == (0.3, 2.3)
