"""Training many small tanh-linear networks at once, with per-network early stopping.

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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from .fnn import MinMax
from .scg import BatchedSCG

OPTIMIZERS = ("scg", "adam", "lbfgs")
STOP_REASONS = ("running", "validation", "max_iter", "min_grad")
Data = dict[str, Tensor]
"""Training data of a batch, see :func:`batch_data`."""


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


def batch_data(
    X: NDArray[np.float64],
    targets: NDArray[np.float64],
    train_rows: NDArray[np.bool_],
    val_rows: NDArray[np.bool_],
    x_scales: Sequence[MinMax],
    outputs: NDArray[np.int64],
    dtype: torch.dtype,
) -> Data:
    """Tensors :func:`train` needs for B networks that share their input rows.

    Parameters
    ----------
    X : ndarray, shape (N, n_in)
        Unscaled inputs, the same rows for every network.
    targets : ndarray, shape (B, N, O)
        Each network's targets, already in its own output scaling; columns past
        ``outputs[b]`` are padding (any value).
    train_rows, val_rows : ndarray of bool, shape (B, N)
        Each network's training and validation rows (disjoint).
    x_scales : sequence of MinMax, length B
        Each network's input scaling (fitted on its training rows).
    outputs : ndarray of int, shape (B,)
        Real outputs of each network.
    dtype : torch.dtype
        Training precision.

    Returns
    -------
    dict of Tensor
        ``X (N, n_in + 1)``: X scaled by ``mapminmax`` over all N rows, with a column of
        ones, so that the input-weight-gradient GEMM also sums the bias gradient; ``XT``
        its transpose, so that the hidden GEMM also adds the bias.
        ``gain, offset (B, n_in)``: network b's inputs are ``gain[b] * X + offset[b]``.
        ``T (B, O, N)``: targets. ``w_train, w_val (B, O, N)``: loss weights, 1 / (rows x
        outputs) on a network's real outputs and split rows, else 0. ``mask (B, O)``: 1 on
        real outputs. :func:`train` also needs ``n_params``, see :func:`parameter_counts`.
    """
    common = MinMax.fit(X)
    # Composing the two affine maps in float64 keeps each fold's scaling exact up to the
    # training precision; the shared scaling keeps X (and so the GEMMs) well conditioned.
    gain = np.stack([s.gain / common.gain for s in x_scales])
    offset = np.stack([s.offset - s.gain * common.offset / common.gain for s in x_scales])
    n_out = targets.shape[2]
    mask = (np.arange(n_out)[None, :] < np.asarray(outputs)[:, None]).astype(float)

    def weights(rows: NDArray[np.bool_]) -> NDArray[np.float64]:
        per_row = rows / (rows.sum(1, keepdims=True) * mask.sum(1, keepdims=True))
        return mask[:, :, None] * per_row[:, None, :]

    Xs = np.column_stack([common.transform(X), np.ones(len(X))])
    arrays = {
        "X": Xs,
        "XT": np.ascontiguousarray(Xs.T),
        "gain": gain,
        "offset": offset,
        "T": np.ascontiguousarray(np.asarray(targets).transpose(0, 2, 1)),
        "w_train": weights(np.asarray(train_rows)),
        "w_val": weights(np.asarray(val_rows)),
        "mask": mask,
    }
    return {k: torch.tensor(v, dtype=dtype) for k, v in arrays.items()}


def parameter_counts(neurons: NDArray[np.int64], outputs: NDArray[np.int64], n_in: int) -> Tensor:
    """Real parameters of each network, shape (B,): SCG's restart period (``numel(X)``)."""
    neurons, outputs = np.asarray(neurons), np.asarray(outputs)
    return torch.tensor(neurons * (n_in + 1) + outputs * (neurons + 1))


def select_data(data: Data, index: Tensor) -> Data:
    """The networks ``index`` (1-D long) of a batch; the shared inputs stay shared."""
    return {k: v if k in SHARED else v[index] for k, v in data.items()}


SHARED = ("X", "XT")
"""Keys of :func:`batch_data` without a batch axis."""


def _hidden(data: Data, W1: Tensor, b1: Tensor) -> Tensor:
    """Pre-activations ``(B, H, N)`` of input weights ``W1 (B, H, n_in)``, ``b1 (B, H)``.

    Also the hidden layer's directional derivative, given a direction's input weights.
    """
    B, H, n_in = W1.shape
    bias = torch.baddbmm(b1.unsqueeze(2), W1, data["offset"].unsqueeze(2))
    folded = torch.cat([W1 * data["gain"].unsqueeze(1), bias], 2).view(B * H, n_in + 1)
    return torch.mm(folded, data["XT"]).view(B, H, -1)


def _input_grad(data: Data, raw: Tensor) -> tuple[Tensor, Tensor]:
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
            Z = _hidden(data, W1, b1).tanh_()
            train_loss, val_loss, _ = _output(data, Z, W2, b2)
        return train_loss, val_loss

    def loss_and_grad(self, data: Data) -> Tensor:
        """Training MSE (B,), with each parameter's ``.grad`` set to its gradient."""
        W1, b1, W2, b2 = (p.detach() for p in self.params)
        with torch.no_grad():
            Z = _hidden(data, W1, b1).tanh_()
            loss, _, dY = _output(data, Z, W2, b2)
            dA = torch.ops.aten.tanh_backward(torch.bmm(W2.transpose(1, 2), dY), Z)
            raw = torch.mm(dA.flatten(0, 1), data["X"]).view(*dA.shape[:2], -1)
            grads = [*_input_grad(data, raw), torch.bmm(dY, Z.transpose(1, 2)), dY.sum(2)]
        for p, g in zip(self.params, grads, strict=True):
            p.grad = g
        return loss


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
        self.P = _hidden(self.data, W1, b1)

    def set_direction(self, direction: list[Tensor]) -> None:
        self.direction = direction
        self.Q = _hidden(self.data, direction[0], direction[1])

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
        grads = [*_input_grad(self.data, raw.view(B, H, -1)), dW2b[:, :, :H].contiguous()]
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


@dataclass
class TrainResult:
    """Outcome of :func:`train`, one entry per network.

    Attributes
    ----------
    weights : dict of ndarray
        Best-validation weights, shapes as in :class:`BatchedMLP`.
    best_val : ndarray, shape (B,)
        Lowest validation MSE (scaled units).
    train_at_best : ndarray, shape (B,)
        Training MSE at the best-validation epoch.
    best_epoch : ndarray of int, shape (B,)
        Epochs run when the best weights were reached (0: the initial weights).
    epochs : ndarray of int, shape (B,)
        Epochs run before stopping.
    stop : ndarray of str, shape (B,)
        One of ``validation``, ``max_iter``, ``min_grad``.
    """

    weights: dict[str, NDArray[np.float64]]
    best_val: NDArray[np.float64]
    train_at_best: NDArray[np.float64]
    best_epoch: NDArray[np.int64]
    epochs: NDArray[np.int64]
    stop: NDArray[np.str_]


def _make_optimizer(
    name: str, model: BatchedMLP, restart_every: Tensor, lr: float
) -> torch.optim.Optimizer:
    if name == "scg":
        return BatchedSCG(model.params, restart_every=restart_every)
    if name == "adam":
        return torch.optim.Adam(model.params, lr=lr)
    if name == "lbfgs":
        return torch.optim.LBFGS(model.params, lr=1.0, max_iter=1, line_search_fn="strong_wolfe")
    raise ValueError(f"optimizer must be one of {OPTIMIZERS}, got {name!r}")


def _select_adam_state(opt: torch.optim.Optimizer, index: Tensor) -> None:
    for state in opt.state.values():
        for key, value in state.items():
            if torch.is_tensor(value) and value.dim() > 0:
                state[key] = value[index]


def train(
    weights: dict[str, NDArray[np.float64]],
    data: dict[str, Tensor],
    *,
    max_iter: int = 5000,
    patience: int = 250,
    optimizer: str = "scg",
    min_grad: float = 1e-6,
    lr: float = 1e-2,
    compact_below: float = 0.75,
) -> TrainResult:
    """Train B networks together, each stopping on its own (MATLAB ``train`` rules).

    Every epoch each running network takes one optimiser step and is evaluated on its
    validation split; a network stops after ``patience`` epochs of validation error above
    its best (equal errors count neither way, as in MATLAB), after ``max_iter`` epochs, or
    (SCG only) when its gradient norm falls to ``min_grad``. Its best-validation weights are
    returned. Stopped networks are dropped from the batch once fewer than ``compact_below``
    of it still run, so the tail of a sweep costs only what still trains.

    Parameters
    ----------
    weights : dict of ndarray
        Initial weights, see :class:`BatchedMLP`.
    data : dict of Tensor
        From :func:`batch_data`, in the dtype training should use, with ``n_params``
        (:func:`parameter_counts`).
    max_iter, patience : int
    optimizer : {"scg", "adam", "lbfgs"}
        L-BFGS couples the batch through its shared line search and history, so it is
        not equivalent to separate training and never compacts; SCG and Adam are exact.
    min_grad : float
        MATLAB's ``min_grad`` (1e-6), on the gradient of the scaled MSE.
    lr : float
        Adam's learning rate.
    compact_below : float
        Running fraction below which the batch is compacted.
    """
    model = BatchedMLP(weights, data["X"].dtype)
    B = model.batch_size
    opt = _make_optimizer(optimizer, model, data["n_params"], lr)
    compact_below = 0.0 if optimizer == "lbfgs" else compact_below
    live = data
    line = MLPLine(model, live) if optimizer == "scg" else None
    ids = torch.arange(B)

    best = {k: v.copy() for k, v in weights.items()}
    best_val = model.mse(data)[1].double().numpy().copy()
    train_at_best = np.full(B, np.nan)
    best_epoch = np.zeros(B, dtype=np.int64)
    epochs = np.zeros(B, dtype=np.int64)
    stop = np.full(B, "running", dtype="<U10")
    val_fail = torch.zeros(B, dtype=torch.int64)
    running = torch.ones(B, dtype=torch.bool)

    def closure() -> Tensor:
        return model.loss_and_grad(live)

    def scalar_closure() -> Tensor:
        return closure().sum()

    for epoch in range(max_iter + 1):
        reason = np.full(len(ids), "", dtype="<U10")
        reason[(val_fail >= patience).numpy()] = "validation"
        if epoch == max_iter:
            reason[:] = "max_iter"
        if optimizer == "scg" and opt.perf is not None:
            reason[(opt.gradient_norm() <= min_grad).numpy()] = "min_grad"
        newly = torch.from_numpy(reason != "") & running
        if bool(newly.any()):
            stop[ids[newly].numpy()] = reason[newly.numpy()]
            epochs[ids[newly].numpy()] = epoch
            running &= ~newly
        if not bool(running.any()):
            break
        if running.sum() < compact_below * len(ids):
            keep = torch.nonzero(running).squeeze(1)
            model.select(keep)
            if isinstance(opt, BatchedSCG):
                opt.select(keep)
            else:
                _select_adam_state(opt, keep)
            live = select_data(live, keep)
            if line is not None:
                line.select(keep, live)
            ids, val_fail, running = ids[keep], val_fail[keep], running[keep]
        if line is not None:
            opt.frozen = ~running
            train_loss = opt.step_line(line)
            val = line.val
        elif optimizer == "lbfgs":
            opt.step(scalar_closure)
            train_loss, val = model.mse(live)
        else:
            opt.zero_grad()
            closure()
            opt.step()
            train_loss, val = model.mse(live)
        improved = (val < torch.from_numpy(best_val[ids.numpy()]).to(val.dtype)) & running
        worse = (val > torch.from_numpy(best_val[ids.numpy()]).to(val.dtype)) & running
        val_fail = torch.where(improved, 0, val_fail + worse.long())
        if bool(improved.any()):
            rows, where = ids[improved].numpy(), improved
            best_val[rows] = val[where].double().numpy()
            train_at_best[rows] = train_loss.detach()[where].double().numpy()
            best_epoch[rows] = epoch + 1
            for name, p in zip(BatchedMLP.NAMES, model.params, strict=True):
                best[name][rows] = p.detach()[where].double().numpy()
    return TrainResult(best, best_val, train_at_best, best_epoch, epochs, stop)
