"""Field types, bounds and the request/response shapes several commands share, and the
checks that turn request fields into the service's arguments with typed errors."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
from pydantic import BaseModel, Field, model_validator

from catchsim_server.constants import Vec3
from catchsim_server.errors import CommandError
from catchsim_server.registry import Integral, Request, Response
from catchsim_server.service import EndEffectorTarget, JointCommand

if TYPE_CHECKING:
    from catchsim_server.service import Service
    from catchsim_server.world import IKSolution, WorldObject

MAX_COORD = 100.0
"""Largest |coordinate| of a position a client may set, m."""
MAX_SPEED = 100.0
"""Largest linear speed component a client may set, m/s (and angular, rad/s)."""
MAX_STEPS = 10_000
"""Most control steps one ``step`` call may run."""
MAX_IK_TARGETS = 256
"""Most targets one ``solve_ik`` call may solve."""
MIN_APPROACH = 1e-9
"""Shortest approach vector accepted (it is normalised), 1."""

Handle = Annotated[
    int, Field(ge=0, description="object handle from info/get_object_handle"), Integral
]


class Empty(Request):
    """No fields."""


class ObjectInfo(BaseModel):
    name: str
    handle: int
    type: Literal["body", "joint", "link", "camera"]
    parent: int | None = Field(
        description="handle of the object this one hangs from (the nearest controlled joint "
        "up the robot's chain, else the robot's base); null at the scene root"
    )


class Status(Response):
    """Lifecycle state after the command."""

    state: Literal["stopped", "running", "paused"]
    synchronous: bool
    time: float = Field(description="simulation time, s")
    step: int = Field(description="control steps since start")


class Joints(BaseModel):
    handles: list[int]
    positions: list[float] = Field(description="rad")
    velocities: list[float] = Field(description="rad/s")


class Pose(Response):
    position: list[float] = Field(description="world, m")
    orientation: list[float] = Field(description="quaternion (x, y, z, w)")


class Twist(Response):
    linear: list[float] = Field(description="world, m/s")
    angular: list[float] = Field(description="world, rad/s")


class JointTargets(Request):
    handles: Annotated[list[Handle], Field(min_length=1, max_length=32)]
    positions: list[float] | None = Field(None, description="rad, clipped to limits")
    velocities: list[float] | None = Field(None, description="rad/s, clipped to limits")

    @model_validator(mode="after")
    def _one_kind(self) -> JointTargets:
        values = self.positions if self.positions is not None else self.velocities
        if values is None or (self.positions is not None and self.velocities is not None):
            raise ValueError("give exactly one of positions or velocities")
        if len(values) != len(self.handles):
            raise ValueError(f"{len(values)} values for {len(self.handles)} handles")
        if len(set(self.handles)) != len(self.handles):
            raise ValueError("handles repeat")
        return self


def status(s: Service) -> Status:
    """The lifecycle reply of the lifecycle commands."""
    return Status(state=s.state, synchronous=s.synchronous, time=s.time, step=s.step_count)


def readable_object(s: Service, handle: int, field: str = "handle") -> WorldObject:
    """The object behind ``handle``, if it exists and the scene lets clients read it."""
    obj = s.world.object_by_handle(handle)
    if obj is None:
        raise CommandError("not_found", f"no object with handle {handle}", field)
    if not s.task.readable(handle):
        raise CommandError(
            "permission_denied",
            f"scene {s.scene.id} does not allow reading the true state of '{obj.name}'",
            field,
        )
    return obj


def movable_object(s: Service, handle: int) -> WorldObject:
    """The free body behind ``handle`` (the ball or the hand), which clients may place."""
    obj = readable_object(s, handle)
    if not s.world.is_movable(handle):
        raise CommandError(
            "invalid_argument",
            f"'{obj.name}' cannot be placed or pushed (only free bodies)",
            "handle",
        )
    return obj


def bounded(values: list[float], limit: float, field: str, unit: str) -> np.ndarray:
    """``values`` as an array, refused (naming the element) if any |value| exceeds ``limit``."""
    array = np.asarray(values, dtype=float)
    worst = int(np.argmax(np.abs(array)))
    if abs(array[worst]) > limit:
        raise CommandError(
            "invalid_argument",
            f"{field}[{worst}] = {array[worst]} {unit} exceeds {limit}",
            f"{field}.{worst}",
        )
    return array


def joint_command(s: Service, targets: JointTargets, field: str) -> JointCommand:
    """Checked joint targets as the service's :class:`JointCommand` (fields under ``field``)."""
    prefix = f"{field}." if field else ""
    slots = s.joint_slots(targets.handles, f"{prefix}handles")
    kind: Literal["positions", "velocities"] = (
        "positions" if targets.positions is not None else "velocities"
    )
    values = bounded(getattr(targets, kind), MAX_SPEED, f"{prefix}{kind}", "rad or rad/s")
    return JointCommand(slots, values, kind)


APPROACH_DESCRIPTION = (
    "direction (world, any non-zero length) the ball travels as it arrives: the tool axis "
    "(flange through catch-zone centre) is turned towards -approach, position first"
)


class EndEffectorTargetModel(Request):
    position: Vec3 = Field(description="wanted catch-zone centre, world, m")
    approach: Vec3 | None = Field(None, description=APPROACH_DESCRIPTION)


class IKResult(BaseModel):
    positions: list[float] = Field(description="rad, one per controlled joint, within limits")
    residual: float = Field(description="target to catch-zone centre at positions, m")
    reachable: bool = Field(description="residual <= tolerance")
    iterations: int = Field(description="solver iterations, all starts")
    approach_angle: float | None = Field(
        description="tool axis to -approach at positions, rad; null without approach"
    )


def ik_result(solution: IKSolution) -> IKResult:
    """The wire form of one solution."""
    return IKResult(
        positions=solution.positions.tolist(),
        residual=solution.residual,
        reachable=solution.reachable,
        iterations=solution.iterations,
        approach_angle=solution.approach_angle,
    )


def approach_vector(values: list[float] | None, field: str) -> np.ndarray | None:
    """A checked approach direction (bounded, non-zero), or None."""
    if values is None:
        return None
    array = bounded(values, MAX_COORD, field, "(unitless)")
    if np.linalg.norm(array) < MIN_APPROACH:
        raise CommandError("invalid_argument", f"{field} has zero length", field)
    return array


def ee_target(targets: EndEffectorTargetModel, field: str) -> EndEffectorTarget:
    """Checked end-effector target as the service's :class:`EndEffectorTarget`."""
    position = bounded(targets.position, MAX_COORD, f"{field}.position", "m")
    return EndEffectorTarget(position, approach_vector(targets.approach, f"{field}.approach"))
