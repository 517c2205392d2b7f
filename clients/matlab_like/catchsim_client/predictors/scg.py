"""Scaled conjugate gradient (Moller 1993) as a torch optimiser, vectorised over a batch.

Every parameter tensor has a leading batch axis of size B: row b of every tensor belongs to
problem b, and the B problems are independent. Each problem keeps its own SCG state (scale
lambda, success flag, curvature delta, search direction), so one :meth:`BatchedSCG.step`
performs one MATLAB ``trainscg`` epoch on all B problems at once with a handful of batched
tensor operations. The iteration follows ``trainscg.m`` line by line; the mapping is in
``docs/predictors.md``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Protocol

import torch
from torch import Tensor
from torch.optim import Optimizer

Closure = Callable[[], Tensor]
"""Sets ``p.grad`` of every parameter and returns the per-problem losses, shape (B,)."""


def _dot(a: list[Tensor], b: list[Tensor]) -> Tensor:
    """Per-problem inner product, shape (B,)."""
    total = sum((x * y).flatten(1).sum(1) for x, y in zip(a, b, strict=True))
    # sum() of no terms is the int 0; every caller passes one tensor per parameter, and
    # BatchedSCG refuses an empty parameter list.
    assert isinstance(total, Tensor), "_dot needs at least one pair of tensors"
    return total


def _bcast(s: Tensor, like: Tensor) -> Tensor:
    return s.view(-1, *([1] * (like.dim() - 1)))


class Line(Protocol):
    """The loss of B problems along their search directions ``w + t d``.

    ``step`` is per problem, shape (B,). SCG only ever needs the loss and gradient at one
    step, the directional derivative at another, and to move; a problem that can evaluate
    along a fixed direction cheaply (see :class:`.mlp_line.MLPLine`) implements this.
    """

    def set_direction(self, direction: list[Tensor]) -> None:
        """New search directions d (same shapes as the parameters)."""

    def evaluate(self, step: Tensor | None) -> tuple[Tensor, list[Tensor]]:
        """Losses (B,) and gradients at ``w + step d`` (at ``w`` for None); the gradients
        are new tensors, which the optimiser may overwrite."""

    def slope(self, step: Tensor) -> Tensor:
        """``d . grad E(w + step d)``, shape (B,)."""

    def move(self, step: Tensor, accept: Tensor) -> None:
        """Set ``w <- w + step d`` where ``accept`` (B,) and keep ``w`` elsewhere; ``step``
        is the one last passed to :meth:`evaluate`."""


class ClosureLine:
    """:class:`Line` over parameters and a closure: every evaluation is a full gradient."""

    def __init__(self, params: list[Tensor], closure: Closure) -> None:
        self.params, self.closure = params, closure
        self.base = [p.detach().clone() for p in params]
        self.direction: list[Tensor] = []

    def set_direction(self, direction: list[Tensor]) -> None:
        self.direction = direction

    def evaluate(self, step: Tensor | None) -> tuple[Tensor, list[Tensor]]:
        if step is not None:
            for p, w, d in zip(self.params, self.base, self.direction, strict=True):
                p.copy_(w + _bcast(step, d) * d)
        with torch.enable_grad():
            loss = self.closure()
        grads = []
        for p in self.params:
            if p.grad is None:
                raise RuntimeError(
                    "the closure must fill p.grad of every parameter (call backward on the loss)"
                )
            grads.append(p.grad.detach().clone())
        return loss.detach(), grads

    def slope(self, step: Tensor) -> Tensor:
        return _dot(self.direction, self.evaluate(step)[1])

    def move(self, step: Tensor, accept: Tensor) -> None:
        for p, w, d in zip(self.params, self.base, self.direction, strict=True):
            p.copy_(torch.where(_bcast(accept, w), w + _bcast(step, d) * d, w))
        self.base = [p.detach().clone() for p in self.params]


class BatchedSCG(Optimizer):
    """MATLAB ``trainscg`` on B independent problems.

    Parameters
    ----------
    params : iterable of Tensor
        Tensors of shape (B, ...); row b of each is problem b's share of the parameters.
    sigma : float
        Finite-difference step for the curvature estimate (MATLAB default 5e-5).
    lambda_ : float
        Initial scale of the Levenberg-Marquardt-like regulariser (MATLAB default 5e-7).
    restart_every : Tensor or int, optional
        Per-problem restart period of the conjugate directions, shape (B,). MATLAB restarts
        every ``numel(X)`` epochs; the default is each problem's parameter count.

    Notes
    -----
    ``step(closure)`` needs a closure that evaluates at the parameters' current values,
    fills ``p.grad`` and returns the losses (B,); the loss sum's gradient must have problem b's
    gradient in row b (true when the total loss is a sum of independent losses). Problems
    listed in :attr:`frozen` (bool, (B,)) keep their parameters and state; a trainer sets it
    for problems that have stopped.
    """

    def __init__(
        self,
        params: Iterable[Tensor],
        sigma: float = 5e-5,
        lambda_: float = 5e-7,
        restart_every: Tensor | int | None = None,
    ) -> None:
        super().__init__(params, {"sigma": sigma, "lambda_": lambda_})
        if len(self.param_groups) != 1:
            raise ValueError("BatchedSCG takes a single parameter group")
        first = self.params[0]
        self.batch_size = first.shape[0]
        if any(p.shape[0] != self.batch_size for p in self.params):
            raise ValueError("every parameter needs the same leading batch size")
        if restart_every is None:
            restart_every = sum(p[0].numel() for p in self.params)
        self.restart_every = torch.as_tensor(restart_every).expand(self.batch_size).clone()
        self.frozen = torch.zeros(self.batch_size, dtype=torch.bool)
        self.epoch = 0
        self.perf: Tensor | None = None
        self.grad: list[Tensor] = []
        self.direction: list[Tensor] = []

    @property
    def params(self) -> list[Tensor]:
        return self.param_groups[0]["params"]

    def _initialise(self, line: Line) -> Tensor:
        """Losses, gradients and search directions at the starting point; returns the losses."""
        perf, self.grad = line.evaluate(None)
        self.perf = perf
        self.direction = [-g for g in self.grad]
        line.set_direction(self.direction)
        self.nrmsqr = _dot(self.direction, self.direction)
        dtype = perf.dtype
        self.success = torch.ones(self.batch_size, dtype=torch.bool)
        self.lambdab = torch.zeros(self.batch_size, dtype=dtype)
        self.lambdak = torch.full((self.batch_size,), self.defaults["lambda_"], dtype=dtype)
        self.deltak = torch.zeros(self.batch_size, dtype=dtype)
        return perf

    def gradient_norm(self) -> Tensor:
        """Norm of each problem's gradient at its current parameters, shape (B,)."""
        return _dot(self.grad, self.grad).sqrt()

    @torch.no_grad()
    def step(self, closure: Closure) -> Tensor:  # type: ignore[override]
        """One ``trainscg`` epoch on every problem; returns the losses (B,) after it."""
        line = ClosureLine(self.params, closure)
        line.set_direction(self.direction)
        return self.step_line(line)

    @torch.no_grad()
    def step_line(self, line: Line) -> Tensor:
        """One epoch through a :class:`Line`, for problems that evaluate along d cheaply."""
        perf = self.perf if self.perf is not None else self._initialise(line)
        sigma = self.defaults["sigma"]
        live = ~self.frozen
        d, g, nrmsqr = self.direction, self.grad, self.nrmsqr
        slope_here = _dot(d, g)

        # Second-order information only where the last step succeeded; elsewhere the
        # previous delta is rescaled below, exactly as trainscg does.
        need = self.success & live
        deltak = self.deltak.clone()
        if bool(need.any()):
            sigmak = torch.where(need, sigma / nrmsqr.sqrt(), torch.zeros_like(nrmsqr))
            sigmak = torch.nan_to_num(sigmak, nan=0.0, posinf=0.0)
            curvature = (line.slope(sigmak) - slope_here) / sigmak
            deltak = torch.where(need, curvature, deltak)

        lambdak, lambdab = self.lambdak.clone(), self.lambdab.clone()
        deltak = deltak + (lambdak - lambdab) * nrmsqr
        indefinite = deltak <= 0
        lambdab = torch.where(indefinite, 2 * (lambdak - deltak / nrmsqr), lambdab)
        deltak = torch.where(indefinite, -deltak + lambdak * nrmsqr, deltak)
        lambdak = torch.where(indefinite, lambdab, lambdak)

        muk = -slope_here
        alphak = torch.where(live, muk / deltak, torch.zeros_like(muk))
        alphak = torch.nan_to_num(alphak, nan=0.0, posinf=0.0, neginf=0.0)
        perf_new, g_new = line.evaluate(alphak)
        difk = 2 * deltak * (perf - perf_new) / muk**2

        accept = (difk >= 0) & live
        line.move(alphak, accept)
        restart = (self.epoch % self.restart_every) == 0
        betak = (_dot(g_new, g_new) - _dot(g_new, g)) / muk
        # beta d - g rounds as -g + beta d; restarts are rare, so where() only then.
        d_new = [(_bcast(betak, dd) * dd).sub_(gn) for gn, dd in zip(g_new, d, strict=True)]
        if bool(restart.any()):
            d_new = [
                torch.where(_bcast(restart, gn), -gn, dn)
                for gn, dn in zip(g_new, d_new, strict=True)
            ]
        nrmsqr_new = torch.where(accept, _dot(d_new, d_new), nrmsqr)
        lambdak = torch.where(accept & (difk >= 0.75), 0.25 * lambdak, lambdak)
        lambdab = torch.where(accept, torch.zeros_like(lambdab), lambdak)
        grow = (difk < 0.25) & (nrmsqr_new != 0)
        lambdak = torch.where(grow, lambdak + deltak * (1 - difk) / nrmsqr_new, lambdak)

        # Problems that did not move keep their gradient and direction; they are usually
        # few, so their rows are copied back rather than every row selected by where().
        rejected = torch.nonzero(~accept).squeeze(1)
        if len(rejected):
            for new, old in zip([*g_new, *d_new], [*g, *d], strict=True):
                new[rejected] = old[rejected]
        self.grad, self.direction = g_new, d_new
        if bool(accept.any()):
            line.set_direction(self.direction)
        self.nrmsqr = nrmsqr_new
        perf = torch.where(accept, perf_new, perf)
        self.perf = perf
        self.success = torch.where(live, accept, self.success)
        self.deltak = torch.where(live, deltak, self.deltak)
        self.lambdak = torch.where(live, lambdak, self.lambdak)
        self.lambdab = torch.where(live, lambdab, self.lambdab)
        self.epoch += 1
        return perf

    def select(self, index: Tensor) -> None:
        """Keep only the problems in ``index`` (1-D long), shrinking the batch.

        The trainer calls it after replacing every parameter's data with ``p.data[index]``,
        so that finished problems stop costing compute.
        """
        if self.perf is not None:
            self.grad = [g[index] for g in self.grad]
            self.direction = [d[index] for d in self.direction]
            for name in ("nrmsqr", "perf", "success", "lambdab", "lambdak", "deltak"):
                setattr(self, name, getattr(self, name)[index])
        self.restart_every = self.restart_every[index]
        self.frozen = self.frozen[index]
        self.batch_size = int(index.numel())
