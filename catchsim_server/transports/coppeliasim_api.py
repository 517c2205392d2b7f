"""CoppeliaSim's ``sim`` functions, and a ``catchsim`` module, as adapters onto the registry.

Each function takes CoppeliaSim's arguments (names, order, units, defaults), runs one or
more registry commands through :class:`Api` (the transport's one dispatch path) and
returns CoppeliaSim's return values as a list, one item per Lua return value. No
simulation logic lives here: a function only maps names, argument orders, frames and
shapes. The wire (CBOR, ZMQ, the client's session) is :mod:`catchsim_server.transports.zmq`.

Differences from CoppeliaSim are deliberate and listed in docs/coppeliasim.md: stepping is
the server's synchronous mode (shared by all clients, on by default), one ``sim.step()`` is
one control step (``control_dt``), signals of the three kinds share one namespace (the
registry's), and a vision read renders the scene's camera now.

Argument types follow CoppeliaSim's Lua side: a number with no fractional part counts as
an integer (MATLAB sends every number as a double), ``None`` (Lua's nil) as an omitted
argument; anything else of the wrong type, or too many arguments, is an
``invalid_argument`` error naming the argument.
"""

from __future__ import annotations

import base64
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from catchsim_server.errors import CommandError
from catchsim_server.registry import REGISTRY

Call = Callable[[str, dict[str, Any]], dict[str, Any]]
"""Runs a registry command for the calling client: ``call(name, request) -> response``
(JSON-ready dicts); raises :class:`~catchsim_server.errors.CommandError`."""

HANDLE_WORLD = -1
HANDLE_PARENT = -11
MAX_LOG = 1024
"""Longest ``addLog`` message kept, characters (the ``add_log`` command's limit)."""

SIM_CONSTANTS: dict[str, int] = {
    "handle_world": HANDLE_WORLD,
    "handle_all": -2,
    "handle_all_except_explicit": -3,
    "handle_self": -4,
    "handle_main_script": -5,
    "handle_mainscript": -5,
    "handle_tree": -6,
    "handle_chain": -7,
    "handle_single": -8,
    "handle_default": -9,
    "handle_all_except_self": -10,
    "handle_parent": HANDLE_PARENT,
    "handle_scene": -12,
    "handle_app": -13,
    "simulation_stopped": 0,
    "simulation_paused": 8,
    "simulation_advancing": 16,
    "simulation_advancing_firstafterstop": 16,
    "simulation_advancing_running": 17,
    "simulation_advancing_lastbeforepause": 19,
    "simulation_advancing_firstafterpause": 20,
    "simulation_advancing_abouttostop": 21,
    "simulation_advancing_lastbeforestop": 22,
    "verbosity_useglobal": -1,
    "verbosity_none": 100,
    "verbosity_errors": 200,
    "verbosity_warnings": 300,
    "verbosity_loadinfos": 400,
    "verbosity_default": 400,
    "verbosity_questions": 410,
    "verbosity_scripterrors": 420,
    "verbosity_scriptwarnings": 430,
    "verbosity_msgs": 450,
    "verbosity_scriptinfos": 450,
    "verbosity_infos": 500,
    "verbosity_debug": 600,
    "verbosity_trace": 700,
    "verbosity_tracelua": 800,
    "verbosity_traceall": 900,
}
"""CoppeliaSim's values (4.6+, from its published C++ client's generated constants)."""

STATE_CODES = {"stopped": 0, "paused": 8, "running": 17}
"""Our lifecycle states as ``sim.getSimulationState`` codes."""


# arguments -----------------------------------------------------------------------------
_MISSING = object()


def _bad(i: int, name: str, want: str, value: object) -> CommandError:
    return CommandError(
        "invalid_argument",
        f"argument {i + 1} ({name}) must be {want}, not {type(value).__name__} {value!r:.40}",
        name,
    )


class Args:
    """A call's positional arguments, read one by one with CoppeliaSim's types.

    Parameters
    ----------
    values : list
        The request's ``args``; ``None`` items count as omitted.
    """

    def __init__(self, values: list[Any]) -> None:
        self.values = values
        self.read = 0

    def _get(self, i: int, default: Any) -> Any:
        self.read = max(self.read, i + 1)
        value = self.values[i] if i < len(self.values) else None
        if value is None:
            if default is _MISSING:
                raise CommandError("invalid_argument", f"argument {i + 1} is missing", None)
            return default
        return value

    def value(self, i: int, name: str) -> Any:
        """A required argument of any type (checked by the registry command it feeds)."""
        return self._get(i, _MISSING)

    def raw(self, i: int) -> Any:
        """Argument ``i`` as sent (None if omitted), for arguments of several types."""
        return self.values[i] if i < len(self.values) else None

    def integer(self, i: int, name: str, default: Any = _MISSING) -> int:
        value = self._get(i, default)
        if type(value) is float and value.is_integer():
            return int(value)
        if type(value) is not int:
            raise _bad(i, name, "an integer", value)
        return value

    def number(self, i: int, name: str, default: Any = _MISSING) -> float:
        value = self._get(i, default)
        if type(value) not in (int, float) or not math.isfinite(value):
            raise _bad(i, name, "a finite number", value)
        return float(value)

    def boolean(self, i: int, name: str, default: Any = _MISSING) -> bool:
        value = self._get(i, default)
        if type(value) is not bool:
            raise _bad(i, name, "a boolean", value)
        return value

    def string(self, i: int, name: str, default: Any = _MISSING) -> str:
        value = self._get(i, default)
        if type(value) is not str:
            raise _bad(i, name, "a string", value)
        return value

    def text(self, i: int, name: str) -> str:
        """A string or a buffer of UTF-8 (CoppeliaSim's string signals are buffers)."""
        value = self._get(i, _MISSING)
        if isinstance(value, bytes):
            try:
                return value.decode()
            except UnicodeDecodeError:
                raise _bad(i, name, "text (a buffer of UTF-8)", value) from None
        if type(value) is not str:
            raise _bad(i, name, "a string or buffer", value)
        return value

    def buffer(self, i: int, name: str) -> bytes:
        value = self._get(i, _MISSING)
        if not isinstance(value, bytes):
            raise _bad(i, name, "a buffer", value)
        return value

    def vector(self, i: int, name: str, n: int) -> list[float]:
        value = self._get(i, _MISSING)
        if (
            not isinstance(value, list)
            or len(value) != n
            or any(type(v) not in (int, float) or not math.isfinite(v) for v in value)
        ):
            raise _bad(i, name, f"a list of {n} finite numbers", value)
        return [float(v) for v in value]

    def mapping(self, i: int, name: str, default: Any = _MISSING) -> dict[str, Any]:
        value = self._get(i, default)
        if not isinstance(value, dict):
            raise _bad(i, name, "a map", value)
        return value

    def done(self) -> None:
        """Refuse arguments beyond those read (trailing ``None`` are omitted ones)."""
        extra = [k for k in range(self.read, len(self.values)) if self.values[k] is not None]
        if extra:
            raise CommandError(
                "invalid_argument",
                f"takes at most {self.read} arguments, got {len(self.values)}",
                None,
            )


# the caller's side -----------------------------------------------------------------------
@dataclass
class SceneObjects:
    """The scene's objects by handle and name (fixed for a server's life: a reset keeps
    the handles)."""

    by_name: dict[str, dict[str, Any]]
    by_handle: dict[int, dict[str, Any]]
    camera: str | None
    control_dt: float

    @classmethod
    def from_info(cls, info: dict[str, Any]) -> SceneObjects:
        objects = info["objects"]
        cameras = [o["name"] for o in objects if o["type"] == "camera"]
        return cls(
            by_name={o["name"]: o for o in objects},
            by_handle={o["handle"]: o for o in objects},
            camera=cameras[0] if cameras else None,
            control_dt=info["control_dt"],
        )


@dataclass
class Api:
    """What the functions use: the registry, as the calling client.

    Parameters
    ----------
    call : Call
        Runs a registry command for this client (its token and client id).
    login : callable
        ``login(token)``: checks a token and binds it to the calling client (raises
        ``CommandError`` ``unauthenticated`` if wrong).
    objects : callable
        Returns the scene's :class:`SceneObjects` (cached by the transport).
    caller : str
        The client id (for the log).
    """

    call: Call
    login: Callable[[str], None]
    objects: Callable[[], SceneObjects]
    caller: str = "anonymous"


Function = Callable[[Api, Args], list[Any]]

MODULES: dict[str, dict[str, Function]] = {"sim": {}, "catchsim": {}}
"""Module name -> function name -> adapter, filled by :func:`function`."""
CONSTANTS: dict[str, dict[str, Any]] = {"sim": dict(SIM_CONSTANTS), "catchsim": {}}


def function(module: str, *names: str) -> Callable[[Function], Function]:
    """Register an adapter as ``module.name`` for each of ``names`` (aliases share one)."""

    def register(fn: Function) -> Function:
        for name in names:
            MODULES[module][name] = fn
        return fn

    return register


def module_info(module: str) -> dict[str, dict[str, Any]]:
    """``zmqRemoteApi.info``'s answer: ``{name: {"func": {}}}`` per function and
    ``{name: {"const": value}}`` per constant, from which the clients build the module."""
    info: dict[str, dict[str, Any]] = {name: {"func": {}} for name in MODULES[module]}
    info.update({name: {"const": value} for name, value in CONSTANTS[module].items()})
    return info


def invoke(api: Api, module: str, name: str, values: list[Any]) -> list[Any]:
    """Run ``module.name`` on ``values``; return its Lua return values as a list.

    Raises
    ------
    KeyError
        No such function (the transport checks :data:`MODULES` first).
    CommandError
        The call was refused (bad arguments, or by the registry).
    """
    fn = MODULES[module][name]
    args = Args(values)
    return fn(api, args)


# frames ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Frame:
    """A pose: position (3,), m, and rotation."""

    position: np.ndarray
    rotation: Rotation = field(compare=False)

    @classmethod
    def from_pose(cls, pose: dict[str, Any]) -> Frame:
        return cls(np.asarray(pose["position"]), Rotation.from_quat(pose["orientation"]))

    def inverse_apply(self, other: Frame) -> Frame:
        """``other`` expressed in this frame."""
        inv = self.rotation.inv()
        return Frame(inv.apply(other.position - self.position), inv * other.rotation)

    def apply(self, local: Frame) -> Frame:
        """``local`` (in this frame) expressed in the world."""
        return Frame(
            self.position + self.rotation.apply(local.position), self.rotation * local.rotation
        )


def _pose(api: Api, handle: int) -> dict[str, Any]:
    return api.call("get_object_pose", {"handle": handle})


def _reference(api: Api, handle: int, relative: int, field_: str) -> Frame | None:
    """The frame ``relative`` names for ``handle`` (None: the world)."""
    if relative == HANDLE_WORLD:
        return None
    if relative == HANDLE_PARENT:
        obj = api.objects().by_handle.get(handle)
        if obj is None or obj["type"] in ("body", "camera"):
            return None  # catchsim's bodies and camera sit at the scene's root
        raise CommandError(
            "invalid_argument",
            f"{field_}: sim.handle_parent is only supported for objects at the scene root "
            "(catchsim's joints and links report world or another object's frame)",
            field_,
        )
    try:
        pose = _pose(api, relative)
    except CommandError as exc:
        raise CommandError(exc.code, f"{field_}: {exc.message}", field_) from None
    return Frame.from_pose(pose)


def _frame_of(api: Api, handle: int, relative: int) -> Frame:
    world = Frame.from_pose(_pose(api, handle))
    reference = _reference(api, handle, relative, "relativeToObjectHandle")
    return world if reference is None else reference.inverse_apply(world)


def _place(
    api: Api, handle: int, relative: int, position: list[float] | None, rotation: Rotation | None
) -> None:
    """Set a free body's position and/or orientation, given in the ``relative`` frame."""
    reference = _reference(api, handle, relative, "relativeToObjectHandle")
    current = Frame.from_pose(_pose(api, handle))
    local = current if reference is None else reference.inverse_apply(current)
    wanted = Frame(
        local.position if position is None else np.asarray(position),
        local.rotation if rotation is None else rotation,
    )
    world = wanted if reference is None else reference.apply(wanted)
    api.call(
        "set_object_pose",
        {
            "handle": handle,
            "position": world.position.tolist(),
            "orientation": world.rotation.as_quat().tolist(),
        },
    )


def _set_args(args: Args, n: int, name: str) -> tuple[int, list[float], int]:
    """``(handle, value, relativeTo)`` of a setter in either order: 4.6+
    ``(handle, value, relativeTo=-1)`` or the older ``(handle, relativeTo, value)``."""
    handle = args.integer(0, "objectHandle")
    if isinstance(args.raw(1), list) or args.raw(1) is None:
        value = args.vector(1, name, n)
        relative = args.integer(2, "relativeToObjectHandle", HANDLE_WORLD)
    else:
        relative = args.integer(1, "relativeToObjectHandle")
        value = args.vector(2, name, n)
    args.done()
    return handle, value, relative


def _get_args(args: Args) -> tuple[int, int]:
    handle = args.integer(0, "objectHandle")
    relative = args.integer(1, "relativeToObjectHandle", HANDLE_WORLD)
    args.done()
    return handle, relative


# objects ---------------------------------------------------------------------------------
def _lookup(api: Api, path: str) -> int | None:
    """Handle of a CoppeliaSim object path (``/ball``, ``/xarm6/joint1``) or plain name.

    catchsim's scenes are flat: the last component names the object, and every earlier
    one must name an object too.
    """
    objects = api.objects().by_name
    parts = [p.split("#", 1)[0] for p in path.strip().lstrip("./").split("/") if p]
    if not parts or any(p not in objects for p in parts):
        return None
    return int(objects[parts[-1]]["handle"])


@function("sim", "getObject")
def get_object(api: Api, args: Args) -> list[Any]:
    path = args.string(0, "path")
    options = args.mapping(1, "options", {})
    args.done()
    unknown = set(options) - {"noError"}
    if unknown:
        raise CommandError(
            "invalid_argument",
            f"options: {sorted(unknown)} not supported (only noError)",
            "options",
        )
    handle = _lookup(api, path)
    if handle is None:
        if options.get("noError"):
            return [-1]
        raise CommandError("not_found", f"object does not exist: '{path}'", "path")
    return [handle]


@function("sim", "getObjectHandle")
def get_object_handle(api: Api, args: Args) -> list[Any]:
    name = args.string(0, "objectName")
    args.mapping(1, "options", {})
    args.done()
    handle = _lookup(api, name)
    if handle is None:
        raise CommandError("not_found", f"object does not exist: '{name}'", "objectName")
    return [handle]


@function("sim", "getObjectAlias")
def get_object_alias(api: Api, args: Args) -> list[Any]:
    handle = args.integer(0, "objectHandle")
    args.integer(1, "options", -1)
    args.done()
    obj = api.objects().by_handle.get(handle)
    if obj is None:
        raise CommandError("not_found", f"no object with handle {handle}", "objectHandle")
    return [obj["name"]]


@function("sim", "getObjectPosition")
def get_object_position(api: Api, args: Args) -> list[Any]:
    handle, relative = _get_args(args)
    return [_frame_of(api, handle, relative).position.tolist()]


@function("sim", "getObjectOrientation")
def get_object_orientation(api: Api, args: Args) -> list[Any]:
    handle, relative = _get_args(args)
    return [_frame_of(api, handle, relative).rotation.as_euler("XYZ").tolist()]


@function("sim", "getObjectQuaternion")
def get_object_quaternion(api: Api, args: Args) -> list[Any]:
    handle, relative = _get_args(args)
    return [_frame_of(api, handle, relative).rotation.as_quat().tolist()]


@function("sim", "getObjectPose")
def get_object_pose(api: Api, args: Args) -> list[Any]:
    handle, relative = _get_args(args)
    frame = _frame_of(api, handle, relative)
    return [frame.position.tolist() + frame.rotation.as_quat().tolist()]


@function("sim", "setObjectPosition")
def set_object_position(api: Api, args: Args) -> list[Any]:
    handle, position, relative = _set_args(args, 3, "position")
    _place(api, handle, relative, position, None)
    return []


@function("sim", "setObjectOrientation")
def set_object_orientation(api: Api, args: Args) -> list[Any]:
    handle, euler, relative = _set_args(args, 3, "eulerAngles")
    _place(api, handle, relative, None, Rotation.from_euler("XYZ", euler))
    return []


def _rotation(q: list[float], name: str) -> Rotation:
    norm = math.sqrt(sum(v * v for v in q))
    if not 1e-6 < norm < 1e6:
        raise CommandError("invalid_argument", f"{name} must be a non-zero quaternion", name)
    return Rotation.from_quat([v / norm for v in q])


@function("sim", "setObjectQuaternion")
def set_object_quaternion(api: Api, args: Args) -> list[Any]:
    handle, quaternion, relative = _set_args(args, 4, "quaternion")
    _place(api, handle, relative, None, _rotation(quaternion, "quaternion"))
    return []


@function("sim", "setObjectPose")
def set_object_pose(api: Api, args: Args) -> list[Any]:
    handle, pose, relative = _set_args(args, 7, "pose")
    _place(api, handle, relative, pose[:3], _rotation(pose[3:], "pose"))
    return []


@function("sim", "getObjectVelocity")
def get_object_velocity(api: Api, args: Args) -> list[Any]:
    handle = args.integer(0, "objectHandle")
    args.done()
    twist = api.call("get_object_velocity", {"handle": handle})
    return [twist["linear"], twist["angular"]]


# joints ----------------------------------------------------------------------------------
def _joint(api: Api, args: Args) -> dict[str, Any]:
    handle = args.integer(0, "jointHandle")
    args.done()
    return api.call("get_joint_state", {"handles": [handle]})


@function("sim", "getJointPosition")
def get_joint_position(api: Api, args: Args) -> list[Any]:
    return [_joint(api, args)["positions"][0]]


@function("sim", "getJointVelocity")
def get_joint_velocity(api: Api, args: Args) -> list[Any]:
    return [_joint(api, args)["velocities"][0]]


@function("sim", "getJointForce")
def get_joint_force(api: Api, args: Args) -> list[Any]:
    return [_joint(api, args)["efforts"][0]]


@function("sim", "setJointPosition")
def set_joint_position(api: Api, args: Args) -> list[Any]:
    handle = args.integer(0, "objectHandle")
    position = args.number(1, "position")
    args.done()
    api.call("set_joint_positions", {"handles": [handle], "positions": [position]})
    return []


def _target(api: Api, args: Args, kind: str) -> list[Any]:
    handle = args.integer(0, "objectHandle")
    value = args.number(1, "targetPosition" if kind == "positions" else "targetVelocity")
    if args.raw(2) is not None:
        raise CommandError(
            "invalid_argument",
            "motionParams are not supported: the joint moves at most at its velocity limit",
            "motionParams",
        )
    args.read = 3
    args.done()
    api.call("set_joint_targets", {"handles": [handle], kind: [value]})
    return []


@function("sim", "setJointTargetPosition")
def set_joint_target_position(api: Api, args: Args) -> list[Any]:
    return _target(api, args, "positions")


@function("sim", "setJointTargetVelocity")
def set_joint_target_velocity(api: Api, args: Args) -> list[Any]:
    return _target(api, args, "velocities")


# simulation ------------------------------------------------------------------------------
def _status(api: Api) -> dict[str, Any]:
    return api.call("get_status", {})


@function("sim", "getSimulationTime")
def get_simulation_time(api: Api, args: Args) -> list[Any]:
    args.done()
    return [_status(api)["time"]]


@function("sim", "getSimulationTimeStep")
def get_simulation_time_step(api: Api, args: Args) -> list[Any]:
    args.done()
    return [api.objects().control_dt]


@function("sim", "getSimulationState")
def get_simulation_state(api: Api, args: Args) -> list[Any]:
    args.done()
    return [STATE_CODES[_status(api)["state"]]]


@function("sim", "startSimulation")
def start_simulation(api: Api, args: Args) -> list[Any]:
    args.done()
    api.call("start", {})
    return []


@function("sim", "stopSimulation")
def stop_simulation(api: Api, args: Args) -> list[Any]:
    args.boolean(0, "wait", False)  # the stop is immediate: there is nothing to wait for
    args.done()
    api.call("stop", {})
    return []


@function("sim", "pauseSimulation")
def pause_simulation(api: Api, args: Args) -> list[Any]:
    args.done()
    api.call("pause", {})
    return []


@function("sim", "setStepping")
def set_stepping(api: Api, args: Args) -> list[Any]:
    enabled = args.boolean(0, "enabled")
    args.done()
    before = _status(api)["synchronous"]
    api.call("set_synchronous", {"enabled": enabled})
    return [int(before)]


@function("sim", "step")
def step(api: Api, args: Args) -> list[Any]:
    args.boolean(0, "wait", True)
    args.done()
    try:
        api.call("step", {"n": 1})
    except CommandError as exc:
        if exc.code != "failed_precondition":
            raise
        status = _status(api)
        if status["state"] != "running":
            return []  # as CoppeliaSim: stepping a stopped or paused simulation returns at once
        if not status["synchronous"]:
            raise CommandError(
                "failed_precondition",
                "the simulation is free-running; call sim.setStepping(True) "
                "(client.setStepping) to step it",
            ) from None
        raise
    return []


# signals ---------------------------------------------------------------------------------
def _set_signal(api: Api, name: str, value: int | float | str) -> list[Any]:
    api.call("set_signal", {"name": name, "value": value})
    return []


def _get_signal(api: Api, args: Args) -> int | float | str | None:
    name = args.string(0, "signalName")
    args.done()
    try:
        return api.call("get_signal", {"name": name})["value"]
    except CommandError as exc:
        if exc.code == "not_found" and exc.field == "name":
            return None  # CoppeliaSim answers nil for a signal that is not set
        raise


def _clear_signal(api: Api, args: Args) -> list[Any]:
    name = args.string(0, "signalName")
    args.done()
    api.call("clear_signal", {"name": name})
    return []


@function("sim", "setFloatSignal")
def set_float_signal(api: Api, args: Args) -> list[Any]:
    name = args.string(0, "signalName")
    value = args.number(1, "signalValue")
    args.done()
    return _set_signal(api, name, value)


@function("sim", "getFloatSignal")
def get_float_signal(api: Api, args: Args) -> list[Any]:
    value = _get_signal(api, args)
    return [float(value) if isinstance(value, int | float) else None]


@function("sim", "setInt32Signal", "setIntegerSignal")
def set_int32_signal(api: Api, args: Args) -> list[Any]:
    name = args.string(0, "signalName")
    value = args.integer(1, "signalValue")
    args.done()
    if not -(2**31) <= value < 2**31:
        raise CommandError(
            "invalid_argument", f"signalValue {value} is not a 32-bit integer", "signalValue"
        )
    return _set_signal(api, name, value)


@function("sim", "getInt32Signal", "getIntegerSignal")
def get_int32_signal(api: Api, args: Args) -> list[Any]:
    value = _get_signal(api, args)
    return [value if isinstance(value, int) else None]


@function("sim", "setStringSignal")
def set_string_signal(api: Api, args: Args) -> list[Any]:
    name = args.string(0, "signalName")
    value = args.text(1, "signalValue")
    args.done()
    return _set_signal(api, name, value)


@function("sim", "getStringSignal")
def get_string_signal(api: Api, args: Args) -> list[Any]:
    value = _get_signal(api, args)
    # CoppeliaSim 4.6+ answers a buffer
    return [value.encode() if isinstance(value, str) else None]


@function("sim", "clearFloatSignal", "clearInt32Signal", "clearIntegerSignal", "clearStringSignal")
def clear_signal(api: Api, args: Args) -> list[Any]:
    return _clear_signal(api, args)


# vision ----------------------------------------------------------------------------------
def _camera(api: Api, handle: int) -> str:
    obj = api.objects().by_handle.get(handle)
    if obj is None:
        raise CommandError("not_found", f"no object with handle {handle}", "sensorHandle")
    if obj["type"] != "camera":
        raise CommandError(
            "invalid_argument",
            f"'{obj['name']}' (handle {handle}) is not a vision sensor",
            "sensorHandle",
        )
    return str(obj["name"])


def _no_window(args: Args, first: int) -> None:
    if args.raw(first) is not None or args.raw(first + 1) is not None:
        raise CommandError(
            "invalid_argument", "pos and size are not supported: the full image is returned", "pos"
        )
    args.read = max(args.read, first + 2)
    args.done()


@function("sim", "getVisionSensorImg")
def get_vision_sensor_img(api: Api, args: Args) -> list[Any]:
    name = _camera(api, args.integer(0, "sensorHandle"))
    options = args.integer(1, "options", 0)
    if options & ~1:
        raise CommandError(
            "invalid_argument", f"options {options}: only bit 0 (greyscale) is supported", "options"
        )
    args.number(2, "rgbaCutOff", 0.0)
    _no_window(args, 3)
    image = api.call("get_camera_image", {"name": name, "depth": False})
    png = np.frombuffer(base64.b64decode(image["rgb"]), dtype=np.uint8)
    bgr = cv2.imdecode(png, cv2.IMREAD_COLOR)
    if bgr is None:
        raise CommandError("internal", "the camera's PNG did not decode")
    # CoppeliaSim's images run bottom to top (the sensor's y axis points up)
    if options & 1:
        pixels = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)[::-1]
    else:
        pixels = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)[::-1]
    return [np.ascontiguousarray(pixels).tobytes(), [image["width"], image["height"]]]


@function("sim", "getVisionSensorDepth")
def get_vision_sensor_depth(api: Api, args: Args) -> list[Any]:
    name = _camera(api, args.integer(0, "sensorHandle"))
    options = args.integer(1, "options", 0)
    if options & ~1:
        raise CommandError(
            "invalid_argument", f"options {options}: only bit 0 (metres) is supported", "options"
        )
    _no_window(args, 2)
    image = api.call("get_camera_image", {"name": name, "depth": True})
    depth = np.frombuffer(base64.b64decode(image["depth"]), dtype="<f4").reshape(
        image["height"], image["width"]
    )
    if not options & 1:
        near, far = image["near"], image["far"]
        depth = (depth - near) / (far - near)
    return [
        np.ascontiguousarray(depth[::-1], dtype="<f4").tobytes(),
        [image["width"], image["height"]],
    ]


@function("sim", "getVisionSensorResolution")
def get_vision_sensor_resolution(api: Api, args: Args) -> list[Any]:
    name = _camera(api, args.integer(0, "sensorHandle"))
    args.done()
    image = api.call("get_camera_image", {"name": name, "depth": False})
    return [[image["width"], image["height"]]]


# helpers ---------------------------------------------------------------------------------
@function("sim", "addLog")
def add_log(api: Api, args: Args) -> list[Any]:
    verbosity = args.integer(0, "verbosityLevel")
    message = args.string(1, "logMessage")
    args.done()
    level = (
        "error"
        if verbosity <= 200 or verbosity == 420
        else "warning"
        if verbosity in (300, 430)
        else "info"
    )
    api.call("add_log", {"message": f"[{api.caller}] {message}"[:MAX_LOG], "level": level})
    return []


@function("sim", "packFloatTable")
def pack_float_table(api: Api, args: Args) -> list[Any]:
    table = args.value(0, "floatNumbers")
    start = args.integer(1, "startIndex", 0)
    count = args.integer(2, "count", 0)
    args.done()
    if not isinstance(table, list) or any(type(v) not in (int, float) for v in table):
        raise _bad(0, "floatNumbers", "a list of numbers", table)
    part = table[start : start + count] if count else table[start:]
    return [struct.pack(f"<{len(part)}f", *part)]


@function("sim", "unpackFloatTable")
def unpack_float_table(api: Api, args: Args) -> list[Any]:
    data = args.buffer(0, "data")
    start = args.integer(1, "startIndex", 0)
    count = args.integer(2, "count", 0)
    offset = args.integer(3, "additionalByteOffset", 0)
    args.done()
    values = np.frombuffer(data[offset:], dtype="<f4", count=(len(data) - offset) // 4)
    part = values[start : start + count] if count else values[start:]
    return [part.astype(float).tolist()]


# the catchsim module -----------------------------------------------------------------------
@function("catchsim", "login")
def login(api: Api, args: Args) -> list[Any]:
    token = args.string(0, "token")
    args.done()
    api.login(token)
    return []


@function("catchsim", "call")
def call(api: Api, args: Args) -> list[Any]:
    name = args.string(0, "command")
    request = args.mapping(1, "request", {})
    args.done()
    if name not in REGISTRY:
        raise CommandError("not_found", f"no command '{name}'", "command")
    return [api.call(name, request)]


@function("catchsim", "info")
def info(api: Api, args: Args) -> list[Any]:
    args.done()
    return [api.call("info", {})]


@function("catchsim", "reset")
def reset(api: Api, args: Args) -> list[Any]:
    seed = args.integer(0, "seed", None)
    args.done()
    api.call("reset", {} if seed is None else {"seed": seed})
    return []


@function("catchsim", "step")
def step_observe(api: Api, args: Args) -> list[Any]:
    n = args.integer(0, "n", 1)
    request: dict[str, Any] = {"n": n}
    targets = args.raw(1)
    if targets is not None:
        request["joint_targets"] = args.mapping(1, "jointTargets")
    args.read = 2
    args.done()
    return [api.call("step", request)]


@function("catchsim", "throw")
def throw(api: Api, args: Args) -> list[Any]:
    what = args.raw(0)
    if what is None:
        request: dict[str, Any] = {}
    elif isinstance(what, dict):
        request = {"release": what}
    else:
        request = {"seed": args.integer(0, "seedOrRelease")}
    args.read = 1
    args.done()
    return [api.call("throw", request)]


@function("catchsim", "getTrackerSamples")
def get_tracker_samples(api: Api, args: Args) -> list[Any]:
    since = args.integer(0, "sinceStep", 0)
    args.done()
    out = api.call("get_tracker_samples", {"since_step": since})
    return [out["samples"], out["step"]]


@function("catchsim", "getGroundTruth")
def get_ground_truth(api: Api, args: Args) -> list[Any]:
    args.done()
    return [api.call("get_ground_truth", {})]


@function("catchsim", "solveIk")
def solve_ik(api: Api, args: Args) -> list[Any]:
    targets = args.value(0, "targets")
    options = args.mapping(1, "options", {})
    args.done()
    out = api.call("solve_ik", {"targets": targets, **options})
    return [out["results"], out["joint_handles"]]
