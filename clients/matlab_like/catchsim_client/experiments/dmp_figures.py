"""Chapter 5's figures: dynamic movement primitives learned from a minimum-jerk demonstration.

``catchsim experiment dmp --out results/dmp`` writes, to ``--out``:

- ``dmp_demo.png``: the minimum-jerk demonstration (position, velocity, acceleration);
- ``dmp_internal.png``: phase, basis activations, forcing term demanded and learned;
- ``dmp_contributions.png``: acceleration, velocity and position, with the attractor's and
  the forcing term's contributions apart;
- ``dmp_goals.png``, ``dmp_taus.png``: outputs for several goals and several time constants;
- ``dmp_final_velocity.png``: the final-velocity variant reaching several end velocities;
- ``dmp_goal_switch.png``: the goal moved mid-movement, both forms, with the velocity bound;
- ``summary.md`` and ``summary.csv``: the measured figures against the issue's targets.

Nothing here is random; ``--seed`` is accepted for the common interface and recorded.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

from catchsim_client.control.dmp import DMP, FinalVelocityDMP, goal_jump_velocity_bound
from catchsim_client.control.min_jerk import min_jerk

DEMO_DT = 0.01  # s, the demonstration's sampling and the control step
DEMO_T = np.arange(101) * DEMO_DT  # a 1 s movement from 0 to 1 m


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--n-basis", type=int, default=50, help="kernels per dimension (default: %(default)s)"
    )


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def _cumulative(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Trapezoidal running integral along time, starting at zero."""
    steps = 0.5 * (values[1:] + values[:-1]) * np.diff(t)[:, None]
    return np.vstack([np.zeros((1, values.shape[1])), np.cumsum(steps, axis=0)])


def _measure(dmp: DMP, fv: FinalVelocityDMP, demo: np.ndarray) -> list[tuple[str, float, str]]:
    """The issue's figures, as (what, measured, target)."""
    base = _rmse(dmp.rollout(DEMO_T)[0], demo)
    ratio = _rmse(dmp.rollout(DEMO_T, goal=[2.0])[0], 2.0 * demo) / base
    th = np.arange(51) * DEMO_DT
    fast = _rmse(dmp.rollout(th, tau=0.5)[0], min_jerk(2.0 * th, 0.0, 1.0, duration=1.0)[0])
    rows = [
        ("reproduction RMSE (m)", base, "<= 2e-3"),
        ("goal 2: RMSE vs 2 x demo / reproduction RMSE", ratio, "<= 2.05"),
        ("tau 0.5: RMSE vs demo(2t) over 0.5 s (m)", fast, "<= 3e-3"),
        ("final-velocity variant: reproduction RMSE (m)", _rmse(fv.rollout(DEMO_T)[0], demo), ""),
    ]
    for v in (0.5, 1.0, 2.0):
        y, yd, _ = fv.rollout(DEMO_T, goal=[1.0], goal_velocity=[v])
        rows.append((f"final velocity {v} m/s: relative error", abs(yd[-1, 0] - v) / v, "<= 0.02"))
        rows.append((f"final velocity {v} m/s: goal error (m)", abs(y[-1, 0] - 1.0), "<= 1e-3"))
    for model in (dmp, fv):
        k, delta = 30, 0.3
        a, b = model.start(), model.start()
        for i in range(k + 1):
            va = a.step(DEMO_DT)[1][0]
            vb = b.step(DEMO_DT, goal=[1.0 + delta] if i == k else None)[1][0]
        x = math.exp(-model.alpha_x * k * DEMO_DT / model.tau_)
        bound = float(goal_jump_velocity_bound(model, [delta], DEMO_DT, x=x)[0])
        name = type(model).__name__
        rows.append((f"{name}: velocity jump, goal +0.3 m at 0.3 s (m/s)", abs(vb - va), ""))
        rows.append((f"{name}: its bound (m/s)", bound, "jump <= bound"))
    return rows


def _write_summary(out: Path, rows: list[tuple[str, float, str]], args: argparse.Namespace) -> None:
    with open(out / "summary.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["what", "measured", "target"])
        writer.writerows((w, f"{m:.6g}", t) for w, m, t in rows)
    lines = [
        "# Dynamic movement primitives (chapter 5)",
        "",
        f"Demonstration: minimum jerk 0 -> 1 m in 1 s, dt = {DEMO_DT} s; {args.n_basis} kernels,",
        "alpha_z = 25, beta_z = alpha_z / 4, alpha_x = -ln 0.01, 1 ms integration substeps.",
        f"Deterministic (seed {args.seed} recorded, unused).",
        "",
        "| what | measured | target |",
        "|---|---|---|",
        *(f"| {w} | {m:.4g} | {t} |" for w, m, t in rows),
        "",
    ]
    (out / "summary.md").write_text("\n".join(lines))


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    demo, demo_v, demo_a = min_jerk(DEMO_T, 0.0, 1.0)
    dmp = DMP(1, n_basis=args.n_basis).fit(DEMO_T, demo)
    fv = FinalVelocityDMP(1, n_basis=args.n_basis).fit(DEMO_T, demo)
    # Figures are drawn on a 1 ms grid (10 ms with --quick); the metrics use the demo's grid.
    dt = DEMO_DT if args.quick else 1e-3
    t = np.arange(round(1.2 / dt) + 1) * dt
    saved: list[str] = []

    def save(fig: plt.Figure, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        saved.append(name)

    fig, axes = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
    for ax, values, label in zip(
        axes, (demo, demo_v, demo_a), ("y (m)", "dy/dt (m/s)", "d2y/dt2 (m/s^2)"), strict=True
    ):
        ax.plot(DEMO_T, values[:, 0], ".-", ms=3)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_title("Minimum-jerk demonstration")
    axes[-1].set_xlabel("t (s)")
    save(fig, "dmp_demo.png")

    x = dmp.phase(t)
    psi = dmp.basis(x)
    y, yd, ydd = dmp.rollout(t)
    f_learned = dmp.forcing(x)[:, 0]
    tau = dmp.tau_
    # What fit() regresses on: the demonstration's finite-difference derivatives.
    fd_v = np.gradient(demo[:, 0], DEMO_T)
    fd_a = np.gradient(fd_v, DEMO_T)
    f_target = tau**2 * fd_a - dmp.alpha_z * (dmp.beta_z * (dmp.goal_[0] - demo[:, 0]) - tau * fd_v)
    fig, axes = plt.subplots(3, 1, figsize=(6, 7), sharex=True)
    axes[0].plot(t, x)
    axes[0].axvline(dmp.tau_, color="k", lw=0.5)
    axes[0].set_ylabel("phase x")
    axes[1].plot(t, psi / psi.sum(axis=1, keepdims=True), lw=0.8)
    axes[1].set_ylabel("normalised activations")
    axes[2].plot(DEMO_T, f_target, ".", ms=3, label="demanded by the demonstration")
    axes[2].plot(t, f_learned, label="learned")
    axes[2].set_ylabel("forcing f (m)")
    axes[2].legend()
    axes[0].set_title(f"Internal states ({args.n_basis} kernels, centres equally spaced in time)")
    axes[-1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    save(fig, "dmp_internal.png")

    a_attr = (dmp.alpha_z * (dmp.beta_z * (dmp.goal_ - y) - tau * yd)) / tau**2
    a_force = dmp.forcing(x) / tau**2
    v_attr, v_force = _cumulative(a_attr, t), _cumulative(a_force, t)
    p_attr, p_force = _cumulative(v_attr, t), _cumulative(v_force, t)
    # The two contributions nearly cancel, so their sum gets its own column and scale.
    fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    for row, total, attr, force, ref, label in (
        (axes[0], ydd, a_attr, a_force, demo_a, "d2y/dt2 (m/s^2)"),
        (axes[1], yd, v_attr, v_force, demo_v, "dy/dt (m/s)"),
        (axes[2], y - dmp.y0_, p_attr, p_force, demo - dmp.y0_, "y - y0 (m)"),
    ):
        row[0].plot(t, attr[:, 0], label="attractor")
        row[0].plot(t, force[:, 0], label="forcing")
        row[1].plot(t, total[:, 0], "k", label="DMP = attractor + forcing")
        row[1].plot(DEMO_T, ref[:, 0], ".", color="tab:red", ms=2, label="demonstration")
        row[0].set_ylabel(label)
        for ax in row:
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[0, 1].legend(fontsize=8)
    axes[0, 0].set_title("Attractor and forcing contributions")
    axes[0, 1].set_title("Their sum")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    save(fig, "dmp_contributions.png")

    goals = (0.5, 1.0, 2.0) if args.quick else (-0.5, 0.5, 1.0, 1.5, 2.0)
    fig, axes = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for g in goals:
        gy, gyd, _ = dmp.rollout(t, goal=[g])
        axes[0].plot(t, gy[:, 0], label=f"g = {g} m")
        axes[1].plot(t, gyd[:, 0])
    axes[0].set_ylabel("y (m)")
    axes[1].set_ylabel("dy/dt (m/s)")
    axes[0].legend(fontsize=8)
    axes[0].set_title("Spatial scaling: several goals, y0 = 0")
    axes[-1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    save(fig, "dmp_goals.png")

    taus = (0.5, 1.0, 2.0) if args.quick else (0.5, 0.75, 1.0, 1.5, 2.0)
    t_long = np.arange(round(2.4 / dt) + 1) * dt
    fig, axes = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for tau_i in taus:
        ty, tyd, _ = dmp.rollout(t_long, tau=tau_i)
        axes[0].plot(t_long, ty[:, 0], label=f"tau = {tau_i} s")
        axes[1].plot(t_long, tyd[:, 0])
    axes[0].set_ylabel("y (m)")
    axes[1].set_ylabel("dy/dt (m/s)")
    axes[0].legend(fontsize=8)
    axes[0].set_title("Temporal scaling: tau is the duration (tau / 2 is twice as fast)")
    axes[-1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    save(fig, "dmp_taus.png")

    fig, axes = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for v in (0.0, 0.5, 1.0, 2.0):
        vy, vyd, _ = fv.rollout(t, goal=[1.0], goal_velocity=[v])
        (line,) = axes[0].plot(t, vy[:, 0], label=f"final velocity {v} m/s")
        gy = fv.goal_trajectory(t, goal=[1.0], goal_velocity=[v])[0]
        axes[0].plot(t, gy[:, 0], "--", color=line.get_color(), lw=0.8)
        axes[1].plot(t, vyd[:, 0], color=line.get_color())
        axes[1].plot([fv.tau_], [v], "o", color=line.get_color())
    axes[0].axvline(fv.tau_, color="k", lw=0.5)
    axes[1].axvline(fv.tau_, color="k", lw=0.5)
    axes[0].set_ylabel("y (m); goal path dashed")
    axes[1].set_ylabel("dy/dt (m/s)")
    axes[0].legend(fontsize=8)
    axes[0].set_title("Final velocity (Muelling et al. 2013): goal 1 m at t = tau")
    axes[-1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    save(fig, "dmp_final_velocity.png")

    switch = 0.5
    fig, axes = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for model, style in ((dmp, "-"), (fv, "--")):
        stepper = model.start()
        ys, vs = [stepper.y[0]], [stepper.yd[0]]
        for ti in t[1:]:
            new_goal = [1.3] if abs(ti - dt - switch) < dt / 2 else None
            sy, syd, _ = stepper.step(dt, goal=new_goal)
            ys.append(sy[0])
            vs.append(syd[0])
        axes[0].plot(t, ys, style, label=type(model).__name__)
        axes[1].plot(t, vs, style)
    axes[0].axvline(switch, color="k", lw=0.5)
    axes[1].axvline(switch, color="k", lw=0.5)
    axes[0].set_ylabel("y (m)")
    axes[1].set_ylabel("dy/dt (m/s)")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"Goal moved 1 -> 1.3 m at t = {switch} s")
    axes[-1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    save(fig, "dmp_goal_switch.png")

    rows = _measure(dmp, fv, demo)
    _write_summary(out, rows, args)
    print(f"wrote {', '.join(saved)}, summary.md, summary.csv to {out}")
    for what, measured, target in rows:
        print(f"  {what}: {measured:.4g} {target}")
    return 0
