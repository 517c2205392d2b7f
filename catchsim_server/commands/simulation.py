"""Scene information, handles, the lifecycle and ``step``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import BaseModel, Field

from catchsim_server.commands.models import (
    MAX_STEPS,
    Empty,
    EndEffectorTargetModel,
    IKResult,
    Joints,
    JointTargets,
    ObjectInfo,
    Status,
    ee_target,
    ik_result,
    joint_command,
    status,
)
from catchsim_server.constants import Vec3
from catchsim_server.errors import CommandError
from catchsim_server.registry import Integral, Request, Response, command

if TYPE_CHECKING:
    from catchsim_server.service import Service


# info and handles ----------------------------------------------------------------------------
class InfoResponse(Response):
    version: str
    scene: str
    physics_dt: float = Field(description="s")
    control_dt: float = Field(description="s")
    objects: list[ObjectInfo]
    joint_handles: list[int] = Field(description="controlled joints, in control order")
    joint_lower: list[float] = Field(description="rad")
    joint_upper: list[float] = Field(description="rad")
    joint_max_velocity: list[float] = Field(description="rad/s")
    catch_radius: float = Field(description="m")
    ball_radius: float = Field(description="m")
    gravity: float = Field(description="m/s^2")
    state: Literal["stopped", "running", "paused"]
    synchronous: bool
    time: float
    step: int
    seed: int


@command("info", Empty, InfoResponse)
def info(s: Service, req: Empty) -> InfoResponse:
    """Server version, scene id, rates, objects and handles, joint limits, state."""
    lim = s.world.limits
    return InfoResponse(
        version=s.version,
        scene=s.scene.id,
        physics_dt=s.scene.physics.physics_dt,
        control_dt=s.scene.physics.control_dt,
        objects=[
            ObjectInfo(name=o.name, handle=o.handle, type=o.type, parent=s.world.parent(o.handle))
            for o in s.world.objects()
        ],
        joint_handles=s.world.joint_handles,
        joint_lower=lim.lower.tolist(),
        joint_upper=lim.upper.tolist(),
        joint_max_velocity=lim.max_velocity.tolist(),
        catch_radius=s.scene.catch.radius,
        ball_radius=s.scene.ball.radius,
        gravity=s.scene.physics.gravity,
        state=s.state,
        synchronous=s.synchronous,
        time=s.time,
        step=s.step_count,
        seed=s.seed,
    )


class NameRequest(Request):
    name: Annotated[str, Field(min_length=1, max_length=128)]


class HandleResponse(Response):
    handle: int


@command("get_object_handle", NameRequest, HandleResponse)
def get_object_handle(s: Service, req: NameRequest) -> HandleResponse:
    """Object name -> integer handle."""
    obj = s.world.object_by_name(req.name)
    if obj is None:
        raise CommandError("not_found", f"no object named '{req.name}'", "name")
    return HandleResponse(handle=obj.handle)


# lifecycle -----------------------------------------------------------------------------------
@command("get_status", Empty, Status)
def get_status(s: Service, req: Empty) -> Status:
    """Lifecycle state, synchronous mode, simulation time and step (a cheap part of info)."""
    return status(s)


@command("start", Empty, Status, control=True)
def start(s: Service, req: Empty) -> Status:
    """Start (or resume) the simulation."""
    s.start()
    return status(s)


@command("stop", Empty, Status, control=True)
def stop(s: Service, req: Empty) -> Status:
    """Stop the simulation and restore the scene to time 0 (as V-REP does)."""
    s.stop()
    return status(s)


@command("pause", Empty, Status, control=True)
def pause(s: Service, req: Empty) -> Status:
    """Pause a running simulation."""
    s.pause()
    return status(s)


class ResetRequest(Request):
    seed: Annotated[int, Field(ge=0, lt=2**63), Integral] | None = Field(
        None, description="new seed of throws and noise; the current one if omitted"
    )


@command("reset", ResetRequest, Status, control=True)
def reset(s: Service, req: ResetRequest) -> Status:
    """Restore the scene to time 0, keeping the lifecycle state; optionally reseed."""
    s.reset(req.seed)
    return status(s)


class SynchronousRequest(Request):
    enabled: bool


@command("set_synchronous", SynchronousRequest, Status, control=True)
def set_synchronous(s: Service, req: SynchronousRequest) -> Status:
    """On: the simulation advances only on step. Off: free-running in real time."""
    s.set_synchronous(req.enabled)
    return status(s)


# stepping ------------------------------------------------------------------------------------
class StepRequest(Request):
    n: Annotated[int, Field(ge=1, le=MAX_STEPS), Integral] = Field(
        1, description="control steps to run"
    )
    joint_targets: JointTargets | None = Field(None, description="applied before stepping")
    ee_target: EndEffectorTargetModel | None = Field(
        None,
        description="catch-zone target instead of joint_targets: solved from the current "
        "posture, its positions applied as position targets (reachable or not), then stepped",
    )


class TrackerSample(BaseModel):
    """One camera frame's measurements (docs/tracker.md, world frame)."""

    time: float = Field(description="capture time on the simulation clock, s")
    step: int = Field(description="control step the frame was captured in")
    frame: int = Field(description="camera tick index k (tick at k / rate_hz)")
    available_step: int = Field(description="control step at whose end it was reported")
    hand: Vec3 | None = Field(description="measured grip point, m")
    hand_velocity: Vec3 | None = Field(description="fitted hand velocity, m/s")
    hand_valid: bool = Field(description="the hand was seen")
    ball: Vec3 | None = Field(description="measured ball centre, m")
    ball_velocity: Vec3 | None = Field(description="fitted ball velocity, m/s")
    ball_valid: bool = Field(description="the ball was seen")


class TaskEvent(BaseModel):
    """A task event (:class:`catchsim_server.catching.Event`)."""

    type: Literal["release", "catch", "floor"]
    time: float = Field(description="s")
    step: int = Field(description="control step")
    throw: int = Field(description="throw id")
    position: Vec3 = Field(description="ball centre, world, m")
    distance: float = Field(description="ball to catch-zone centre, m")


class StepResponse(Response):
    time: float = Field(description="simulation time after the steps, s")
    step: int
    joints: Joints
    tracker: list[TrackerSample] = Field(description="tracker samples produced by these steps")
    events: list[TaskEvent] = Field(description="task events (release, catch, floor)")
    ee_position: Vec3 = Field(description="catch-zone centre after the steps, world, m")
    ik: IKResult | None = Field(
        None, description="the solved ee_target (null without one); positions as applied"
    )


@command("step", StepRequest, StepResponse, control=True)
def step(s: Service, req: StepRequest) -> StepResponse:
    """Apply joint or end-effector targets (optional), advance n control steps, observe."""
    targets = req.joint_targets
    command_ = None if targets is None else joint_command(s, targets, "joint_targets")
    target = None if req.ee_target is None else ee_target(req.ee_target, "ee_target")
    obs = s.step(req.n, command_, target)
    return StepResponse(
        time=s.time,
        step=s.step_count,
        joints=Joints(**s.joints()),
        tracker=obs.tracker,
        events=obs.events,
        ee_position=s.world.catch_point().tolist(),
        ik=None if obs.ik is None else ik_result(obs.ik),
    )
