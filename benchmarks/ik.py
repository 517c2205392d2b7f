"""Inverse-kinematics service costs and accuracy on ``catch_6dof`` (xArm6), in process.

Prints a table: per-target cost of ``Service.solve_ik`` for paths of 1, 10 and 100 targets;
median and worst residual and the reachable fraction over a reachable set (catch-zone
centres of random in-limit postures in front of the arm, reachable by construction), each
target solved from home, with and without an approach axis; the cost of an unreachable
target; and a ``step`` with ``ee_target`` (tracking a moving target) against a plain ``step``.

Usage: ``python benchmarks/ik.py [--targets N] [--steps S]``
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from catchsim_server.scene import load_scene
from catchsim_server.service import EndEffectorTarget, Service

APPROACH = np.array([-1.0, 0.0, -0.3])
"""A ball arriving from the thrower's side (+x), falling."""


def cpu_name() -> str:
    """The CPU's model name (Linux), else what the platform module says."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def reachable_set(service: Service, n: int, seed: int = 0) -> np.ndarray:
    """Catch-zone centres of random in-limit postures in front of the arm, shape (n, 3), m."""
    world = service.world
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        world.reset_joints(rng.uniform(world.limits.lower, world.limits.upper))
        p = world.catch_point()
        if p[0] > 0.1 and p[2] > 0.3:
            out.append(p)
    world.reset()
    return np.array(out)


def per_target_us(service: Service, targets: np.ndarray, repeats: int) -> float:
    """Median wall time per target of one solve_ik call over ``targets``, us."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        service.solve_ik(targets)
        times.append((time.perf_counter() - start) / len(targets))
    return statistics.median(times) * 1e6


def accuracy(service: Service, targets: np.ndarray, approach: np.ndarray | None) -> dict:
    """Each target solved alone from home: residuals, reachable fraction, cost, angles."""
    start = time.perf_counter()
    solutions = [service.solve_ik(t[None], approach=approach)[0] for t in targets]
    cost = (time.perf_counter() - start) / len(targets) * 1e6
    residuals = np.array([s.residual for s in solutions])
    out = {
        "median_mm": float(np.median(residuals)) * 1e3,
        "worst_mm": float(residuals.max()) * 1e3,
        "reachable": float(np.mean([s.reachable for s in solutions])),
        "us": cost,
        "iterations": float(np.median([s.iterations for s in solutions])),
        "us_per_iteration": cost * len(targets) / sum(s.iterations for s in solutions),
    }
    if approach is not None:
        angles = np.array([s.approach_angle for s in solutions])
        out["angle_median_deg"] = float(np.degrees(np.median(angles)))
        out["angle_within_1deg"] = float(np.mean(angles < np.radians(1.0)))
    return out


def step_costs(service: Service, steps: int) -> tuple[float, float, float]:
    """Median us of a plain step, a step with a moving ee_target, and its residual (mm)."""
    service.reset()
    service.start()
    plain = []
    for _ in range(steps):
        start = time.perf_counter()
        service.step(1)
        plain.append(time.perf_counter() - start)
    service.reset()
    centre = np.array([0.4, 0.0, 1.0])
    tracked, residuals = [], []
    for k in range(steps):
        # a 10 cm circle at 0.5 Hz: the IK is re-solved every step from a moving posture
        phase = 2 * np.pi * 0.5 * k * service.scene.physics.control_dt
        target = centre + 0.1 * np.array([0.0, np.cos(phase), np.sin(phase)])
        start = time.perf_counter()
        obs = service.step(1, ee_target=EndEffectorTarget(target))
        tracked.append(time.perf_counter() - start)
        residuals.append(obs.ik.residual)
    return (
        statistics.median(plain) * 1e6,
        statistics.median(tracked) * 1e6,
        float(np.median(residuals)) * 1e3,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=200, help="size of the reachable set")
    parser.add_argument("--steps", type=int, default=500, help="steps per step timing")
    args = parser.parse_args()
    service = Service(load_scene("catch_6dof"))
    targets = reachable_set(service, max(args.targets, 100))
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"# solve_ik on catch_6dof, in process; CPU: {cpu_name()}")
    print(f"# {os.cpu_count()} cores, load average {load} (costs scale with other work)")
    print()
    print("| targets per call | us per target (a path from home) |")
    print("|---|---|")
    for k in (1, 10, 100):
        repeats = max(3, 300 // k)
        print(f"| {k} | {per_target_us(service, targets[:k], repeats):.0f} |")
    print()
    print(
        "| reachable set, each from home | targets | median residual mm | worst residual mm "
        "| reachable | us per target | median iterations | us per iteration | approach |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    chosen = targets[: args.targets]
    for name, approach in (("position", None), ("position + approach", APPROACH)):
        r = accuracy(service, chosen, approach)
        axis = (
            f"median {r['angle_median_deg']:.1e} deg, {100 * r['angle_within_1deg']:.0f}% < 1 deg"
            if approach is not None
            else ""
        )
        print(
            f"| {name} | {len(chosen)} | {r['median_mm']:.1e} | {r['worst_mm']:.3f} "
            f"| {100 * r['reachable']:.1f}% | {r['us']:.0f} | {r['iterations']:.0f} "
            f"| {r['us_per_iteration']:.0f} | {axis} |"
        )
    far = accuracy(service, np.array([[3.0, 0.0, 1.0]] * 5), None)
    print()
    print(f"Unreachable target (3 m away): {far['us']:.0f} us, {far['iterations']:.0f} iterations.")
    plain, tracked, residual = step_costs(service, args.steps)
    print()
    print("| step (n = 1) | median us |")
    print("|---|---|")
    print(f"| plain | {plain:.0f} |")
    print(f"| with ee_target (moving) | {tracked:.0f} (median residual {residual:.1e} mm) |")
    service.close()


if __name__ == "__main__":
    main()
