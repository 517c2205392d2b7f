"""Cost of one control step of a 6-D dynamic movement primitive at 100 Hz.

Usage: ``python benchmarks/dmp.py [--repeat R] [--dt DT]``. Each run starts a primitive fitted
to a 6-D minimum-jerk demonstration (1 s) and steps it through the movement (100 steps of
10 ms, each integrated as ten 1 ms substeps); the table gives microseconds per step, best
and median over R runs, and the share of a 10 ms control period, against the target of
20 us (0.2 %). Rows with a new goal or tau apply a different value at every step, the worst
case of a catching controller that re-plans continuously.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

import numpy as np
from machine import cpu_name

from catchsim_client.control.dmp import DMP, DMPStepper, FinalVelocityDMP
from catchsim_client.control.min_jerk import min_jerk

TARGET_US = 20.0
N_DIMS = 6


def step_costs(
    dmp: DMP, dt: float, repeat: int, change: Callable[[DMPStepper, int], None]
) -> list[float]:
    """Microseconds per step, one figure per run through the movement."""
    n_steps = round(dmp.tau_ / dt)
    costs = []
    for _ in range(repeat):
        stepper = dmp.start()
        start = time.perf_counter()
        for k in range(n_steps):
            change(stepper, k)
        costs.append((time.perf_counter() - start) / n_steps * 1e6)
    return costs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200)
    parser.add_argument("--dt", type=float, default=0.01, help="control step, s")
    args = parser.parse_args()
    dt = args.dt
    t = np.arange(101) * 0.01
    demo = min_jerk(t, np.zeros(N_DIMS), np.linspace(0.2, 0.7, N_DIMS))[0]
    goals = demo[-1] + 1e-3 * np.arange(2)[:, None]

    def plain(s: DMPStepper, k: int) -> None:
        s.step(dt)

    def new_goal(s: DMPStepper, k: int) -> None:
        s.step(dt, goal=goals[k % 2])

    def new_tau(s: DMPStepper, k: int) -> None:
        s.step(dt, tau=1.0 + 1e-3 * (k % 2))

    rows: list[tuple[str, float, float, bool]] = []
    for cls in (DMP, FinalVelocityDMP):
        dmp = cls(N_DIMS).fit(t, demo)
        for label, change, judged in (
            ("step", plain, True),
            ("step, new goal each step", new_goal, False),
            ("step, new tau each step", new_tau, False),
        ):
            costs = step_costs(dmp, dt, args.repeat, change)
            rows.append((f"{cls.__name__} {label}", min(costs), statistics.median(costs), judged))
    single = DMP(N_DIMS, max_substep=dt).fit(t, demo)
    costs = step_costs(single, dt, args.repeat, plain)
    rows.append(("DMP step, one substep per step", min(costs), statistics.median(costs), False))

    period_us = dt * 1e6
    print(
        f"6-D DMP, control step {dt * 1e3:g} ms, {args.repeat} runs of {round(1 / dt)} steps; "
        f"{cpu_name()}, load average {os.getloadavg()[0]:.1f}"
    )
    print(f"| {'what':<44} | {'best us':>7} | {'median':>7} | {'of period':>9} | {'target':>8} |")
    print(f"|{'-' * 46}|{'-' * 9}|{'-' * 9}|{'-' * 11}|{'-' * 10}|")
    for what, best, median, judged in rows:
        target = f"<= {TARGET_US:.0f} us" if judged else ""
        share = f"{100 * median / period_us:.2f} %"
        print(f"| {what:<44} | {best:>7.1f} | {median:>7.1f} | {share:>9} | {target:>8} |")
    judged_ok = all(median <= TARGET_US for _, _, median, j in rows if j)
    print(f"verdict (median of the judged rows): {'pass' if judged_ok else 'FAIL'}")


if __name__ == "__main__":
    main()
