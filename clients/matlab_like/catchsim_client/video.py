"""Frames of the observer camera to a video file: GIF (pillow) or MP4 (imageio, if present)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from catchsim_client.client import Client
from catchsim_client.images import decode_rgb

OBSERVER_EYE = (-0.8, -3.2, 2.0)
"""m, world: behind and beside the arm, the thrower in view (``catch_6dof``)."""
OBSERVER_TARGET = (1.6, 0.0, 1.1)
"""m, world: between the arm and the thrower."""


class ObserverRecorder:
    """Collect observer-camera frames of a scene server.

    Parameters
    ----------
    client : Client
    width, height : int, px
    eye, target : sequence of float, m, world
    """

    def __init__(
        self,
        client: Client,
        width: int = 640,
        height: int = 480,
        eye: Sequence[float] = OBSERVER_EYE,
        target: Sequence[float] = OBSERVER_TARGET,
    ) -> None:
        self.client = client
        self.request = {"width": width, "height": height, "eye": eye, "target": target}
        self.frames: list[NDArray[np.uint8]] = []

    def capture(self) -> None:
        """Render the scene now and keep the frame."""
        reply = self.client.camera_image(depth=False, **self.request)  # type: ignore[arg-type]
        self.frames.append(decode_rgb(reply["rgb"]))


def write_video(frames: Sequence[NDArray[np.uint8]], path: str | Path, fps: float) -> Path:
    """Write (H, W, 3) uint8 frames as ``.gif`` (pillow) or ``.mp4`` (needs imageio-ffmpeg).

    Raises
    ------
    ValueError
        No frames, or a suffix other than ``.gif`` and ``.mp4``.
    RuntimeError
        ``.mp4`` without imageio and its ffmpeg plugin installed.
    """
    path = Path(path)
    if not frames:
        raise ValueError("video: no frames to write")
    if not fps > 0:
        raise ValueError(f"video: fps {fps} must be > 0")
    suffix = path.suffix.lower()
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        images[0].save(
            path,
            save_all=True,
            append_images=images[1:],
            duration=max(20, round(1000 / fps)),
            loop=0,
        )
    elif suffix == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError:
            raise RuntimeError(
                "video: .mp4 needs imageio and imageio-ffmpeg (pip install imageio "
                "imageio-ffmpeg); .gif works without them"
            ) from None
        imageio.mimwrite(path, list(frames), fps=fps)
    else:
        raise ValueError(f"video: {path.name} is not .gif or .mp4")
    return path
