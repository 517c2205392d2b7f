"""SCG's evaluations along a search direction for a :class:`.batched_mlp.BatchedMLP`."""

from __future__ import annotations

import torch
from torch import Tensor

from .batched_mlp import BatchedMLP, hidden, input_grad
from .batching import Data


def _cut(x: Tensor, rows: slice | None) -> Tensor:
    """Rows ``rows`` of x, or x itself for None (a chunk that is the whole batch)."""
    return x if rows is None else x[rows]


class MLPLine:
    """:class:`.scg.Line` of a :class:`BatchedMLP` that evaluates along d cheaply.

    The hidden pre-activations are affine in the step: with ``P`` the pre-activations at
    the current weights and ``Q`` the directional derivative for the direction, those at
    ``w + t d`` are ``P + t Q``. One GEMM per new direction (Q) and one per epoch (the
    input-weight gradient at ``alphak``) replace the two forward and two weight-gradient
    GEMMs of evaluating SCG's two trial points from scratch. Training and validation rows are
    evaluated together, so the validation error of each trial point is a by-product.
    ``P`` follows accepted steps and is recomputed exactly every ``refresh`` moves,
    bounding the rounding drift. The values are those of full evaluations up to rounding.

    A trial point is evaluated about ``chunk_bytes`` of activations (some networks) at a
    time, in scratch buffers kept from call to call and reused from chunk to chunk, so a
    large batch needs no whole-batch temporaries and no fresh allocation per epoch (chunks
    of 1 to 4 MB measured as fast as none at 40 and 400 networks). The scratch activations
    carry a row of ones, so each output-layer product also adds the output bias and each
    output-weight gradient also sums the bias gradient.

    Attributes
    ----------
    val : Tensor, shape (B,)
        Validation MSE at the current weights.
    """

    def __init__(
        self, model: BatchedMLP, data: Data, refresh: int = 50, chunk_bytes: int = 1 << 22
    ) -> None:
        self.model, self.refresh, self.chunk_bytes = model, refresh, chunk_bytes
        self.moves = 0
        self.direction: list[Tensor] = []
        self._set_data(data)
        self._exact()
        self.val = model.mse(data)[1]

    def _set_data(self, data: Data) -> None:
        self.data = data
        T = data["T"]
        B, n_out, N = T.shape
        H = self.model.params[0].shape[1]
        size = min(B, max(1, self.chunk_bytes // (H * N * T.element_size())))
        # Doubling is exact, so dE/dY = err * (2 w_train) has the bits of 2 (err w_train).
        w_grad = 2.0 * data["w_train"]
        # Per network, its (O N) squared errors times these two columns are its training and
        # validation MSE: one bmm in place of two weighted sums. The columns are stored as
        # rows, the layout in which MKL's batched product is fast (10x at 40 x 3 x 1000).
        w_loss = torch.stack([data["w_train"], data["w_val"]], 1)
        w_loss = w_loss.view(B, 2, n_out * N).transpose(1, 2)
        # Scratch [Z; 1] for the evaluation, [Z; (1 - Z^2) Q; 1] for the slope, and the
        # output layer's errors, squares and (slope) outputs with their derivatives.
        Z1, S = T.new_ones(size, H + 1, N), T.new_ones(size, 2 * H + 1, N)
        dZ, E, sq = (
            T.new_empty(size, H, N),
            T.new_empty(size, n_out, N),
            T.new_empty(size, n_out, N),
        )
        Y = T.new_empty(size, 2 * n_out, N)
        self.zeros = T.new_zeros(B, n_out, H)
        # Per chunk its rows (None: the whole batch, sliced by nothing) and the views of
        # constant and scratch tensors, made once: per-call slicing and allocation cost a
        # lone network as much as some of its arithmetic.
        self.chunks = []
        for i in range(0, B, size):
            rows = slice(i, min(i + size, B))
            n = rows.stop - rows.start
            views = {
                "T": T[rows],
                "w_grad": w_grad[rows],
                "w_loss": w_loss[rows],
                "Z1": Z1[:n],
                "Z1T": Z1[:n].transpose(1, 2),
                "Z": Z1[:n, :H],
                "dZ": dZ[:n],
                "dZ2": dZ[:n].view(n * H, N),
                "E": E[:n],
                "sq": sq[:n],
                "sq_rows": sq[:n].view(n, 1, n_out * N),
                "S": S[:n],
                "S_Z": S[:n, :H],
                "S_dZ": S[:n, H : 2 * H],
                "Y": Y[:n],
                "Y_out": Y[:n, :n_out],
                "Y_dt": Y[:n, n_out:],
            }
            self.chunks.append((None if n == B else rows, views))

    def _exact(self) -> None:
        W1, b1 = (p.detach() for p in self.model.params[:2])
        self.P = hidden(self.data, W1, b1)

    def set_direction(self, direction: list[Tensor]) -> None:
        self.direction = direction
        self.Q = hidden(self.data, direction[0], direction[1])

    def _output_weights(self, step: Tensor | None) -> tuple[Tensor, Tensor]:
        """Output weights ``W2 (B, n_out, H)`` and ``b2 (B, n_out)`` at ``w + step d``."""
        _, _, W2, b2 = (p.detach() for p in self.model.params)
        if step is None:
            return W2, b2
        return (
            torch.addcmul(W2, step.view(-1, 1, 1), self.direction[2]),
            torch.addcmul(b2, step.view(-1, 1), self.direction[3]),
        )

    def evaluate(self, step: Tensor | None) -> tuple[Tensor, list[Tensor]]:
        W2, b2 = self._output_weights(step)
        W2b = torch.cat([W2, b2.unsqueeze(2)], 2)
        W2T = W2.transpose(1, 2)
        P, X = self.P, self.data["X"]
        B, H, _ = P.shape
        A = P if step is None else torch.empty_like(P)
        losses = P.new_empty(B, 1, 2)
        raw = P.new_empty(B * H, X.shape[1])
        dW2b = torch.empty_like(W2b)
        for rows, v in self.chunks:
            if step is not None:
                torch.addcmul(
                    _cut(P, rows),
                    _cut(step, rows).view(-1, 1, 1),
                    _cut(self.Q, rows),
                    out=_cut(A, rows),
                )
            Z, E, dZ = v["Z"], v["E"], v["dZ"]
            torch.tanh(_cut(A, rows), out=Z)
            torch.bmm(_cut(W2b, rows), v["Z1"], out=E).sub_(v["T"])
            torch.square(E, out=v["sq"])
            torch.bmm(v["sq_rows"], v["w_loss"], out=_cut(losses, rows))
            E.mul_(v["w_grad"])
            torch.bmm(_cut(W2T, rows), E, out=dZ)
            torch.ops.aten.tanh_backward.grad_input(dZ, Z, grad_input=dZ)
            hidden_rows = None if rows is None else slice(rows.start * H, rows.stop * H)
            torch.mm(v["dZ2"], X, out=_cut(raw, hidden_rows))
            torch.bmm(E, v["Z1T"], out=_cut(dW2b, rows))
        loss, val = losses.view(B, 2).unbind(1)
        if step is not None:
            self._pending = (step, A, val)
        grads = [*input_grad(self.data, raw.view(B, H, -1)), dW2b[:, :, :H].contiguous()]
        return loss, [*grads, dW2b[:, :, H]]

    def slope(self, step: Tensor) -> Tensor:
        # d . g = <dY, dY/dt>, the outputs' derivative along d being
        # W2 (1 - Z^2) Q + D2 Z + db2: contracting the hidden layer first keeps the
        # (B, H, N) backward product out. Outputs and their derivatives are one bmm,
        # [Y; dY/dt] = [[W2, 0, b2], [D2, W2, db2]] [Z; (1 - Z^2) Q; 1].
        W2, b2 = self._output_weights(step)
        _, _, D2, dB2 = self.direction
        M = torch.cat(
            [
                torch.cat([W2, self.zeros, b2.unsqueeze(2)], 2),
                torch.cat([D2, W2, dB2.unsqueeze(2)], 2),
            ],
            1,
        )
        out = self.P.new_empty(len(W2))
        for rows, v in self.chunks:
            Q, Z = _cut(self.Q, rows), v["S_Z"]
            torch.addcmul(_cut(self.P, rows), _cut(step, rows).view(-1, 1, 1), Q, out=Z).tanh_()
            torch.ops.aten.tanh_backward.grad_input(Q, Z, grad_input=v["S_dZ"])
            torch.bmm(_cut(M, rows), v["S"], out=v["Y"])
            dY = v["Y_out"].sub_(v["T"]).mul_(v["w_grad"])
            torch.sum(v["Y_dt"].mul_(dY), (1, 2), out=_cut(out, rows))
        return out

    def move(self, step: Tensor, accept: Tensor) -> None:
        pending_step, A, val = self._pending
        if pending_step is not step:
            raise ValueError("move() must follow evaluate() with the same step")
        t = torch.where(accept, step, torch.zeros_like(step))
        for p, d in zip(self.model.params, self.direction, strict=True):
            p.data.add_(t.view(-1, *([1] * (d.dim() - 1))) * d)
        self.val = torch.where(accept, val, self.val)
        self.moves += 1
        if self.moves % self.refresh == 0:
            self._exact()
        elif bool(accept.all()):
            self.P = A
        else:
            # The addcmul that made A, so accepted networks get A bit for bit.
            self.P.addcmul_(t.view(-1, 1, 1), self.Q)

    def select(self, index: Tensor, data: Data) -> None:
        """Keep only the networks ``index`` (1-D long); ``data`` is already selected."""
        self._set_data(data)
        for name in ("P", "Q", "val"):
            setattr(self, name, getattr(self, name)[index])
        self.direction = [d[index] for d in self.direction]
