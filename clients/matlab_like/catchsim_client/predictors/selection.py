"""Which trained fold network each sub-network keeps: the two selection protocols.

Both start from the same Monte Carlo cross-validation sweep, every (layout, sub-network,
fold) network already trained, and keep, per (layout, sub-network), the fold with the
lowest validation MSE (:func:`best_folds`). They differ in how a sub-network's layout is
chosen:

- ``"clean"`` (the default): the layout with the lowest *mean* validation MSE over its
  folds (:func:`layouts_on_validation`), an honest estimate of what the layout achieves on unseen
  throws; the test set is first touched to report the chosen model's errors.
- ``"test"``: the layout whose best-fold network has the lowest *test* MSE
  (:func:`layouts_on_test`), the dissertation's protocol. The same test set then reports the
  error, so that error is biased low.

Ties go to the first (smallest) layout.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

PROTOCOLS: dict[str, str] = {
    "clean": "clean: validation-only selection",
    "test": "dissertation: test-set selection",
}
"""Selection protocols by name, with the label the studies print."""

DEFAULT = "clean"


def check_protocol(name: str) -> str:
    """``name`` if it is a protocol of :data:`PROTOCOLS`, else a ValueError."""
    if name not in PROTOCOLS:
        raise ValueError(f"selection protocol must be one of {sorted(PROTOCOLS)}, got {name!r}")
    return name


def _scores(a: ArrayLike, ndim: int, what: str) -> NDArray[np.float64]:
    """``a`` as floats, of ``ndim`` axes, none empty, with no NaN (+inf is allowed: it
    loses every comparison)."""
    a = np.asarray(a, dtype=float)
    if a.ndim != ndim or 0 in a.shape:
        raise ValueError(f"{what} must be a non-empty {ndim}-d array, got shape {a.shape}")
    if np.isnan(a).any():
        raise ValueError(f"{what} holds NaN: no layout can be selected on it")
    return a


def best_folds(val_mse: ArrayLike) -> NDArray[np.int64]:
    """The fold with the lowest validation MSE of each (layout, sub-network).

    Parameters
    ----------
    val_mse : array_like, shape (n_layouts, n_subnets, folds)
        Best validation MSE of every fold's network (scaled units).

    Returns
    -------
    ndarray of int, shape (n_layouts, n_subnets)
        Fold index into axis 2 of ``val_mse``.
    """
    return _scores(val_mse, 3, "val_mse").argmin(axis=2)


def layouts_on_validation(val_mse: ArrayLike) -> NDArray[np.int64]:
    """The clean protocol's layout of each sub-network: lowest mean validation MSE.

    The mean over folds, not the best fold's MSE: the minimum of K noisy estimates favours
    the layouts whose folds scatter most, and is biased low.

    Parameters
    ----------
    val_mse : array_like, shape (n_layouts, n_subnets, folds)
        Best validation MSE of every fold's network (scaled units).

    Returns
    -------
    ndarray of int, shape (n_subnets,)
        Layout index into axis 0 of ``val_mse``.
    """
    return _scores(val_mse, 3, "val_mse").mean(axis=2).argmin(axis=0)


def layouts_on_test(test_mse: ArrayLike) -> NDArray[np.int64]:
    """The dissertation's layout of each sub-network: lowest test MSE of its best fold.

    Parameters
    ----------
    test_mse : array_like, shape (n_layouts, n_subnets)
        Test MSE (scaled units) of each layout's best-fold network (:func:`best_folds`).

    Returns
    -------
    ndarray of int, shape (n_subnets,)
        Layout index into axis 0 of ``test_mse``.
    """
    return _scores(test_mse, 2, "test_mse").argmin(axis=0)
