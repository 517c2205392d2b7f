"""V-REP's legacy remote API, in Python, over the catchsim server.

Dissertation-era MATLAB scripts port line by line::

    client_id = simxStart("127.0.0.1", 7447, True, True, 5000, 5)
    rc, ball = simxGetObjectHandle(client_id, "ball", simx_opmode_blocking)
    simxSynchronous(client_id, True)
    simxStartSimulation(client_id, simx_opmode_blocking)
    rc, p = simxGetObjectPosition(client_id, ball, -1, simx_opmode_streaming)
    while ...:
        simxSetJointTargetPosition(client_id, joint, q, simx_opmode_oneshot)
        simxSynchronousTrigger(client_id)
        rc, p = simxGetObjectPosition(client_id, ball, -1, simx_opmode_buffer)
    simxFinish(client_id)

Functions return what V-REP's Python binding returns: a ``simx_return_*`` code, followed by
the values. Operation modes:

=========================  ===============================================================
``simx_opmode_blocking``   a query: send, wait for the reply
``simx_opmode_oneshot``    send; run in order with the other calls (answered like blocking)
``simx_opmode_streaming``  subscribe to the server's state stream, return the latest value
                           (``simx_return_novalue_flag`` until the first state arrives)
``simx_opmode_buffer``     the latest streamed value, no round trip
``simx_opmode_discontinue`` stop streaming that value
=========================  ===============================================================

Streamed values come from the per-step state (joint positions, object poses, signals), so
``buffer`` reads are as fresh as the last step the server ran.

A refused call returns ``simx_return_remote_error_flag`` (or ``simx_return_timeout_flag`` if
the server did not answer) and keeps the reason, which :func:`simxGetLastErrors` returns, as
V-REP's server kept its error strings for the client that caused them.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from catchsim_client.client import Client
from catchsim_client.wire import RemoteError

simx_opmode_oneshot = 0x000000
simx_opmode_blocking = 0x010000
simx_opmode_oneshot_wait = simx_opmode_blocking
simx_opmode_streaming = 0x020000
simx_opmode_discontinue = 0x040000
simx_opmode_buffer = 0x060000
simx_opmode_remove = 0x070000

simx_return_ok = 0x000000
simx_return_novalue_flag = 0x000001
simx_return_timeout_flag = 0x000002
simx_return_illegal_opmode_flag = 0x000004
simx_return_remote_error_flag = 0x000008
simx_return_split_progress_flag = 0x000010
simx_return_local_error_flag = 0x000020
simx_return_initialize_error_flag = 0x000040

sim_handle_parent = -11
sim_handle_all = -2
_WORLD = -1

sim_object_shape_type = 0
sim_object_joint_type = 1
sim_object_dummy_type = 4
sim_object_visionsensor_type = 9
_OBJECT_TYPES = {
    "body": sim_object_shape_type,
    "joint": sim_object_joint_type,
    "link": sim_object_dummy_type,
    "camera": sim_object_visionsensor_type,
}
"""V-REP's object type of each catchsim object type (a link is a frame: a dummy)."""

simx_headeroffset_crc = 0
simx_headeroffset_version = 2
simx_headeroffset_message_id = 3
simx_headeroffset_client_time = 7
simx_headeroffset_server_time = 11
simx_headeroffset_scene_id = 15
simx_headeroffset_server_state = 17
"""Offsets of V-REP's message header, the ``infoType`` of :func:`simxGetInMessageInfo`."""

MAX_ERRORS = 50
"""Error messages kept per connection, oldest dropped first (V-REP kept the last 50)."""


@dataclass
class _Frame:
    """One camera frame as a streamed vision read serves it."""

    rgb: np.ndarray
    """(height, width, 3) uint8, top row first."""
    depth: np.ndarray
    """(height, width) float32 in [0, 1] between the clipping planes, top row first."""
    time: float
    """Simulation time of the frame, s."""
    rate: float
    """The camera's frame rate, frames per second (frame k at k / rate s)."""

    def due(self, now: float) -> bool:
        """A camera tick lies after this frame and at or before ``now`` (s)."""
        return math.floor(now * self.rate + 1e-9) > math.floor(self.time * self.rate + 1e-9)


@dataclass
class _Connection:
    client: Client
    latest: dict[str, Any] | None = None
    unsubscribe: Any = None
    streamed: set[tuple[str, Any]] = field(default_factory=set)
    last_step: dict[str, Any] | None = None
    fresh: threading.Condition = field(default_factory=threading.Condition)
    errors: deque[str] = field(default_factory=lambda: deque(maxlen=MAX_ERRORS))
    paused: bool = False
    held: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    frames: dict[int, _Frame] = field(default_factory=dict)


_connections: dict[int, _Connection] = {}
_ids = itertools.count()


def _code(exc: RemoteError) -> int:
    return simx_return_timeout_flag if exc.code == "unavailable" else simx_return_remote_error_flag


def simxStart(
    connectionAddress: str = "127.0.0.1",
    connectionPort: int = 7447,
    waitUntilConnected: bool = True,
    doNotReconnectOnceDisconnected: bool = True,
    timeOutInMs: int = 5000,
    commThreadCycleInMs: int = 5,
    *,
    transport: str = "zenoh",
    token: str | None = None,
) -> int:
    """Connect; return a client id, or -1 if no server answered.

    ``connectionAddress`` and ``connectionPort`` name the server's zenoh listen endpoint
    (``tcp/<address>:<port>``) or, with ``transport="http"``, its HTTP address. A full
    zenoh endpoint (``tcp/...``) or URL (``http://...``) may be given as the address.
    """
    timeout = max(timeOutInMs, 1) / 1000.0
    try:
        if transport == "http" or connectionAddress.startswith("http"):
            url = (
                connectionAddress
                if connectionAddress.startswith("http")
                else (f"http://{connectionAddress}:{connectionPort}")
            )
            client = Client.http(url, token=token, timeout=timeout)
        else:
            endpoint = (
                connectionAddress
                if "/" in connectionAddress
                else (f"tcp/{connectionAddress}:{connectionPort}")
            )
            client = Client.zenoh([endpoint], token=token, timeout=timeout)
    except RemoteError:
        return -1
    client_id = next(_ids)
    _connections[client_id] = _Connection(client)
    return client_id


def simxFinish(clientID: int) -> None:
    """Close one connection (giving up the control lease), or all with ``clientID = -1``.

    The next client may take control at once; a server that is gone is no error.
    """
    ids = list(_connections) if clientID == -1 else [clientID]
    for cid in ids:
        conn = _connections.pop(cid, None)
        if conn is not None:
            conn.client.close()


def simxGetConnectionId(clientID: int) -> int:
    """``clientID`` while connected, else -1."""
    return clientID if clientID in _connections else -1


def _conn(clientID: int) -> _Connection | None:
    return _connections.get(clientID)


def _blocking(clientID: int, command: str, **request: Any) -> tuple[int, dict[str, Any] | None]:
    conn = _conn(clientID)
    if conn is None:
        return simx_return_initialize_error_flag, None
    try:
        return simx_return_ok, conn.client.call(command, **request)
    except RemoteError as exc:
        conn.errors.append(f"{command}: {exc}")
        return _code(exc), None


def _send(clientID: int, opmode: int, command: str, **request: Any) -> int:
    """A setter: held for the next batch while communication is paused and ``opmode`` is
    ``simx_opmode_oneshot`` (then ``simx_return_novalue_flag``, as V-REP's oneshot calls
    return before any reply), else sent at once."""
    conn = _conn(clientID)
    if conn is not None and conn.paused and opmode == simx_opmode_oneshot:
        conn.held.append((command, request))
        return simx_return_novalue_flag
    return _blocking(clientID, command, **request)[0]


def simxPauseCommunication(clientID: int, enable: bool | int) -> int:
    """Pause (``enable`` true) or resume the sending of ``simx_opmode_oneshot`` setters.

    The setters called while paused (joint targets and positions, object positions, signal
    sets and clears) are held and reach the server together, in order, in one ``batch``
    command when communication resumes, so they take effect at once, with no step in
    between (V-REP's reason for the function). The batch is all or none: if the server
    refuses one of them, none is applied, resuming returns the error code and
    :func:`simxGetLastErrors` says which call was refused. Reads and blocking calls made
    while paused are sent at once.
    """
    conn = _conn(clientID)
    if conn is None:
        return simx_return_initialize_error_flag
    if enable:
        conn.paused = True
        return simx_return_ok
    conn.paused = False
    held, conn.held = conn.held, []
    if not held:
        return simx_return_ok
    commands = [{"command": name, "request": request} for name, request in held]
    return _blocking(clientID, "batch", commands=commands)[0]


def simxGetLastErrors(clientID: int, operationMode: int) -> tuple[int, list[str]]:
    """The messages of this connection's refused calls since the last read, oldest first.

    V-REP's signature and return shape, ``(returnCode, errorStrings)``; reading clears
    them, as in V-REP. V-REP fetched them from the server (``simx_opmode_blocking``);
    catchsim's replies carry each refusal's message already, so every operation mode
    returns them with no round trip. At most the last :data:`MAX_ERRORS` are kept. Each
    is ``"<command>: <code>: <message>"`` with the field when the server named one.
    """
    conn = _conn(clientID)
    if conn is None:
        return simx_return_initialize_error_flag, []
    messages = list(conn.errors)
    conn.errors.clear()
    return simx_return_ok, messages


def _subscribe(conn: _Connection) -> int:
    """Keep the latest state of the server's stream in ``conn.latest`` (once per connection)."""
    if conn.unsubscribe is not None:
        return simx_return_ok

    def keep(state: dict[str, Any]) -> None:
        with conn.fresh:
            conn.latest = state
            conn.fresh.notify_all()

    try:
        conn.unsubscribe = conn.client.subscribe_state(keep)
    except RemoteError as exc:
        conn.errors.append(f"subscribe: {exc}")
        return _code(exc)
    return simx_return_ok


def _streamed(conn: _Connection, key: tuple[str, Any], opmode: int, extract) -> tuple[int, Any]:
    """Serve a read in streaming, buffer or discontinue mode from the state stream."""
    if opmode == simx_opmode_discontinue:
        conn.streamed.discard(key)
        return simx_return_novalue_flag, None
    if opmode == simx_opmode_streaming:
        conn.streamed.add(key)
        rc = _subscribe(conn)
        if rc != simx_return_ok:
            conn.streamed.discard(key)
            return rc, None
    elif key not in conn.streamed:
        return simx_return_novalue_flag, None
    with conn.fresh:
        state = conn.latest
    if state is None:
        return simx_return_novalue_flag, None
    value = extract(state)
    return (simx_return_novalue_flag, None) if value is None else (simx_return_ok, value)


def _read(
    clientID: int,
    opmode: int,
    key: tuple[str, Any],
    command: str,
    request: dict,
    from_reply,
    from_state,
) -> tuple[int, Any]:
    conn = _conn(clientID)
    if conn is None:
        return simx_return_initialize_error_flag, None
    if opmode in (simx_opmode_streaming, simx_opmode_buffer, simx_opmode_discontinue):
        return _streamed(conn, key, opmode, from_state)
    if opmode not in (simx_opmode_blocking, simx_opmode_oneshot):
        return simx_return_illegal_opmode_flag, None
    rc, reply = _blocking(clientID, command, **request)
    return rc, None if reply is None else from_reply(reply)


# objects --------------------------------------------------------------------------------------
def simxGetObjectHandle(clientID: int, objectName: str, operationMode: int) -> tuple[int, int]:
    """Object name -> handle (``simx_return_remote_error_flag`` and 0 if unknown)."""
    rc, reply = _blocking(clientID, "get_object_handle", name=objectName)
    return rc, 0 if reply is None else reply["handle"]


def _objects(clientID: int) -> tuple[int, list[dict[str, Any]]]:
    conn = _conn(clientID)
    if conn is None:
        return simx_return_initialize_error_flag, []
    try:
        return simx_return_ok, conn.client.info()["objects"]
    except RemoteError as exc:
        conn.errors.append(f"info: {exc}")
        return _code(exc), []


def simxGetObjects(clientID: int, objectType: int, operationMode: int) -> tuple[int, list[int]]:
    """Handles of the scene's objects of one V-REP type (``sim_handle_all``: every one).

    Bodies are shapes (``sim_object_shape_type``), joints joints, links (the end effector)
    dummies and the camera a vision sensor; the list comes from the connection's first
    ``info`` (handles do not change while a server runs).
    """
    rc, objects = _objects(clientID)
    return rc, [
        o["handle"]
        for o in objects
        if objectType == sim_handle_all or _OBJECT_TYPES[o["type"]] == objectType
    ]


def simxGetObjectParent(
    clientID: int, childObjectHandle: int, operationMode: int
) -> tuple[int, int]:
    """The object ``childObjectHandle`` hangs from, -1 at the scene root.

    catchsim's tree: each joint hangs from the joint before it (the first from the robot's
    base body), the end effector from the last joint; the robot, the ball, the hand, the
    floor and the camera are at the root. V-REP models put a link shape between joints.
    """
    rc, objects = _objects(clientID)
    for o in objects:
        if o["handle"] == childObjectHandle:
            return rc, -1 if o["parent"] is None else o["parent"]
    if rc == simx_return_ok:
        _note(clientID, f"get_object_parent: no object with handle {childObjectHandle}")
        rc = simx_return_remote_error_flag
    return rc, -1


def simxGetObjectChild(
    clientID: int, parentObjectHandle: int, childIndex: int, operationMode: int
) -> tuple[int, int]:
    """The ``childIndex``-th (from 0, by handle) object hanging from ``parentObjectHandle``
    (``-1``: the scene root), or -1 when there are no more, as in V-REP."""
    rc, objects = _objects(clientID)
    parent = None if parentObjectHandle == _WORLD else parentObjectHandle
    children = sorted(o["handle"] for o in objects if o["parent"] == parent)
    return rc, children[childIndex] if 0 <= childIndex < len(children) else -1


def _note(clientID: int, message: str) -> None:
    conn = _conn(clientID)
    if conn is not None:
        conn.errors.append(message)


def _relative(position: np.ndarray, ref_pose: dict[str, Any]) -> list[float]:
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_quat(ref_pose["orientation"])
    return rot.inv().apply(position - np.asarray(ref_pose["position"])).tolist()


def simxGetObjectPosition(
    clientID: int, objectHandle: int, relativeToObjectHandle: int, operationMode: int
) -> tuple[int, list[float] | None]:
    """Position (m) of an object in the world (``-1``) or relative to another object."""

    def from_state(state: dict[str, Any]) -> list[float] | None:
        obj = state["objects"].get(str(objectHandle))
        if obj is None:
            return None
        if relativeToObjectHandle == _WORLD:
            return obj["position"]
        ref = state["objects"].get(str(relativeToObjectHandle))
        return None if ref is None else _relative(np.asarray(obj["position"]), ref)

    if relativeToObjectHandle == _WORLD or operationMode in (
        simx_opmode_streaming,
        simx_opmode_buffer,
    ):
        rc, value = _read(
            clientID,
            operationMode,
            ("pose", objectHandle),
            "get_object_pose",
            {"handle": objectHandle},
            lambda r: r["position"],
            from_state,
        )
        return rc, value
    rc, pose = _blocking(clientID, "get_object_pose", handle=objectHandle)
    rc2, ref = _blocking(clientID, "get_object_pose", handle=relativeToObjectHandle)
    if pose is None or ref is None:
        return rc | rc2, None
    return simx_return_ok, _relative(np.asarray(pose["position"]), ref)


def simxSetObjectPosition(
    clientID: int,
    objectHandle: int,
    relativeToObjectHandle: int,
    position: list[float],
    operationMode: int,
) -> int:
    """Place a free body, in the world (``-1``) or in the frame of another object (whose
    pose is read when the call is made, also while communication is paused)."""
    from scipy.spatial.transform import Rotation

    world = np.asarray([float(v) for v in position])
    if relativeToObjectHandle != _WORLD:
        rc, ref = _blocking(clientID, "get_object_pose", handle=relativeToObjectHandle)
        if ref is None:
            return rc
        rot = Rotation.from_quat(ref["orientation"])
        world = rot.apply(world) + np.asarray(ref["position"])
    return _send(
        clientID, operationMode, "set_object_pose", handle=objectHandle, position=world.tolist()
    )


def _orientation(
    clientID: int, objectHandle: int, relativeToObjectHandle: int, operationMode: int
) -> tuple[int, Any]:
    """The object's orientation as a scipy ``Rotation``, in the world or another frame."""
    from scipy.spatial.transform import Rotation

    def from_state(state: dict[str, Any]) -> Any:
        obj = state["objects"].get(str(objectHandle))
        return None if obj is None else Rotation.from_quat(obj["orientation"])

    if relativeToObjectHandle == _WORLD:
        return _read(
            clientID,
            operationMode,
            ("pose", objectHandle),
            "get_object_pose",
            {"handle": objectHandle},
            lambda r: Rotation.from_quat(r["orientation"]),
            from_state,
        )
    rc, pose = _blocking(clientID, "get_object_pose", handle=objectHandle)
    rc2, ref = _blocking(clientID, "get_object_pose", handle=relativeToObjectHandle)
    if pose is None or ref is None:
        return rc | rc2, None
    rot = Rotation.from_quat(ref["orientation"]).inv() * Rotation.from_quat(pose["orientation"])
    return simx_return_ok, rot


def simxGetObjectOrientation(
    clientID: int, objectHandle: int, relativeToObjectHandle: int, operationMode: int
) -> tuple[int, list[float] | None]:
    """Euler angles alpha, beta, gamma (rad; about the object's own x, then y, then z), in
    the world (``-1``) or relative to another object (blocking only)."""
    rc, rot = _orientation(clientID, objectHandle, relativeToObjectHandle, operationMode)
    return rc, None if rot is None else rot.as_euler("XYZ").tolist()


def simxGetObjectQuaternion(
    clientID: int, objectHandle: int, relativeToObjectHandle: int, operationMode: int
) -> tuple[int, list[float] | None]:
    """Orientation quaternion (x, y, z, w), as :func:`simxGetObjectOrientation`."""
    rc, rot = _orientation(clientID, objectHandle, relativeToObjectHandle, operationMode)
    return rc, None if rot is None else rot.as_quat().tolist()


def simxSetObjectOrientation(
    clientID: int,
    objectHandle: int,
    relativeToObjectHandle: int,
    eulerAngles: list[float],
    operationMode: int,
) -> int:
    """Turn a free body to Euler angles alpha, beta, gamma (rad; world frame only)."""
    from scipy.spatial.transform import Rotation

    if relativeToObjectHandle != _WORLD:
        return simx_return_local_error_flag
    rc, pose = _blocking(clientID, "get_object_pose", handle=objectHandle)
    if pose is None:
        return rc
    quat = Rotation.from_euler("XYZ", [float(v) for v in eulerAngles]).as_quat().tolist()
    rc, _ = _blocking(
        clientID,
        "set_object_pose",
        handle=objectHandle,
        position=pose["position"],
        orientation=quat,
    )
    return rc


def simxGetObjectVelocity(
    clientID: int, objectHandle: int, operationMode: int
) -> tuple[int, list[float] | None, list[float] | None]:
    """Linear (m/s) and angular (rad/s) velocity, world frame."""
    rc, reply = _blocking(clientID, "get_object_velocity", handle=objectHandle)
    if reply is None:
        return rc, None, None
    return rc, reply["linear"], reply["angular"]


# joints ---------------------------------------------------------------------------------------
def _joint_from_state(handle: int):
    def extract(state: dict[str, Any]) -> float | None:
        joints = state["joints"]
        if handle not in joints["handles"]:
            return None
        return joints["positions"][joints["handles"].index(handle)]

    return extract


def simxGetJointPosition(
    clientID: int, jointHandle: int, operationMode: int
) -> tuple[int, float | None]:
    """Joint position, rad."""
    return _read(
        clientID,
        operationMode,
        ("joint", jointHandle),
        "get_joint_state",
        {"handles": [jointHandle]},
        lambda r: r["positions"][0],
        _joint_from_state(jointHandle),
    )


def simxGetJointForce(clientID: int, jointHandle: int, operationMode: int) -> tuple[int, float]:
    """Torque (N m) the joint's motor applied in the last physics step, about its axis.

    PyBullet's applied motor torque; V-REP returned the force or torque the joint's
    dynamics engine reported, with its own sign convention. Blocking in every mode.
    """
    rc, reply = _blocking(clientID, "get_joint_state", handles=[jointHandle])
    return rc, 0.0 if reply is None else float(reply["efforts"][0])


def simxSetJointPosition(
    clientID: int, jointHandle: int, position: float, operationMode: int
) -> int:
    """Teleport a joint to ``position`` (rad, clipped) at rest, its motor holding it."""
    return _send(
        clientID,
        operationMode,
        "set_joint_positions",
        handles=[jointHandle],
        positions=[float(position)],
    )


def simxSetJointTargetPosition(
    clientID: int, jointHandle: int, targetPosition: float, operationMode: int
) -> int:
    """Position target, rad (clipped to the joint's limits by the server)."""
    return _send(
        clientID,
        operationMode,
        "set_joint_targets",
        handles=[jointHandle],
        positions=[float(targetPosition)],
    )


def simxSetJointTargetVelocity(
    clientID: int, jointHandle: int, targetVelocity: float, operationMode: int
) -> int:
    """Velocity target, rad/s (clipped to the joint's limit by the server)."""
    return _send(
        clientID,
        operationMode,
        "set_joint_targets",
        handles=[jointHandle],
        velocities=[float(targetVelocity)],
    )


# simulation -----------------------------------------------------------------------------------
def simxSynchronous(clientID: int, enable: bool) -> int:
    """Synchronous mode on (advance only on trigger) or off (free-running)."""
    rc, _ = _blocking(clientID, "set_synchronous", enabled=bool(enable))
    return rc


STREAM_WAIT = 1.0
"""Longest wait (s) after a trigger for the streamed state of that step."""


def simxSynchronousTrigger(clientID: int) -> int:
    """Advance one control step; its observation is kept for :func:`simxGetLastObservation`.

    While values are streamed, returns once the state of the new step has arrived, so the
    next ``buffer`` read sees that step (V-REP scripts used a ping for the same end).
    """
    rc, reply = _blocking(clientID, "step", n=1)
    conn = _conn(clientID)
    if reply is not None and conn is not None:
        conn.last_step = reply
        _refresh_frames(conn, reply["time"])
        if conn.unsubscribe is not None:
            with conn.fresh:
                conn.fresh.wait_for(
                    lambda: conn.latest is not None and conn.latest["step"] >= reply["step"],
                    timeout=STREAM_WAIT,
                )
    return rc


def simxGetLastObservation(clientID: int) -> dict[str, Any] | None:
    """The full observation of the last trigger (tracker samples, events); catchsim only."""
    conn = _conn(clientID)
    return None if conn is None else conn.last_step


def simxStartSimulation(clientID: int, operationMode: int) -> int:
    rc, _ = _blocking(clientID, "start")
    return rc


def simxStopSimulation(clientID: int, operationMode: int) -> int:
    rc, _ = _blocking(clientID, "stop")
    return rc


def simxPauseSimulation(clientID: int, operationMode: int) -> int:
    rc, _ = _blocking(clientID, "pause")
    return rc


def simxGetLastCmdTime(clientID: int) -> int:
    """Simulation time of the last step, ms."""
    conn = _conn(clientID)
    if conn is None or conn.last_step is None:
        return 0
    return round(conn.last_step["time"] * 1000)


def simxGetPingTime(clientID: int) -> tuple[int, float]:
    """Round-trip time of a small query, ms."""
    t0 = time.perf_counter()
    rc, _ = _blocking(clientID, "get_lease")
    return rc, (time.perf_counter() - t0) * 1000.0


# signals --------------------------------------------------------------------------------------
def _get_signal(clientID: int, name: str, opmode: int) -> tuple[int, float | int | str | None]:
    return _read(
        clientID,
        opmode,
        ("signal", name),
        "get_signal",
        {"name": name},
        lambda r: r["value"],
        lambda state: state["signals"].get(name),
    )


def simxGetFloatSignal(clientID: int, signalName: str, operationMode: int) -> tuple[int, float]:
    rc, value = _get_signal(clientID, signalName, operationMode)
    return rc, 0.0 if value is None else float(value)


def simxSetFloatSignal(
    clientID: int, signalName: str, signalValue: float, operationMode: int
) -> int:
    return _send(clientID, operationMode, "set_signal", name=signalName, value=float(signalValue))


def simxClearFloatSignal(clientID: int, signalName: str, operationMode: int) -> int:
    return _send(clientID, operationMode, "clear_signal", name=signalName)


def simxGetIntegerSignal(clientID: int, signalName: str, operationMode: int) -> tuple[int, int]:
    rc, value = _get_signal(clientID, signalName, operationMode)
    return rc, 0 if value is None else int(value)


def simxSetIntegerSignal(
    clientID: int, signalName: str, signalValue: int, operationMode: int
) -> int:
    return _send(clientID, operationMode, "set_signal", name=signalName, value=int(signalValue))


def simxClearIntegerSignal(clientID: int, signalName: str, operationMode: int) -> int:
    return _send(clientID, operationMode, "clear_signal", name=signalName)


def simxGetStringSignal(clientID: int, signalName: str, operationMode: int) -> tuple[int, str]:
    rc, value = _get_signal(clientID, signalName, operationMode)
    return rc, "" if value is None else str(value)


def simxSetStringSignal(
    clientID: int, signalName: str, signalValue: str | bytes, operationMode: int
) -> int:
    value = signalValue.decode() if isinstance(signalValue, bytes) else str(signalValue)
    return _send(clientID, operationMode, "set_signal", name=signalName, value=value)


def simxClearStringSignal(clientID: int, signalName: str, operationMode: int) -> int:
    return _send(clientID, operationMode, "clear_signal", name=signalName)


def simxGetAndClearStringSignal(
    clientID: int, signalName: str, operationMode: int
) -> tuple[int, str]:
    """Read a string signal and clear it (two calls; blocking only)."""
    rc, value = simxGetStringSignal(clientID, signalName, simx_opmode_blocking)
    if rc == simx_return_ok:
        rc = simxClearStringSignal(clientID, signalName, simx_opmode_blocking)
    return rc, value


def simxAddStatusbarMessage(clientID: int, message: str, operationMode: int) -> int:
    """A line in the server's log (V-REP showed it in its status bar)."""
    rc, _ = _blocking(clientID, "add_log", message=str(message)[:1024])
    return rc


_SERVER_STATE = {"stopped": 0, "running": 1, "paused": 3}
"""V-REP's server-state bits: bit 0 simulation not stopped, bit 1 paused."""


def simxGetInMessageInfo(clientID: int, infoType: int) -> tuple[int, int]:
    """What V-REP's last reply header said, for ``simx_headeroffset_server_state`` (bit 0:
    the simulation is not stopped; bit 1: paused) and ``simx_headeroffset_server_time``
    (simulation time, ms): ``(1, info)``, or ``(-1, 0)`` as V-REP's for anything else.

    From the state stream while one runs (no round trip), else from a ``get_status`` call
    (catchsim's replies carry no header).
    """
    conn = _conn(clientID)
    if conn is None or infoType not in (
        simx_headeroffset_server_state,
        simx_headeroffset_server_time,
    ):
        return -1, 0
    with conn.fresh:
        state = conn.latest
    if state is None:
        rc, state = _blocking(clientID, "get_status")
        if state is None:
            return -1, 0
    if infoType == simx_headeroffset_server_state:
        return 1, _SERVER_STATE[state["state"]]
    return 1, round(state["time"] * 1000)


sim_floatparam_simulation_time_step = 1
"""V-REP's parameter id of the simulation time step."""


def simxGetFloatingParameter(
    clientID: int, paramIdentifier: int, operationMode: int
) -> tuple[int, float]:
    """Only ``sim_floatparam_simulation_time_step``: the control step, s (what one
    :func:`simxSynchronousTrigger` advances)."""
    if paramIdentifier != sim_floatparam_simulation_time_step:
        return simx_return_remote_error_flag, 0.0
    rc, reply = _blocking(clientID, "info")
    return rc, 0.0 if reply is None else float(reply["control_dt"])


def simxPackFloats(floatList: list[float]) -> bytes:
    """Floats as float32 little-endian bytes (V-REP's string signals carry them so)."""
    return np.asarray(floatList, dtype="<f4").tobytes()


def simxUnpackFloats(floatsPackedInString: bytes | str) -> list[float]:
    data = floatsPackedInString
    raw = data.encode("latin-1") if isinstance(data, str) else bytes(data)
    return np.frombuffer(raw[: len(raw) // 4 * 4], dtype="<f4").astype(float).tolist()


# vision sensors -------------------------------------------------------------------------------
def _fetch_frame(conn: _Connection, sensorHandle: int) -> tuple[int, _Frame | None]:
    """Render one frame of a camera on the server (RGB and depth in one call)."""
    import base64

    import cv2

    try:
        objects = conn.client.info()["objects"]
    except RemoteError as exc:
        conn.errors.append(f"info: {exc}")
        return _code(exc), None
    cameras = {o["handle"]: o["name"] for o in objects if o["type"] == "camera"}
    if sensorHandle not in cameras:
        conn.errors.append(f"get_camera_image: object {sensorHandle} is not a camera")
        return simx_return_remote_error_flag, None
    try:
        reply = conn.client.call("get_camera_image", name=cameras[sensorHandle], depth=True)
    except RemoteError as exc:
        conn.errors.append(f"get_camera_image: {exc}")
        return _code(exc), None
    png = np.frombuffer(base64.b64decode(reply["rgb"]), dtype=np.uint8)
    bgr = cv2.imdecode(png, cv2.IMREAD_COLOR)
    if bgr is None:
        # cv2 signals bytes it cannot decode with None, not an exception.
        conn.errors.append("get_camera_image: the reply's rgb field is not a PNG image")
        return simx_return_local_error_flag, None
    h, w = reply["height"], reply["width"]
    metres = np.frombuffer(base64.b64decode(reply["depth"]), dtype="<f4").reshape(h, w)
    near, far = reply["near"], reply["far"]
    depth = np.clip((metres - near) / (far - near), 0.0, 1.0).astype(np.float32)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    return simx_return_ok, _Frame(rgb, depth, reply["time"], reply["rate_hz"])


def _refresh_frames(conn: _Connection, now: float) -> None:
    """Render anew the streamed frames that a camera tick at or before ``now`` (s) replaces."""
    for handle, frame in list(conn.frames.items()):
        if frame.due(now):
            rc, new = _fetch_frame(conn, handle)
            if new is not None:
                conn.frames[handle] = new


def _frame(clientID: int, sensorHandle: int, opmode: int) -> tuple[int, _Frame | None]:
    """A camera frame: rendered at the call (blocking, oneshot), or the streamed one.

    ``streaming`` renders a first frame and keeps the camera streamed; each
    :func:`simxSynchronousTrigger` then renders a new one when the step passes one of the
    camera's ticks (k / rate_hz s, 30 Hz in the shipped scenes, the tracker's ticks), as
    V-REP rendered a streamed sensor in its simulation step. ``buffer`` returns the kept
    frame: no round trip, no render. In free-running mode (no triggers) a buffer read
    renders a new frame when the state stream shows a tick gone by.
    """
    conn = _conn(clientID)
    if conn is None:
        return simx_return_initialize_error_flag, None
    if opmode == simx_opmode_discontinue:
        conn.frames.pop(sensorHandle, None)
        return simx_return_novalue_flag, None
    if opmode == simx_opmode_buffer:
        kept = conn.frames.get(sensorHandle)
        if kept is None:
            return simx_return_novalue_flag, None
        with conn.fresh:
            latest = conn.latest
        triggered = -1 if conn.last_step is None else conn.last_step["step"]
        if latest is not None and latest["step"] > triggered:
            _refresh_frames(conn, latest["time"])
        return simx_return_ok, conn.frames[sensorHandle]
    if opmode not in (simx_opmode_blocking, simx_opmode_oneshot, simx_opmode_streaming):
        return simx_return_illegal_opmode_flag, None
    rc, new = _fetch_frame(conn, sensorHandle)
    if new is not None and opmode == simx_opmode_streaming:
        conn.frames[sensorHandle] = new
        _subscribe(conn)  # the stream's time tells a free-running client when a frame is due
    return rc, new


def _rgb(frame: _Frame, options: int) -> np.ndarray:
    import cv2

    return cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY) if options & 1 else frame.rgb


def simxGetVisionSensorImage(
    clientID: int, sensorHandle: int, options: int, operationMode: int
) -> tuple[int, list[int], list[int]]:
    """Colour image of a camera as V-REP's Python binding gives it: ``(rc, [width,
    height], image)``.

    ``image`` is a flat list of signed bytes (-128..127; ``v & 255`` is the 0..255 value),
    RGB interleaved, the bottom row first; ``options & 1`` gives one grey byte per pixel
    (luma, 0.299 R + 0.587 G + 0.114 B). On failure ``(rc, [], [])``. Streaming and buffer
    reads as in :func:`_frame`.
    """
    rc, frame = _frame(clientID, sensorHandle, operationMode)
    if frame is None:
        return rc, [], []
    image = _rgb(frame, options)[::-1]
    h, w = frame.depth.shape
    return rc, [w, h], np.ascontiguousarray(image).view(np.int8).ravel().tolist()


def simxGetVisionSensorDepthBuffer(
    clientID: int, sensorHandle: int, operationMode: int
) -> tuple[int, list[int], list[float]]:
    """Depth of a camera as V-REP's Python binding gives it: ``(rc, [width, height],
    buffer)``, ``buffer`` a flat list of floats in [0, 1], linear between the near (0) and
    far (1) clipping planes (metres = near + buffer * (far - near)), the bottom row first.
    On failure ``(rc, [], [])``."""
    rc, frame = _frame(clientID, sensorHandle, operationMode)
    if frame is None:
        return rc, [], []
    h, w = frame.depth.shape
    return rc, [w, h], frame.depth[::-1].ravel().astype(float).tolist()


def simxGetVisionSensorImage2(
    clientID: int, sensorHandle: int, options: int, operationMode: int
) -> tuple[int, list[int] | None, np.ndarray | None]:
    """Colour image of a camera: ``(rc, [width, height], image)``.

    ``image`` is ``ndarray (height, width, 3) uint8``, top row first (V-REP's buffer is
    bottom row first); ``options & 1`` gives a greyscale ``(height, width)`` image.
    Streaming and buffer reads as in :func:`simxGetVisionSensorImage`.
    """
    rc, frame = _frame(clientID, sensorHandle, operationMode)
    if frame is None:
        return rc, None, None
    h, w = frame.depth.shape
    return rc, [w, h], _rgb(frame, options)


def simxGetVisionSensorDepthBuffer2(
    clientID: int, sensorHandle: int, operationMode: int
) -> tuple[int, list[int] | None, np.ndarray | None]:
    """Depth of a camera as V-REP gives it: ``(rc, [width, height], buffer)``.

    ``buffer`` is ``ndarray (height, width) float32`` in [0, 1], linear between the near
    (0) and far (1) clipping planes: metres = near + buffer * (far - near). Top row first.
    """
    rc, frame = _frame(clientID, sensorHandle, operationMode)
    if frame is None:
        return rc, None, None
    h, w = frame.depth.shape
    return rc, [w, h], frame.depth
