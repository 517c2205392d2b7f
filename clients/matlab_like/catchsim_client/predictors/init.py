"""Initial weights of a batch of one-hidden-layer networks (MATLAB ``initnw``)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def nguyen_widrow(
    rng: np.random.Generator, neurons: NDArray[np.int64], outputs: NDArray[np.int64], n_in: int
) -> dict[str, NDArray[np.float64]]:
    """MATLAB ``initnw`` weights for inputs already scaled to [-1, 1], zero-padded.

    Hidden layer: rows of random direction and magnitude ``0.7 H^(1/n_in)`` mapped onto
    tanh's active range [-2, 2], biases spread evenly across it. Linear output layer:
    uniform in [-1, 1], as ``initnw`` does for a transfer function of infinite range.

    Parameters
    ----------
    rng : numpy.random.Generator
    neurons, outputs : ndarray of int, shape (B,)
        Hidden neurons and outputs of each network.
    n_in : int
        Inputs per network.

    Returns
    -------
    dict of ndarray
        ``W1 (B, H, n_in)``, ``b1 (B, H)``, ``W2 (B, O, H)``, ``b2 (B, O)`` with H and O
        the largest neuron and output counts.
    """
    B, H, n_out = len(neurons), int(neurons.max()), int(outputs.max())
    W1, b1 = np.zeros((B, H, n_in)), np.zeros((B, H))
    W2, b2 = np.zeros((B, n_out, H)), np.zeros((B, n_out))
    for b, (h, o) in enumerate(zip(neurons, outputs, strict=True)):
        direction = rng.uniform(-1.0, 1.0, (h, n_in))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        magnitude = 0.7 * h ** (1.0 / n_in)
        W1[b, :h] = 2.0 * magnitude * direction
        if h > 1:
            b1[b, :h] = 2.0 * magnitude * np.linspace(-1.0, 1.0, h) * np.sign(W1[b, :h, 0])
        W2[b, :o, :h] = rng.uniform(-1.0, 1.0, (o, h))
        b2[b, :o] = rng.uniform(-1.0, 1.0, o)
    return {"W1": W1, "b1": b1, "W2": W2, "b2": b2}
