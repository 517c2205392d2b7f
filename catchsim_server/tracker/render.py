"""Headless rendering for the tracker: a light "camera world", detection and occlusion.

Why a second world. A TinyRenderer frame of the whole ``catch_6dof`` scene at 160 x 120
costs ~18 ms, almost all of it drawing the arm and the textured floor; the ball and the hand
alone cost ~0.3 ms. The tracker therefore renders a second PyBullet DIRECT client that holds
only copies of the tracked bodies (same visual shapes, poses copied before every frame).
What that world cannot show, occlusion by the arm or the floor, is checked in the physics
world with one ``rayTest`` per object from the optical centre to the object's near side
(:func:`occluded`): an object whose ray is blocked by another body counts as occluded. So
occlusion is all-or-nothing at the object's centre ray; a partly hidden ball keeps its full
mask. Occlusion of one tracked body by another (the ball in front of the hand) is rendered.

Detection uses the segmentation mask (exact, and blind to colour), never colour thresholds.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from catchsim_server.tracker.camera import PinholeCamera, linearise_depth, pixel_sample_points

FloatArray = NDArray[np.float64]

OCCLUSION_MARGIN = 0.002
"""The occlusion ray stops this far (m) short of the object's near side, so it cannot hit the
object itself."""


@dataclass(frozen=True)
class Frame:
    """One rendered frame of the camera world.

    Attributes
    ----------
    segmentation : ndarray, shape (H, W), int
        Camera-world body id per pixel, -1 for background.
    depth : ndarray, shape (H, W), m
        Axial depth per pixel (``far`` where nothing is drawn).
    """

    segmentation: NDArray[np.int32]
    depth: FloatArray


@dataclass(frozen=True)
class Detection:
    """A body found in a frame.

    Attributes
    ----------
    u, v : float, px
        Mask centroid in continuous image coordinates.
    z_min : float, m
        Smallest axial depth over the mask: the body's nearest point along the optical axis.
    pixels : int
        Mask size.
    truncated : bool
        The mask touches the image border (its centroid is then biased).
    """

    u: float
    v: float
    z_min: float
    pixels: int
    truncated: bool


def detect(frame: Frame, body: int) -> Detection | None:
    """The mask of ``body`` in ``frame`` reduced to centroid and nearest depth; None if absent."""
    rows, cols = np.nonzero(frame.segmentation == body)
    if rows.size == 0:
        return None
    height, width = frame.segmentation.shape
    u, v = pixel_sample_points(cols, rows)
    truncated = bool(
        rows.min() == 0 or cols.min() == 0 or rows.max() == height - 1 or cols.max() == width - 1
    )
    return Detection(
        u=float(u.mean()),
        v=float(v.mean()),
        z_min=float(frame.depth[rows, cols].min()),
        pixels=int(rows.size),
        truncated=truncated,
    )


def support(geometry: int, dimensions: tuple[float, ...], orientation: list[float], axis) -> float:
    """Distance from a shape's centre to its nearest plane perpendicular to ``axis``.

    The nearest axial depth of a convex body at centre depth ``z`` is ``z - support``, which
    is how a detection's ``z_min`` becomes the centre's depth.

    Parameters
    ----------
    geometry : int
        ``pybullet.GEOM_SPHERE`` or ``pybullet.GEOM_BOX``.
    dimensions : tuple of float
        Visual-shape dimensions as PyBullet reports them (sphere: radius first; box: full
        extents), m.
    orientation : list of float, shape (4,)
        Body orientation quaternion (x, y, z, w).
    axis : array_like, shape (3,)
        Unit optical axis, world frame.
    """
    if geometry == pb.GEOM_SPHERE:
        return float(dimensions[0])
    if geometry == pb.GEOM_BOX:
        rotation = np.array(pb.getMatrixFromQuaternion(orientation)).reshape(3, 3)
        half = np.asarray(dimensions[:3], dtype=float) / 2.0
        return float(half @ np.abs(rotation.T @ np.asarray(axis, dtype=float)))
    raise ValueError(f"tracked bodies must be spheres or boxes, not geometry {geometry}")


def occluded(
    client: int, start: FloatArray, target: FloatArray, clearance: float, ignore: set[int]
) -> bool:
    """Whether the segment from the optical centre to ``target``'s near side hits a body.

    Parameters
    ----------
    client : int
        Physics client of the world to test (the full scene).
    start, target : ndarray, shape (3,), m, world
        Optical centre and the object's centre.
    clearance : float, m
        How far before ``target`` the segment ends (the object's near side).
    ignore : set of int
        Bodies that do not occlude (tracked bodies, whose mutual occlusion is rendered).
    """
    offset = target - start
    distance = float(np.linalg.norm(offset))
    end = start + offset * max(0.0, (distance - clearance - OCCLUSION_MARGIN) / distance)
    hit = pb.rayTest(start.tolist(), end.tolist(), physicsClientId=client)[0]
    return hit[0] >= 0 and hit[0] not in ignore


class CameraWorld:
    """A DIRECT client holding copies of the tracked bodies, rendered by TinyRenderer.

    Parameters
    ----------
    source : int
        Physics client of the full scene.
    bodies : list of int
        Bodies of ``source`` to copy (their first visual shape: a sphere or a box).
    camera : PinholeCamera
    """

    def __init__(self, source: int, bodies: list[int], camera: PinholeCamera) -> None:
        self.source = source
        self.camera = camera
        self.client = pb.connect(pb.DIRECT)
        weakref.finalize(self, pb.disconnect, physicsClientId=self.client)
        self.copies: dict[int, int] = {}
        self.shapes: dict[int, tuple[int, tuple[float, ...]]] = {}
        for body in bodies:
            data = pb.getVisualShapeData(body, physicsClientId=source)[0]
            geometry, dimensions, rgba = data[2], tuple(data[3]), list(data[7])
            if geometry == pb.GEOM_SPHERE:
                visual = pb.createVisualShape(
                    geometry, radius=dimensions[0], rgbaColor=rgba, physicsClientId=self.client
                )
            else:
                half = [d / 2.0 for d in dimensions[:3]]
                visual = pb.createVisualShape(
                    geometry, halfExtents=half, rgbaColor=rgba, physicsClientId=self.client
                )
            self.copies[body] = pb.createMultiBody(
                baseMass=0.0, baseVisualShapeIndex=visual, physicsClientId=self.client
            )
            self.shapes[body] = (geometry, dimensions)

    def render(self) -> Frame:
        """Copy the tracked bodies' poses from the full scene and render one frame."""
        for body, copy in self.copies.items():
            pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=self.source)
            pb.resetBasePositionAndOrientation(copy, pos, orn, physicsClientId=self.client)
        cam = self.camera
        _, _, _, depth, seg = pb.getCameraImage(
            cam.width,
            cam.height,
            cam.view_list,
            cam.projection_list,
            renderer=pb.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )
        shape = (cam.height, cam.width)
        return Frame(
            segmentation=np.asarray(seg, dtype=np.int32).reshape(shape),
            depth=linearise_depth(np.asarray(depth).reshape(shape), cam.near, cam.far),
        )

    def support(self, body: int, axis: FloatArray) -> float:
        """:func:`support` of a tracked body of the full scene along ``axis``, m."""
        geometry, dimensions = self.shapes[body]
        orientation = pb.getBasePositionAndOrientation(body, physicsClientId=self.source)[1]
        return support(geometry, dimensions, list(orientation), axis)


def render_scene(client: int, camera: PinholeCamera) -> tuple[NDArray[np.uint8], FloatArray]:
    """Render the full scene as the camera sees it (for ``get_camera_image``).

    Returns
    -------
    rgb : ndarray, shape (H, W, 3), uint8
    depth : ndarray, shape (H, W), m along the optical axis (``far`` where nothing is drawn)
    """
    _, _, rgba, depth, _ = pb.getCameraImage(
        camera.width,
        camera.height,
        camera.view_list,
        camera.projection_list,
        renderer=pb.ER_TINY_RENDERER,
        flags=pb.ER_NO_SEGMENTATION_MASK,
        physicsClientId=client,
    )
    shape = (camera.height, camera.width)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(*shape, 4)[..., :3]
    return rgb, linearise_depth(np.asarray(depth).reshape(shape), camera.near, camera.far)
