"""Cost of one flight-sample update of the fused estimator, against a 20 us target.

Usage: ``python benchmarks/fused_update.py [--repeat R] [--samples N]``. Each run feeds one
synthetic flight of N samples at 100 Hz (40 dB-like noise) to the filter, starting from a
release-state prior; the table gives microseconds per sample, best and median over R
runs, and the share of the 10 ms control period. Rows:

* ``FusedFilter.update``: the recursive covariance form, one sample in (the judged row:
  what a loop that keeps the filter's state pays per sample);
* ``... + parabola``: the same and the predicted flight out;
* ``fused_posterior`` over all samples so far: the stateless form the 3R strategy calls
  every tick, averaged over the flight (its cost grows with the samples);
* ``FusedStrategy`` call: the whole strategy per tick with the noise model, the gate and a
  stand-in release predictor (the network's own cost is not counted).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

import numpy as np
from machine import cpu_name

from catchsim_client.control.strategies import FusedStrategy, Observations
from catchsim_client.predictors.fused import FusedFilter, Gaussian, SnrNoise, fused_posterior
from catchsim_client.predictors.parabola import Parabola

TARGET_US = 20.0
RATE_HZ = 100.0
PRIOR_SD = np.array([0.06, 0.05, 0.04, 0.3, 0.15, 0.27])
SIGMA = np.array([0.02, 0.003, 0.013])


def _flight(n: int) -> tuple[Gaussian, np.ndarray, np.ndarray, Parabola]:
    rng = np.random.default_rng(0)
    truth = Parabola.from_release([3.5, 0.1, 1.6], [-5.2, -0.1, 2.2], 0.5)
    t = 0.505 + np.arange(n) / RATE_HZ
    z = truth.position(t) + SIGMA * rng.standard_normal((n, 3))
    prior = Gaussian(0.5, np.r_[truth.p0, truth.v0] + PRIOR_SD, np.diag(PRIOR_SD**2))
    return prior, t, z, truth


def per_sample(run: Callable[[], int], repeat: int) -> list[float]:
    """Microseconds per sample, one figure per run; ``run`` returns its sample count."""
    costs = []
    for _ in range(repeat):
        start = time.perf_counter()
        n = run()
        costs.append((time.perf_counter() - start) / n * 1e6)
    return costs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200)
    parser.add_argument("--samples", type=int, default=60, help="flight samples per run")
    args = parser.parse_args()
    n = args.samples
    prior, t, z, truth = _flight(n)
    R = np.diag(SIGMA**2)
    kf = FusedFilter(prior)

    def updates() -> int:
        kf.reset(prior)
        for k in range(n):
            kf.update(t[k], z[k], R)
        return n

    def updates_parabola() -> int:
        kf.reset(prior)
        for k in range(n):
            kf.update(t[k], z[k], R)
            kf.parabola()
        return n

    def batch() -> int:
        for k in range(1, n + 1):
            fused_posterior(prior, t[:k], z[:k], SIGMA)
        return n

    release = np.r_[truth.p0, truth.v0] + PRIOR_SD
    strategy = FusedStrategy(
        lambda pa: release, np.diag(PRIOR_SD**2), SnrNoise(40.0, RATE_HZ), gate_samples=5
    )
    t_a = np.arange(51) / RATE_HZ
    phase_a = np.tile(release, (51, 1))
    views = [Observations(t[k - 1], phase_a, t_a, z[:k], t[:k], truth) for k in range(1, n + 1)]

    def strategy_calls() -> int:
        for k, obs in enumerate(views):
            strategy(k, obs)
        return n

    rows = [
        ("FusedFilter.update", per_sample(updates, args.repeat), True),
        ("FusedFilter.update + parabola", per_sample(updates_parabola, args.repeat), False),
        (f"fused_posterior over 1..{n} samples", per_sample(batch, args.repeat), False),
        (f"FusedStrategy call, 1..{n} samples", per_sample(strategy_calls, args.repeat), False),
    ]
    period_us = 1e6 / RATE_HZ
    print(
        f"fused estimator, {n} flight samples at {RATE_HZ:g} Hz, {args.repeat} runs; "
        f"{cpu_name()}, load average {os.getloadavg()[0]:.1f}"
    )
    print(f"| {'what':<40} | {'best us':>7} | {'median':>7} | {'of period':>9} | {'target':>8} |")
    print(f"|{'-' * 42}|{'-' * 9}|{'-' * 9}|{'-' * 11}|{'-' * 10}|")
    for what, costs, judged in rows:
        best, median = min(costs), statistics.median(costs)
        target = f"<= {TARGET_US:.0f} us" if judged else ""
        share = f"{100 * median / period_us:.2f} %"
        print(f"| {what:<40} | {best:>7.1f} | {median:>7.1f} | {share:>9} | {target:>8} |")
    ok = all(statistics.median(c) <= TARGET_US for _, c, j in rows if j)
    print(f"verdict (median of the judged row): {'pass' if ok else 'FAIL'}")


if __name__ == "__main__":
    main()
