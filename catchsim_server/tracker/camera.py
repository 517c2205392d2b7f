"""Pinhole camera geometry of the tracker: matrices, intrinsics, depth, (de)projection.

Pure numpy. The camera follows PyBullet's OpenGL conventions: the view matrix maps world to
an eye frame with x right, y up and the optical axis along -z; the projection matrix is a
symmetric perspective frustum. Continuous image coordinates ``(u, v)`` run from the top-left
corner of the image, ``u`` along columns and ``v`` along rows, in pixels. TinyRenderer
rasterises from the bottom-left corner and samples each pixel at its integer corner, so the
sample point of image pixel (column ``c``, row ``r``, row 0 at the top) is
``(u, v) = (c, r + 1)`` (measured: mask centroids of spheres at known points match this
to 0.01 px on average; see :func:`pixel_sample_points`).

Depth. The renderer's depth buffer holds ``d`` in [0, 1], non-linear in the distance;
:func:`linearise_depth` turns it into ``z = far near / (far - (far - near) d)``, the distance
along the optical axis in metres (not the range along the pixel's ray).

Intrinsics. From the projection matrix ``P`` (row-major), ``fx = P[0, 0] W / 2`` and
``fy = P[1, 1] H / 2`` in pixels, principal point ``(cx, cy) = (W / 2, H / 2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from catchsim_server.tracker.config import CameraConfig

FloatArray = NDArray[np.float64]


def look_at(position: ArrayLike, target: ArrayLike, up: ArrayLike) -> FloatArray:
    """World-to-eye matrix of a camera at ``position`` looking at ``target`` (gluLookAt).

    Returns
    -------
    view : ndarray, shape (4, 4), row-major; eye frame x right, y up, optical axis -z
    """
    eye = np.asarray(position, dtype=float)
    forward = np.asarray(target, dtype=float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=float))
    norm = np.linalg.norm(right)
    if norm < 1e-9:
        raise ValueError("the camera's up vector is parallel to its optical axis")
    right /= norm
    true_up = np.cross(right, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def perspective(fov_deg: float, aspect: float, near: float, far: float) -> FloatArray:
    """OpenGL perspective projection (gluPerspective), vertical field of view in degrees.

    Returns
    -------
    projection : ndarray, shape (4, 4), row-major
    """
    f = 1.0 / math.tan(math.radians(fov_deg) / 2.0)
    projection = np.zeros((4, 4))
    projection[0, 0] = f / aspect
    projection[1, 1] = f
    projection[2, 2] = (far + near) / (near - far)
    projection[2, 3] = 2.0 * far * near / (near - far)
    projection[3, 2] = -1.0
    return projection


def gl_list(matrix: FloatArray) -> list[float]:
    """A row-major 4 x 4 matrix as the column-major list of 16 floats PyBullet takes."""
    return [float(x) for x in matrix.T.reshape(-1)]


SAMPLE_OFFSET = (0.0, 1.0)
"""(u, v) of the sample point of pixel (0, 0), px (TinyRenderer's convention, measured)."""


def pixel_sample_points(cols: ArrayLike, rows: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Image pixel indices -> continuous ``(u, v)`` of the points the renderer sampled."""
    return (
        np.asarray(cols, dtype=float) + SAMPLE_OFFSET[0],
        np.asarray(rows, dtype=float) + SAMPLE_OFFSET[1],
    )


def linearise_depth(buffer: ArrayLike, near: float, far: float) -> FloatArray:
    """Depth-buffer values ``d`` in [0, 1] -> distance along the optical axis, m."""
    d = np.asarray(buffer, dtype=float)
    return far * near / (far - (far - near) * d)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels (see the module notes for the pixel convention)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def as_dict(self) -> dict[str, float | int]:
        """``{width, height, fx, fy, cx, cy}`` for the wire."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
        }


class PinholeCamera:
    """The scene camera's matrices and its pixel <-> world maps.

    Parameters
    ----------
    config : CameraConfig
        Resolution, field of view, near/far and pose.
    """

    def __init__(self, config: CameraConfig) -> None:
        self.config = config
        self.width = config.width
        self.height = config.height
        self.near = config.near
        self.far = config.far
        self.view = look_at(config.position, config.target, config.up)
        self.projection = perspective(
            config.fov_deg, config.width / config.height, config.near, config.far
        )
        self.view_list = gl_list(self.view)
        self.projection_list = gl_list(self.projection)
        self.eye_to_world = np.linalg.inv(self.view)
        self.position = np.asarray(config.position, dtype=float)
        self.axis: FloatArray = np.asarray(-self.eye_to_world[:3, 2], dtype=np.float64)
        """Unit optical axis in the world frame."""
        self.intrinsics = Intrinsics(
            width=self.width,
            height=self.height,
            fx=self.projection[0, 0] * self.width / 2.0,
            fy=self.projection[1, 1] * self.height / 2.0,
            cx=self.width / 2.0,
            cy=self.height / 2.0,
        )

    def deproject(self, u: ArrayLike, v: ArrayLike, z: ArrayLike) -> FloatArray:
        """Pixel coordinates and axial depth -> world points.

        Parameters
        ----------
        u, v : array_like, shape (...), px
            Continuous image coordinates (see :func:`pixel_sample_points`).
        z : array_like, shape (...), m along the optical axis

        Returns
        -------
        points : ndarray, shape (..., 3), m, world frame
        """
        k = self.intrinsics
        z = np.asarray(z, dtype=float)
        x = (np.asarray(u, dtype=float) - k.cx) / k.fx * z
        y = (k.cy - np.asarray(v, dtype=float)) / k.fy * z
        eye = np.stack([x, y, -z, np.ones_like(z)], axis=-1)
        return (eye @ self.eye_to_world.T)[..., :3]

    def project(self, points: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """World points -> pixel coordinates and axial depth.

        Parameters
        ----------
        points : array_like, shape (..., 3), m, world frame

        Returns
        -------
        u, v : ndarray, shape (...), px (continuous, see :meth:`deproject`)
        z : ndarray, shape (...), m along the optical axis (negative behind the camera)
        """
        p = np.asarray(points, dtype=float)
        eye = p @ self.view[:3, :3].T + self.view[:3, 3]
        z = -eye[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.intrinsics.cx + self.intrinsics.fx * eye[..., 0] / z
            v = self.intrinsics.cy - self.intrinsics.fy * eye[..., 1] / z
        return u, v, z

    def in_view(self, point: ArrayLike, margin: float = 0.0) -> bool:
        """Whether a world point projects inside the image, ``margin`` px from the border,
        between the near and far planes."""
        u, v, z = self.project(point)
        return bool(
            self.near <= z <= self.far
            and margin <= u <= self.width - margin
            and margin <= v <= self.height - margin
        )
