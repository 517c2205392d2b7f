"""Discrete dynamic movement primitives (Ijspeert et al. 2013) and a final-velocity variant.

Transformation system, per dimension, with ``tau`` the time constant in s (the movement
lasts ``tau``; halving ``tau`` runs it twice as fast, the inverse of pydmps' ``tau``), ``g``
the goal and ``y0`` the start:

    tau * dz/dt = alpha_z * (beta_z * (g - y) - z) + f(x)
    tau * dy/dt = z
    tau * dx/dt = -alpha_x * x                                   (canonical system)

    f(x) = k * x * sum_i psi_i(x) w_i / sum_i psi_i(x),    psi_i(x) = exp(-h_i (x - c_i)^2)

``k = (g - y0) / (g_demo - y0_demo)`` makes the shape scale with the amplitude (Ijspeert's
``(g - y0)`` factor with the demonstration's amplitude folded into the weights, so a
dimension that does not move in the demonstration keeps ``k = 1`` instead of dividing by
zero). ``alpha_x = -ln 0.01``: the phase has fallen to 1 % at ``t = tau``. Centres are
equally spaced in time over ``[0, tau]``, ``c_i = exp(-alpha_x * i / (n_basis - 1))``; widths
are ``h_i = 1 / (c_{i+1} - c_i)^2`` (the last kernel takes its neighbour's), so each kernel
has fallen to ``exp(-1)`` at the next centre. Weights come from per-kernel locally weighted
regression of the forcing term demanded by the demonstration, with regressor ``x``.

Integration. With ``v = dy/dt`` the transformation system is linear in ``(y, v)``:

    dv/dt = -(alpha_z beta_z / tau^2) y - (alpha_z / tau) v + u(t),
    u = (alpha_z beta_z g + f(x)) / tau^2.

Each step is split into equal substeps of at most ``max_substep`` (1 ms). The phase is
computed exactly at every substep node, ``u`` is evaluated there with that phase, and the
linear system is integrated exactly for ``u`` linear between nodes (first-order-hold
discretisation). The state, the phase and the forcing term returned for an instant therefore
all belong to that instant; nothing is evaluated a step ahead or behind. The substeps of a
control step compose into one linear map ``s' = M s + G u_nodes``, so a step costs one
vectorised evaluation of the basis at ``n + 1`` phases and a few small matrix products.

Final velocity (:class:`FinalVelocityDMP`): Muelling et al. 2013, which replaces the fixed
goal by a fifth-order goal trajectory ``g(t)`` from the start state to ``(g_f, gd_f, 0)`` at
``t = tau`` (continued at ``gd_f`` afterwards):

    tau * dz/dt = alpha_z * (beta_z * (g(t) - y) + tau * dg/dt - z) + tau^2 d2g/dt2 + f(x)

Chosen over Kober et al. 2010's moving goal because the error ``y - g(t)`` starts at zero
with zero rate, so a non-zero final velocity adds no acceleration burst at the start: in
Kober's form the goal starts ``tau * gd_f`` behind its end point and moves at ``gd_f`` from
the first instant, which for ``alpha_z = 25`` gives an initial acceleration of
``alpha_z * gd_f * (1 - beta_z) / tau`` (about -260 m/s^2 for 2 m/s in 1 s) and a swing back
before the movement. Re-planning the quintic from the goal trajectory's current position,
velocity and acceleration also keeps a goal change mid-movement smooth, which catching
needs as the catch-point estimate improves.
"""

from __future__ import annotations

import math
from typing import Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from catchsim_client.control.min_jerk import quintic_coefficients

__all__ = ["DMP", "DMPStepper", "FinalVelocityDMP", "goal_jump_velocity_bound"]

Array = NDArray[np.float64]

_AMPLITUDE_EPS = 1e-10
_LOG_FLOOR = -700.0
_POWERS = np.arange(6)
# _DERIVATIVES[k] @ c: coefficients (6, n_dims) of the k-th time derivative of the polynomial
# with coefficients c; the transposes turn a row of powers of t into one of its derivatives.
_DERIVATIVES = np.stack(
    [np.linalg.matrix_power(np.diag(np.arange(1.0, 6.0), k=1), k) for k in range(3)]
)
_DERIVATIVES_T = _DERIVATIVES.transpose(0, 2, 1).copy()


def _transition(stiffness: float, damping: float, durations: Array) -> Array:
    """``exp(A d)`` for ``A = [[0, 1], [-stiffness, -damping]]`` and each duration ``d``.

    Closed form ``e^{mu d} (C I + S (A - mu I))`` with ``mu = -damping / 2``; ``C, S`` are
    cosh and sinh/r (overdamped), 1 and d (critical) or cos and sin/r (underdamped).

    Returns
    -------
    phi : ndarray, shape (n, 2, 2)
    """
    mu = -0.5 * damping
    disc = mu * mu - stiffness
    if disc > 0.0:
        r = math.sqrt(disc)
        c, s = np.cosh(r * durations), np.sinh(r * durations) / r
    elif disc < 0.0:
        r = math.sqrt(-disc)
        c, s = np.cos(r * durations), np.sin(r * durations) / r
    else:
        c, s = np.ones_like(durations), durations
    e = np.exp(mu * durations)
    phi = np.empty((durations.shape[0], 2, 2))
    phi[:, 0, 0] = e * (c - mu * s)
    phi[:, 0, 1] = e * s
    phi[:, 1, 0] = -stiffness * e * s
    phi[:, 1, 1] = e * (c - (damping + mu) * s)
    return phi


def _step_gains(stiffness: float, damping: float, dt: float, n: int) -> tuple[Array, Array]:
    """Exact map of ``n`` first-order-hold substeps: ``s(dt) = M s(0) + G u_nodes``.

    Returns
    -------
    m : ndarray, shape (2, 2)
    gains : ndarray, shape (2, n + 1)
        Column ``j`` multiplies the input at node ``j`` (time ``j dt / n``).
    """
    h = dt / n
    phi = _transition(stiffness, damping, np.asarray(h * np.arange(n + 1), dtype=np.float64))
    # One substep: s(h) = Phi s(0) + (ga - gb) u(0) + gb u(h), with
    # ga = A^-1 (Phi - I) B and gb = A^-1 (ga / h - B) for B = (0, 1), det A = stiffness.
    p01, p11 = phi[1, 0, 1], phi[1, 1, 1]
    ga = np.array([(-damping * p01 - (p11 - 1.0)) / stiffness, p01])
    gb = np.array([(-damping * ga[0] / h - (ga[1] / h - 1.0)) / stiffness, ga[0] / h])
    # Node j's input reaches the end through Phi^(n-1-j) from its own substep and
    # Phi^(n-j) from the one before it.
    back = phi[n - 1 :: -1]
    gains = np.zeros((2, n + 1))
    gains[:, :n] += (back @ (ga - gb)).T
    gains[:, 1:] += (back @ gb).T
    return phi[n], gains


class DMP:
    """Discrete dynamic movement primitive of Ijspeert et al. 2013, any number of dimensions.

    Parameters
    ----------
    n_dims : int
        Number of dimensions.
    n_basis : int
        Number of Gaussian kernels in phase.
    alpha_z : float
        Damping gain of the transformation system (dimensionless; time is in units of tau).
    beta_z : float, optional
        Stiffness gain; default ``alpha_z / 4`` (critically damped).
    alpha_x : float, optional
        Canonical-system gain; default ``-ln 0.01`` (phase at 1 % when ``t = tau``).
    max_substep : float
        Longest integration substep, s.

    Attributes
    ----------
    centers : ndarray, shape (n_basis,)
        Kernel centres in phase.
    widths : ndarray, shape (n_basis,)
        Kernel widths ``h_i``, 1/phase^2.
    weights_ : ndarray, shape (n_dims, n_basis), m
        Fitted kernel weights, for the demonstration's amplitude.
    y0_ : ndarray, shape (n_dims,), m
        Start of the demonstration.
    goal_ : ndarray, shape (n_dims,), m
        End of the demonstration.
    goal_velocity_ : ndarray, shape (n_dims,), m/s
        Velocity the demonstration ends with (zero for this class, which ends at rest).
    tau_ : float, s
        Duration of the demonstration.
    """

    def __init__(
        self,
        n_dims: int,
        n_basis: int = 50,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        alpha_x: float | None = None,
        *,
        max_substep: float = 1e-3,
    ) -> None:
        if n_dims < 1 or n_basis < 2:
            raise ValueError("need n_dims >= 1 and n_basis >= 2")
        if max_substep <= 0.0:
            raise ValueError("max_substep must be positive")
        self.n_dims = int(n_dims)
        self.n_basis = int(n_basis)
        self.alpha_z = float(alpha_z)
        self.beta_z = self.alpha_z / 4.0 if beta_z is None else float(beta_z)
        self.alpha_x = -math.log(0.01) if alpha_x is None else float(alpha_x)
        self.max_substep = float(max_substep)
        self.centers = np.exp(-self.alpha_x * np.linspace(0.0, 1.0, self.n_basis))
        spacing = np.abs(np.diff(self.centers))
        self.widths = 1.0 / np.append(spacing, spacing[-1]) ** 2

    def phase(self, t: ArrayLike, tau: float | None = None) -> Array:
        """Canonical-system phase ``x = exp(-alpha_x t / tau)``.

        Parameters
        ----------
        t : array-like, shape (n_steps,)
            Time since the movement started, s.
        tau : float, optional
            Time constant, s; default the demonstration's.

        Returns
        -------
        x : ndarray, shape (n_steps,)
        """
        tau = self.tau_ if tau is None else float(tau)
        return np.exp(-self.alpha_x * np.asarray(t, dtype=float) / tau)

    def basis(self, x: ArrayLike) -> Array:
        """Gaussian kernel activations ``psi_i(x)``, not normalised.

        Activations are floored at ``exp(-700)`` (about 1e-304): the normalising sum never
        vanishes, and ``exp`` stays off its slow path for results that underflow.

        Parameters
        ----------
        x : array-like, shape (n_steps,)
            Phase.

        Returns
        -------
        psi : ndarray, shape (n_steps, n_basis)
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return np.exp(np.maximum(-self.widths * (x[:, None] - self.centers) ** 2, _LOG_FLOOR))

    def _shape(self, x: Array) -> Array:
        """``x sum psi w / sum psi``: the forcing term at the demonstration's amplitude, m."""
        psi = self.basis(x)
        return (psi @ self.weights_.T) * (x / psi.sum(axis=1))[:, None]

    def _scale(self, y0: Array, goal: Array) -> Array:
        """Amplitude factor ``k`` per dimension; 1 where the demonstration does not move."""
        return (goal - y0) * self._inv_amplitude + self._fixed_scale

    def forcing(
        self, x: ArrayLike, y0: ArrayLike | None = None, goal: ArrayLike | None = None
    ) -> Array:
        """Forcing term ``f(x)`` of a movement from ``y0`` to ``goal``.

        Parameters
        ----------
        x : array-like, shape (n_steps,)
            Phase.
        y0, goal : array-like, shape (n_dims,), optional
            Start and goal, m; default the demonstration's.

        Returns
        -------
        f : ndarray, shape (n_steps, n_dims), m (``tau^2`` times an acceleration)
        """
        y0 = self.y0_ if y0 is None else np.asarray(y0, dtype=float)
        goal = self.goal_ if goal is None else np.asarray(goal, dtype=float)
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return self._shape(x) * self._scale(y0, goal)

    def goal_trajectory(
        self,
        t: ArrayLike,
        y0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        goal_velocity: ArrayLike | None = None,
    ) -> tuple[Array, Array, Array]:
        """The goal the attractor pulls towards, for a movement that starts at rest.

        Parameters
        ----------
        t : array-like, shape (n_steps,)
            Time since the movement started, s.
        y0, goal : array-like, shape (n_dims,), optional
            Start and goal, m; default the demonstration's.
        tau : float, optional
            Time constant, s; default the demonstration's.
        goal_velocity : array-like, shape (n_dims,), optional
            Final velocity, m/s; default the demonstration's.

        Returns
        -------
        g : ndarray, shape (n_steps, n_dims), m
        gd : ndarray, shape (n_steps, n_dims), m/s
        gdd : ndarray, shape (n_steps, n_dims), m/s^2
            For :class:`DMP` the fixed goal and zeros.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        shape = (t.shape[0], self.n_dims)
        goal = self.goal_ if goal is None else np.asarray(goal, dtype=float)
        return np.broadcast_to(goal, shape).copy(), np.zeros(shape), np.zeros(shape)

    def _end_velocity(self, yd_end: Array) -> Array:
        """The demonstration's final velocity as this formulation represents it."""
        return np.zeros(self.n_dims)

    def fit(
        self,
        t: ArrayLike,
        y: ArrayLike,
        yd: ArrayLike | None = None,
        ydd: ArrayLike | None = None,
    ) -> Self:
        """Learn the weights from one demonstration that starts at rest.

        Parameters
        ----------
        t : array-like, shape (n_steps,)
            Sample times, s; the movement lasts ``t[-1] - t[0]``, which becomes ``tau_``.
        y : array-like, shape (n_steps, n_dims), or (n_steps,) for one dimension, m
            Demonstrated positions.
        yd, ydd : array-like, shape like ``y``, optional
            Velocities (m/s) and accelerations (m/s^2); by default finite differences of
            ``y`` (``numpy.gradient``).

        Returns
        -------
        self : DMP
        """
        t = np.asarray(t, dtype=float)
        y = self._as_2d(y)
        yd = np.gradient(y, t, axis=0) if yd is None else self._as_2d(yd)
        ydd = np.gradient(yd, t, axis=0) if ydd is None else self._as_2d(ydd)
        if y.shape != (t.shape[0], self.n_dims) or yd.shape != y.shape or ydd.shape != y.shape:
            raise ValueError(f"expected y, yd, ydd of shape ({t.shape[0]}, {self.n_dims})")
        tau = float(t[-1] - t[0])
        if tau <= 0.0:
            raise ValueError("t must increase")
        self.tau_ = tau
        self.y0_ = y[0].copy()
        self.goal_ = y[-1].copy()
        self.goal_velocity_ = self._end_velocity(yd[-1])
        amplitude = self.goal_ - self.y0_
        moving = np.abs(amplitude) > _AMPLITUDE_EPS
        self._inv_amplitude = np.where(moving, 1.0 / np.where(moving, amplitude, 1.0), 0.0)
        self._fixed_scale = np.where(moving, 0.0, 1.0)
        tr = t - t[0]
        g, gd, gdd = self.goal_trajectory(tr)
        f_target = tau**2 * (ydd - gdd) - self.alpha_z * (self.beta_z * (g - y) + tau * (gd - yd))
        x = self.phase(tr)
        psi = self.basis(x)
        num = (psi * x[:, None]).T @ f_target
        den = psi.T @ (x * x)
        self.weights_ = (num / den[:, None]).T.copy()
        return self

    def _as_2d(self, a: ArrayLike) -> Array:
        a = np.asarray(a, dtype=float)
        return a[:, None] if a.ndim == 1 and self.n_dims == 1 else a

    def start(
        self,
        y0: ArrayLike | None = None,
        yd0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        goal_velocity: ArrayLike | None = None,
        ydd0: ArrayLike | None = None,
    ) -> DMPStepper:
        """Begin a movement from the current state, to be advanced with ``step``.

        Parameters
        ----------
        y0 : array-like, shape (n_dims,), optional
            Current position, m; default the demonstration's start.
        yd0, ydd0 : array-like, shape (n_dims,), optional
            Current velocity (m/s) and acceleration (m/s^2; only the final-velocity goal
            trajectory uses it); default zero.
        goal : array-like, shape (n_dims,), optional
            Goal, m; default the demonstration's.
        tau : float, optional
            Time constant, s; default the demonstration's.
        goal_velocity : array-like, shape (n_dims,), optional
            Velocity to arrive with, m/s; only :class:`FinalVelocityDMP` accepts non-zero.

        Returns
        -------
        stepper : DMPStepper
        """
        return DMPStepper(self, y0, yd0, ydd0, goal, tau, goal_velocity)

    def rollout(
        self,
        t: ArrayLike,
        y0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        goal_velocity: ArrayLike | None = None,
    ) -> tuple[Array, Array, Array]:
        """Run the primitive open loop from rest, sampled at ``t`` (the stepper, unattended).

        Parameters
        ----------
        t : array-like, shape (n_steps,)
            Sample times, s; the movement starts at ``t[0]``.
        y0, goal : array-like, shape (n_dims,), optional
            Start and goal, m; default the demonstration's.
        tau : float, optional
            Time constant, s; default the demonstration's. ``tau / 2`` is twice as fast.
        goal_velocity : array-like, shape (n_dims,), optional
            Velocity to arrive with, m/s; only :class:`FinalVelocityDMP` accepts non-zero.

        Returns
        -------
        y : ndarray, shape (n_steps, n_dims), m
        yd : ndarray, shape (n_steps, n_dims), m/s
        ydd : ndarray, shape (n_steps, n_dims), m/s^2
        """
        t = np.asarray(t, dtype=float)
        stepper = self.start(y0, None, goal, tau, goal_velocity)
        y = np.empty((t.shape[0], self.n_dims))
        yd = np.empty_like(y)
        ydd = np.empty_like(y)
        y[0], yd[0], ydd[0] = stepper.y, stepper.yd, stepper.ydd
        for k, dt in enumerate(np.diff(t), start=1):
            y[k], yd[k], ydd[k] = stepper.step(float(dt))
        return y, yd, ydd


class DMPStepper:
    """A primitive in progress, advanced one control step at a time (from :meth:`DMP.start`).

    ``step`` accepts a new goal, time constant or final velocity, effective from the current
    instant; the start ``y0`` of the amplitude scaling stays the movement's start, and a new
    ``tau`` keeps the phase where it is and changes only its rate.

    Attributes
    ----------
    t : float, s
        Time since the movement started.
    x : float
        Phase at ``t``.
    y, yd, ydd : ndarray, shape (n_dims,)
        Position (m), velocity (m/s) and acceleration (m/s^2) at ``t``.
    goal : ndarray, shape (n_dims,), m
    goal_velocity : ndarray, shape (n_dims,), m/s
    tau : float, s
    """

    def __init__(
        self,
        dmp: DMP,
        y0: ArrayLike | None,
        yd0: ArrayLike | None,
        ydd0: ArrayLike | None,
        goal: ArrayLike | None,
        tau: float | None,
        goal_velocity: ArrayLike | None,
    ) -> None:
        n = dmp.n_dims
        self._dmp = dmp
        self._ab = dmp.alpha_z * dmp.beta_z
        self._neg_widths = -dmp.widths
        # A column of ones makes the same product yield sum(psi) for the normalisation.
        self._weights_aug = np.hstack([dmp.weights_.T, np.ones((dmp.n_basis, 1))])
        self._y0 = dmp.y0_.copy() if y0 is None else self._vector(y0)
        self.t = 0.0
        self.x = 1.0
        self._s = np.zeros((2, n))
        self._s[0] = self._y0
        if yd0 is not None:
            self._s[1] = self._vector(yd0)
        self.tau = dmp.tau_ if tau is None else float(tau)
        self.goal = dmp.goal_.copy() if goal is None else self._vector(goal)
        self.goal_velocity = (
            dmp.goal_velocity_.copy() if goal_velocity is None else self._vector(goal_velocity)
        )
        self._check_goal_velocity(self.goal_velocity)
        self._scale = dmp._scale(self._y0, self.goal)
        self._map_key: tuple[float, float] | None = None
        ydd_start = np.zeros(n) if ydd0 is None else self._vector(ydd0)
        self._retime()
        self._plan(self._s[0].copy(), self._s[1].copy(), ydd_start)
        f0 = dmp._shape(np.ones(1))[0] * self._forcing_gain
        self.ydd = f0 + self._goal_input_now() - self._feedback @ self._s

    def _vector(self, a: ArrayLike) -> Array:
        return np.asarray(a, dtype=float).reshape(self._dmp.n_dims).copy()

    def _check_goal_velocity(self, goal_velocity: Array) -> None:
        if np.any(goal_velocity != 0.0):
            raise ValueError("DMP ends at rest; use FinalVelocityDMP for a final velocity")

    @property
    def y(self) -> Array:
        return self._s[0].copy()

    @property
    def yd(self) -> Array:
        return self._s[1].copy()

    def _retime(self) -> None:
        """Gains that depend on tau and goal: ``dv/dt = u - feedback @ (y, v)``."""
        tau = self.tau
        self._feedback = np.array([self._ab / (tau * tau), self._dmp.alpha_z / tau])
        self._forcing_gain = self._scale / (tau * tau)

    def _plan(self, g: Array, gd: Array, gdd: Array) -> None:
        """Set the goal input from the current instant, given the goal trajectory's state."""
        self._u_goal = self._ab * self.goal / self.tau**2
        self._drive: Array | None = None

    def _goal_state(self) -> tuple[Array, Array, Array]:
        zero = np.zeros(self._dmp.n_dims)
        return self.goal, zero, zero

    def _goal_input_now(self) -> Array:
        """Goal part of the input acceleration ``u`` at ``t``, m/s^2."""
        return self._u_goal

    def _goal_drive(self) -> tuple[Array, Array]:
        """Goal part of ``G u_nodes`` over the coming step, and of ``u`` at its end."""
        if self._drive is None:
            self._drive = np.multiply.outer(self._gain_sum, self._u_goal)
        return self._drive, self._u_goal

    def _set_step(self, dt: float) -> None:
        dmp = self._dmp
        n = max(1, math.ceil(dt / dmp.max_substep - 1e-9))
        self._map, self._gains = _step_gains(self._ab / self.tau**2, dmp.alpha_z / self.tau, dt, n)
        self._gain_sum = self._gains.sum(axis=1)
        self._offsets: Array = np.asarray((dt / n) * np.arange(n + 1), dtype=np.float64)
        self._decay = np.exp(-dmp.alpha_x * self._offsets / self.tau)
        self._map_key = (dt, self.tau)
        self._drive = None

    def step(
        self,
        dt: float,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        goal_velocity: ArrayLike | None = None,
    ) -> tuple[Array, Array, Array]:
        """Advance by ``dt``, after applying any new goal, time constant or final velocity.

        Parameters
        ----------
        dt : float
            Control step, s.
        goal : array-like, shape (n_dims,), optional
            New goal, m.
        tau : float, optional
            New time constant, s.
        goal_velocity : array-like, shape (n_dims,), optional
            New final velocity, m/s (:class:`FinalVelocityDMP` only).

        Returns
        -------
        y : ndarray, shape (n_dims,), m
        yd : ndarray, shape (n_dims,), m/s
        ydd : ndarray, shape (n_dims,), m/s^2
            The state at the end of the step (fresh arrays, safe to keep).
        """
        if goal is not None or tau is not None or goal_velocity is not None:
            self._change(goal, tau, goal_velocity)
        if self._map_key != (dt, self.tau):
            self._set_step(dt)
        xs = self.x * self._decay
        d = xs[:, None] - self._dmp.centers
        d *= d
        d *= self._neg_widths
        np.maximum(d, _LOG_FLOOR, out=d)
        sums = np.exp(d, out=d) @ self._weights_aug
        # The amplitude factor k and 1 / tau^2 are folded into the per-node normalisation.
        f = sums[:, :-1] * np.multiply.outer(xs / sums[:, -1], self._forcing_gain)
        drive, u_goal_end = self._goal_drive()
        s = self._map @ self._s + self._gains @ f + drive
        self._s = s
        self.x = float(xs[-1])
        self.t += dt
        self.ydd = f[-1] + u_goal_end - self._feedback @ s
        return s[0], s[1], self.ydd

    def _change(
        self, goal: ArrayLike | None, tau: float | None, goal_velocity: ArrayLike | None
    ) -> None:
        state = self._goal_state()
        if goal is not None:
            self.goal = self._vector(goal)
            self._scale = self._dmp._scale(self._y0, self.goal)
        if tau is not None:
            self.tau = float(tau)
        if goal_velocity is not None:
            gv = self._vector(goal_velocity)
            self._check_goal_velocity(gv)
            self.goal_velocity = gv
        self._retime()
        self._plan(*state)


class FinalVelocityDMP(DMP):
    """DMP that reaches its goal at ``t = tau`` with a chosen velocity (Muelling et al. 2013).

    The fixed goal of :class:`DMP` becomes a fifth-order goal trajectory from the start
    state (position, velocity, acceleration) to ``(goal, goal_velocity, 0)`` at ``t = tau``,
    continued at ``goal_velocity`` afterwards; the attractor follows it with velocity and
    acceleration feed-forward. The weights are learned against the demonstration's own goal
    trajectory (from rest to the demonstration's end state), so a demonstration that is
    itself minimum-jerk needs almost no forcing. Changing goal, ``tau`` or final velocity
    mid-movement re-plans the quintic from the goal trajectory's current state over the
    phase's remaining time ``tau (1 + ln(x) / alpha_x)``. Parameters and attributes as
    :class:`DMP`; ``goal_velocity_`` is the velocity the demonstration ends with.
    """

    def goal_trajectory(
        self,
        t: ArrayLike,
        y0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        goal_velocity: ArrayLike | None = None,
    ) -> tuple[Array, Array, Array]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        y0 = self.y0_ if y0 is None else np.asarray(y0, dtype=float)
        goal = self.goal_ if goal is None else np.asarray(goal, dtype=float)
        tau = self.tau_ if tau is None else float(tau)
        gv = self.goal_velocity_ if goal_velocity is None else np.asarray(goal_velocity, float)
        zero = np.zeros(self.n_dims)
        quintic = quintic_coefficients(y0, zero, zero, goal, gv, zero, tau)
        pieces = _goal_pieces(quintic, goal, gv, tau)
        g, gd, gdd = (_evaluate_pieces(d @ pieces, tau, t) for d in _DERIVATIVES)
        return g, gd, gdd

    goal_trajectory.__doc__ = DMP.goal_trajectory.__doc__

    def _end_velocity(self, yd_end: Array) -> Array:
        return yd_end.copy()

    def start(
        self,
        y0: ArrayLike | None = None,
        yd0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        goal_velocity: ArrayLike | None = None,
        ydd0: ArrayLike | None = None,
    ) -> DMPStepper:
        return _FinalVelocityStepper(self, y0, yd0, ydd0, goal, tau, goal_velocity)

    start.__doc__ = DMP.start.__doc__


def _goal_pieces(quintic: Array, goal: Array, goal_velocity: Array, span: float) -> Array:
    """A goal path as two polynomials in local time, shape (2, 6, n_dims).

    The quintic over ``[0, span]`` ends at ``(goal, goal_velocity, 0)``; the second piece is
    that end state moving on at constant velocity.
    """
    pieces = np.zeros((2,) + quintic.shape)
    pieces[0] = quintic
    pieces[1, 0] = goal - goal_velocity * span
    pieces[1, 1] = goal_velocity
    return pieces


def _evaluate_pieces(pieces: Array, span: float, t: Array) -> Array:
    """The piecewise polynomial ``pieces`` (2, 6, n_dims) at local times ``t``, (n, n_dims)."""
    powers = t[:, None] ** _POWERS
    if t[-1] <= span:
        return powers @ pieces[0]
    if t[0] > span:
        return powers @ pieces[1]
    return np.where((t <= span)[:, None], powers @ pieces[0], powers @ pieces[1])


class _FinalVelocityStepper(DMPStepper):
    """Stepper whose goal is a quintic, re-planned whenever goal, tau or final velocity change."""

    # Below this remaining time a quintic would need unbounded accelerations: the goal then
    # jumps to its end state and moves on at the final velocity.
    _MIN_REMAINING = 1e-6

    def _check_goal_velocity(self, goal_velocity: Array) -> None:
        """Any final velocity is allowed."""

    def _plan(self, g: Array, gd: Array, gdd: Array) -> None:
        dmp = self._dmp
        tau = self.tau
        remaining = tau * (1.0 + math.log(self.x) / dmp.alpha_x) if self.x > 0.0 else 0.0
        self._plan_t = self.t
        if remaining > self._MIN_REMAINING:
            zero = np.zeros(dmp.n_dims)
            quintic = quintic_coefficients(
                g, gd, gdd, self.goal, self.goal_velocity, zero, remaining
            )
            self._span = remaining
        else:
            quintic = np.zeros((6, dmp.n_dims))
            quintic[0], quintic[1] = self.goal, self.goal_velocity
            self._span = 0.0
        self._pieces = _goal_pieces(quintic, self.goal, self.goal_velocity, self._span)
        d = _DERIVATIVES
        to_input = (self._ab * d[0] + (dmp.alpha_z * tau) * d[1] + (tau * tau) * d[2]) / tau**2
        self._u_pieces = to_input @ self._pieces

    def _local_powers(self) -> tuple[Array, int]:
        local = self.t - self._plan_t
        return np.asarray(local**_POWERS, dtype=np.float64), 0 if local <= self._span else 1

    def _goal_state(self) -> tuple[Array, Array, Array]:
        powers, piece = self._local_powers()
        g, gd, gdd = (_DERIVATIVES_T @ powers) @ self._pieces[piece]
        return g, gd, gdd

    def _goal_input_now(self) -> Array:
        powers, piece = self._local_powers()
        return powers @ self._u_pieces[piece]

    def _goal_drive(self) -> tuple[Array, Array]:
        u = _evaluate_pieces(self._u_pieces, self._span, (self.t - self._plan_t) + self._offsets)
        return self._gains @ u, u[-1]


def goal_jump_velocity_bound(
    dmp: DMP, delta_goal: ArrayLike, dt: float, x: float = 1.0, tau: float | None = None
) -> Array:
    """Most a goal jump at phase ``x`` can move the velocity within one control step.

    The velocity's response to an acceleration impulse never exceeds 1 in magnitude when
    ``beta_z <= alpha_z / 4`` (no overshoot), so over a step of ``dt`` the velocity departs
    from the unperturbed run by at most ``dt * max |du|``, ``du`` the change of the input
    acceleration during the step. The integrator is exact for the piecewise-linear input it
    uses, so this holds for the discrete steps as well. With ``k' = 1 / (g_demo - y0_demo)``
    (zero for a dimension the demonstration does not move) and ``shape`` the forcing term at
    the demonstration's amplitude:

    - :class:`DMP`: the goal jumps, ``du = dg (alpha_z beta_z + k' shape(x)) / tau^2``,
      maximised over the phases the step visits. The two terms oppose each other early in
      the movement, where the forcing holds the attractor back.
    - :class:`FinalVelocityDMP`: the goal path is re-planned from its current state, so it
      departs from the old one as the quintic from rest to ``(dg, 0, 0)`` over the remaining
      time ``T``. With ``s = dt / T``: ``|du| tau^2 <= |dg| (alpha_z beta_z 10 s^3 + alpha_z
      tau 30 s^2 / T + tau^2 60 s / T^2 + |k' shape|)``. Requires ``T >= dt``.

    Parameters
    ----------
    dmp : DMP
        A fitted primitive with ``beta_z <= alpha_z / 4``.
    delta_goal : array-like, shape (n_dims,)
        Goal change, m.
    dt : float
        Control step, s.
    x : float
        Phase at the start of the step in which the goal changes.
    tau : float, optional
        Time constant in use, s; default the demonstration's.

    Returns
    -------
    bound : ndarray, shape (n_dims,), m/s
    """
    if dmp.beta_z > dmp.alpha_z / 4.0:
        raise ValueError("the bound needs beta_z <= alpha_z / 4 (no overshoot)")
    tau = dmp.tau_ if tau is None else float(tau)
    xs = np.linspace(x * math.exp(-dmp.alpha_x * dt / tau), x, 201)
    shape = dmp._shape(xs) * dmp._inv_amplitude
    ab = dmp.alpha_z * dmp.beta_z
    if isinstance(dmp, FinalVelocityDMP):
        remaining = tau * (1.0 + math.log(x) / dmp.alpha_x)
        if remaining < dt:
            raise ValueError("no bound for a re-plan less than one step before the end")
        s = dt / remaining
        path = ab * 10.0 * s**3 + dmp.alpha_z * tau * 30.0 * s**2 / remaining
        gain = path + tau * tau * 60.0 * s / remaining**2 + np.max(np.abs(shape), axis=0)
    else:
        gain = np.max(np.abs(ab + shape), axis=0)
    return np.abs(np.asarray(delta_goal, dtype=float)) * gain * (dt / tau**2)
