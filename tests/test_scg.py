"""BatchedSCG on problems with known answers, and against a plain trainscg reference."""

import numpy as np
import pytest
import scipy.optimize
import torch

from catchsim_client.predictors.scg import BatchedSCG


def reference_trainscg(f, grad, x, epochs, sigma=5e-5, lam=5e-7):
    """trainscg.m's update loop written plainly for one problem (no stopping rules)."""
    g = grad(x)
    perf = f(x)
    d = -g
    nrmsqr = d @ d
    success, lambdab, lambdak, deltak = True, 0.0, lam, 0.0
    for epoch in range(epochs):
        if success:
            sigmak = sigma / np.sqrt(nrmsqr)
            deltak = d @ ((grad(x + sigmak * d) - g) / sigmak)
        deltak = deltak + (lambdak - lambdab) * nrmsqr
        if deltak <= 0:
            lambdab = 2 * (lambdak - deltak / nrmsqr)
            deltak = -deltak + lambdak * nrmsqr
            lambdak = lambdab
        muk = -d @ g
        alphak = muk / deltak
        x_temp = x + alphak * d
        perf_temp = f(x_temp)
        difk = 2 * deltak * (perf - perf_temp) / muk**2
        if difk >= 0:
            g_old, x, perf = g, x_temp, perf_temp
            g = grad(x)
            lambdab, success = 0.0, True
            if epoch % x.size == 0:
                d = -g
            else:
                d = -g + ((g @ g - g @ g_old) / muk) * d
            nrmsqr = d @ d
            if difk >= 0.75:
                lambdak = 0.25 * lambdak
        else:
            lambdab, success = lambdak, False
        if difk < 0.25 and nrmsqr != 0:
            lambdak = lambdak + deltak * (1 - difk) / nrmsqr
    return x


def rosenbrock(x):
    return (1 - x[..., 0]) ** 2 + 100 * (x[..., 1] - x[..., 0] ** 2) ** 2


def rosenbrock_grad(x):
    dx = -2 * (1 - x[0]) - 400 * x[0] * (x[1] - x[0] ** 2)
    return np.array([dx, 200 * (x[1] - x[0] ** 2)])


def run_batched(loss_fn, x0, epochs):
    x = torch.tensor(x0, dtype=torch.float64, requires_grad=True)
    opt = BatchedSCG([x])

    def closure():
        x.grad = None
        loss = loss_fn(x)
        loss.sum().backward()
        return loss

    for _ in range(epochs):
        opt.step(closure)
    return x.detach().numpy(), opt


def spd_quadratics(batch, n, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(batch, n, n))
    a = q @ q.transpose(0, 2, 1) + n * np.eye(n)
    b = rng.normal(size=(batch, n))
    return a, b


def test_quadratics_converge_to_their_solutions():
    a, b = spd_quadratics(batch=6, n=8)
    at, bt = torch.tensor(a), torch.tensor(b)

    def loss(x):
        return 0.5 * torch.einsum("bi,bij,bj->b", x, at, x) - (bt * x).sum(1)

    x, _ = run_batched(loss, np.zeros((6, 8)), epochs=40)
    np.testing.assert_allclose(x, np.linalg.solve(a, b[..., None])[..., 0], atol=1e-8)


def test_rosenbrock_reaches_its_minimum():
    starts = np.array([[-1.2, 1.0], [0.0, 0.0], [2.0, -1.0], [-0.5, 2.5]])
    x, _ = run_batched(rosenbrock, starts, epochs=600)
    np.testing.assert_allclose(x, np.ones_like(starts), atol=1e-5)


def test_batched_matches_the_plain_reference_per_problem():
    starts = np.array([[-1.2, 1.0], [0.3, -0.4], [1.5, 1.5]])
    # Rounding differences between autograd and the hand gradient grow through the
    # finite-difference curvature, so the comparison stays within the first 30 epochs.
    x, _ = run_batched(rosenbrock, starts, epochs=30)
    for row, start in zip(x, starts, strict=True):
        expected = reference_trainscg(rosenbrock, rosenbrock_grad, start.copy(), epochs=30)
        np.testing.assert_allclose(row, expected, rtol=0, atol=1e-7)


def test_problems_stay_independent():
    starts = np.array([[-1.2, 1.0], [0.3, -0.4]])
    together, _ = run_batched(rosenbrock, starts, epochs=30)
    alone, _ = run_batched(rosenbrock, starts[1:], epochs=30)
    np.testing.assert_allclose(together[1], alone[0], rtol=1e-12)


def test_regression_minimum_matches_scipy_cg():
    rng = np.random.default_rng(5)
    inputs = rng.normal(size=(40, 3))
    targets = np.tanh(inputs @ [0.5, -1.0, 0.3]) + 0.05 * rng.normal(size=40)
    it, tt = torch.tensor(inputs), torch.tensor(targets)

    def loss_np(w):
        return np.mean((np.tanh(inputs @ w[:3] + w[3]) * w[4] - targets) ** 2)

    def loss(w):
        pred = torch.tanh(w[:, :3] @ it.T + w[:, 3:4]) * w[:, 4:5]
        return ((pred - tt) ** 2).mean(1)

    start = np.array([[0.1, 0.1, 0.1, 0.0, 0.5]])
    x, _ = run_batched(loss, start, epochs=400)
    expected = scipy.optimize.minimize(loss_np, start[0], method="CG", tol=1e-12).fun
    assert loss_np(x[0]) == pytest.approx(expected, rel=1e-6, abs=1e-12)


def test_frozen_problems_do_not_move_and_select_shrinks():
    starts = np.array([[-1.2, 1.0], [0.3, -0.4], [1.5, 1.5]])
    x = torch.tensor(starts, requires_grad=True)
    opt = BatchedSCG([x])

    def closure():
        x.grad = None
        loss = rosenbrock(x)
        loss.sum().backward()
        return loss

    opt.frozen[1] = True
    for _ in range(5):
        opt.step(closure)
    np.testing.assert_array_equal(x.detach()[1].numpy(), starts[1])
    keep = torch.tensor([0, 2])
    x.data = x.data[keep]
    opt.select(keep)
    assert opt.step(closure).shape == (2,)
    assert opt.gradient_norm().shape == (2,)
