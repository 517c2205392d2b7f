"""Pictures of the depth-camera tracker, taken over the wire from an embedded server.

* ``tracker_depth_frame.png``: the camera's depth image of ``catch_6dof`` mid-flight
  (``get_camera_image``) with the latest tracker sample (circles: measured) and the true
  ball and hand at the image's time (crosses: ``get_ground_truth``);
* ``tracker_throw.png``: one tracked throw, measured ball and hand samples (from the ``step``
  replies) against the true ball track per axis, with the release marked.

The pixel positions come from the scene's camera model (``catchsim_server.tracker.camera``,
one of the modules the client shares with the server), so the client reads no server state
beyond what the commands return.
"""

from __future__ import annotations

import argparse
import base64
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from catchsim_client.client import Client  # noqa: E402
from catchsim_client.embedded import EmbeddedServer  # noqa: E402
from catchsim_server.scene import load_scene  # noqa: E402
from catchsim_server.tracker.camera import PinholeCamera  # noqa: E402

SCENE = "catch_6dof"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of this study (``--out``, ``--seed`` and ``--quick`` are common)."""
    parser.add_argument(
        "--mid-flight",
        type=float,
        default=0.25,
        help="s after release at which the depth frame is taken",
    )
    parser.add_argument(
        "--connect", default=None, help="zenoh endpoint of a running catch_6dof server"
    )


def _depth_frame(
    camera: PinholeCamera,
    image: dict[str, Any],
    truth: dict[str, Any],
    sample: dict[str, Any] | None,
    path: Path,
) -> Path:
    raw = base64.b64decode(image["depth"])
    depth = np.frombuffer(raw, dtype="<f4").reshape(image["height"], image["width"])
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    shown = np.where(depth < camera.far - 1e-3, depth, np.nan)
    im = ax.imshow(shown, cmap="viridis", extent=(0, camera.width, camera.height, 0))
    fig.colorbar(im, ax=ax, label="depth along the optical axis, m")
    for name, colour in (("ball", "tab:orange"), ("hand", "tab:red")):
        u, v, _ = camera.project(np.array(truth[name]["position"]))
        ax.plot(u, v, "x", color="k", markersize=8, label=f"{name} true")
        if sample is not None and sample[f"{name}_valid"]:
            mu, mv, _ = camera.project(np.array(sample[name]))
            ax.plot(mu, mv, "o", mfc="none", color=colour, markersize=12, label=f"{name} measured")
    when = f"t = {image['time']:.3f} s"
    if sample is not None:
        when += f", latest sample captured at {sample['time']:.3f} s"
    ax.set_title(f"depth frame at {when} ({camera.width}x{camera.height})", fontsize=9)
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


def _play(client: Client, mid_flight: float, out: Path) -> list[Path]:
    dt = client.info()["control_dt"]
    client.start()
    throw = client.call("throw")
    samples: list[dict[str, Any]] = []
    truth: list[dict[str, Any]] = []

    def advance(until: float) -> None:
        while True:
            gt = client.call("get_ground_truth")
            truth.append({"time": gt["time"], "ball": gt["ball"]["position"]})
            if gt["time"] >= until - 1e-9 or gt["phase"] in ("caught", "landed"):
                return
            samples.extend(client.step()["tracker"])

    advance(throw["release_time"] + mid_flight)
    camera = PinholeCamera(load_scene(SCENE).camera)
    image = client.call("get_camera_image")
    gt = client.call("get_ground_truth")
    paths = [_depth_frame(camera, image, gt, samples[-1] if samples else None, out / FRAME)]
    advance(float("inf"))
    samples.extend(client.step(n=max(1, round(0.05 / dt)))["tracker"])
    paths.append(_throw_plot(samples, truth, throw["release_time"], out / "tracker_throw.png"))
    return paths


FRAME = "tracker_depth_frame.png"


def run(args: argparse.Namespace) -> int:
    """Throw once in ``catch_6dof`` and draw the pictures into ``args.out``."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    server = None if args.connect else EmbeddedServer(SCENE, seed=args.seed).start()
    endpoint = args.connect if server is None else server.zenoh_endpoint
    try:
        with Client.zenoh([endpoint]) as client:
            paths = _play(client, args.mid_flight, out)
    finally:
        if server is not None:
            server.stop()
    for path in paths:
        print(path)
    return 0
