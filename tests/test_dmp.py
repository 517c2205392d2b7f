"""Dynamic movement primitives: reproduction, spatial and temporal scaling, final velocity,
goal changes mid-movement, and the integration scheme."""

from __future__ import annotations

import math

import numpy as np
import pytest

from catchsim_client.control.dmp import DMP, FinalVelocityDMP, goal_jump_velocity_bound
from catchsim_client.control.min_jerk import evaluate_quintic, min_jerk, quintic_coefficients

DT = 0.01
T = np.arange(101) * DT  # 0 .. 1 s


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


@pytest.fixture(scope="module")
def demo() -> np.ndarray:
    return min_jerk(T, 0.0, 1.0)[0]


@pytest.fixture(scope="module")
def dmp(demo: np.ndarray) -> DMP:
    return DMP(1, n_basis=50).fit(T, demo)


def test_min_jerk_meets_its_boundary_conditions() -> None:
    c = quintic_coefficients(
        [0.3, -1.0], [0.5, 0.0], [-2.0, 1.0], [1.2, 0.4], [2.0, -1.0], [0.7, 0.0], 0.8
    )
    y, yd, ydd = evaluate_quintic(c, np.array([0.0, 0.8]), 0.8)
    np.testing.assert_allclose(y, [[0.3, -1.0], [1.2, 0.4]], atol=1e-12)
    np.testing.assert_allclose(yd, [[0.5, 0.0], [2.0, -1.0]], atol=1e-12)
    np.testing.assert_allclose(ydd, [[-2.0, 1.0], [0.7, 0.0]], atol=1e-12)
    s = T
    y, yd, ydd = min_jerk(T, 0.0, 1.0)
    np.testing.assert_allclose(y[:, 0], 10 * s**3 - 15 * s**4 + 6 * s**5, atol=1e-14)
    assert yd.max() == pytest.approx(1.875)
    peak = min_jerk(np.array([0.0, 0.5 - math.sqrt(3) / 6]), 0.0, 1.0, duration=1.0)[2][1, 0]
    assert peak == pytest.approx(10 / math.sqrt(3), rel=1e-12)
    # Past the end a movement that ends in motion keeps its final velocity.
    y, yd, _ = min_jerk(np.array([0.0, 1.0, 1.5]), 0.0, 1.0, duration=1.0, yd1=2.0)
    assert y[2, 0] == pytest.approx(2.0) and yd[2, 0] == pytest.approx(2.0)


def test_reproduces_min_jerk_demo(dmp: DMP, demo: np.ndarray) -> None:
    y, _, _ = dmp.rollout(T)
    err = rmse(y, demo)
    print(f"reproduction RMSE {err:.3e}")
    assert err <= 2e-3
    assert dmp.weights_.shape == (1, 50) and dmp.tau_ == pytest.approx(1.0)


def test_goal_scales_the_shape(dmp: DMP, demo: np.ndarray) -> None:
    base = rmse(dmp.rollout(T)[0], demo)
    y2, _, _ = dmp.rollout(T, y0=[0.0], goal=[2.0])
    ratio = rmse(y2, 2.0 * demo) / base
    print(f"goal 2: RMSE / reproduction RMSE = {ratio:.4f}")
    assert ratio <= 2.05
    # A goal on the other side mirrors the shape.
    ym, _, _ = dmp.rollout(T, goal=[-1.0])
    assert rmse(ym, -demo) <= 1.0001 * base


def test_halved_tau_runs_twice_as_fast(dmp: DMP) -> None:
    th = np.arange(51) * DT
    y, _, _ = dmp.rollout(th, tau=0.5)
    err = rmse(y, min_jerk(2.0 * th, 0.0, 1.0, duration=1.0)[0])
    print(f"tau 0.5 RMSE against demo(2t) {err:.3e}")
    assert err <= 3e-3


@pytest.mark.parametrize("velocity", [0.5, 1.0, 2.0])
def test_final_velocity_is_reached(demo: np.ndarray, velocity: float) -> None:
    fv = FinalVelocityDMP(1).fit(T, demo)
    y, yd, ydd = fv.rollout(T, goal=[1.0], goal_velocity=[velocity])
    rel = abs(yd[-1, 0] - velocity) / velocity
    print(f"final velocity {velocity}: relative error {rel:.2e}, goal error {y[-1, 0] - 1:.2e} m")
    assert rel <= 0.02
    assert abs(y[-1, 0] - 1.0) <= 1e-3
    # No burst at the start: the goal path starts with the state (Kober's form would
    # start at about -alpha_z * v * (beta_z - 1) m/s^2).
    assert abs(ydd[0, 0]) < 1.0


def test_final_velocity_variant_reproduces_and_rejects_nothing_else(demo: np.ndarray) -> None:
    fv = FinalVelocityDMP(1).fit(T, demo)
    assert rmse(fv.rollout(T)[0], demo) <= 2e-3
    with pytest.raises(ValueError, match="FinalVelocityDMP"):
        DMP(1).fit(T, demo).rollout(T, goal_velocity=[1.0])


def _goal_jump(dmp: DMP, k_switch: int, new_goal: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocities of an unperturbed run and of one whose goal moves before step k_switch."""
    a, b = dmp.start(), dmp.start()
    va, vb = [a.yd[0]], [b.yd[0]]
    for k in range(100):
        va.append(a.step(DT)[1][0])
        vb.append(b.step(DT, goal=[new_goal] if k == k_switch else None)[1][0])
    return np.array(va), np.array(vb)


@pytest.mark.parametrize("cls", [DMP, FinalVelocityDMP])
@pytest.mark.parametrize(("k_switch", "delta"), [(10, 0.5), (30, 0.3), (30, -0.3), (70, 0.3)])
def test_goal_moved_mid_movement_respects_the_velocity_bound(
    demo: np.ndarray, cls: type[DMP], k_switch: int, delta: float
) -> None:
    dmp = cls(1).fit(T, demo)
    va, vb = _goal_jump(dmp, k_switch, 1.0 + delta)
    # Velocity is a state: it cannot jump at the instant the goal moves.
    assert vb[k_switch] == va[k_switch]
    jump = abs(vb[k_switch + 1] - va[k_switch + 1])
    x = math.exp(-dmp.alpha_x * k_switch * DT / dmp.tau_)
    bound = float(goal_jump_velocity_bound(dmp, [delta], DT, x=x)[0])
    print(f"{cls.__name__} goal +{delta} at {k_switch * DT:.2f} s: jump {jump:.4f} <= {bound:.4f}")
    assert jump <= bound
    assert jump >= 0.3 * bound  # the bound is not vacuous


def test_final_velocity_variant_reaches_a_goal_moved_mid_movement(demo: np.ndarray) -> None:
    fv = FinalVelocityDMP(1).fit(T, demo)
    st = fv.start(goal_velocity=[1.0])
    for k in range(100):
        y, yd, _ = st.step(DT, goal=[1.3] if k == 50 else None)
    assert abs(y[0] - 1.3) <= 1e-3 and abs(yd[0] - 1.0) <= 0.02


def test_zero_forcing_matches_the_closed_form_attractor(dmp: DMP) -> None:
    """With no forcing the critically damped response is known exactly: checks the
    integrator, which is exact for inputs linear between substeps."""
    free = DMP(1).fit(T, min_jerk(T, 0.0, 1.0)[0])
    free.weights_ = np.zeros_like(free.weights_)
    tt = np.linspace(0.0, 1.5, 61)
    y, yd, _ = free.rollout(tt)
    w = free.alpha_z / (2.0 * free.tau_)
    np.testing.assert_allclose(y[:, 0], 1.0 - (1.0 + w * tt) * np.exp(-w * tt), atol=1e-12)
    np.testing.assert_allclose(yd[:, 0], w * w * tt * np.exp(-w * tt), atol=1e-11)


def test_phase_state_and_forcing_belong_to_the_same_instant(dmp: DMP) -> None:
    st = dmp.start()
    a, b, tau = dmp.alpha_z, dmp.beta_z, dmp.tau_
    for _ in range(60):
        y, yd, ydd = st.step(DT)
        assert st.x == pytest.approx(math.exp(-dmp.alpha_x * st.t / tau), rel=1e-12)
        f = dmp.forcing([st.x])[0]
        expected = (a * (b * (dmp.goal_ - y) - tau * yd) + f) / tau**2
        np.testing.assert_allclose(ydd, expected, rtol=1e-10, atol=1e-9)


def test_substeps_converge(demo: np.ndarray) -> None:
    fine = DMP(1, max_substep=1e-4).fit(T, demo).rollout(T)[0]
    default = DMP(1).fit(T, demo).rollout(T)[0]
    coarse = DMP(1, max_substep=DT).fit(T, demo).rollout(T)[0]
    assert np.max(np.abs(default - fine)) < 5e-6
    assert np.max(np.abs(coarse - fine)) < 3e-4


def test_stepper_accepts_tau_mid_movement_and_starts_from_a_moving_state(dmp: DMP) -> None:
    st = dmp.start(y0=[0.2], yd0=[0.5])
    assert st.y[0] == 0.2 and st.yd[0] == 0.5
    for k in range(150):
        st.step(DT, tau=0.5 if k == 20 else None)
    x_switch = math.exp(-dmp.alpha_x * 0.2)
    assert st.x == pytest.approx(x_switch * math.exp(-dmp.alpha_x * 1.3 / 0.5), rel=1e-9)
    assert abs(st.y[0] - 1.0) < 1e-3


def test_dimensions_are_independent_and_a_still_dimension_stays_still() -> None:
    y0, goal = np.array([0.0, 0.5, -0.2]), np.array([1.0, 0.5, 0.6])
    demo = min_jerk(T, y0, goal)[0]
    dmp = DMP(3).fit(T, demo)
    y, _, _ = dmp.rollout(T, goal=[1.2, 0.7, 0.6])
    single = DMP(1).fit(T, demo[:, 0]).rollout(T, goal=[1.2])[0]
    np.testing.assert_allclose(y[:, 0], single[:, 0], atol=1e-12)
    assert rmse(dmp.rollout(T)[0], demo) <= 2e-3
    # The still dimension has no amplitude to scale: it is carried to its new goal by the
    # attractor alone.
    assert abs(y[-1, 1] - 0.7) < 1e-2 and np.all(np.isfinite(y))
