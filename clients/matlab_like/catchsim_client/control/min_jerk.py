"""Minimum-jerk trajectories: the demonstrations of chapter 5 and the DMP goal trajectory.

Between two boundary states (position, velocity, acceleration) the trajectory of least
integrated squared jerk is the fifth-order polynomial that meets both (Flash and Hogan
1985). From rest to rest it is the familiar

    y(t) = y0 + (g - y0) (10 s^3 - 15 s^4 + 6 s^5),    s = t / T.

Outside ``[0, T]`` the trajectory continues from the nearer boundary at that boundary's
velocity with zero acceleration, so a movement that ends in motion keeps moving.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["min_jerk", "quintic_coefficients", "evaluate_quintic"]


def quintic_coefficients(
    y0: ArrayLike,
    yd0: ArrayLike,
    ydd0: ArrayLike,
    y1: ArrayLike,
    yd1: ArrayLike,
    ydd1: ArrayLike,
    duration: float,
) -> NDArray[np.float64]:
    """Coefficients of the fifth-order polynomial joining two boundary states.

    Parameters
    ----------
    y0, yd0, ydd0 : array-like, shape (n_dims,)
        Start position (m), velocity (m/s) and acceleration (m/s^2).
    y1, yd1, ydd1 : array-like, shape (n_dims,)
        End position (m), velocity (m/s) and acceleration (m/s^2).
    duration : float
        Time between the two states, s; must be positive.

    Returns
    -------
    coefficients : ndarray, shape (6, n_dims)
        ``y(t) = sum_j coefficients[j] * t**j`` for ``t`` in s from the start.
    """
    if duration <= 0.0:
        raise ValueError(f"duration must be positive, got {duration}")
    u = 1.0 / float(duration)
    u2, u3 = u * u, u * u * u
    u4, u5 = u3 * u, u3 * u2
    # The coefficients are linear in the boundary conditions (y0, yd0, ydd0, y1, yd1, ydd1):
    # the first three rows are the start state, the last three solve the end conditions.
    q = np.array(
        [
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
            [-10.0 * u3, -6.0 * u2, -1.5 * u, 10.0 * u3, -4.0 * u2, 0.5 * u],
            [15.0 * u4, 8.0 * u3, 1.5 * u2, -15.0 * u4, 7.0 * u3, -u2],
            [-6.0 * u5, -3.0 * u4, -0.5 * u3, 6.0 * u5, -3.0 * u4, 0.5 * u3],
        ]
    )
    values = (y0, yd0, ydd0, y1, yd1, ydd1)
    shapes = [np.shape(v) for v in values]
    shape = shapes[0] if shapes.count(shapes[0]) == 6 else np.broadcast_shapes(*shapes)
    boundary = np.empty((6,) + (shape or (1,)))
    for row, v in zip(boundary, values, strict=True):
        row[...] = v
    return q @ boundary


def evaluate_quintic(
    coefficients: NDArray[np.float64], t: ArrayLike, duration: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Position, velocity and acceleration of a quintic, continued linearly outside its span.

    Parameters
    ----------
    coefficients : ndarray, shape (6, n_dims)
        From :func:`quintic_coefficients`.
    t : array-like, shape (n_steps,)
        Times, s from the start of the polynomial.
    duration : float
        Span of the polynomial, s.

    Returns
    -------
    y : ndarray, shape (n_steps, n_dims), m
    yd : ndarray, shape (n_steps, n_dims), m/s
    ydd : ndarray, shape (n_steps, n_dims), m/s^2
        Zero outside ``[0, duration]``.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    tc = np.clip(t, 0.0, duration)
    powers = tc[:, None] ** np.arange(6)
    c = coefficients
    y = powers @ c
    yd = powers[:, :5] @ (c[1:] * np.arange(1, 6)[:, None])
    ydd = powers[:, :4] @ (c[2:] * np.array([2.0, 6.0, 12.0, 20.0])[:, None])
    outside = (t < 0.0) | (t > duration)
    if np.any(outside):
        y = y + yd * (t - tc)[:, None]
        ydd = np.where(outside[:, None], 0.0, ydd)
    return y, yd, ydd


def min_jerk(
    t: ArrayLike,
    y0: ArrayLike,
    goal: ArrayLike,
    duration: float | None = None,
    yd0: ArrayLike = 0.0,
    ydd0: ArrayLike = 0.0,
    yd1: ArrayLike = 0.0,
    ydd1: ArrayLike = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Minimum-jerk trajectory from ``y0`` to ``goal``, by default from rest to rest.

    Parameters
    ----------
    t : array-like, shape (n_steps,)
        Sample times, s; the movement starts at ``t[0]``.
    y0, goal : array-like, shape (n_dims,) or scalar
        Start and end positions, m.
    duration : float, optional
        Movement time, s; default ``t[-1] - t[0]``.
    yd0, ydd0, yd1, ydd1 : array-like, shape (n_dims,) or scalar
        Boundary velocities (m/s) and accelerations (m/s^2); zero by default.

    Returns
    -------
    y : ndarray, shape (n_steps, n_dims), m
    yd : ndarray, shape (n_steps, n_dims), m/s
    ydd : ndarray, shape (n_steps, n_dims), m/s^2
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    T = float(t[-1] - t[0]) if duration is None else float(duration)
    c = quintic_coefficients(y0, yd0, ydd0, goal, yd1, ydd1, T)
    return evaluate_quintic(c, t - t[0], T)
