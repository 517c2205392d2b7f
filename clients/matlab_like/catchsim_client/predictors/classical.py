"""The classical predictor: least-squares parabola through the flight samples seen so far.

The dissertation's baseline fits x(t) and y(t) with straight lines and z(t) with a free
quadratic. Fixing the quadratic coefficient to ``-g/2`` is offered as an option because it
needs fewer samples and is less noisy early in the flight, but it is not the default.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .parabola import Parabola


def fit_parabola(t: ArrayLike, p: ArrayLike, gravity: float | None = None) -> Parabola:
    """Fit x, y linear and z quadratic in time by least squares.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (s).
    p : array_like, shape (n, 3)
        Observed ball positions (m).
    gravity : float or None
        None (default, as the dissertation) fits z's quadratic coefficient freely and needs
        ``n >= 3``. A value g (m/s^2) fixes the vertical acceleration to ``-g`` and needs
        ``n >= 2``.

    Returns
    -------
    Parabola
        Referenced at the latest sample time, where the fit is used for extrapolation.
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(p, dtype=float)
    if t.ndim != 1 or p.shape != (t.size, 3):
        raise ValueError(f"expected t (n,) and p (n, 3), got {t.shape} and {p.shape}")
    min_samples = 3 if gravity is None else 2
    if t.size < min_samples:
        raise ValueError(f"need at least {min_samples} samples, got {t.size}")
    t0 = float(t[-1])
    # Centring on the latest sample keeps the normal equations well conditioned and gives
    # p0, v0 directly at the time extrapolation starts from.
    dt = t - t0
    linear = np.column_stack([np.ones_like(dt), dt])
    coef_xy, *_ = np.linalg.lstsq(linear, p[:, :2], rcond=None)
    if gravity is None:
        quad = np.column_stack([np.ones_like(dt), dt, 0.5 * dt**2])
        coef_z, *_ = np.linalg.lstsq(quad, p[:, 2], rcond=None)
        az = float(coef_z[2])
    else:
        az = -float(gravity)
        coef_z, *_ = np.linalg.lstsq(linear, p[:, 2] - 0.5 * az * dt**2, rcond=None)
    return Parabola(
        t0=t0,
        p0=np.array([coef_xy[0, 0], coef_xy[0, 1], coef_z[0]]),
        v0=np.array([coef_xy[1, 0], coef_xy[1, 1], coef_z[1]]),
        a=np.array([0.0, 0.0, az]),
    )


class ClassicalPredictor:
    """Refit the parabola on every flight sample seen so far.

    Parameters
    ----------
    gravity : float or None
        See :func:`fit_parabola`.

    Attributes
    ----------
    parabola_ : Parabola
        The latest fit, set by :meth:`fit`.
    """

    def __init__(self, gravity: float | None = None) -> None:
        self.gravity = gravity

    def fit(self, t: ArrayLike, p: ArrayLike) -> ClassicalPredictor:
        """Fit on flight samples ``t`` (n,) s and ``p`` (n, 3) m; returns self."""
        self.parabola_ = fit_parabola(t, p, self.gravity)
        return self

    def predict(self, t: ArrayLike) -> np.ndarray:
        """Predicted position (m) at time(s) ``t`` (s); shape ``t.shape + (3,)``."""
        return self.parabola_.position(t)
