"""Training B networks together, each with its own early stopping (MATLAB ``train`` rules).

The batch is laid out by :mod:`.batching`, evaluated by :mod:`.batched_mlp`, and stepped by
:class:`.scg.BatchedSCG` along :class:`.mlp_line.MLPLine` (or by torch's Adam or L-BFGS).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from .batched_mlp import BatchedMLP
from .batching import select_data
from .mlp_line import MLPLine
from .scg import BatchedSCG

OPTIMIZERS = ("scg", "adam", "lbfgs")
STOP_REASONS = ("running", "validation", "max_iter", "min_grad")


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
) -> BatchedSCG | torch.optim.Adam | torch.optim.LBFGS:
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
        if isinstance(opt, BatchedSCG) and opt.perf is not None:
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
        if isinstance(opt, BatchedSCG):
            assert line is not None, "an MLPLine is built for every SCG run"
            opt.frozen = ~running
            train_loss = opt.step_line(line)
            val = line.val
        elif isinstance(opt, torch.optim.LBFGS):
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
