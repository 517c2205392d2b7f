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

MAX_ERRORS = 50
"""Error messages kept per connection, oldest dropped first (V-REP kept the last 50)."""


@dataclass
class _Connection:
    client: Client
    latest: dict[str, Any] | None = None
    unsubscribe: Any = None
    streamed: set[tuple[str, Any]] = field(default_factory=set)
    last_step: dict[str, Any] | None = None
    fresh: threading.Condition = field(default_factory=threading.Condition)
    errors: deque[str] = field(default_factory=lambda: deque(maxlen=MAX_ERRORS))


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


def _streamed(conn: _Connection, key: tuple[str, Any], opmode: int, extract) -> tuple[int, Any]:
    """Serve a read in streaming, buffer or discontinue mode from the state stream."""
    if opmode == simx_opmode_discontinue:
        conn.streamed.discard(key)
        return simx_return_novalue_flag, None
    if opmode == simx_opmode_streaming:
        conn.streamed.add(key)
        if conn.unsubscribe is None:

            def keep(state: dict[str, Any]) -> None:
                with conn.fresh:
                    conn.latest = state
                    conn.fresh.notify_all()

            try:
                conn.unsubscribe = conn.client.subscribe_state(keep)
            except RemoteError as exc:
                conn.streamed.discard(key)
                conn.errors.append(f"subscribe: {exc}")
                return _code(exc), None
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
    """Place a free body (world frame only: ``relativeToObjectHandle = -1``)."""
    if relativeToObjectHandle != _WORLD:
        return simx_return_local_error_flag
    rc, _ = _blocking(
        clientID, "set_object_pose", handle=objectHandle, position=[float(v) for v in position]
    )
    return rc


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


def simxSetJointPosition(
    clientID: int, jointHandle: int, position: float, operationMode: int
) -> int:
    """Teleport a joint to ``position`` (rad, clipped) at rest, its motor holding it."""
    rc, _ = _blocking(
        clientID, "set_joint_positions", handles=[jointHandle], positions=[float(position)]
    )
    return rc


def simxSetJointTargetPosition(
    clientID: int, jointHandle: int, targetPosition: float, operationMode: int
) -> int:
    """Position target, rad (clipped to the joint's limits by the server)."""
    rc, _ = _blocking(
        clientID, "set_joint_targets", handles=[jointHandle], positions=[float(targetPosition)]
    )
    return rc


def simxSetJointTargetVelocity(
    clientID: int, jointHandle: int, targetVelocity: float, operationMode: int
) -> int:
    """Velocity target, rad/s (clipped to the joint's limit by the server)."""
    rc, _ = _blocking(
        clientID, "set_joint_targets", handles=[jointHandle], velocities=[float(targetVelocity)]
    )
    return rc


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
    rc, _ = _blocking(clientID, "set_signal", name=signalName, value=float(signalValue))
    return rc


def simxClearFloatSignal(clientID: int, signalName: str, operationMode: int) -> int:
    rc, _ = _blocking(clientID, "clear_signal", name=signalName)
    return rc


def simxGetIntegerSignal(clientID: int, signalName: str, operationMode: int) -> tuple[int, int]:
    rc, value = _get_signal(clientID, signalName, operationMode)
    return rc, 0 if value is None else int(value)


def simxSetIntegerSignal(
    clientID: int, signalName: str, signalValue: int, operationMode: int
) -> int:
    rc, _ = _blocking(clientID, "set_signal", name=signalName, value=int(signalValue))
    return rc


def simxClearIntegerSignal(clientID: int, signalName: str, operationMode: int) -> int:
    rc, _ = _blocking(clientID, "clear_signal", name=signalName)
    return rc


def simxGetStringSignal(clientID: int, signalName: str, operationMode: int) -> tuple[int, str]:
    rc, value = _get_signal(clientID, signalName, operationMode)
    return rc, "" if value is None else str(value)


def simxSetStringSignal(
    clientID: int, signalName: str, signalValue: str | bytes, operationMode: int
) -> int:
    value = signalValue.decode() if isinstance(signalValue, bytes) else str(signalValue)
    rc, _ = _blocking(clientID, "set_signal", name=signalName, value=value)
    return rc


def simxClearStringSignal(clientID: int, signalName: str, operationMode: int) -> int:
    rc, _ = _blocking(clientID, "clear_signal", name=signalName)
    return rc


def simxGetAndClearStringSignal(
    clientID: int, signalName: str, operationMode: int
) -> tuple[int, str]:
    """Read a string signal and clear it (two calls; blocking only)."""
    rc, value = simxGetStringSignal(clientID, signalName, simx_opmode_blocking)
    if rc == simx_return_ok:
        rc = simxClearStringSignal(clientID, signalName, simx_opmode_blocking)
    return rc, value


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
def _camera_image(clientID: int, sensorHandle: int, depth: bool) -> tuple[int, dict | None]:
    conn = _conn(clientID)
    if conn is None:
        return simx_return_initialize_error_flag, None
    try:
        objects = conn.client.info()["objects"]
    except RemoteError as exc:
        conn.errors.append(f"info: {exc}")
        return _code(exc), None
    cameras = {o["handle"]: o["name"] for o in objects if o["type"] == "camera"}
    if sensorHandle not in cameras:
        conn.errors.append(f"get_camera_image: object {sensorHandle} is not a camera")
        return simx_return_remote_error_flag, None
    return _blocking(clientID, "get_camera_image", name=cameras[sensorHandle], depth=depth)


def simxGetVisionSensorImage2(
    clientID: int, sensorHandle: int, options: int, operationMode: int
) -> tuple[int, list[int] | None, np.ndarray | None]:
    """Colour image of a camera: ``(rc, [width, height], image)``.

    ``image`` is ``ndarray (height, width, 3) uint8``, top row first (V-REP's buffer is
    bottom row first); ``options & 1`` gives a greyscale ``(height, width)`` image.
    """
    import base64

    import cv2

    rc, reply = _camera_image(clientID, sensorHandle, depth=False)
    if reply is None:
        return rc, None, None
    png = np.frombuffer(base64.b64decode(reply["rgb"]), dtype=np.uint8)
    bgr = cv2.imdecode(png, cv2.IMREAD_COLOR)
    if bgr is None:
        # cv2 signals bytes it cannot decode with None, not an exception.
        conn = _conn(clientID)
        if conn is not None:
            conn.errors.append("get_camera_image: the reply's rgb field is not a PNG image")
        return simx_return_local_error_flag, None, None
    image = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY if options & 1 else cv2.COLOR_BGR2RGB)
    return rc, [reply["width"], reply["height"]], image


def simxGetVisionSensorDepthBuffer2(
    clientID: int, sensorHandle: int, operationMode: int
) -> tuple[int, list[int] | None, np.ndarray | None]:
    """Depth of a camera as V-REP gives it: ``(rc, [width, height], buffer)``.

    ``buffer`` is ``ndarray (height, width) float32`` in [0, 1], linear between the near
    (0) and far (1) clipping planes: metres = near + buffer * (far - near). Top row first.
    """
    import base64

    rc, reply = _camera_image(clientID, sensorHandle, depth=True)
    if reply is None:
        return rc, None, None
    h, w = reply["height"], reply["width"]
    metres = np.frombuffer(base64.b64decode(reply["depth"]), dtype="<f4").reshape(h, w)
    near, far = reply["near"], reply["far"]
    buffer = np.clip((metres - near) / (far - near), 0.0, 1.0).astype(np.float32)
    return rc, [w, h], buffer
