"""Networks, scaling, batched training, the cross-validation sweep and model files."""

import numpy as np
import pytest
import torch

from catchsim_client.predictors.fnn import ARCHETYPES, MinMax, NumpyFNN, flatten_inputs
from catchsim_client.predictors.mccv import release_errors, run_mccv
from catchsim_client.predictors.model_io import load_model, save_model
from catchsim_client.predictors.scg import BatchedSCG
from catchsim_client.predictors.training import BatchedMLP, MLPLine, nguyen_widrow, train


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


def test_hand_gradient_matches_autograd_with_padding():
    weights = _weights([3, 2], [2, 1])
    model = BatchedMLP(weights, torch.float64)
    X = torch.randn(2, 7, 5, dtype=torch.float64)
    T = torch.randn(2, 7, 2, dtype=torch.float64)
    mask = torch.tensor([[1.0, 1.0], [1.0, 0.0]], dtype=torch.float64)
    loss = model.loss_and_grad(X, T, mask)
    hand = [p.grad.clone() for p in model.params]
    W1, b1, W2, b2 = (p.detach().clone().requires_grad_(True) for p in model.params)
    Y = torch.tanh(X @ W1.transpose(1, 2) + b1[:, None]) @ W2.transpose(1, 2) + b2[:, None]
    auto_loss = (((Y - T) * mask[:, None]) ** 2).sum((1, 2)) / (7 * mask.sum(1))
    auto_loss.sum().backward()
    torch.testing.assert_close(loss, auto_loss.detach())
    for h, a in zip(hand, (W1.grad, b1.grad, W2.grad, b2.grad), strict=True):
        torch.testing.assert_close(h, a)
    # Padded units and outputs get exactly zero gradient, so they stay at zero.
    assert torch.all(hand[0][1, 2] == 0) and torch.all(hand[2][1, 1] == 0)


def _regression(n, seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 5))
    y = np.column_stack([np.tanh(x @ [1.0, -0.5, 0.3, 0.0, 0.2]), x[:, 0] * 0.5])
    return torch.tensor(x), torch.tensor(y)


def test_train_fits_a_known_function_and_keeps_best_weights():
    x, y = _regression(200, 1)
    xv, yv = _regression(80, 2)
    data = {
        "X_train": x.expand(3, -1, -1).contiguous(),
        "T_train": y.expand(3, -1, -1).contiguous(),
        "X_val": xv.expand(3, -1, -1).contiguous(),
        "T_val": yv.expand(3, -1, -1).contiguous(),
        "mask": torch.ones(3, 2, dtype=torch.float64),
        "n_params": torch.tensor([6 * 4 + 2 * 5] * 3),
    }
    weights = _weights([4, 4, 4], [2, 2, 2], seed=3)
    result = train(weights, data, max_iter=300, patience=20)
    assert np.all(result.best_val < 1e-3)
    model = BatchedMLP(result.weights, torch.float64)
    val = model.mse(data["X_val"], data["T_val"], data["mask"]).numpy()
    np.testing.assert_allclose(val, result.best_val, rtol=1e-10)
    assert set(result.stop) <= {"validation", "max_iter", "min_grad"}


def test_patience_stops_each_network_on_its_own():
    x, y = _regression(30, 4)
    xv, yv = _regression(30, 5)
    data = {
        "X_train": torch.stack([x, x]),
        "T_train": torch.stack([y, y]),
        "X_val": torch.stack([xv, xv + 3.0]),
        "T_val": torch.stack([yv, yv]),
        "mask": torch.ones(2, 2, dtype=torch.float64),
        "n_params": torch.tensor([102, 102]),
    }
    result = train(_weights([15, 15], [2, 2], seed=6), data, max_iter=400, patience=10)
    assert result.epochs[1] < 400 and result.stop[1] == "validation"
    assert result.epochs[1] - result.best_epoch[1] == 10


def _throws(n, seed):
    rng = np.random.default_rng(seed)
    Y = np.column_stack([rng.uniform(2.5, 3.5, (n, 3)), rng.uniform(-3, 3, (n, 3))])
    t = np.arange(4)[None, :, None] * 0.01
    pos = Y[:, None, :3] - Y[:, None, 3:] * (0.2 - t)
    X = np.concatenate([pos, np.broadcast_to(Y[:, None, 3:], pos.shape)], axis=2)
    return X + rng.normal(0, 1e-3, X.shape), Y


@pytest.mark.parametrize("archetype", ["two", "four"])
def test_mccv_selects_and_reports(archetype, tmp_path):
    Xc, Yc = _throws(120, 7)
    Xt, Yt = _throws(60, 8)
    result = run_mccv(Xc, Yc, Xt, Yt, archetype, neurons=[2, 4], folds=3, max_iter=150)
    n_sub = len(ARCHETYPES[archetype].subnets)
    assert result.val_mse.shape == (2, n_sub, 3)
    for s, name in enumerate(result.subnets):
        folds = result.val_mse[:, s].argmin(axis=1)
        np.testing.assert_array_equal(result.best_fold[:, s], folds)
        assert result.best_layout[name] == result.neurons[result.test_mse[:, s].argmin()]
    rows = result.to_rows()
    assert len(rows) == 2 * n_sub and sum(r["selected"] for r in rows) == n_sub
    assert result.test_errors["velocity_error"] < 0.5

    path = save_model(tmp_path / "model.npz", result.best_model)
    loaded = load_model(path)
    np.testing.assert_allclose(loaded.predict(Xt), result.best_model.predict(Xt))
    np.testing.assert_allclose(loaded.predict(Xt[0].ravel()), result.best_model.predict(Xt)[0])
    assert loaded.metadata["data_hash"] == result.best_model.metadata["data_hash"]
    assert loaded.metadata["L"] == 4


def test_release_errors_are_mean_euclidean():
    truth = np.zeros((2, 6))
    pred = np.array([[3.0, 4.0, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, 3.0]])
    errors = release_errors(pred, truth)
    assert errors["position_error"] == 2.5 and errors["velocity_error"] == 2.0


def test_numpy_fnn_needs_all_outputs():
    with pytest.raises(ValueError):
        NumpyFNN([])


def test_line_search_shortcut_matches_full_evaluations():
    x, y = _regression(60, 9)
    xv, yv = _regression(20, 10)
    data = {
        "X_train": torch.stack([x, x]),
        "T_train": torch.stack([y, y[:, [1, 0]]]),
        "X_val": torch.stack([xv, xv]),
        "T_val": torch.stack([yv, yv[:, [1, 0]]]),
        "mask": torch.tensor([[1.0, 1.0], [1.0, 0.0]], dtype=torch.float64),
    }
    weights = _weights([4, 3], [2, 1], seed=11)
    full, fast = BatchedMLP(weights, torch.float64), BatchedMLP(weights, torch.float64)
    opt_full, opt_fast = BatchedSCG(full.params), BatchedSCG(fast.params)
    line = MLPLine(fast, data, refresh=7)
    # Finite-difference curvature amplifies rounding, so compare a short run loosely;
    # a wrong shortcut would differ at the first digit.
    for _ in range(15):
        opt_full.step(lambda: full.loss_and_grad(data["X_train"], data["T_train"], data["mask"]))
        opt_fast.step_line(line)
    for a, b in zip(full.params, fast.params, strict=True):
        torch.testing.assert_close(a.detach(), b.detach(), rtol=1e-5, atol=1e-7)
    val = fast.mse(data["X_val"], data["T_val"], data["mask"])
    torch.testing.assert_close(line.val, val, rtol=1e-9, atol=1e-12)
