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
from typing import Any

from catchsim_client.wire import HttpWire, RemoteError, StateCallback, Wire, ZenohWire

__all__ = ["Client", "RemoteError"]

READ_ONLY_COMMANDS = frozenset(
    {
        "info",
        "get_object_handle",
        "get_object_pose",
        "get_object_velocity",
        "get_joint_state",
        "get_signal",
        "release_control",
        "get_lease",
        "get_tracker_samples",
        "get_camera_image",
        "get_ground_truth",
    }
)
"""Commands that never take the control lease (the registry's non-control ones); any other
command, known or not, may have taken it."""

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
        positions: Sequence[float] | None = None,
        velocities: Sequence[float] | None = None,
        handles: Sequence[int] | None = None,
    ) -> dict[str, Any]:
        """Apply joint targets (all controlled joints unless ``handles``), run ``n`` steps.

        Returns the observation: ``time`` (s), ``step``, ``joints`` (handles, positions rad,
        velocities rad/s), ``tracker`` samples and ``events``.
        """
        targets = None
        if positions is not None or velocities is not None:
            targets = {"handles": list(handles or self.joint_handles)}
            if positions is not None:
                targets["positions"] = [float(v) for v in positions]
            else:
                targets["velocities"] = [float(v) for v in velocities]
        return self.call("step", n=n, joint_targets=targets)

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

    # signals ------------------------------------------------------------------------------
    def set_signal(self, name: str, value: float | int | str) -> dict[str, Any]:
        return self.call("set_signal", name=name, value=value)

    def get_signal(self, name: str) -> float | int | str:
        return self.call("get_signal", name=name)["value"]

    def clear_signal(self, name: str) -> dict[str, Any]:
        return self.call("clear_signal", name=name)

    # streams ------------------------------------------------------------------------------
    def subscribe_state(self, callback: StateCallback) -> Callable[[], None]:
        """Call ``callback(state)`` for every published step; returns an unsubscribe."""
        return self.wire.subscribe("state", callback)
