"""Figures of a throw dataset: hand position per axis (dissertation figs 3.1 to 3.3), landings."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from catchsim_server.thrower import throw_from_seed  # noqa: E402

if TYPE_CHECKING:
    from catchsim_client.dataset import ThrowDataset


def plot_hand_axes(ds: ThrowDataset, folder: str | Path, n: int = 4) -> list[Path]:
    """``hand_x.png``, ``hand_y.png``, ``hand_z.png``: hand position against time, phase A.

    Lines are the true quintic hand motion, dots the tracker's noisy samples, for the first
    ``n`` throws; a cross marks each release.
    """
    folder = Path(folder)
    grid_t = np.linspace(0.0, 1.0, 200)
    paths = []
    for axis, name in enumerate("xyz"):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for i in range(min(n, len(ds))):
            throw = throw_from_seed(int(ds.seeds[i]), ds.distribution)
            t = grid_t * throw.phase_a_duration
            pos, _, _ = throw.hand_state(t)
            (line,) = ax.plot(t, pos[:, axis], lw=1.5, label=f"throw {i}")
            k = ds.phase_a_len[i]
            ax.plot(ds.phase_a_t[i, :k], ds.phase_a[i, :k, axis], ".", ms=3, color=line.get_color())
            ax.plot(throw.phase_a_duration, throw.release.position[axis], "x", color="k")
        ax.set_xlabel("time since phase-A start (s)")
        ax.set_ylabel(f"hand {name} (m)")
        ax.set_title(
            f"Hand motion, {name.upper()} axis: quintic (lines), samples (dots)", fontsize=10
        )
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = folder / f"hand_{name}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_landings(ds: ThrowDataset, folder: str | Path) -> Path:
    """``landing.png``: top view of landing and aim points with the aim region."""
    dist = ds.distribution
    cx, cy, _ = dist.aim_center
    fig, ax = plt.subplots(figsize=(6, 5))
    inside = ds.inside_aim
    inside_x, inside_y = ds.landing[inside, :2].T
    outside_x, outside_y = ds.landing[~inside, :2].T
    aim_x, aim_y = ds.aim[:, :2].T
    ax.scatter(inside_x, inside_y, s=6, label="landing, aimed inside", color="tab:blue")
    ax.scatter(outside_x, outside_y, s=6, label="landing, aimed outside", color="tab:red")
    ax.scatter(aim_x, aim_y, s=2, color="0.6", label="aim points")
    for radius, style in ((dist.aim_radius, "-"), (dist.outside_radius, "--")):
        ax.add_patch(plt.Circle((cx, cy), radius, fill=False, ls=style, color="k"))
    ax.plot(0, 0, "k^", ms=9, label="robot base")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Landing points, top view (circles: aim sphere, outer shell)", fontsize=10)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    path = Path(folder) / "landing.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_dataset(ds: ThrowDataset, folder: str | Path) -> list[Path]:
    """All dataset figures into ``folder``."""
    Path(folder).mkdir(parents=True, exist_ok=True)
    return [*plot_hand_axes(ds, folder), plot_landings(ds, folder)]
