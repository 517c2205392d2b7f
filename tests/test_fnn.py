"""Networks, scaling, batched training, the cross-validation sweep and model files."""

import numpy as np
import pytest
import torch

from catchsim_client.predictors.batched_mlp import BatchedMLP
from catchsim_client.predictors.batching import batch_data, parameter_counts, select_data
from catchsim_client.predictors.fnn import ARCHETYPES, MinMax, NumpyFNN, flatten_inputs
from catchsim_client.predictors.init import nguyen_widrow
from catchsim_client.predictors.mccv import release_errors, run_mccv
from catchsim_client.predictors.mlp_line import MLPLine
from catchsim_client.predictors.model_io import load_model, save_model
from catchsim_client.predictors.scg import BatchedSCG
from catchsim_client.predictors.trainer import train


def test_minmax_maps_training_range_to_unit_interval():
    x = np.array([[0.0, 5.0, 2.0], [4.0, 7.0, 2.0], [1.0, 6.0, 2.0]])
    scale = MinMax.fit(x)
    scaled = scale.transform(x)
    np.testing.assert_allclose(scaled.min(0), [-1, -1, 0])
    np.testing.assert_allclose(scaled.max(0), [1, 1, 0])
    np.testing.assert_allclose(scale.inverse(scaled), x)


def test_flatten_is_sample_major():
    X = np.arange(2 * 3 * 6, dtype=float).reshape(2, 3, 6)
    flat = flatten_inputs(X)
    assert flat.shape == (2, 18)
    np.testing.assert_array_equal(flat[1, 6:12], X[1, 1])


def _weights(neurons, outputs, n_in=5, seed=0):
    rng = np.random.default_rng(seed)
    return nguyen_widrow(rng, np.asarray(neurons), np.asarray(outputs), n_in)


def _regression(n, seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 5))
    y = np.column_stack([np.tanh(x @ [1.0, -0.5, 0.3, 0.0, 0.2]), x[:, 0] * 0.5])
    return x, y


def _folds(x, y, outputs, seed, n_train):
    """Per-network random splits of shared rows, each scaled on its own training rows.

    Returns the :func:`batch_data` tensors (float64) and, per network, its own scaled
    inputs, targets and split, the plain formulation the shared-row path must reproduce.
    """
    rng = np.random.default_rng(seed)
    B, n_out = len(outputs), max(outputs)
    train_rows = np.zeros((B, len(x)), dtype=bool)
    targets = np.zeros((B, len(x), n_out))
    x_scales, plain = [], []
    for b, o in enumerate(outputs):
        rows = rng.permutation(len(x))[:n_train]
        train_rows[b, rows] = True
        x_scales.append(MinMax.fit(x[rows]))
        cols = [(b + k) % y.shape[1] for k in range(o)]
        targets[b, :, :o] = MinMax.fit(y[rows][:, cols]).transform(y[:, cols])
        plain.append((x_scales[b].transform(x), targets[b, :, :o], train_rows[b]))
    data = batch_data(x, targets, train_rows, ~train_rows, x_scales, outputs, torch.float64)
    return data, plain


def _plain_loss(params, b, plain, rows):
    """Network b's MSE on its own scaled inputs, by autograd-friendly torch operations."""
    x, t, train_rows = plain[b]
    keep = train_rows if rows == "train" else ~train_rows
    W1, b1, W2, b2 = params
    o = t.shape[1]
    X = torch.tensor(x[keep])
    Y = torch.tanh(X @ W1[b].T + b1[b]) @ W2[b, :o].T + b2[b, :o]
    return ((Y - torch.tensor(t[keep])) ** 2).mean()


def test_hand_gradient_matches_autograd_with_padding():
    x, y = _regression(9, 0)
    data, plain = _folds(x, y, [2, 1], seed=1, n_train=7)
    model = BatchedMLP(_weights([3, 2], [2, 1]), torch.float64)
    loss = model.loss_and_grad(data)
    hand = [p.grad.clone() for p in model.params]
    params = [p.detach().clone().requires_grad_(True) for p in model.params]
    auto_loss = torch.stack([_plain_loss(params, b, plain, "train") for b in range(2)])
    auto_loss.sum().backward()
    torch.testing.assert_close(loss, auto_loss.detach())
    for h, a in zip(hand, params, strict=True):
        torch.testing.assert_close(h, a.grad)
    # Padded units and outputs get exactly zero gradient, so they stay at zero.
    assert torch.all(hand[0][1, 2] == 0) and torch.all(hand[2][1, 1] == 0)
    val = torch.stack([_plain_loss(params, b, plain, "val") for b in range(2)])
    torch.testing.assert_close(model.mse(data)[1], val.detach())


def _val_variance(data):
    """Each network's validation-row target variance (B,): the MSE of predicting the mean."""
    T, w = data["T"], data["w_val"]
    mean = (T * w).sum(2, keepdim=True) / w.sum(2, keepdim=True)
    return (((T - mean) ** 2) * w).sum((1, 2)).numpy()


def test_train_fits_a_known_function_and_keeps_best_weights():
    """Training fits a smooth function well, and returns the weights of its best epoch.

    Guarantees: (1) the returned weights reproduce ``best_val`` (the best epoch's weights are
    kept, not the last ones); the tolerance is float64 rounding of recomputing the MSE in a
    batch of another shape than the compacted one it was measured in. (2) Each network
    explains at least 95 % of its validation targets' variance and errs at most 1/20 of its
    untrained error. Where a run ends depends on rounding (SCG amplifies it through its
    finite-difference curvature), so the limits are set from the method's spread, not one
    run: over 40 initialisations (120 networks) of this problem the worst network left
    0.39 % of the variance and 0.14 % of its initial error, the median 0.01 % and 0.002 %,
    so the limits hold a margin of 13 x and 37 x over the worst case seen.
    """
    x, y = _regression(280, 1)
    data, _ = _folds(x, y, [2, 2, 2], seed=2, n_train=200)
    data["n_params"] = parameter_counts(np.array([4, 4, 4]), np.array([2, 2, 2]), 5)
    weights = _weights([4, 4, 4], [2, 2, 2], seed=3)
    untrained = BatchedMLP(weights, torch.float64).mse(data)[1].numpy()
    result = train(weights, data, max_iter=300, patience=20)
    assert np.all(result.best_val < 0.05 * _val_variance(data))
    assert np.all(result.best_val < 0.05 * untrained)
    val = BatchedMLP(result.weights, torch.float64).mse(data)[1].numpy()
    np.testing.assert_allclose(val, result.best_val, rtol=1e-10)
    assert set(result.stop) <= {"validation", "max_iter", "min_grad"}


def test_patience_stops_each_network_on_its_own():
    x, y = _regression(60, 4)
    data, _ = _folds(x, y, [2, 2], seed=5, n_train=30)
    # Network 1's validation targets are off by 3, so fitting its training rows makes
    # its validation error rise.
    data["T"][1] += 3.0 * (data["w_val"][1] > 0)
    data["n_params"] = parameter_counts(np.array([15, 15]), np.array([2, 2]), 5)
    result = train(_weights([15, 15], [2, 2], seed=6), data, max_iter=400, patience=10)
    assert result.epochs[1] < 400 and result.stop[1] == "validation"
    assert result.epochs[1] - result.best_epoch[1] == 10


@pytest.mark.parametrize(
    ("neurons", "outputs", "rtol"),
    [
        # One layout: the shared-row GEMMs give each network its lone result exactly.
        ([4, 4, 4, 4, 4], [2, 2, 2, 2, 2], 1e-12),
        # Mixed layouts, zero-padded: rounding differs with the padded shapes.
        ([6, 3, 5, 2, 4], [2, 1, 2, 2, 1], 1e-6),
    ],
)
def test_shared_rows_train_like_networks_one_at_a_time(neurons, outputs, rtol):
    # Different splits and scalings in one batch, stopping at different epochs (so the
    # batch is compacted), against each network trained alone (B = 1).
    x, y = _regression(120, 12)
    y = y + np.random.default_rng(3).normal(0, 0.1, y.shape)
    neurons, outputs = np.array(neurons), np.array(outputs)
    data, _ = _folds(x, y, outputs, seed=13, n_train=90)
    data["n_params"] = parameter_counts(neurons, outputs, 5)
    weights = _weights(neurons, outputs, seed=14)
    options = {"max_iter": 400, "patience": 15}
    together = train(weights, data, **options)
    assert len(set(together.epochs)) > 1
    for b, (h, o) in enumerate(zip(neurons, outputs, strict=True)):
        one = {"W1": weights["W1"][b : b + 1, :h], "b1": weights["b1"][b : b + 1, :h]}
        one |= {"W2": weights["W2"][b : b + 1, :o, :h], "b2": weights["b2"][b : b + 1, :o]}
        single = select_data(data, torch.tensor([b]))
        single |= {k: single[k][:, :o] for k in ("T", "w_train", "w_val", "mask")}
        alone = train(one, single, **options)
        assert alone.epochs[0] == together.epochs[b]
        assert alone.best_epoch[0] == together.best_epoch[b]
        np.testing.assert_allclose(alone.best_val[0], together.best_val[b], rtol=rtol)
        for name, real in (("W1", (slice(h),)), ("W2", (slice(o), slice(h)))):
            got = together.weights[name][(b, *real)]
            np.testing.assert_allclose(alone.weights[name][0], got, rtol=0, atol=100 * rtol)


@pytest.mark.parametrize("archetype", ["two", "four"])
def test_mccv_selects_and_reports(archetype, tmp_path, linear_throws):
    Xc, Yc = linear_throws(120, 7)
    Xt, Yt = linear_throws(60, 8)
    result = run_mccv(Xc, Yc, Xt, Yt, archetype, neurons=[2, 4], folds=3, max_iter=150)
    n_sub = len(ARCHETYPES[archetype].subnets)
    assert result.val_mse.shape == (2, n_sub, 3)
    for s, name in enumerate(result.subnets):
        folds = result.val_mse[:, s].argmin(axis=1)
        np.testing.assert_array_equal(result.best_fold[:, s], folds)
        mean_val = result.val_mse[:, s].mean(axis=1)
        assert result.best_layout[name] == result.neurons[mean_val.argmin()]
        tested = result.neurons[result.test_mse[:, s].argmin()]
        assert result.test_selected_layout[name] == tested
    rows = result.to_rows()
    assert len(rows) == 2 * n_sub
    for protocol in ("clean", "test"):
        assert sum(r[f"selected_{protocol}"] for r in rows) == n_sub
    for r in rows:
        assert r["val_mse"] <= r["val_mse_mean"]
    assert result.test_selected_errors["velocity_error"] < 0.5
    assert result.test_errors["velocity_error"] < 0.5

    path = save_model(tmp_path / "model.npz", result.best_model)
    loaded = load_model(path)
    np.testing.assert_allclose(loaded.predict(Xt), result.best_model.predict(Xt))
    np.testing.assert_allclose(loaded.predict(Xt[0].ravel()), result.best_model.predict(Xt)[0])
    assert loaded.metadata["data_hash"] == result.best_model.metadata["data_hash"]
    assert loaded.metadata["L"] == 4
    assert loaded.metadata["selection"] == "clean"
    assert loaded.metadata["layouts"] == result.best_layout


def test_release_errors_are_mean_euclidean():
    truth = np.zeros((2, 6))
    pred = np.array([[3.0, 4.0, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, 3.0]])
    errors = release_errors(pred, truth)
    assert errors["position_error"] == 2.5 and errors["velocity_error"] == 2.0


def test_numpy_fnn_needs_all_outputs():
    with pytest.raises(ValueError):
        NumpyFNN([])


def test_line_search_shortcut_matches_plain_per_network_training():
    # The reference is the plain formulation: each network on its own scaled inputs,
    # autograd gradients and full evaluations at both SCG trial points.
    x, y = _regression(80, 9)
    data, plain = _folds(x, y, [2, 1], seed=10, n_train=60)
    weights = _weights([4, 3], [2, 1], seed=11)
    full = [torch.tensor(weights[k], requires_grad=True) for k in BatchedMLP.NAMES]
    fast = BatchedMLP(weights, torch.float64)
    opt_full, opt_fast = BatchedSCG(full), BatchedSCG(fast.params)
    line = MLPLine(fast, data, refresh=7)

    def closure():
        for p in full:
            p.grad = None
        loss = torch.stack([_plain_loss(full, b, plain, "train") for b in range(2)])
        loss.sum().backward()
        return loss.detach()

    # Finite-difference curvature amplifies rounding, so compare a short run loosely;
    # a wrong shortcut would differ at the first digit.
    for _ in range(15):
        opt_full.step(closure)
        opt_fast.step_line(line)
    for a, b in zip(full, fast.params, strict=True):
        torch.testing.assert_close(a.detach(), b.detach(), rtol=1e-5, atol=1e-7)
    val = torch.stack([_plain_loss(full, b, plain, "val") for b in range(2)]).detach()
    torch.testing.assert_close(line.val, val, rtol=1e-5, atol=1e-9)
    torch.testing.assert_close(line.val, fast.mse(data)[1], rtol=1e-9, atol=1e-12)


def test_model_cache_key_covers_every_trainer_module():
    # A module the sweep imports but the cache key leaves out would let a changed trainer
    # reuse models trained by the old one.
    import ast
    from pathlib import Path

    from catchsim_client import predictors
    from catchsim_client.experiments.cache import TRAINER_MODULES

    folder = Path(predictors.__file__).parent
    seen, todo = set(), ["mccv"]
    while todo:
        name = todo.pop()
        seen.add(name)
        tree = ast.parse((folder / f"{name}.py").read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module not in seen:
                todo.append(node.module)
    assert seen <= set(TRAINER_MODULES)
