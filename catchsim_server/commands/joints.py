"""Joint state and joint targets of the controlled joints."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Annotated

from pydantic import Field, model_validator

from catchsim_server.commands.models import (
    MAX_SPEED,
    Handle,
    Joints,
    JointTargets,
    bounded,
    joint_command,
)
from catchsim_server.registry import Request, Response, command
from catchsim_server.service import JointCommand

if TYPE_CHECKING:
    from catchsim_server.service import Service


class JointStateRequest(Request):
    handles: Annotated[list[Handle], Field(max_length=32)] | None = Field(
        None, description="controlled joints to read; all if omitted"
    )


class JointStateResponse(Joints):
    efforts: list[float] = Field(
        description="torque each joint's motor applied in the last physics step, N m"
    )


@command("get_joint_state", JointStateRequest, JointStateResponse)
def get_joint_state(s: Service, req: JointStateRequest) -> JointStateResponse:
    """Positions (rad), velocities (rad/s) and motor torques (N m) of controlled joints."""
    joints = s.joints()
    efforts = s.world.joint_efforts().tolist()
    if req.handles is None:
        return JointStateResponse(**joints, efforts=efforts)
    slots = s.joint_slots(req.handles, "handles")
    return JointStateResponse(
        handles=list(req.handles),
        positions=[joints["positions"][k] for k in slots],
        velocities=[joints["velocities"][k] for k in slots],
        efforts=[efforts[k] for k in slots],
    )


class TargetsResponse(Response):
    handles: list[int]
    positions: list[float] | None = Field(None, description="applied targets after clipping, rad")
    velocities: list[float] | None = Field(None, description="applied targets after clipping")


@command("set_joint_targets", JointTargets, TargetsResponse, control=True, batchable=True)
def set_joint_targets(s: Service, req: JointTargets) -> Callable[[], TargetsResponse]:
    """Position or velocity targets of controlled joints, clipped to their limits."""
    command_ = joint_command(s, req, "")

    def apply() -> TargetsResponse:
        applied = s.set_joint_targets(command_).tolist()
        return TargetsResponse(handles=req.handles, **{command_.kind: applied})

    return apply


class JointPositions(Request):
    handles: Annotated[list[Handle], Field(min_length=1, max_length=32)]
    positions: list[float] = Field(description="rad, clipped to limits")

    @model_validator(mode="after")
    def _matching(self) -> JointPositions:
        if len(self.positions) != len(self.handles):
            raise ValueError(f"{len(self.positions)} positions for {len(self.handles)} handles")
        if len(set(self.handles)) != len(self.handles):
            raise ValueError("handles repeat")
        return self


@command("set_joint_positions", JointPositions, TargetsResponse, control=True, batchable=True)
def set_joint_positions(s: Service, req: JointPositions) -> Callable[[], TargetsResponse]:
    """Teleport controlled joints to positions at rest, clipped to their limits.

    The joints' motors are given the same positions as targets, so they hold them (V-REP's
    and CoppeliaSim's ``setJointPosition``). Physics does not run: the move is instant.
    """
    slots = s.joint_slots(req.handles, "handles")
    values = bounded(req.positions, MAX_SPEED, "positions", "rad")

    def apply() -> TargetsResponse:
        applied = s.set_joint_positions(JointCommand(slots, values, "positions")).tolist()
        return TargetsResponse(handles=req.handles, positions=applied)

    return apply
