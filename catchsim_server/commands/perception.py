"""Throws and perception: ``throw``, ``get_tracker_samples``, ``get_camera_image``,
``get_ground_truth``.

Images travel as JSON on both transports (the registry path): ``rgb`` is a base64 PNG and
``depth`` base64 of float32 little-endian metres along the optical axis, row-major
(H, W), row 0 at the top. See docs/tracker.md.
"""

from __future__ import annotations

import base64
from typing import TYPE_CHECKING, Annotated, Any

import cv2
import numpy as np
from pydantic import BaseModel, Field

from catchsim_server.commands.models import MAX_COORD, MAX_SPEED, Empty, bounded
from catchsim_server.constants import Vec3
from catchsim_server.errors import CommandError
from catchsim_server.registry import Integral, Request, Response, command
from catchsim_server.thrower import ReleaseState, Throw, throw_from_release, throw_from_seed
from catchsim_server.tracker.camera import PinholeCamera
from catchsim_server.tracker.config import CameraConfig
from catchsim_server.tracker.render import render_scene

if TYPE_CHECKING:
    from catchsim_server.service import Service


# throw ---------------------------------------------------------------------------------------
class Release(Request):
    position: Vec3 = Field(description="ball centre at release, world, m")
    velocity: Vec3 = Field(description="ball velocity at release, world, m/s")


class ThrowRequest(Request):
    seed: Annotated[int, Field(ge=0, lt=2**63), Integral] | None = Field(
        None, description="throw seed; the next throw of the service's seed stream if omitted"
    )
    release: Release | None = Field(None, description="explicit release state (not with seed)")


class ThrowInfo(BaseModel):
    """A throw's privileged description (only where the scene allows ground truth)."""

    release_position: list[float] = Field(description="world, m")
    release_velocity: list[float] = Field(description="world, m/s")
    aim_point: list[float] = Field(description="world, m")
    inside_aim: bool
    landing_point: list[float] = Field(description="world, m (z = 0)")
    flight_time: float = Field(description="release to z = 0, s")
    phase_a_duration: float = Field(description="s")


class ThrowResponse(Response):
    throw_id: int
    seed: int | None = Field(description="reproduces the throw; null for an explicit release")
    start_time: float = Field(description="start of phase A, simulation clock, s")
    release_time: float = Field(description="release, simulation clock, s")
    throw: ThrowInfo | None = Field(
        None, description="release, aim and landing; null unless privileged reads are allowed"
    )


def _throw_info(throw: Throw) -> ThrowInfo:
    return ThrowInfo(
        release_position=throw.release.position.tolist(),
        release_velocity=throw.release.velocity.tolist(),
        aim_point=throw.aim_point.tolist(),
        inside_aim=throw.inside_aim,
        landing_point=throw.landing_point.tolist(),
        flight_time=throw.flight_time,
        phase_a_duration=throw.phase_a_duration,
    )


def _explicit_throw(s: Service, release: Release) -> Throw:
    position = bounded(release.position, MAX_COORD, "release.position", "m")
    velocity = bounded(release.velocity, MAX_SPEED, "release.velocity", "m/s")
    if position[2] <= s.scene.ball.radius:
        raise CommandError(
            "invalid_argument",
            f"release.position z = {position[2]} m must be above the floor by more than the "
            f"ball radius ({s.scene.ball.radius} m)",
            "release.position.2",
        )
    return throw_from_release(ReleaseState(position, velocity), s.scene.throws)


@command("throw", ThrowRequest, ThrowResponse, control=True)
def throw(s: Service, req: ThrowRequest) -> ThrowResponse:
    """Start a throw: by seed, the next of the seed stream, or an explicit release state.

    Refused (``failed_precondition``) unless the simulation is running and no throw is in
    phase A or flight.
    """
    if req.seed is not None and req.release is not None:
        raise CommandError("invalid_argument", "give seed or release, not both", "release")
    if req.release is not None:
        new = _explicit_throw(s, req.release)
    elif req.seed is not None:
        new = throw_from_seed(req.seed, s.scene.throws)
    else:
        new = None
    throw_id, new = s.throw(new)
    start = s.time
    return ThrowResponse(
        throw_id=throw_id,
        seed=new.seed,
        start_time=start,
        release_time=start + new.release_time,
        throw=_throw_info(new) if s.scene.privileges.allow_ground_truth else None,
    )


# tracker samples -----------------------------------------------------------------------------
class SamplesRequest(Request):
    since_step: Annotated[int, Field(ge=0), Integral] = Field(
        0, description="samples reported at this control step or later (available_step)"
    )


class SamplesResponse(Response):
    samples: list[dict[str, Any]] = Field(description="tracker samples, oldest first")
    step: int = Field(description="current control step; ask since step + 1 next time")


@command("get_tracker_samples", SamplesRequest, SamplesResponse)
def get_tracker_samples(s: Service, req: SamplesRequest) -> SamplesResponse:
    """Tracker samples kept since a given step (time, hand/ball points, velocities, validity)."""
    return SamplesResponse(samples=s.tracker.samples_since(req.since_step), step=s.step_count)


# camera image --------------------------------------------------------------------------------
class ImageRequest(Request):
    name: Annotated[str, Field(min_length=1, max_length=128)] | None = Field(
        None, description="camera name; the scene's camera if omitted"
    )
    depth: bool = Field(True, description="include the depth image")
    width: Annotated[int, Field(ge=16, le=1920), Integral] | None = Field(
        None, description="image width, px; the camera's if omitted"
    )
    height: Annotated[int, Field(ge=12, le=1080), Integral] | None = Field(
        None, description="image height, px; the camera's if omitted"
    )
    eye: Vec3 | None = Field(
        None,
        description="observer viewpoint: optical centre, world, m (with target); the "
        "camera's pose if omitted. The tracker keeps its own camera",
    )
    target: Vec3 | None = Field(None, description="a point the observer looks at, world, m")
    up: Vec3 | None = Field(None, description="observer's up direction; +z if omitted")
    fov_deg: Annotated[float, Field(gt=5.0, lt=170.0)] | None = Field(
        None, description="vertical field of view, deg; the camera's if omitted"
    )


class Intrinsics(BaseModel):
    width: int
    height: int
    fx: float = Field(description="px")
    fy: float = Field(description="px")
    cx: float = Field(description="px, from the image's left edge")
    cy: float = Field(description="px, from the image's top edge")


class ImageResponse(Response):
    name: str
    width: int
    height: int
    time: float = Field(description="simulation time of the image, s")
    step: int
    rate_hz: float = Field(description="the camera's frame rate, frames per second")
    rgb: str = Field(description="base64 PNG, 8-bit RGB")
    depth: str | None = Field(
        None, description="base64 float32 little-endian, (height, width), m along the optical axis"
    )
    near: float = Field(description="m")
    far: float = Field(description="m; pixels showing nothing read far")
    intrinsics: Intrinsics
    view_matrix: list[float] = Field(description="world -> eye, 16 floats, column-major (OpenGL)")
    projection_matrix: list[float] = Field(description="16 floats, column-major (OpenGL)")


def _observer(config: CameraConfig, req: ImageRequest) -> PinholeCamera | None:
    """The camera a request with a resolution or a viewpoint asks for (None: the scene's)."""
    if (req.eye is None) != (req.target is None):
        field = "target" if req.target is None else "eye"
        raise CommandError("invalid_argument", "give eye and target together", field)
    if req.up is not None and req.eye is None:
        raise CommandError("invalid_argument", "up needs eye and target", "up")
    update: dict[str, Any] = {
        k: v
        for k, v in (("width", req.width), ("height", req.height), ("fov_deg", req.fov_deg))
        if v is not None
    }
    if req.eye is not None and req.target is not None:
        for name in ("eye", "target"):
            bounded(getattr(req, name), MAX_COORD, name, "m")
        if req.eye == req.target:
            raise CommandError("invalid_argument", "eye and target must differ", "target")
        update.update(position=req.eye, target=req.target, up=req.up or [0.0, 0.0, 1.0])
    if not update:
        return None
    try:
        return PinholeCamera(config.model_copy(update=update))
    except ValueError as e:
        # look_at refuses an up vector along the optical axis
        raise CommandError("invalid_argument", str(e), "up") from None


@command("get_camera_image", ImageRequest, ImageResponse)
def get_camera_image(s: Service, req: ImageRequest) -> ImageResponse:
    """RGB and depth of the scene's camera, or of an observer's viewpoint, rendered now."""
    config = s.scene.camera
    if req.name is not None and req.name != config.name:
        raise CommandError(
            "not_found", f"no camera named '{req.name}' (have '{config.name}')", "name"
        )
    observer = _observer(s.tracker.camera.config, req)
    if observer is None and not config.enabled:
        raise CommandError("failed_precondition", f"camera '{config.name}' is disabled", "name")
    camera = s.tracker.camera if observer is None else observer
    rgb, depth = render_scene(s.world.client_id, camera)
    ok, png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise CommandError("internal", "PNG encoding failed")
    return ImageResponse(
        name=config.name,
        width=camera.width,
        height=camera.height,
        time=s.time,
        step=s.step_count,
        rate_hz=config.rate_hz,
        rgb=base64.b64encode(png.tobytes()).decode(),
        depth=base64.b64encode(depth.astype("<f4").tobytes()).decode() if req.depth else None,
        near=camera.near,
        far=camera.far,
        intrinsics=Intrinsics(**camera.intrinsics.as_dict()),
        view_matrix=camera.view_list,
        projection_matrix=camera.projection_list,
    )


# ground truth --------------------------------------------------------------------------------
class BodyState(BaseModel):
    position: list[float] = Field(description="world, m")
    velocity: list[float] = Field(description="world, m/s")


class GroundTruthResponse(Response):
    time: float = Field(description="s")
    step: int
    phase: str = Field(description="idle, phase_a, flight, caught or landed")
    ball: BodyState
    hand: BodyState = Field(description="grip point (where the ball sits in the palm)")
    throw_id: int
    throw_seed: int | None
    start_time: float | None = Field(description="start of phase A, simulation clock, s")
    release_time: float | None = Field(description="release, simulation clock, s")
    throw: ThrowInfo | None


@command("get_ground_truth", Empty, GroundTruthResponse)
def get_ground_truth(s: Service, req: Empty) -> GroundTruthResponse:
    """True ball and hand state, phase and throw; refused unless the scene allows it."""
    if not s.scene.privileges.allow_ground_truth:
        raise CommandError(
            "permission_denied", f"scene {s.scene.id} does not allow privileged reads"
        )
    world, task = s.world, s.task
    current = task.throw
    points = s.tracker.true_points()
    hand_velocity = np.zeros(3)
    if task.phase == "phase_a" and current is not None:
        hand_velocity = current.hand_state(s.time - task.t0)[1]
    return GroundTruthResponse(
        time=s.time,
        step=s.step_count,
        phase=task.phase,
        ball=BodyState(
            position=points["ball"].tolist(),
            velocity=world.velocity(world.ball.handle)[0].tolist(),
        ),
        hand=BodyState(position=points["hand"].tolist(), velocity=hand_velocity.tolist()),
        throw_id=task.throw_id,
        throw_seed=None if current is None else current.seed,
        start_time=None if current is None else task.t0,
        release_time=None if current is None else task.t0 + current.release_time,
        throw=None if current is None else _throw_info(current),
    )
