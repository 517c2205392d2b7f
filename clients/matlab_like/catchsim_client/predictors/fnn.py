"""Feed-forward anticipation networks in plain numpy: archetypes, min-max scaling, prediction.

This module never imports torch, so the control loop can load a trained model and predict
with a numpy forward pass. Training (torch) lives in :mod:`.training`.

Inputs are the first L phase-A samples ``X (N, L, 6)`` flattened sample by sample, as a
MATLAB column would be built: ``[x1 y1 z1 vx1 vy1 vz1 x2 ... vzL]`` (m, m/s). Outputs are
the release state ``[x y z vx vy vz]`` (m, m/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

OUTPUT_NAMES = ("x", "y", "z", "vx", "vy", "vz")
POSITION = (0, 1, 2)
VELOCITY = (3, 4, 5)


@dataclass(frozen=True)
class Archetype:
    """How the six outputs are split over independent networks.

    Attributes
    ----------
    name : str
    subnets : tuple of (str, tuple of int)
        Each network's name and the output columns it predicts.
    """

    name: str
    subnets: tuple[tuple[str, tuple[int, ...]], ...]

    @property
    def max_outputs(self) -> int:
        return max(len(cols) for _, cols in self.subnets)


ARCHETYPES: dict[str, Archetype] = {
    "one": Archetype("one", (("all", POSITION + VELOCITY),)),
    "two": Archetype("two", (("position", POSITION), ("velocity", VELOCITY))),
    "four": Archetype("four", (("position", POSITION), ("vx", (3,)), ("vy", (4,)), ("vz", (5,)))),
}


def flatten_inputs(X: ArrayLike) -> NDArray[np.float64]:
    """``(N, L, 6)`` phase-A samples to ``(N, 6 L)`` network inputs (sample-major)."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 3 or X.shape[2] != 6:
        raise ValueError(f"expected X of shape (N, L, 6), got {X.shape}")
    return X.reshape(X.shape[0], -1)


@dataclass(frozen=True)
class MinMax:
    """MATLAB ``mapminmax``: per-feature affine map of the fitted range onto [-1, 1].

    ``scaled = gain * x + offset``. Constant features get gain 1 and map to 0, where
    ``mapminmax`` would divide by zero.

    Attributes
    ----------
    gain, offset : ndarray, shape (n_features,)
    """

    gain: NDArray[np.float64]
    offset: NDArray[np.float64]

    @classmethod
    def fit(cls, x: ArrayLike) -> MinMax:
        """Fit on ``x (N, n_features)``: the training split only."""
        x = np.asarray(x, dtype=float)
        lo, hi = x.min(axis=0), x.max(axis=0)
        span = hi - lo
        gain = np.where(span > 0, 2.0 / np.where(span > 0, span, 1.0), 1.0)
        offset = np.where(span > 0, -1.0 - lo * gain, -lo)
        return cls(gain, offset)

    def transform(self, x: ArrayLike) -> NDArray[np.float64]:
        return np.asarray(x, dtype=float) * self.gain + self.offset

    def inverse(self, y: ArrayLike) -> NDArray[np.float64]:
        return (np.asarray(y, dtype=float) - self.offset) / self.gain

    def select(self, columns: ArrayLike) -> MinMax:
        columns = np.asarray(columns)
        return MinMax(self.gain[columns], self.offset[columns])


@dataclass(frozen=True)
class Subnet:
    """One trained tanh-linear network with its own scaling.

    Attributes
    ----------
    columns : tuple of int
        Output columns (of the six) this network predicts.
    W1 : ndarray, shape (H, n_in)
    b1 : ndarray, shape (H,)
    W2 : ndarray, shape (n_out, H)
    b2 : ndarray, shape (n_out,)
    x_scale : MinMax over the n_in inputs
    y_scale : MinMax over the n_out outputs
    """

    columns: tuple[int, ...]
    W1: NDArray[np.float64]
    b1: NDArray[np.float64]
    W2: NDArray[np.float64]
    b2: NDArray[np.float64]
    x_scale: MinMax
    y_scale: MinMax

    @property
    def neurons(self) -> int:
        return int(self.W1.shape[0])

    def predict(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Outputs (..., n_out) in m or m/s for raw inputs ``x (..., n_in)``."""
        hidden = np.tanh(self.x_scale.transform(x) @ self.W1.T + self.b1)
        return self.y_scale.inverse(hidden @ self.W2.T + self.b2)


class NumpyFNN:
    """An archetype's trained networks; predicts the release state from phase-A samples.

    Parameters
    ----------
    subnets : list of Subnet
        Together they cover the six outputs once.
    metadata : dict
        JSON-serialisable description (L, archetype, layouts, data hash, options, versions).
    """

    def __init__(self, subnets: list[Subnet], metadata: dict | None = None) -> None:
        covered = sorted(c for s in subnets for c in s.columns)
        if covered != list(range(6)):
            raise ValueError(f"subnets must cover outputs 0..5 once, got {covered}")
        self.subnets = subnets
        self.metadata = dict(metadata or {})

    @property
    def n_inputs(self) -> int:
        return int(self.subnets[0].W1.shape[1])

    def predict(self, x: ArrayLike) -> NDArray[np.float64]:
        """Release state ``[x y z vx vy vz]`` (m, m/s).

        Parameters
        ----------
        x : array_like, shape (6 L,) or (N, 6 L) or (N, L, 6)
            Raw phase-A samples, flattened sample-major (see :func:`flatten_inputs`).

        Returns
        -------
        ndarray, shape (6,) or (N, 6)
        """
        x = np.asarray(x, dtype=float)
        if x.ndim == 3:
            x = flatten_inputs(x)
        out = np.empty(x.shape[:-1] + (6,))
        for net in self.subnets:
            out[..., net.columns] = net.predict(x)
        return out
