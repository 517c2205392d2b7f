"""The tracker's most recent samples as fixed-shape arrays, with a validity mask.

A learning agent needs an observation of fixed shape, while the tracker reports a sample
every third or fourth control step (30 Hz camera, 100 Hz control) and may miss the ball or
the hand in any of them. :class:`SampleWindow` keeps the last ``size`` samples that the
step replies brought, newest first, and lays them out as arrays where a missing point is
zeros with its ``*_valid`` flag 0.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import NDArray

FIELDS = ("ball", "ball_velocity", "hand", "hand_velocity")
"""Vector fields of a tracker sample (each world, m or m/s)."""


class SampleWindow:
    """The last ``size`` tracker samples, newest first.

    Parameters
    ----------
    size : int
        Samples kept (slots of the observation).
    """

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"samples: {size} must be at least 1")
        self.size = size
        self._samples: deque[dict[str, Any]] = deque(maxlen=size)

    def clear(self) -> None:
        """Forget every sample (a new episode)."""
        self._samples.clear()

    def add(self, samples: Iterable[dict[str, Any]]) -> None:
        """Append a step reply's ``tracker`` samples (oldest first, as the server sends)."""
        self._samples.extend(samples)

    def latest_ball(self) -> NDArray[np.float64] | None:
        """The newest valid ball measurement (m, world), or None if none is kept."""
        for sample in reversed(self._samples):
            if sample.get("ball_valid") and sample.get("ball") is not None:
                return np.asarray(sample["ball"], dtype=float)
        return None

    def arrays(self, now: float) -> dict[str, NDArray[Any]]:
        """The window as arrays, slot 0 the newest sample.

        Parameters
        ----------
        now : float, s
            Simulation time the ages are taken at.

        Returns
        -------
        dict
            ``ball``, ``ball_velocity``, ``hand``, ``hand_velocity``: float32 (size, 3),
            zeros where not measured; ``ball_valid``, ``hand_valid``: int8 (size,), 1 where
            the point was measured; ``sample_age``: float32 (size,), s since capture, 0 in
            empty slots (``sample_valid`` 0).
        """
        out: dict[str, NDArray[Any]] = {k: np.zeros((self.size, 3), np.float32) for k in FIELDS}
        out["ball_valid"] = np.zeros(self.size, np.int8)
        out["hand_valid"] = np.zeros(self.size, np.int8)
        out["sample_valid"] = np.zeros(self.size, np.int8)
        out["sample_age"] = np.zeros(self.size, np.float32)
        for slot, sample in enumerate(reversed(self._samples)):
            out["sample_valid"][slot] = 1
            out["sample_age"][slot] = max(0.0, now - float(sample["time"]))
            for point in ("ball", "hand"):
                valid = bool(sample.get(f"{point}_valid")) and sample.get(point) is not None
                out[f"{point}_valid"][slot] = int(valid)
                for key in (point, f"{point}_velocity"):
                    if valid and sample.get(key) is not None:
                        out[key][slot] = sample[key]
        return out
