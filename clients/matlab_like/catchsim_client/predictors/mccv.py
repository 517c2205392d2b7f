"""Monte Carlo cross-validation of the anticipation networks (docs/method.md section 2).

For each archetype sub-network and each layout (hidden neurons), K folds split the
cross-validation throws 75/25 into training and validation at random; every fold trains
one network, scaled on its own training split. Per layout the fold with the lowest
validation error is kept. Each sub-network's layout is then chosen by both protocols of
:mod:`.selection` from the same networks: ``clean`` (the lowest mean validation error,
before the test set is read) and ``test`` (the lowest test error, the dissertation's).
Sub-networks are chosen independently, so the two-network archetype may pair, say, 9
position neurons with 7 velocity neurons.

Errors: validation and test selection use the training objective, the MSE of the scaled
outputs (MATLAB ``mse`` after ``mapminmax``). Reported errors are in physical units: the
position error is the mean over throws of the Euclidean distance between predicted and true
release positions (m), the velocity error likewise (m/s), and per component the RMSE.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import platform
import time
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import torch
from numpy.typing import NDArray

from .batching import Data, batch_data, parameter_counts, select_data
from .fnn import (
    ARCHETYPES,
    OUTPUT_NAMES,
    POSITION,
    VELOCITY,
    Archetype,
    MinMax,
    NumpyFNN,
    Subnet,
    flatten_inputs,
)
from .init import nguyen_widrow
from .selection import best_folds, layouts_on_test, layouts_on_validation
from .trainer import TrainResult, train


def data_hash(X: NDArray, Y: NDArray) -> str:
    """sha256 of the float64 bytes of X then Y."""
    digest = hashlib.sha256()
    for a in (X, Y):
        digest.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return digest.hexdigest()


def release_errors(Y_pred: NDArray, Y_true: NDArray) -> dict[str, float]:
    """Position error (m) and velocity error (m/s) as mean Euclidean distances, and RMSEs.

    Parameters
    ----------
    Y_pred, Y_true : ndarray, shape (N, 6)
    """
    diff = np.asarray(Y_pred) - np.asarray(Y_true)
    out = {
        "position_error": float(np.linalg.norm(diff[:, POSITION], axis=1).mean()),
        "velocity_error": float(np.linalg.norm(diff[:, VELOCITY], axis=1).mean()),
    }
    for k, name in enumerate(OUTPUT_NAMES):
        out[f"rmse_{name}"] = float(np.sqrt(np.mean(diff[:, k] ** 2)))
    return out


@dataclass
class MCCVResult:
    """Everything a results table needs, as plain arrays, under both selection protocols.

    Attributes
    ----------
    archetype : str
    subnets : list of str
        Sub-network names, axis 1 of the arrays below.
    neurons : ndarray of int, shape (n_layouts,)
        Axis 0 of the arrays below.
    val_mse : ndarray, shape (n_layouts, n_subnets, folds)
        Best validation MSE of every fold's network (scaled units).
    epochs, best_epoch : ndarray of int, shape (n_layouts, n_subnets, folds)
    best_fold : ndarray of int, shape (n_layouts, n_subnets)
        The fold with the lowest validation MSE (both protocols keep it).
    test_mse : ndarray, shape (n_layouts, n_subnets)
        Scaled-output test MSE of each layout's best-fold network.
    test_rmse : ndarray, shape (n_layouts, n_subnets, 6)
        Test RMSE per output (m, m/s) of each best-fold network; NaN where it has no output.
    best_layout : dict of str to int
        Neuron count of each sub-network chosen by the clean protocol (lowest mean
        validation MSE; :func:`.selection.layouts_on_validation`).
    models : dict of (str, int) to Subnet
        The best-fold network of every (sub-network, neurons).
    best_model : NumpyFNN
        The clean protocol's layouts put together.
    test_errors : dict of str to float
        :func:`release_errors` of ``best_model`` on the test set, computed once, after
        selection.
    test_selected_layout : dict of str to int or None
        The dissertation's layouts (lowest test MSE; :func:`.selection.layouts_on_test`);
        None when the test MSE is not finite (test targets missing), where that protocol
        cannot select.
    test_selected_model : NumpyFNN or None
        Those layouts put together.
    test_selected_errors : dict of str to float or None
        :func:`release_errors` of ``test_selected_model`` on the same test set it was
        selected on, so biased low.
    wall_time : float
        Seconds spent training.
    options : dict
    """

    archetype: str
    subnets: list[str]
    neurons: NDArray[np.int64]
    val_mse: NDArray[np.float64]
    epochs: NDArray[np.int64]
    best_epoch: NDArray[np.int64]
    best_fold: NDArray[np.int64]
    test_mse: NDArray[np.float64]
    test_rmse: NDArray[np.float64]
    best_layout: dict[str, int]
    models: dict[tuple[str, int], Subnet]
    best_model: NumpyFNN
    test_errors: dict[str, float]
    test_selected_layout: dict[str, int] | None
    test_selected_model: NumpyFNN | None
    test_selected_errors: dict[str, float] | None
    wall_time: float
    options: dict = field(default_factory=dict)

    def to_rows(self) -> list[dict]:
        """One dict per (sub-network, layout): best fold, errors, epochs; table-ready.

        Validation columns (scaled-output MSE over the layout's ``folds`` networks):
        ``val_mse`` is the best fold's, the minimum over folds (best-of-K, biased low);
        ``val_mse_mean`` the mean, on which the clean protocol selects; ``val_mse_median``
        the median. ``test_mse`` and ``test_rmse_*`` are the best fold's on the test set.
        ``selected_clean`` and ``selected_test`` mark the layout each protocol chose.
        """
        chosen_by_test = self.test_selected_layout or {}
        rows = []
        for i, h in enumerate(self.neurons):
            for j, name in enumerate(self.subnets):
                fold = int(self.best_fold[i, j])
                row = {
                    "archetype": self.archetype,
                    "subnet": name,
                    "neurons": int(h),
                    "best_fold": fold,
                    "val_mse": float(self.val_mse[i, j, fold]),
                    "val_mse_mean": float(np.mean(self.val_mse[i, j])),
                    "val_mse_median": float(np.median(self.val_mse[i, j])),
                    "test_mse": float(self.test_mse[i, j]),
                    "epochs": int(self.epochs[i, j, fold]),
                    "best_epoch": int(self.best_epoch[i, j, fold]),
                    "selected_clean": self.best_layout[name] == int(h),
                    "selected_test": chosen_by_test.get(name) == int(h),
                }
                for k, out in enumerate(OUTPUT_NAMES):
                    if not np.isnan(self.test_rmse[i, j, k]):
                        row[f"test_rmse_{out}"] = float(self.test_rmse[i, j, k])
                rows.append(row)
        return rows


def _folds(
    rng: np.random.Generator, n: int, folds: int, train_fraction: float
) -> tuple[NDArray[np.int64], int]:
    """Row permutations of ``range(n)``, shape (folds, n), and how many rows train."""
    n_train = int(round(train_fraction * n))
    return np.stack([rng.permutation(n) for _ in range(folds)]), n_train


def _train_task(init: dict[str, NDArray], data: Data, options: dict, threads: int) -> TrainResult:
    torch.set_num_threads(threads)
    return train(init, data, **options)


def _train_all(
    tasks: list[tuple[dict[str, NDArray], Data]],
    options: dict,
    workers: int,
    threads: int,
    ray_address: str | None = None,
) -> list[TrainResult]:
    """Train every layout batch ``(initial weights, data)``: here, in ``workers`` processes,
    or as Ray tasks (one per batch) when ``ray_address`` is given."""
    if ray_address is not None:
        return _train_on_ray(tasks, options, threads, ray_address)
    if workers <= 1:
        return [_train_task(init, data, options, threads) for init, data in tasks]
    # The widest layouts go first so the last batches to finish are the cheap ones.
    order = sorted(range(len(tasks)), key=lambda i: -tasks[i][0]["W1"].shape[1])
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        futures = {i: pool.submit(_train_task, *tasks[i], options, threads) for i in order}
        return [futures[i].result() for i in range(len(tasks))]


def _train_on_ray(
    tasks: list[tuple[dict[str, NDArray], Data]], options: dict, threads: int, address: str
) -> list[TrainResult]:
    """One Ray task per layout batch, each given ``threads`` CPUs; the same function and
    inputs as a pool process gets, so the same results."""
    from catchsim_client.cluster import ray_session

    with ray_session(address) as ray:
        remote = ray.remote(num_cpus=threads)(_train_task)
        refs = [remote.remote(init, data, options, threads) for init, data in tasks]
        return list(ray.get(refs))


def _assemble(
    models: dict[tuple[str, int], Subnet], layout: dict[str, int], protocol: str, metadata: dict
) -> NumpyFNN:
    """The sub-networks of ``layout`` as one model; its metadata names the layouts and the
    selection protocol that chose them."""
    return NumpyFNN(
        [models[name, h] for name, h in layout.items()],
        {**metadata, "layouts": layout, "selection": protocol},
    )


def _test_scores(
    models: dict[tuple[str, int], Subnet],
    arch: Archetype,
    neurons: NDArray[np.int64],
    Xt: NDArray[np.float64],
    Y_test: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Test MSE (scaled), shape (n_layouts, n_subnets), and test RMSE per output (m, m/s),
    shape (n_layouts, n_subnets, 6) with NaN where a sub-network has no output, of every
    best-fold network."""
    test_mse = np.zeros((len(neurons), len(arch.subnets)))
    test_rmse = np.full(test_mse.shape + (6,), np.nan)
    for i, h in enumerate(neurons):
        for s, (name, cols) in enumerate(arch.subnets):
            net = models[name, int(h)]
            pred = net.predict(Xt)
            scaled = net.y_scale.transform(pred) - net.y_scale.transform(Y_test[:, cols])
            test_mse[i, s] = float(np.mean(scaled**2))
            test_rmse[i, s, list(cols)] = np.sqrt(np.mean((pred - Y_test[:, cols]) ** 2, axis=0))
    return test_mse, test_rmse


def run_mccv(
    X_cv: NDArray,
    Y_cv: NDArray,
    X_test: NDArray,
    Y_test: NDArray,
    archetype: str = "two",
    neurons: Iterable[int] = range(2, 21),
    folds: int = 50,
    max_iter: int = 5000,
    patience: int = 250,
    seed: int = 0,
    optimizer: str = "scg",
    train_fraction: float = 0.75,
    dtype: torch.dtype = torch.float32,
    threads: int | None = None,
    layouts_per_batch: int = 1,
    workers: int = 1,
    ray: str | None = None,
) -> MCCVResult:
    """Monte Carlo cross-validation sweep of one archetype.

    Parameters
    ----------
    X_cv : ndarray, shape (N, L, 6)
        Cross-validation inputs (m, m/s), first L phase-A samples.
    Y_cv : ndarray, shape (N, 6)
        Release position (m) and velocity (m/s).
    X_test, Y_test : ndarray, shapes (M, L, 6) and (M, 6)
        The fixed test set, never trained on. The clean protocol selects before
        ``Y_test`` is read; the test-set protocol selects on it.
    archetype : {"one", "two", "four"}
    neurons : iterable of int
        Layouts (hidden neurons) to sweep.
    folds : int
        K, the number of random splits.
    max_iter, patience, optimizer
        See :func:`.trainer.train`.
    seed : int
        Fixes the splits and the initial weights.
    train_fraction : float
        Training share of each split.
    dtype : torch.dtype
        Training precision; float32 by default (see ``docs/predictors.md``).
    threads : int, optional
        torch intra-op threads; default all cores.
    layouts_per_batch : int
        Layouts trained together in one batched model (zero-padded to the widest).
    workers : int
        Processes training layout batches side by side, each with ``threads`` threads;
        1 trains in this process.
    ray : str, optional
        Train the layout batches as Ray tasks instead (one per batch, ``threads`` CPUs
        each) on the cluster at this address (``auto``, ``local`` or ``ray://...``; needs
        the ``cluster`` extra); ``workers`` is then unused. Same results as the pool.

    Returns
    -------
    MCCVResult
        The clean protocol's model and errors, and the test-set protocol's beside them
        (:mod:`.selection`), both from the same trained fold networks.
    """
    arch = ARCHETYPES[archetype]
    neurons = np.array(sorted(set(neurons)), dtype=np.int64)
    threads = threads or torch.get_num_threads()
    torch.set_num_threads(threads)
    rng = np.random.default_rng(seed)
    Xc, Xt = flatten_inputs(X_cv), flatten_inputs(X_test)
    Y_cv, Y_test = np.asarray(Y_cv, dtype=float), np.asarray(Y_test, dtype=float)
    for what, x, y in (("cross-validation", Xc, Y_cv), ("test", Xt, Y_test)):
        if y.shape != (len(x), 6):
            raise ValueError(f"{what} targets must have shape ({len(x)}, 6), got {y.shape}")
    perms, n_train = _folds(rng, len(Xc), folds, train_fraction)
    x_scales = [MinMax.fit(Xc[p[:n_train]]) for p in perms]
    y_scales = [MinMax.fit(Y_cv[p[:n_train]]) for p in perms]
    S, n_out, n_in = len(arch.subnets), arch.max_outputs, Xc.shape[1]
    outputs = np.array([len(cols) for _, cols in arch.subnets] * folds)
    # Network b = f S + s is fold f's sub-network s; every network sees all N rows.
    targets = np.zeros((S * folds, len(Xc), n_out))
    train_rows = np.zeros((S * folds, len(Xc)), dtype=bool)
    for f, p in enumerate(perms):
        y = y_scales[f].transform(Y_cv)
        for s, (_, cols) in enumerate(arch.subnets):
            targets[f * S + s, :, : len(cols)] = y[:, cols]
            train_rows[f * S + s, p[:n_train]] = True
    net_scales = [x_scales[f] for f in range(folds) for _ in range(S)]

    shape = (len(neurons), S, folds)
    val_mse, epochs, best_epoch = np.zeros(shape), np.zeros(shape, int), np.zeros(shape, int)
    weights_of: dict[tuple[int, int, int], dict[str, NDArray]] = {}
    tasks, groups = [], []
    fold_data = batch_data(Xc, targets, train_rows, ~train_rows, net_scales, outputs, dtype)
    for first in range(0, len(neurons), layouts_per_batch):
        group = neurons[first : first + layouts_per_batch]
        per_net = np.repeat(group, S * folds)
        outs = np.tile(outputs, len(group))
        init = nguyen_widrow(rng, per_net, outs, n_in)
        data = select_data(fold_data, torch.arange(S * folds).repeat(len(group)))
        data["n_params"] = parameter_counts(per_net, outs, n_in)
        tasks.append((init, data))
        groups.append((first, per_net, outs))
    options = {"max_iter": max_iter, "patience": patience, "optimizer": optimizer}
    start = time.perf_counter()
    for (first, per_net, outs), result in zip(
        groups, _train_all(tasks, options, workers, threads, ray), strict=True
    ):
        for b in range(len(per_net)):
            g, rest = divmod(b, S * folds)
            f, s = divmod(rest, S)
            i = first + g
            val_mse[i, s, f] = result.best_val[b]
            epochs[i, s, f] = result.epochs[b]
            best_epoch[i, s, f] = result.best_epoch[b]
            h, o = int(per_net[b]), int(outs[b])
            weights_of[i, s, f] = {
                "W1": result.weights["W1"][b, :h],
                "b1": result.weights["b1"][b, :h],
                "W2": result.weights["W2"][b, :o, :h],
                "b2": result.weights["b2"][b, :o],
            }
    wall_time = time.perf_counter() - start

    options = {
        "folds": folds,
        "max_iter": max_iter,
        "patience": patience,
        "seed": seed,
        "optimizer": optimizer,
        "train_fraction": train_fraction,
        "dtype": str(dtype).removeprefix("torch."),
        "layouts_per_batch": layouts_per_batch,
        "workers": workers,
        "threads": threads,
    }
    metadata = {
        "L": int(np.asarray(X_cv).shape[1]),
        "archetype": archetype,
        "flatten": "sample-major [x y z vx vy vz] per sample",
        "data_hash": data_hash(X_cv, Y_cv),
        "training": options,
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "torch": torch.__version__,
        },
    }

    # The clean protocol's whole choice, folds and layouts, is made here from the
    # validation errors; Y_test is read only after it.
    best_fold = best_folds(val_mse)
    models: dict[tuple[str, int], Subnet] = {}
    for i, h in enumerate(neurons):
        for s, (name, cols) in enumerate(arch.subnets):
            f = int(best_fold[i, s])
            models[name, int(h)] = Subnet(
                columns=cols,
                x_scale=x_scales[f],
                y_scale=y_scales[f].select(cols),
                **weights_of[i, s, f],
            )
    names = [name for name, _ in arch.subnets]
    best_layout = dict(zip(names, neurons[layouts_on_validation(val_mse)].tolist(), strict=True))
    best_model = _assemble(models, best_layout, "clean", metadata)

    test_errors = release_errors(best_model.predict(Xt), Y_test)
    test_mse, test_rmse = _test_scores(models, arch, neurons, Xt, Y_test)
    test_selected_layout, test_model, test_selected_errors = None, None, None
    if not np.isnan(test_mse).any():
        chosen = neurons[layouts_on_test(test_mse)].tolist()
        test_selected_layout = dict(zip(names, chosen, strict=True))
        test_model = _assemble(models, test_selected_layout, "test", metadata)
        test_selected_errors = release_errors(test_model.predict(Xt), Y_test)
    return MCCVResult(
        archetype=archetype,
        subnets=names,
        neurons=neurons,
        val_mse=val_mse,
        epochs=epochs,
        best_epoch=best_epoch,
        best_fold=best_fold,
        test_mse=test_mse,
        test_rmse=test_rmse,
        best_layout=best_layout,
        models=models,
        best_model=best_model,
        test_errors=test_errors,
        test_selected_layout=test_selected_layout,
        test_selected_model=test_model,
        test_selected_errors=test_selected_errors,
        wall_time=wall_time,
        options=options,
    )
