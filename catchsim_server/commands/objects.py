"""Poses and twists of the scene's objects."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field

from catchsim_server.commands.models import (
    MAX_COORD,
    MAX_SPEED,
    Empty,
    Handle,
    Pose,
    Twist,
    bounded,
    movable_object,
    readable_object,
)
from catchsim_server.constants import Quat, Vec3
from catchsim_server.errors import CommandError
from catchsim_server.registry import Request, Response, command

if TYPE_CHECKING:
    from catchsim_server.service import Service


class HandleRequest(Request):
    handle: Handle


def _pose(s: Service, handle: int) -> Pose:
    pos, orn = s.world.pose(handle)
    return Pose(position=pos.tolist(), orientation=orn.tolist())


def _twist(s: Service, handle: int) -> Twist:
    lin, ang = s.world.velocity(handle)
    return Twist(linear=lin.tolist(), angular=ang.tolist())


@command("get_object_pose", HandleRequest, Pose)
def get_object_pose(s: Service, req: HandleRequest) -> Pose:
    """World position and orientation of any object."""
    readable_object(s, req.handle)
    return _pose(s, req.handle)


class SetPoseRequest(Request):
    handle: Handle
    position: Vec3 = Field(description="world, m")
    orientation: Quat | None = Field(None, description="(x, y, z, w); kept if omitted")


@command("set_object_pose", SetPoseRequest, Pose, control=True, batchable=True)
def set_object_pose(s: Service, req: SetPoseRequest) -> Callable[[], Pose]:
    """Teleport a free body (the ball or the hand); the ball is then left to physics."""
    movable_object(s, req.handle)
    pos = bounded(req.position, MAX_COORD, "position", "m")
    given = None
    if req.orientation is not None:
        given = np.asarray(req.orientation, dtype=float)
        norm = float(np.linalg.norm(given))
        if not 1e-6 < norm < 1e6:
            raise CommandError(
                "invalid_argument", "orientation must be a non-zero quaternion", "orientation"
            )
        given = given / norm

    def apply() -> Pose:
        # read when applied: in a batch, an earlier entry may have turned the body
        orn = s.world.pose(req.handle)[1] if given is None else given
        s.set_object_pose(req.handle, pos, orn)
        return _pose(s, req.handle)

    return apply


@command("get_object_velocity", HandleRequest, Twist)
def get_object_velocity(s: Service, req: HandleRequest) -> Twist:
    """World linear and angular velocity of any object."""
    readable_object(s, req.handle)
    return _twist(s, req.handle)


class SetTwistRequest(Request):
    handle: Handle
    linear: Vec3 = Field(description="world, m/s")
    angular: Vec3 | None = Field(None, description="world, rad/s; zero if omitted")


@command("set_object_velocity", SetTwistRequest, Twist, control=True, batchable=True)
def set_object_velocity(s: Service, req: SetTwistRequest) -> Callable[[], Twist]:
    """Set a free body's velocity; on the ball this launches it (a manual throw)."""
    movable_object(s, req.handle)
    lin = bounded(req.linear, MAX_SPEED, "linear", "m/s")
    ang = bounded(req.angular or [0.0, 0.0, 0.0], MAX_SPEED, "angular", "rad/s")

    def apply() -> Twist:
        s.set_object_velocity(req.handle, lin, ang)
        return _twist(s, req.handle)

    return apply


class LinkPose(Pose):
    name: str = Field(description="URDF link name (the first entry is the base)")


class LinkPosesResponse(Response):
    time: float = Field(description="simulation time, s")
    step: int
    links: list[LinkPose] = Field(description="the robot's base and links, in URDF order")
    ball: Vec3 = Field(description="ball centre, world, m")
    hand: Vec3 = Field(description="thrower's hand body origin, world, m")
    ee_position: Vec3 = Field(description="catch-zone centre, world, m")


@command("get_link_poses", Empty, LinkPosesResponse)
def get_link_poses(s: Service, req: Empty) -> LinkPosesResponse:
    """Poses of every robot link, the ball and the hand in one read (for viewers)."""
    world = s.world
    return LinkPosesResponse(
        time=s.time,
        step=s.step_count,
        links=[
            LinkPose(name=name, position=pos.tolist(), orientation=orn.tolist())
            for name, pos, orn in world.link_poses()
        ],
        ball=world.pose(world.ball.handle)[0].tolist(),
        hand=world.pose(world.hand.handle)[0].tolist(),
        ee_position=world.catch_point().tolist(),
    )
