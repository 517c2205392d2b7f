"""Jacobian inverse kinematics of the 3R arm: ``qdot = J(q)^-1 (r_d - r)``, speed-scaled.

The dissertation scales the joint velocity so that the fastest joint always runs at its
limit, up or down, with the direction kept. Scaling up has one catch it does not discuss:
near the target a full-speed step jumps past it and the arm chatters around the 2 mm
threshold. :func:`ik_step` therefore never takes more than the full Newton step
``J^-1 e``, which to first order puts the end-effector on the target.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from catchsim_client.control.arm3r import Arm3R

STOP_TOLERANCE = 2e-3
# Below this manipulability (m^3; the arm's best posture has 0.0416) the closed-form
# inverse is swapped for damped least squares, so a stretched or folded elbow or a hand
# over the shoulder's vertical gives a bounded direction instead of inf/NaN.
SINGULAR_MANIPULABILITY = 1e-4
DAMPING = 0.05


def joint_velocity(arm: Arm3R, q: ArrayLike, e: ArrayLike) -> NDArray[np.float64]:
    """Joint velocity that moves the end-effector by ``e`` in one second, to first order.

    Closed-form ``J^-1 e`` away from singularities; damped least squares
    ``J^T (J J^T + lambda^2 I)^-1 e`` with ``lambda^2 = DAMPING^2 (1 - w / w0)^2`` when the
    manipulability ``w`` drops below ``w0 = SINGULAR_MANIPULABILITY`` (Nakamura and
    Hanafusa's variable damping, so the switch is continuous).

    Parameters
    ----------
    arm : Arm3R
    q : array_like, shape (3,), rad
    e : array_like, shape (3,), m
        Desired end-effector displacement.

    Returns
    -------
    qdot : ndarray, shape (3,), rad/s
    """
    q = np.asarray(q, dtype=float)
    e = np.asarray(e, dtype=float)
    w = float(arm.manipulability(q))
    if w >= SINGULAR_MANIPULABILITY:
        return arm.jacobian_inverse(q) @ e
    jac = arm.jacobian(q)
    lam2 = DAMPING**2 * (1.0 - w / SINGULAR_MANIPULABILITY) ** 2
    return jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(3), e)


def scale_joint_velocity(qdot: ArrayLike, qdot_max: ArrayLike) -> NDArray[np.float64]:
    """Scale a joint velocity so its fastest joint (relative to its limit) runs at the limit.

    The direction is kept and the scale may be above or below one.

    Parameters
    ----------
    qdot : array_like, shape (3,), rad/s
    qdot_max : float or array_like, shape (3,), rad/s
        Joint speed limits, positive.

    Returns
    -------
    qdot_scaled : ndarray, shape (3,), rad/s
        ``s * qdot`` with ``max_j |s qdot_j| / qdot_max_j = 1``; zero for a zero ``qdot``.
    """
    qdot = np.asarray(qdot, dtype=float)
    ratio = np.max(np.abs(qdot) / np.broadcast_to(np.asarray(qdot_max, dtype=float), qdot.shape))
    if ratio == 0.0:
        return np.zeros_like(qdot)
    return qdot / ratio


def ik_step(
    arm: Arm3R,
    q: ArrayLike,
    r_d: ArrayLike,
    dt: float,
    qdot_max: ArrayLike | None = None,
    tol: float = STOP_TOLERANCE,
) -> NDArray[np.float64]:
    """One control tick toward the end-effector target ``r_d``.

    Parameters
    ----------
    arm : Arm3R
    q : array_like, shape (3,), rad
        Current joint angles.
    r_d : array_like, shape (3,), m
        Target end-effector position (world frame).
    dt : float, s
        Tick length (0.01 s at 100 Hz).
    qdot_max : float or array_like, shape (3,), rad/s, optional
        Joint speed limits; the arm's own by default.
    tol : float, m
        The arm stands still once within this distance of the target.

    Returns
    -------
    q_next : ndarray, shape (3,), rad
        Joint angles after the tick, clipped to the joint limits (a joint at its limit
        stays there while the others keep the scaled velocity).
    """
    q = np.asarray(q, dtype=float)
    e = np.asarray(r_d, dtype=float) - arm.forward(q)
    if np.linalg.norm(e) < tol:
        return q.copy()
    qdot = joint_velocity(arm, q, e)
    full_speed = scale_joint_velocity(qdot, arm.qdot_max if qdot_max is None else qdot_max)
    step = full_speed * dt
    if np.linalg.norm(step) > np.linalg.norm(qdot):
        step = qdot
    return arm.clip(q + step)
