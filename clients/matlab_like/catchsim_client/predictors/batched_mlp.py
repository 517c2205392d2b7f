"""Many small tanh-linear networks evaluated and differentiated at once (:class:`BatchedMLP`).

Every network of a cross-validation sweep sees the same N input rows (the fold only decides
which rows train and which validate), so the networks share one input matrix ``X (N, n_in)``
and differ by per-network row masks, per-network targets and a per-network affine input
map (each fold's ``mapminmax``, expressed relative to the shared scaling). The map is folded
into the input weights, so the hidden pre-activations of all B networks are one large GEMM
``(B H, n_in + 1) @ (n_in + 1, N)`` and their input-weight gradients another, ``(B H, N)
@ (N, n_in + 1)``, a column of ones in the inputs carrying the hidden bias and its
gradient; large GEMMs run near peak where B small batched products do not. Activations are
laid out ``(B, H, N)`` with the rows innermost, so the elementwise work streams through
memory and the small output layer (O = 1 to 6) is a ``bmm`` over the B networks.

The loss that the optimiser sees is the sum of the B networks' training MSEs, so every
gradient row is one network's own gradient. Networks with fewer hidden neurons or outputs
than the batch's widest are zero-padded: a padded unit has zero input and output weights,
hence tanh(0) = 0 activations and exactly zero gradients, so it stays zero and the network
behaves as its own smaller layout.

Gradients are written by hand (one hidden layer) rather than by autograd: it skips the
input gradient and the graph bookkeeping, which is most of the cost at these sizes.
"""

from __future__ import annotations

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from .batching import Data


def hidden(data: Data, W1: Tensor, b1: Tensor) -> Tensor:
    """Pre-activations ``(B, H, N)`` of input weights ``W1 (B, H, n_in)``, ``b1 (B, H)``.

    Also the hidden layer's directional derivative, given a direction's input weights.
    """
    B, H, n_in = W1.shape
    bias = torch.baddbmm(b1.unsqueeze(2), W1, data["offset"].unsqueeze(2))
    folded = torch.cat([W1 * data["gain"].unsqueeze(1), bias], 2).view(B * H, n_in + 1)
    return torch.mm(folded, data["XT"]).view(B, H, -1)


def input_grad(data: Data, raw: Tensor) -> tuple[Tensor, Tensor]:
    """Gradients of W1 (B, H, n_in) and b1 (B, H) from ``raw = dA @ X`` (B, H, n_in + 1).

    ``dA (B, H, N)`` are the pre-activation gradients; X's ones column makes the last
    column of ``raw`` the bias gradient.
    """
    db1 = raw[:, :, -1].contiguous()
    dW1 = raw[:, :, :-1].mul(data["gain"].unsqueeze(1))
    return dW1.addcmul_(db1.unsqueeze(2), data["offset"].unsqueeze(1)), db1


def _output(data: Data, Z: Tensor, W2: Tensor, b2: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Training loss (B,), validation loss (B,) and training dE/dY (B, O, N) at Z."""
    err = torch.baddbmm(b2.unsqueeze(2), W2, Z).sub_(data["T"])
    sq = err.square()
    train_loss = (sq * data["w_train"]).sum((1, 2))
    val_loss = (sq.mul_(data["w_val"])).sum((1, 2))
    return train_loss, val_loss, err.mul_(data["w_train"]).mul_(2.0)


class BatchedMLP:
    """B one-hidden-layer networks ``y = W2 tanh(W1 x + b1) + b2`` on shared input rows.

    Parameters
    ----------
    weights : dict of ndarray
        ``W1 (B, H, n_in)``, ``b1 (B, H)``, ``W2 (B, O, H)``, ``b2 (B, O)``, in each
        network's own input and output scaling.
    dtype : torch.dtype
    """

    NAMES = ("W1", "b1", "W2", "b2")

    def __init__(self, weights: dict[str, NDArray[np.float64]], dtype: torch.dtype) -> None:
        self.params = [torch.tensor(weights[k], dtype=dtype) for k in self.NAMES]
        for p in self.params:
            p.requires_grad_(True)

    @property
    def batch_size(self) -> int:
        return self.params[0].shape[0]

    def select(self, index: Tensor) -> None:
        """Keep only the networks ``index`` (1-D long)."""
        for p in self.params:
            p.data = p.data[index]

    def mse(self, data: Data) -> tuple[Tensor, Tensor]:
        """Training and validation MSE of every network, each shape (B,), scaled units."""
        W1, b1, W2, b2 = (p.detach() for p in self.params)
        with torch.no_grad():
            Z = hidden(data, W1, b1).tanh_()
            train_loss, val_loss, _ = _output(data, Z, W2, b2)
        return train_loss, val_loss

    def loss_and_grad(self, data: Data) -> Tensor:
        """Training MSE (B,), with each parameter's ``.grad`` set to its gradient."""
        W1, b1, W2, b2 = (p.detach() for p in self.params)
        with torch.no_grad():
            Z = hidden(data, W1, b1).tanh_()
            loss, _, dY = _output(data, Z, W2, b2)
            dA = torch.ops.aten.tanh_backward(torch.bmm(W2.transpose(1, 2), dY), Z)
            raw = torch.mm(dA.flatten(0, 1), data["X"]).view(*dA.shape[:2], -1)
            grads = [*input_grad(data, raw), torch.bmm(dY, Z.transpose(1, 2)), dY.sum(2)]
        for p, g in zip(self.params, grads, strict=True):
            p.grad = g
        return loss
