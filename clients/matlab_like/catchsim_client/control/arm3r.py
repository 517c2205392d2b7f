"""Kinematics of the spatial 3R (anthropomorphic) arm of the catching simulation.

Convention (world frame, z up, floor at z = 0):

- Link 1 (length ``l1``) is vertical: the shoulder sits at ``base + (0, 0, l1)``.
- Joint 1 rotates about world +z. ``q1 = 0`` turns the arm's plane toward +x (the thrower).
- Joints 2 and 3 rotate about the horizontal axis ``(sin q1, -cos q1, 0)`` (that is
  ``-y`` of link 1's frame), so positive angles lift the arm.
- ``q2`` is the elevation of the upper arm (length ``l2``) above the horizontal and
  ``q3`` the forearm's (length ``l3``) angle relative to the upper arm.
- Zero posture ``q = 0``: upper arm and forearm stretched horizontally toward +x at
  shoulder height, end-effector at ``base + (l2 + l3, 0, l1)``.

Forward kinematics, with ``r = l2 cos q2 + l3 cos(q2 + q3)`` and
``h = l2 sin q2 + l3 sin(q2 + q3)``::

    p = shoulder + (r cos q1, r sin q1, h)

This is Siciliano's anthropomorphic arm (Robotics: Modelling, Planning and Control,
sec. 2.9.4) with the DH parameters ``a = (0, l2, l3)``, ``alpha = (pi/2, 0, 0)``,
``d = (l1, 0, 0)``; ``det J = -l2 l3 sin q3 (l2 cos q2 + l3 cos(q2 + q3))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize

L1 = 0.3
L2 = 0.3
L3 = 0.3
BASE = (0.0, 0.0, 0.8)
# Dissertation: q1 < 105 deg, 0 < q2 < 150 deg, q3 < 180 deg; the lower bounds of q1 and
# q3 are not given and are read as symmetric.
Q_MIN = (np.deg2rad(-105.0), 0.0, np.deg2rad(-180.0))
Q_MAX = (np.deg2rad(105.0), np.deg2rad(150.0), np.deg2rad(180.0))
QDOT_MAX = (3.0, 3.0, 3.0)


@dataclass(frozen=True)
class Arm3R:
    """Spatial 3R arm: geometry, joint limits and joint speed limits.

    Parameters
    ----------
    l1, l2, l3 : float, m
        Vertical base link, upper arm and forearm lengths.
    base : tuple of 3 float, m
        World position of joint 1 (the foot of the vertical link).
    q_min, q_max : tuple of 3 float, rad
        Joint limits, inclusive.
    qdot_max : tuple of 3 float, rad/s
        Maximum speed of each joint.
    """

    l1: float = L1
    l2: float = L2
    l3: float = L3
    base: tuple[float, float, float] = BASE
    q_min: tuple[float, float, float] = Q_MIN
    q_max: tuple[float, float, float] = Q_MAX
    qdot_max: tuple[float, float, float] = QDOT_MAX

    @property
    def shoulder(self) -> NDArray[np.float64]:
        """World position of the shoulder (joints 2 and 3 axes), shape (3,), m."""
        return np.asarray(self.base, dtype=float) + np.array([0.0, 0.0, self.l1])

    @property
    def reach(self) -> tuple[float, float]:
        """Smallest and largest end-effector distance from the shoulder, m."""
        return abs(self.l2 - self.l3), self.l2 + self.l3

    def forward(self, q: ArrayLike) -> NDArray[np.float64]:
        """End-effector position.

        Parameters
        ----------
        q : array_like, shape (..., 3), rad
            Joint angles.

        Returns
        -------
        p : ndarray, shape (..., 3), m
            End-effector position in the world frame.
        """
        q = np.asarray(q, dtype=float)
        q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
        r = self.l2 * np.cos(q2) + self.l3 * np.cos(q2 + q3)
        h = self.l2 * np.sin(q2) + self.l3 * np.sin(q2 + q3)
        return self.shoulder + np.stack([r * np.cos(q1), r * np.sin(q1), h], axis=-1)

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Position Jacobian ``dp/dq``.

        Parameters
        ----------
        q : array_like, shape (..., 3), rad

        Returns
        -------
        J : ndarray, shape (..., 3, 3), m/rad
            ``J[..., i, j] = d p_i / d q_j``.
        """
        q = np.asarray(q, dtype=float)
        q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
        c1, s1 = np.cos(q1), np.sin(q1)
        c23, s23 = np.cos(q2 + q3), np.sin(q2 + q3)
        r = self.l2 * np.cos(q2) + self.l3 * c23
        h = self.l2 * np.sin(q2) + self.l3 * s23
        zero = np.zeros_like(q1)
        cols = [
            np.stack([-s1 * r, c1 * r, zero], axis=-1),
            np.stack([-c1 * h, -s1 * h, r], axis=-1),
            np.stack([-c1 * self.l3 * s23, -s1 * self.l3 * s23, self.l3 * c23], axis=-1),
        ]
        return np.stack(cols, axis=-1)

    def jacobian_det(self, q: ArrayLike) -> NDArray[np.float64]:
        """Determinant of the Jacobian, shape (...,), m^3."""
        q = np.asarray(q, dtype=float)
        q2, q3 = q[..., 1], q[..., 2]
        r = self.l2 * np.cos(q2) + self.l3 * np.cos(q2 + q3)
        return -self.l2 * self.l3 * np.sin(q3) * r

    def jacobian_inverse(self, q: ArrayLike) -> NDArray[np.float64]:
        """Closed-form inverse of the Jacobian.

        ``J = Rz(q1) M`` with ``M`` block-structured in the arm's plane (radial,
        tangential, vertical): the tangential row is ``r dq1`` and the radial/vertical
        rows are the planar 2R Jacobian of the upper arm and forearm, whose determinant
        is ``l2 l3 sin q3``. Inverting the blocks gives the inverse without a
        numerical solve.

        Parameters
        ----------
        q : array_like, shape (3,), rad

        Returns
        -------
        J_inv : ndarray, shape (3, 3), rad/m
            Infinite or NaN entries at a singularity (``sin q3 = 0`` or ``r = 0``);
            :func:`catchsim_client.control.ik.joint_velocity` handles those.
        """
        q1, q2, q3 = np.asarray(q, dtype=float)
        c1, s1 = np.cos(q1), np.sin(q1)
        c23, s23 = np.cos(q2 + q3), np.sin(q2 + q3)
        r = self.l2 * np.cos(q2) + self.l3 * c23
        h = self.l2 * np.sin(q2) + self.l3 * s23
        with np.errstate(divide="ignore", invalid="ignore"):
            planar = np.array([[self.l3 * c23, self.l3 * s23], [-r, -h]]) / (
                self.l2 * self.l3 * np.sin(q3)
            )
            m_inv = np.array(
                [
                    [0.0, 1.0 / r, 0.0],
                    [planar[0, 0], 0.0, planar[0, 1]],
                    [planar[1, 0], 0.0, planar[1, 1]],
                ]
            )
        rz_t = np.array([[c1, s1, 0.0], [-s1, c1, 0.0], [0.0, 0.0, 1.0]])
        return m_inv @ rz_t

    def manipulability(self, q: ArrayLike) -> NDArray[np.float64]:
        """Yoshikawa's manipulability ``sqrt(det(J J^T)) = |det J|``, shape (...,), m^3."""
        return np.abs(self.jacobian_det(q))

    def within_limits(self, q: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_]:
        """Whether joint angles ``q`` (shape (..., 3), rad) lie within the limits, (...,)."""
        q = np.asarray(q, dtype=float)
        lo, hi = np.asarray(self.q_min), np.asarray(self.q_max)
        return np.all((q >= lo - tol) & (q <= hi + tol), axis=-1)

    def clip(self, q: ArrayLike) -> NDArray[np.float64]:
        """Joint angles clipped to the limits, shape (..., 3), rad."""
        return np.clip(np.asarray(q, dtype=float), self.q_min, self.q_max)

    def best_manipulability_posture(self) -> NDArray[np.float64]:
        """Posture of largest manipulability within the joint limits.

        Manipulability does not depend on ``q1``, so ``q1 = 0`` (facing the thrower) is
        taken; ``(q2, q3)`` comes from a 1 degree grid refined by bounded L-BFGS-B. With
        the default arm this is ``(0, 35.26 deg, -70.53 deg)``: elbow below, hand at
        shoulder height ``l2 cos q2 + l3 cos(q2 + q3) = 0.49 m`` in front of the shoulder.

        Returns
        -------
        q : ndarray, shape (3,), rad
        """
        lo, hi = np.asarray(self.q_min)[1:], np.asarray(self.q_max)[1:]
        g2, g3 = np.meshgrid(
            np.linspace(lo[0], hi[0], int(np.degrees(hi[0] - lo[0])) + 1),
            np.linspace(lo[1], hi[1], int(np.degrees(hi[1] - lo[1])) + 1),
            indexing="ij",
        )
        grid = np.stack([np.zeros_like(g2), g2, g3], axis=-1)
        w = self.manipulability(grid)
        i = np.unravel_index(np.argmax(w), w.shape)
        res = minimize(
            lambda x: -self.manipulability(np.array([0.0, x[0], x[1]])),
            x0=np.array([g2[i], g3[i]]),
            method="L-BFGS-B",
            bounds=list(zip(lo, hi, strict=True)),
            options={"ftol": 1e-15, "gtol": 1e-12},
        )
        return np.array([0.0, res.x[0], res.x[1]])

    def inverse_kinematics(self, p: ArrayLike) -> NDArray[np.float64]:
        """All analytic inverse-kinematics solutions, ignoring joint limits.

        The four candidates are (arm plane toward the point, arm plane away from it and
        leaning over the vertical) x (elbow ``q3 >= 0``, elbow ``q3 <= 0``).

        Parameters
        ----------
        p : array_like, shape (..., 3), m
            End-effector positions in the world frame.

        Returns
        -------
        q : ndarray, shape (..., 4, 3), rad
            Angles wrapped to ``(-pi, pi]``; NaN where ``p`` is out of the arm's reach.
        """
        d = np.asarray(p, dtype=float) - self.shoulder
        dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
        rho = np.hypot(dx, dy)
        c3 = (rho**2 + dz**2 - self.l2**2 - self.l3**2) / (2.0 * self.l2 * self.l3)
        with np.errstate(invalid="ignore"):
            q3_abs = np.arccos(np.where(np.abs(c3) <= 1.0, c3, np.nan))
        sols = []
        for q1, planar_r in ((np.arctan2(dy, dx), rho), (np.arctan2(-dy, -dx), -rho)):
            for q3 in (q3_abs, -q3_abs):
                q2 = np.arctan2(dz, planar_r) - np.arctan2(
                    self.l3 * np.sin(q3), self.l2 + self.l3 * np.cos(q3)
                )
                sols.append(np.stack([q1, q2, q3], axis=-1))
        q = np.stack(sols, axis=-2)
        return np.arctan2(np.sin(q), np.cos(q))

    def is_reachable(self, p: ArrayLike) -> NDArray[np.bool_]:
        """Whether an inverse-kinematics solution within the joint limits exists.

        Parameters
        ----------
        p : array_like, shape (..., 3), m

        Returns
        -------
        reachable : ndarray of bool, shape (...,)
        """
        p = np.asarray(p, dtype=float)
        lo, hi = self.reach
        dist = np.linalg.norm(p - self.shoulder, axis=-1)
        # Most samples of a flight are far from the arm: the distance test rules them out
        # before the (costlier) inverse kinematics.
        in_shell = (dist >= lo) & (dist <= hi)
        reachable = np.zeros(dist.shape, dtype=bool)
        q = self.inverse_kinematics(p[in_shell])
        reachable[in_shell] = np.any(self.within_limits(q) & ~np.any(np.isnan(q), axis=-1), axis=-1)
        return reachable
