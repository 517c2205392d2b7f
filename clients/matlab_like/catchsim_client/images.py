"""Decoding of the server's camera images (``get_camera_image``'s base64 fields)."""

from __future__ import annotations

import base64

import cv2
import numpy as np
from numpy.typing import NDArray


def decode_rgb(rgb: str) -> NDArray[np.uint8]:
    """A base64 PNG as an (H, W, 3) uint8 RGB array, row 0 at the top.

    Raises
    ------
    ValueError
        If the bytes are not a PNG image (cv2 signals it with None, not an exception).
    """
    png = np.frombuffer(base64.b64decode(rgb), dtype=np.uint8)
    bgr = cv2.imdecode(png, cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError("rgb: not a PNG image")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def decode_depth(depth: str, width: int, height: int) -> NDArray[np.float32]:
    """Base64 float32 little-endian metres as a (height, width) array, row 0 at the top."""
    metres = np.frombuffer(base64.b64decode(depth), dtype="<f4")
    if metres.size != width * height:
        raise ValueError(f"depth: {metres.size} values for a {width}x{height} image")
    return metres.reshape(height, width).astype(np.float32)
