"""Pictures of the depth-camera tracker, run in process (no server needed).

* ``tracker_depth_frame.png``: the camera's depth image of ``catch_6dof`` mid-flight with the
  tracker's detections (circles: measured, crosses: truth) of the ball and the hand;
* ``tracker_throw.png``: one tracked throw, measured ball and hand samples against the true
  ball track per axis, with the release marked.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from catchsim_server.scene import load_scene  # noqa: E402
from catchsim_server.service import Service  # noqa: E402


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of this study (``--out``, ``--seed`` and ``--quick`` are common)."""
    parser.add_argument(
        "--mid-flight",
        type=float,
        default=0.25,
        help="s after release at which the depth frame is taken",
    )


def _depth_frame(service: Service, path: Path) -> Path:
    tracker = service.tracker
    camera = tracker.camera
    _, depth = tracker.image()
    sample = tracker.history[-1]
    truth = tracker.truth[-1]
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    shown = np.where(depth < camera.far - 1e-3, depth, np.nan)
    image = ax.imshow(shown, cmap="viridis", extent=(0, camera.width, camera.height, 0))
    fig.colorbar(image, ax=ax, label="depth along the optical axis, m")
    for name, colour in (("ball", "tab:orange"), ("hand", "tab:red")):
        u, v, _ = camera.project(np.array(truth[name]))
        ax.plot(u, v, "x", color="white", markersize=8)
        if sample[f"{name}_valid"]:
            mu, mv, _ = camera.project(np.array(sample[name]))
            ax.plot(mu, mv, "o", mfc="none", color=colour, markersize=12, label=f"{name} measured")
    ax.set_title(f"depth frame at t = {sample['time']:.3f} s ({camera.width}x{camera.height})")
    ax.set_xlabel("u, px")
    ax.set_ylabel("v, px")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _throw_plot(samples: list[dict], truth: list[dict], release: float, path: Path) -> Path:
    t_true = np.array([f["time"] for f in truth])
    ball_true = np.array([f["ball"] for f in truth])
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 7.0), sharex=True)
    for axis, ax in enumerate(axes):
        ax.plot(t_true, ball_true[:, axis], "-", color="k", lw=1, label="true ball")
        for name, colour in (("hand", "tab:red"), ("ball", "tab:orange")):
            seen = [s for s in samples if s[f"{name}_valid"]]
            ax.plot(
                [s["time"] for s in seen],
                [s[name][axis] for s in seen],
                ".",
                color=colour,
                label=f"{name} measured",
            )
        ax.axvline(release, color="grey", ls=":", lw=1)
        ax.set_ylabel(f"{'xyz'[axis]}, m")
    axes[0].legend(fontsize=8)
    axes[0].set_title("tracked throw (dotted line: release)")
    axes[-1].set_xlabel("simulation time, s")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run(args: argparse.Namespace) -> int:
    """Throw once in ``catch_6dof`` and draw the pictures into ``args.out``."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    service = Service(load_scene("catch_6dof"), seed=args.seed)
    service.state = "running"
    throw = service.task.next_seeded_throw()
    service.task.start_throw(throw, service.time)
    dt = service.scene.physics.control_dt
    samples = service.advance(int((throw.release_time + args.mid_flight) / dt)).tracker
    paths = [_depth_frame(service, out / "tracker_depth_frame.png")]
    rest = throw.duration - throw.release_time - args.mid_flight
    samples += service.advance(max(1, int(rest / dt) + 5)).tracker
    truth = list(service.tracker.truth)
    paths.append(_throw_plot(samples, truth, throw.release_time, out / "tracker_throw.png"))
    service.close()
    for path in paths:
        print(path)
    return 0
