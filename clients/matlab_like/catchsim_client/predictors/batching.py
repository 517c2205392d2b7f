"""Training data of B networks that share their input rows (one cross-validation sweep).

A fold decides only which rows train and which validate, so the networks of a sweep share one
input matrix and differ by row weights, targets and an affine input map (see
:mod:`.batched_mlp`). A batch's data is a dict of tensors; :func:`select_data` keeps some of
its networks when a batch is compacted.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from .fnn import MinMax

Data = dict[str, Tensor]
"""Training data of a batch, see :func:`batch_data`."""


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
