"""Training many small tanh-linear networks at once, with per-network early stopping.

B independent networks are stacked into weight tensors with a leading batch axis and
evaluated with ``torch.baddbmm``; the loss that the optimiser sees is the sum of the B
networks' losses, so every gradient row is one network's own gradient. Networks with fewer
hidden neurons or outputs than the batch's widest are zero-padded: a padded unit has zero
input and output weights, hence tanh(0) = 0 activations and exactly zero gradients, so it
stays zero and the network behaves as its own smaller layout.

Gradients are written by hand (one hidden layer) rather than by autograd: it skips the
input gradient and the graph bookkeeping, which is most of the cost at these sizes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from .scg import BatchedSCG

OPTIMIZERS = ("scg", "adam", "lbfgs")
STOP_REASONS = ("running", "validation", "max_iter", "min_grad")


def nguyen_widrow(
    rng: np.random.Generator, neurons: NDArray[np.int64], outputs: NDArray[np.int64], n_in: int
) -> dict[str, NDArray[np.float64]]:
    """MATLAB ``initnw`` weights for inputs already scaled to [-1, 1], zero-padded.

    Hidden layer: rows of random direction and magnitude ``0.7 H^(1/n_in)`` mapped onto
    tanh's active range [-2, 2], biases spread evenly across it. Linear output layer:
    uniform in [-1, 1], as ``initnw`` does for a transfer function of infinite range.

    Parameters
    ----------
    neurons, outputs : ndarray of int, shape (B,)
        Hidden neurons and outputs of each network.
    n_in : int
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


class BatchedMLP:
    """B one-hidden-layer networks ``y = W2 tanh(W1 x + b1) + b2``.

    Parameters
    ----------
    weights : dict of ndarray
        ``W1 (B, H, n_in)``, ``b1 (B, H)``, ``W2 (B, O, H)``, ``b2 (B, O)``.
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
        for p in self.params:
            p.data = p.data[index]

    def forward(self, X: Tensor) -> tuple[Tensor, Tensor]:
        """Hidden activations (B, N, H) and outputs (B, N, O) for inputs ``X (B, N, n_in)``."""
        W1, b1, W2, b2 = (p.detach() for p in self.params)
        Z = torch.baddbmm(b1.unsqueeze(1), X, W1.transpose(1, 2)).tanh_()
        return Z, torch.baddbmm(b2.unsqueeze(1), Z, W2.transpose(1, 2))

    def mse(self, X: Tensor, T: Tensor, mask: Tensor) -> Tensor:
        """Per-network mean squared error over rows and real outputs, shape (B,).

        ``mask (B, O)`` is 1 for a network's real outputs and 0 for padding.
        """
        with torch.no_grad():
            err = (self.forward(X)[1] - T).mul_(mask.unsqueeze(1))
            return err.square_().sum((1, 2)) / (X.shape[1] * mask.sum(1))

    def loss_and_grad(self, X: Tensor, T: Tensor, mask: Tensor) -> Tensor:
        """Per-network MSE (B,), with each parameter's ``.grad`` set to its gradient."""
        W1, b1, W2, b2 = (p.detach() for p in self.params)
        with torch.no_grad():
            Z, Y = self.forward(X)
            scale = 1.0 / (X.shape[1] * mask.sum(1))
            err = (Y - T).mul_(mask.unsqueeze(1))
            loss = err.square().sum((1, 2)) * scale
            dY = err.mul_((2.0 * scale).view(-1, 1, 1))
            grads = [None, None, torch.bmm(dY.transpose(1, 2), Z), dY.sum(1)]
            dA = torch.bmm(dY, W2).mul_(Z.square_().neg_().add_(1.0))
            grads[0] = torch.bmm(dA.transpose(1, 2), X)
            grads[1] = dA.sum(1)
        for p, g in zip(self.params, grads, strict=True):
            p.grad = g
        return loss


class MLPLine:
    """:class:`.scg.Line` of a :class:`BatchedMLP` that evaluates along d without GEMMs.

    The hidden pre-activations are affine in the step: with ``P = X W1^T + b1`` at the
    current weights and ``Q = X D1^T + db1`` for the direction, the pre-activations at
    ``w + t d`` are ``P + t Q``. One GEMM per new direction (Q) and one per accepted step
    (the input-weight gradient) replace the two forward and two weight-gradient GEMMs of
    evaluating SCG's two trial points from scratch; the validation split rides along the
    same way, so its error after each step costs no GEMM either. ``P`` follows accepted
    steps by ``P += t Q`` and is recomputed exactly every ``refresh`` steps, bounding the
    rounding drift. The values are the same as full evaluations up to rounding.
    """

    def __init__(self, model: BatchedMLP, data: dict[str, Tensor], refresh: int = 50) -> None:
        self.model, self.data, self.refresh = model, data, refresh
        self.moves = 0
        self.direction: list[Tensor] = []
        self._exact()

    def _exact(self) -> None:
        W1, b1 = (p.detach() for p in self.model.params[:2])
        self.P = torch.baddbmm(b1.unsqueeze(1), self.data["X_train"], W1.transpose(1, 2))
        self.Pv = torch.baddbmm(b1.unsqueeze(1), self.data["X_val"], W1.transpose(1, 2))
        self.val = self._outputs_loss(self.Pv, self.data["T_val"], 0.0)[0]

    def _outputs_loss(self, A: Tensor, T: Tensor, step: Tensor | float) -> tuple[Tensor, ...]:
        """Loss (B,), hidden Z, output error gradient dY and W2 at pre-activations A."""
        _, _, W2, b2 = (p.detach() for p in self.model.params)
        if self.direction:
            t = step.view(-1, 1, 1) if torch.is_tensor(step) else step
            W2 = W2 + t * self.direction[2]
            b2 = b2 + (t[:, :, 0] if torch.is_tensor(step) else t) * self.direction[3]
        Z = torch.tanh(A)
        mask = self.data["mask"]
        scale = 1.0 / (A.shape[1] * mask.sum(1))
        err = (torch.baddbmm(b2.unsqueeze(1), Z, W2.transpose(1, 2)) - T).mul_(mask.unsqueeze(1))
        loss = err.square().sum((1, 2)) * scale
        return loss, Z, err.mul_((2.0 * scale).view(-1, 1, 1)), W2

    def set_direction(self, direction: list[Tensor]) -> None:
        self.direction = direction
        D1, db1 = direction[0], direction[1].unsqueeze(1)
        self.Q = torch.baddbmm(db1, self.data["X_train"], D1.transpose(1, 2))
        self.Qv = torch.baddbmm(db1, self.data["X_val"], D1.transpose(1, 2))

    def _at(self, step: Tensor | None) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        if step is None:
            A, t = self.P, 0.0
        else:
            A, t = torch.addcmul(self.P, step.view(-1, 1, 1), self.Q), step
        loss, Z, dY, W2 = self._outputs_loss(A, self.data["T_train"], t)
        dA = torch.bmm(dY, W2).mul_(Z.square().neg_().add_(1.0))
        return loss, Z, dY, dA, A

    def evaluate(self, step: Tensor | None) -> tuple[Tensor, list[Tensor]]:
        loss, Z, dY, dA, A = self._at(step)
        grads = [
            torch.bmm(dA.transpose(1, 2), self.data["X_train"]),
            dA.sum(1),
            torch.bmm(dY.transpose(1, 2), Z),
            dY.sum(1),
        ]
        if step is not None:
            self._pending = (step, A)
        return loss, grads

    def slope(self, step: Tensor) -> Tensor:
        _, Z, dY, dA, _ = self._at(step)
        _, _, dW2, db2 = self.direction
        return (
            (dA * self.Q).sum((1, 2))
            + (torch.bmm(dY.transpose(1, 2), Z) * dW2).sum((1, 2))
            + (dY.sum(1) * db2).sum(1)
        )

    def move(self, step: Tensor, accept: Tensor) -> None:
        pending_step, A = self._pending
        if pending_step is not step:
            raise ValueError("move() must follow evaluate() with the same step")
        # The validation error at the trial point needs the output weights before the move.
        Av = torch.addcmul(self.Pv, step.view(-1, 1, 1), self.Qv)
        val = self._outputs_loss(Av, self.data["T_val"], step)[0]
        t = torch.where(accept, step, torch.zeros_like(step))
        for p, d in zip(self.model.params, self.direction, strict=True):
            p.data.add_(t.view(-1, *([1] * (d.dim() - 1))) * d)
        self.moves += 1
        if self.moves % self.refresh == 0:
            self._exact()
            return
        keep = accept.view(-1, 1, 1)
        self.P = torch.where(keep, A, self.P)
        self.Pv = torch.where(keep, Av, self.Pv)
        self.val = torch.where(accept, val, self.val)

    def select(self, index: Tensor, data: dict[str, Tensor]) -> None:
        self.data = data
        for name in ("P", "Pv", "Q", "Qv", "val"):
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
        ``X_train (B, n, n_in)``, ``T_train (B, n, O)``, ``X_val (B, m, n_in)``,
        ``T_val (B, m, O)``, ``mask (B, O)`` and ``n_params (B,)``, all in scaled units
        and in the dtype training should use.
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
    model = BatchedMLP(weights, data["X_train"].dtype)
    B = model.batch_size
    opt = _make_optimizer(optimizer, model, data["n_params"], lr)
    compact_below = 0.0 if optimizer == "lbfgs" else compact_below
    live = data
    line = MLPLine(model, live) if optimizer == "scg" else None
    ids = torch.arange(B)

    best = {k: v.copy() for k, v in weights.items()}
    best_val = model.mse(data["X_val"], data["T_val"], data["mask"]).double().numpy().copy()
    train_at_best = np.full(B, np.nan)
    best_epoch = np.zeros(B, dtype=np.int64)
    epochs = np.zeros(B, dtype=np.int64)
    stop = np.full(B, "running", dtype="<U10")
    val_fail = torch.zeros(B, dtype=torch.int64)
    running = torch.ones(B, dtype=torch.bool)

    def closure() -> Tensor:
        return model.loss_and_grad(live["X_train"], live["T_train"], live["mask"])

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
            live = {k: v[keep] for k, v in live.items()}
            if line is not None:
                line.select(keep, live)
            ids, val_fail, running = ids[keep], val_fail[keep], running[keep]
        if line is not None:
            opt.frozen = ~running
            train_loss = opt.step_line(line)
            val = line.val
        elif optimizer == "lbfgs":
            opt.step(scalar_closure)
            train_loss = model.mse(live["X_train"], live["T_train"], live["mask"])
        else:
            opt.zero_grad()
            train_loss = closure()
            opt.step()
        if line is None:
            val = model.mse(live["X_val"], live["T_val"], live["mask"])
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
