"""A plain Pythonic client of the scene server, over zenoh or HTTP.

    with Client.zenoh(["tcp/127.0.0.1:7447"]) as c:
        c.reset(seed=1); c.start()
        obs = c.step(positions=[0, -0.3, -0.9, 0, -0.4, 0])

Each method is one command of the server's registry (docs/api.md) and returns its response
dict; a refusal raises :class:`~catchsim_client.wire.RemoteError` with the typed error.
Closing (or leaving the ``with`` block) gives the control lease up, so the next client may
take control at once instead of waiting out ``--lease-timeout``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from catchsim_client.wire import HttpWire, RemoteError, StateCallback, Wire, ZenohWire

if TYPE_CHECKING:
    # Annotations only: the client itself does not need numpy at import.
    import numpy as np
    from numpy.typing import NDArray

__all__ = ["Client", "RemoteError"]

READ_ONLY_COMMANDS = frozenset(
    {
        "info",
        "get_object_handle",
        "get_status",
        "get_object_pose",
        "get_object_velocity",
        "get_joint_state",
        "solve_ik",
        "get_signal",
        "release_control",
        "get_lease",
        "get_tracker_samples",
        "get_camera_image",
        "get_ground_truth",
        "add_log",
        "get_link_poses",
    }
)
"""Commands that never take the control lease (the registry's non-control ones); any other
command, known or not, may have taken it."""

COMMAND_METHODS = {
    "info": "info",
    "get_object_handle": "handle",
    "get_status": "status",
    "start": "start",
    "stop": "stop",
    "pause": "pause",
    "reset": "reset",
    "set_synchronous": "set_synchronous",
    "step": "step",
    "get_object_pose": "pose",
    "set_object_pose": "set_pose",
    "get_object_velocity": "velocity",
    "set_object_velocity": "set_velocity",
    "get_joint_state": "joint_state",
    "set_joint_targets": "set_joint_targets",
    "set_joint_positions": "set_joint_positions",
    "solve_ik": "solve_ik",
    "set_signal": "set_signal",
    "get_signal": "get_signal",
    "clear_signal": "clear_signal",
    "acquire_control": "acquire_control",
    "release_control": "release_control",
    "get_lease": "lease",
    "throw": "throw",
    "get_tracker_samples": "tracker_samples",
    "get_camera_image": "camera_image",
    "get_ground_truth": "ground_truth",
    "add_log": "add_log",
    "batch": "batch",
    "get_link_poses": "link_poses",
}
"""The :class:`Client` method of each registry command (tests hold it to the registry)."""

CLOSE_TIMEOUT = 2.0
"""Longest wait (s) for the ``release_control`` sent on close, so closing against a server
that is gone or stuck does not take the wire's full timeout."""


class Client:
    """Commands of one scene server.

    Parameters
    ----------
    wire : Wire
        A :class:`~catchsim_client.wire.ZenohWire` or :class:`~catchsim_client.wire.HttpWire`.
    """

    def __init__(self, wire: Wire) -> None:
        self.wire = wire
        self.scene = wire.scene
        self._info: dict[str, Any] | None = None
        self._may_hold_lease = False
        self._closed = False

    @classmethod
    def zenoh(cls, connect: Sequence[str], **kwargs: Any) -> Client:
        """Client over zenoh; ``kwargs`` go to :class:`~catchsim_client.wire.ZenohWire`."""
        return cls(ZenohWire(connect, **kwargs))

    @classmethod
    def http(cls, url: str, **kwargs: Any) -> Client:
        """Client over HTTP; ``kwargs`` go to :class:`~catchsim_client.wire.HttpWire`."""
        return cls(HttpWire(url, **kwargs))

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Give the control lease up if this client may hold it, then close the connection.

        The server keeps running. Never raises for a server that is gone (the lease then
        lapses there on its own); closing twice does nothing.
        """
        if self._closed:
            return
        self._closed = True
        try:
            if self._may_hold_lease:
                self.wire.call("release_control", {}, timeout=CLOSE_TIMEOUT)
        except RemoteError:
            pass  # nothing left to release on a server we cannot reach
        finally:
            self.wire.close()

    def call(self, command: str, **request: Any) -> dict[str, Any]:
        """Send any registry command; ``None`` fields are left out."""
        if command not in READ_ONLY_COMMANDS:
            self._may_hold_lease = True
        return self.wire.call(command, {k: v for k, v in request.items() if v is not None})

    # info ---------------------------------------------------------------------------------
    def info(self, refresh: bool = False) -> dict[str, Any]:
        """Server version, scene, rates, objects, joint limits, state (cached)."""
        if self._info is None or refresh:
            self._info = self.call("info")
        return self._info

    def handle(self, name: str) -> int:
        """Object name -> handle."""
        return self.call("get_object_handle", name=name)["handle"]

    @property
    def joint_handles(self) -> list[int]:
        """Handles of the controlled joints, in control order."""
        return self.info()["joint_handles"]

    # lifecycle ----------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """``state``, ``synchronous``, ``time`` (s) and ``step``."""
        return self.call("get_status")

    def start(self) -> dict[str, Any]:
        return self.call("start")

    def stop(self) -> dict[str, Any]:
        return self.call("stop")

    def pause(self) -> dict[str, Any]:
        return self.call("pause")

    def reset(self, seed: int | None = None) -> dict[str, Any]:
        return self.call("reset", seed=seed)

    def set_synchronous(self, enabled: bool) -> dict[str, Any]:
        return self.call("set_synchronous", enabled=enabled)

    def step(
        self,
        n: int = 1,
        positions: Sequence[float] | NDArray[np.float64] | None = None,
        velocities: Sequence[float] | NDArray[np.float64] | None = None,
        handles: Sequence[int] | None = None,
        ee_position: Sequence[float] | None = None,
        approach: Sequence[float] | None = None,
    ) -> dict[str, Any]:
        """Apply joint targets (all controlled joints unless ``handles``) or an end-effector
        target (``ee_position``, m, world, with an optional ``approach`` direction: the
        server solves IK and applies it), then run ``n`` steps.

        Returns the observation: ``time`` (s), ``step``, ``joints`` (handles, positions rad,
        velocities rad/s), ``tracker`` samples, ``events``, ``ee_position`` (catch-zone
        centre, m) and ``ik`` (the solved end-effector target, or None).
        """
        targets: dict[str, list[int] | list[float]] | None = None
        if positions is not None or velocities is not None:
            targets = {"handles": list(handles or self.joint_handles)}
            if positions is not None:
                targets["positions"] = [float(v) for v in positions]
            elif velocities is not None:
                targets["velocities"] = [float(v) for v in velocities]
        ee = None
        if ee_position is not None:
            ee = {"position": [float(v) for v in ee_position]}
            if approach is not None:
                ee["approach"] = [float(v) for v in approach]
        return self.call("step", n=n, joint_targets=targets, ee_target=ee)

    def solve_ik(
        self,
        targets: Sequence[Sequence[float]],
        seed: Sequence[float] | None = None,
        approach: Sequence[float] | None = None,
        tolerance: float | None = None,
    ) -> dict[str, Any]:
        """Joint positions that put the catch zone at each target (m, world), solved as a
        path (each seeded with the previous): ``results`` with ``positions`` (rad),
        ``residual`` (m) and ``reachable`` per target. Changes nothing in the scene."""
        return self.call(
            "solve_ik",
            targets=[[float(v) for v in t] for t in targets],
            seed=None if seed is None else [float(v) for v in seed],
            approach=None if approach is None else [float(v) for v in approach],
            tolerance=tolerance,
        )

    # objects and joints -------------------------------------------------------------------
    def pose(self, handle: int) -> dict[str, Any]:
        return self.call("get_object_pose", handle=handle)

    def set_pose(
        self, handle: int, position: Sequence[float], orientation: Sequence[float] | None = None
    ) -> dict[str, Any]:
        return self.call(
            "set_object_pose",
            handle=handle,
            position=list(position),
            orientation=None if orientation is None else list(orientation),
        )

    def velocity(self, handle: int) -> dict[str, Any]:
        return self.call("get_object_velocity", handle=handle)

    def set_velocity(
        self, handle: int, linear: Sequence[float], angular: Sequence[float] | None = None
    ) -> dict[str, Any]:
        return self.call(
            "set_object_velocity",
            handle=handle,
            linear=list(linear),
            angular=None if angular is None else list(angular),
        )

    def joint_state(self, handles: Sequence[int] | None = None) -> dict[str, Any]:
        return self.call("get_joint_state", handles=None if handles is None else list(handles))

    def set_joint_targets(
        self,
        handles: Sequence[int],
        positions: Sequence[float] | None = None,
        velocities: Sequence[float] | None = None,
    ) -> dict[str, Any]:
        return self.call(
            "set_joint_targets",
            handles=list(handles),
            positions=None if positions is None else [float(v) for v in positions],
            velocities=None if velocities is None else [float(v) for v in velocities],
        )

    def set_joint_positions(
        self, handles: Sequence[int], positions: Sequence[float]
    ) -> dict[str, Any]:
        """Teleport joints to ``positions`` (rad, clipped) at rest, motors holding them."""
        return self.call(
            "set_joint_positions",
            handles=list(handles),
            positions=[float(v) for v in positions],
        )

    # signals ------------------------------------------------------------------------------
    def set_signal(self, name: str, value: float | int | str) -> dict[str, Any]:
        return self.call("set_signal", name=name, value=value)

    def get_signal(self, name: str) -> float | int | str:
        return self.call("get_signal", name=name)["value"]

    def clear_signal(self, name: str) -> dict[str, Any]:
        return self.call("clear_signal", name=name)

    # control lease ------------------------------------------------------------------------
    def acquire_control(self) -> dict[str, Any]:
        """Take (or renew) the control lease: ``holder``, ``expires_in`` (s)."""
        return self.call("acquire_control")

    def release_control(self) -> dict[str, Any]:
        """Give the control lease up (if this client holds it)."""
        return self.call("release_control")

    def lease(self) -> dict[str, Any]:
        """Who holds the control lease and for how long (s)."""
        return self.call("get_lease")

    # throws and perception ----------------------------------------------------------------
    def throw(
        self,
        seed: int | None = None,
        position: Sequence[float] | None = None,
        velocity: Sequence[float] | None = None,
    ) -> dict[str, Any]:
        """Start a throw: by ``seed``, the next of the server's seed stream (no argument), or
        an explicit release state (``position`` m and ``velocity`` m/s, world)."""
        release = None
        if position is not None or velocity is not None:
            if position is None or velocity is None:
                raise ValueError("an explicit release needs both position and velocity")
            release = {"position": list(position), "velocity": list(velocity)}
        return self.call("throw", seed=seed, release=release)

    def tracker_samples(self, since_step: int = 0) -> dict[str, Any]:
        """Tracker samples reported at ``since_step`` or later, and the current step."""
        return self.call("get_tracker_samples", since_step=since_step)

    def camera_image(
        self,
        name: str | None = None,
        depth: bool = True,
        width: int | None = None,
        height: int | None = None,
        eye: Sequence[float] | None = None,
        target: Sequence[float] | None = None,
        up: Sequence[float] | None = None,
        fov_deg: float | None = None,
    ) -> dict[str, Any]:
        """The scene camera's RGB (base64 PNG) and depth (base64 float32, m), rendered now;
        with ``width``/``height`` (px) at another resolution, with ``eye`` and ``target``
        (m, world; ``up``, ``fov_deg`` deg optional) from an observer's viewpoint."""
        return self.call(
            "get_camera_image",
            name=name,
            depth=depth,
            width=width,
            height=height,
            eye=None if eye is None else [float(v) for v in eye],
            target=None if target is None else [float(v) for v in target],
            up=None if up is None else [float(v) for v in up],
            fov_deg=fov_deg,
        )

    def ground_truth(self) -> dict[str, Any]:
        """True ball and hand state, phase and throw (where the scene allows it)."""
        return self.call("get_ground_truth")

    # log and batches --------------------------------------------------------------------
    def add_log(self, message: str, level: str = "info") -> dict[str, Any]:
        """A line in the server's log (``level``: info, warning or error)."""
        return self.call("add_log", message=message, level=level)

    def batch(self, calls: Sequence[tuple[str, dict[str, Any]]]) -> list[dict[str, Any]]:
        """Apply ``(command, request)`` pairs together in one round trip, all or none
        (``batch`` lists the commands it takes); returns their replies in order."""
        commands = [
            {"command": name, "request": {k: v for k, v in req.items() if v is not None}}
            for name, req in calls
        ]
        return self.call("batch", commands=commands)["replies"]

    def link_poses(self) -> dict[str, Any]:
        """Every robot link's pose, the ball's and the hand's position (m, world) at once."""
        return self.call("get_link_poses")

    # streams ------------------------------------------------------------------------------
    def subscribe_state(self, callback: StateCallback) -> Callable[[], None]:
        """Call ``callback(state)`` for every published step; returns an unsubscribe."""
        return self.wire.subscribe("state", callback)
