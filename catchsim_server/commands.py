"""The commands: typed request/response models and one handler each.

Units are SI (m, s, rad, m/s, rad/s); frames are world; quaternions are (x, y, z, w); time
is simulation time in seconds plus the integer control-step count. Every handler checks all
of its request before changing anything, so a refused command changes nothing.

Importing this module fills :data:`catchsim_server.registry.REGISTRY`.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
from pydantic import BaseModel, Field, model_validator

from catchsim_server.constants import Quat, Vec3
from catchsim_server.errors import CommandError
from catchsim_server.registry import Request, Response, command

if TYPE_CHECKING:
    from catchsim_server.service import Service

MAX_COORD = 100.0
"""Largest |coordinate| of a position a client may set, m."""
MAX_SPEED = 100.0
"""Largest linear speed component a client may set, m/s (and angular, rad/s)."""
MAX_STEPS = 10_000
"""Most control steps one ``step`` call may run."""

Handle = Annotated[int, Field(ge=0, description="object handle from info/get_object_handle")]
SignalName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.:/-]{1,64}$")]
SignalValue = int | float | Annotated[str, Field(max_length=4096)]
MAX_SIGNALS = 1024


class Empty(Request):
    """No fields."""


# shared response shapes ---------------------------------------------------------------------
class ObjectInfo(BaseModel):
    name: str
    handle: int
    type: Literal["body", "joint", "link", "camera"]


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


def _status(s: Service) -> Status:
    return Status(state=s.state, synchronous=s.synchronous, time=s.time, step=s.step_count)


def _object(s: Service, handle: int, field: str = "handle"):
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


def _movable(s: Service, handle: int):
    obj = _object(s, handle)
    if not s.world.is_movable(handle):
        raise CommandError(
            "invalid_argument",
            f"'{obj.name}' cannot be placed or pushed (only free bodies)",
            "handle",
        )
    return obj


def _bounded(values: list[float], limit: float, field: str, unit: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    worst = int(np.argmax(np.abs(array)))
    if abs(array[worst]) > limit:
        raise CommandError(
            "invalid_argument",
            f"{field}[{worst}] = {array[worst]} {unit} exceeds {limit}",
            f"{field}.{worst}",
        )
    return array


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
        objects=[ObjectInfo(name=o.name, handle=o.handle, type=o.type) for o in s.world.objects()],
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
@command("start", Empty, Status, control=True)
def start(s: Service, req: Empty) -> Status:
    """Start (or resume) the simulation."""
    s.state = "running"
    return _status(s)


@command("stop", Empty, Status, control=True)
def stop(s: Service, req: Empty) -> Status:
    """Stop the simulation and restore the scene to time 0 (as V-REP does)."""
    s.state = "stopped"
    s.restore()
    return _status(s)


@command("pause", Empty, Status, control=True)
def pause(s: Service, req: Empty) -> Status:
    """Pause a running simulation."""
    if s.state != "running":
        raise CommandError("failed_precondition", f"cannot pause while {s.state}")
    s.state = "paused"
    return _status(s)


class ResetRequest(Request):
    seed: Annotated[int, Field(ge=0, lt=2**63)] | None = Field(
        None, description="new seed of throws and noise; the current one if omitted"
    )


@command("reset", ResetRequest, Status, control=True)
def reset(s: Service, req: ResetRequest) -> Status:
    """Restore the scene to time 0, keeping the lifecycle state; optionally reseed."""
    s.restore(req.seed)
    return _status(s)


class SynchronousRequest(Request):
    enabled: bool


@command("set_synchronous", SynchronousRequest, Status, control=True)
def set_synchronous(s: Service, req: SynchronousRequest) -> Status:
    """On: the simulation advances only on step. Off: free-running in real time."""
    s.synchronous = req.enabled
    return _status(s)


# stepping ------------------------------------------------------------------------------------
class JointTargets(Request):
    handles: Annotated[list[Handle], Field(min_length=1, max_length=32)]
    positions: list[float] | None = Field(None, description="rad, clipped to limits")
    velocities: list[float] | None = Field(None, description="rad/s, clipped to limits")

    @model_validator(mode="after")
    def _one_kind(self) -> JointTargets:
        if (self.positions is None) == (self.velocities is None):
            raise ValueError("give exactly one of positions or velocities")
        values = self.positions if self.positions is not None else self.velocities
        if len(values) != len(self.handles):
            raise ValueError(f"{len(values)} values for {len(self.handles)} handles")
        if len(set(self.handles)) != len(self.handles):
            raise ValueError("handles repeat")
        return self


def _joint_slots(s: Service, handles: list[int], prefix: str) -> list[int]:
    """Positions of controlled-joint handles in the control order; typed error otherwise."""
    slots = []
    for i, h in enumerate(handles):
        if s.world.object_by_handle(h) is None:
            raise CommandError("not_found", f"no object with handle {h}", f"{prefix}handles.{i}")
        slot = s.world.joint_slot(h)
        if slot is None:
            raise CommandError(
                "invalid_argument", f"handle {h} is not a controlled joint", f"{prefix}handles.{i}"
            )
        slots.append(slot)
    return slots


def _check_targets(s: Service, t: JointTargets, prefix: str) -> tuple[list[int], np.ndarray]:
    slots = _joint_slots(s, t.handles, prefix)
    kind = "positions" if t.positions is not None else "velocities"
    values = _bounded(getattr(t, kind), MAX_SPEED, f"{prefix}{kind}", "rad or rad/s")
    return slots, values


def _apply_targets(s: Service, t: JointTargets, slots: list[int], values: np.ndarray) -> None:
    if t.positions is not None:
        s.world.set_joint_targets(values, None, slots)
    else:
        s.world.set_joint_targets(None, values, slots)


class StepRequest(Request):
    n: Annotated[int, Field(ge=1, le=MAX_STEPS)] = Field(1, description="control steps to run")
    joint_targets: JointTargets | None = Field(None, description="applied before stepping")


class StepResponse(Response):
    time: float = Field(description="simulation time after the steps, s")
    step: int
    joints: Joints
    tracker: list[dict] = Field(description="tracker samples produced by these steps")
    events: list[dict] = Field(description="task events (release, catch, floor)")


@command("step", StepRequest, StepResponse, control=True)
def step(s: Service, req: StepRequest) -> StepResponse:
    """Apply joint targets (optional), advance n control steps, return the observation."""
    if s.state != "running":
        raise CommandError("failed_precondition", f"cannot step while {s.state}; send start")
    if not s.synchronous:
        raise CommandError(
            "failed_precondition", "step drives synchronous mode only; send set_synchronous"
        )
    if req.joint_targets is not None:
        slots, values = _check_targets(s, req.joint_targets, "joint_targets.")
        _apply_targets(s, req.joint_targets, slots, values)
    obs = s.advance(req.n)
    return StepResponse(
        time=s.time,
        step=s.step_count,
        joints=Joints(**s.joints()),
        tracker=obs.tracker,
        events=obs.events,
    )


# poses and twists ----------------------------------------------------------------------------
class HandleRequest(Request):
    handle: Handle


@command("get_object_pose", HandleRequest, Pose)
def get_object_pose(s: Service, req: HandleRequest) -> Pose:
    """World position and orientation of any object."""
    _object(s, req.handle)
    pos, orn = s.world.pose(req.handle)
    return Pose(position=pos.tolist(), orientation=orn.tolist())


class SetPoseRequest(Request):
    handle: Handle
    position: Vec3 = Field(description="world, m")
    orientation: Quat | None = Field(None, description="(x, y, z, w); kept if omitted")


@command("set_object_pose", SetPoseRequest, Pose, control=True)
def set_object_pose(s: Service, req: SetPoseRequest) -> Pose:
    """Teleport a free body (the ball or the hand); the ball is then left to physics."""
    _movable(s, req.handle)
    pos = _bounded(req.position, MAX_COORD, "position", "m")
    if req.orientation is None:
        orn = s.world.pose(req.handle)[1]
    else:
        orn = np.asarray(req.orientation, dtype=float)
        norm = float(np.linalg.norm(orn))
        if not 1e-6 < norm < 1e6:
            raise CommandError(
                "invalid_argument", "orientation must be a non-zero quaternion", "orientation"
            )
        orn = orn / norm
    if req.handle == s.world.ball.handle:
        s.task.free_ball()
    s.world.set_pose(req.handle, pos, orn)
    pos, orn = s.world.pose(req.handle)
    return Pose(position=pos.tolist(), orientation=orn.tolist())


@command("get_object_velocity", HandleRequest, Twist)
def get_object_velocity(s: Service, req: HandleRequest) -> Twist:
    """World linear and angular velocity of any object."""
    _object(s, req.handle)
    lin, ang = s.world.velocity(req.handle)
    return Twist(linear=lin.tolist(), angular=ang.tolist())


class SetTwistRequest(Request):
    handle: Handle
    linear: Vec3 = Field(description="world, m/s")
    angular: Vec3 | None = Field(None, description="world, rad/s; zero if omitted")


@command("set_object_velocity", SetTwistRequest, Twist, control=True)
def set_object_velocity(s: Service, req: SetTwistRequest) -> Twist:
    """Set a free body's velocity; on the ball this launches it (a manual throw)."""
    _movable(s, req.handle)
    lin = _bounded(req.linear, MAX_SPEED, "linear", "m/s")
    ang = _bounded(req.angular or [0.0, 0.0, 0.0], MAX_SPEED, "angular", "rad/s")
    if req.handle == s.world.ball.handle:
        s.task.free_ball()
    s.world.set_velocity(req.handle, lin, ang)
    lin, ang = s.world.velocity(req.handle)
    return Twist(linear=lin.tolist(), angular=ang.tolist())


# joints --------------------------------------------------------------------------------------
class JointStateRequest(Request):
    handles: Annotated[list[Handle], Field(max_length=32)] | None = Field(
        None, description="controlled joints to read; all if omitted"
    )


@command("get_joint_state", JointStateRequest, Joints)
def get_joint_state(s: Service, req: JointStateRequest) -> Joints:
    """Positions (rad) and velocities (rad/s) of controlled joints."""
    joints = s.joints()
    if req.handles is None:
        return Joints(**joints)
    slots = _joint_slots(s, req.handles, "")
    return Joints(
        handles=list(req.handles),
        positions=[joints["positions"][k] for k in slots],
        velocities=[joints["velocities"][k] for k in slots],
    )


class TargetsResponse(Response):
    handles: list[int]
    positions: list[float] | None = Field(None, description="applied targets after clipping, rad")
    velocities: list[float] | None = Field(None, description="applied targets after clipping")


@command("set_joint_targets", JointTargets, TargetsResponse, control=True)
def set_joint_targets(s: Service, req: JointTargets) -> TargetsResponse:
    """Position or velocity targets of controlled joints, clipped to their limits."""
    slots, values = _check_targets(s, req, "")
    _apply_targets(s, req, slots, values)
    lim = s.world.limits
    idx = np.array(slots)
    if req.positions is not None:
        applied = np.clip(values, lim.lower[idx], lim.upper[idx])
        return TargetsResponse(handles=req.handles, positions=applied.tolist())
    vmax = lim.max_velocity[idx]
    return TargetsResponse(handles=req.handles, velocities=np.clip(values, -vmax, vmax).tolist())


# signals -------------------------------------------------------------------------------------
class SetSignalRequest(Request):
    name: SignalName
    value: SignalValue


class SignalResponse(Response):
    name: str
    value: SignalValue | None = None
    cleared: bool | None = None


class SignalNameRequest(Request):
    name: SignalName


@command("set_signal", SetSignalRequest, SignalResponse, control=True)
def set_signal(s: Service, req: SetSignalRequest) -> SignalResponse:
    """Set a named int, float or string value (V-REP signals)."""
    if req.name not in s.signals and len(s.signals) >= MAX_SIGNALS:
        raise CommandError("failed_precondition", f"at most {MAX_SIGNALS} signals", "name")
    s.signals[req.name] = req.value
    return SignalResponse(name=req.name, value=req.value)


@command("get_signal", SignalNameRequest, SignalResponse)
def get_signal(s: Service, req: SignalNameRequest) -> SignalResponse:
    """Read a named signal."""
    if req.name not in s.signals:
        raise CommandError("not_found", f"no signal '{req.name}'", "name")
    return SignalResponse(name=req.name, value=s.signals[req.name])


@command("clear_signal", SignalNameRequest, SignalResponse, control=True)
def clear_signal(s: Service, req: SignalNameRequest) -> SignalResponse:
    """Remove a named signal (no error if it was not set)."""
    return SignalResponse(name=req.name, cleared=s.signals.pop(req.name, None) is not None)


# control lease -------------------------------------------------------------------------------
class LeaseResponse(Response):
    holder: str | None
    expires_in: float = Field(description="s of wall time, 0 if nobody holds it")


def _lease(s: Service) -> LeaseResponse:
    left = max(0.0, s.lease.expires - time.monotonic()) if s.lease.holder else 0.0
    return LeaseResponse(holder=s.lease.holder if left > 0 else None, expires_in=left)


@command("acquire_control", Empty, LeaseResponse, control=True)
def acquire_control(s: Service, req: Empty) -> LeaseResponse:
    """Take (or renew) the control lease; other clients' control commands are then refused."""
    return _lease(s)


@command("release_control", Empty, LeaseResponse)
def release_control(s: Service, req: Empty) -> LeaseResponse:
    """Give the control lease up (if this client holds it)."""
    s.lease.release(s.caller)
    return _lease(s)


@command("get_lease", Empty, LeaseResponse)
def get_lease(s: Service, req: Empty) -> LeaseResponse:
    """Who holds the control lease and for how long."""
    return _lease(s)
