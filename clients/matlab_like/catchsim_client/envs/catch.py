"""``Catch-v0``: catch a thrown ball with the scene server's arm, as a Gymnasium environment.

The environment is a client of a real ``catchsim-server``: by default it starts its own on
free loopback ports (an :class:`~catchsim_client.embedded.EmbeddedServer`, stopped by
:meth:`CatchEnv.close`), or it connects to a running one over zenoh. Every
:meth:`~CatchEnv.step` is one ``step`` command, so a vector of these environments is a
vector of servers (``gymnasium.make_vec(..., vectorization_mode="async")``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.envs.samples import SampleWindow

JOINT_MARGIN = 0.1
"""rad: the joint-position observation spans the limits widened by this much, since the
simulated joints sit on a limit give or take a little."""

MAX_SEED = 2**63 - 1
"""Largest server seed (the server takes seeds below 2**63)."""


class CatchEnv(gym.Env[dict[str, Any], NDArray[np.float32]]):
    """Catch the thrower's ball in the arm's catch zone (``catch_6dof``: an xArm6).

    Each episode is one throw. :meth:`reset` sends the server ``reset {seed}``, ``start``,
    a few control steps at rest (the tracker's velocity window sees the hand still) and
    ``throw {}``: the first throw of that seed's stream, the one
    ``catchsim experiment catch6`` plays for the same seed. Each :meth:`step` applies the
    action as targets and advances ``steps_per_action`` control steps of 10 ms.

    The agent sees what the robot may know: its own joints and catch-zone position, and the
    depth-camera tracker's recent measurements of the ball and the thrower's hand, noisy and
    sometimes missing. It never sees the true ball state.

    **Observation** (``Dict``; ``K`` = ``samples``, slot 0 the newest sample; every
    position and velocity in the world frame, z up, floor at z = 0; float32 but the masks)

    ==================  ============  =========  =================================================
    key                 shape         unit       meaning
    ==================  ============  =========  =================================================
    ``joint_position``  (n,)          rad        measured joint positions, in control order
    ``joint_velocity``  (n,)          rad/s      measured joint velocities
    ``ee_position``     (3,)          m          catch-zone centre (the arm's forward kinematics)
    ``time``            (1,)          s          simulation time since the throw started
    ``ball``            (K, 3)        m          tracker's ball centre; 0 where not measured
    ``ball_velocity``   (K, 3)        m/s        tracker's fitted ball velocity; 0 if not
    ``ball_valid``      (K,)          0/1 int8   the ball was measured in this sample
    ``hand``            (K, 3)        m          tracker's grip point of the thrower's hand
    ``hand_velocity``   (K, 3)        m/s        tracker's fitted hand velocity
    ``hand_valid``      (K,)          0/1 int8   the hand was measured in this sample
    ``sample_age``      (K,)          s          ``time`` minus the sample's capture time
    ``sample_valid``    (K,)          0/1 int8   the slot holds a sample (0 early on)
    ==================  ============  =========  =================================================

    ``n`` is the number of controlled joints (6 on ``catch_6dof``). The joint-position box
    is the joint limits widened by 0.1 rad; the other boxes are unbounded.

    **Action** (``Box``, float32)

    ===============  =====  ====  =================================================================
    ``action_type``  shape  unit  meaning
    ===============  =====  ====  =================================================================
    ``"joint"``      (n,)   rad   joint position targets, bounded by the joint limits
    ``"ee"``         (3,)   m     catch-zone target, world; the server solves IK from the current
                                  posture and applies it as joint targets (``step {ee_target}``);
                                  bounded by a box of half-width ``ee_reach`` around the first joint
    ===============  =====  ====  =================================================================

    Actions outside the box are clipped to it; an action of another shape or with a NaN or
    an infinity raises :class:`ValueError` and sends nothing.

    **Reward**: +1 on the step whose reply carries the server's ``catch`` event, else 0.
    With ``shaping`` > 0 each step also adds ``-shaping * d``, ``d`` (m) the distance from
    the catch zone to the newest tracker measurement of the ball (none before the first);
    off by default.

    **Episode end**: terminated on the server's ``catch`` or ``floor`` event; truncated
    once ``max_steps`` control steps have passed since the throw started (default 400,
    4 s: the hand holds the ball at most 0.7 s and flights last at most 1.2 s).

    Parameters
    ----------
    connect : str, optional
        zenoh endpoint of a running server (``tcp/127.0.0.1:7447``); an embedded server on
        free loopback ports if omitted.
    token : str, optional
        The server's token (with ``connect``; an embedded server is started without one).
    scene : str
        Scene of the embedded server (NAME or PATH).
    action_type : {"joint", "ee"}
    samples : int
        Tracker samples in the observation (``K``).
    steps_per_action : int
        Control steps (10 ms each) per :meth:`step`.
    max_steps : int
        Control steps after the throw's start at which the episode is truncated.
    shaping : float, 1/m
        Weight of the distance term of the reward (0: none).
    ee_reach : float, m
        Half-width of the end-effector action box around the first joint (the shoulder).
    idle_steps : int
        Control steps at rest before the throw.
    render_mode : {None, "rgb_array"}
        ``"rgb_array"``: :meth:`render` returns the scene camera's RGB image.
    server_args : sequence of str
        More ``catchsim-server`` flags for the embedded server (e.g. ``["--camera",
        "ideal"]``).
    client_id : str
        Sent with every call (the control lease's holder).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        connect: str | None = None,
        token: str | None = None,
        scene: str = "catch_6dof",
        action_type: str = "joint",
        samples: int = 8,
        steps_per_action: int = 1,
        max_steps: int = 400,
        shaping: float = 0.0,
        ee_reach: float = 0.8,
        idle_steps: int = 5,
        render_mode: str | None = None,
        server_args: tuple[str, ...] | list[str] = (),
        client_id: str = "gym",
    ) -> None:
        if action_type not in ("joint", "ee"):
            raise ValueError(f"action_type: {action_type!r} is not 'joint' or 'ee'")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: {render_mode!r} is not None or 'rgb_array'")
        for name, value in (("steps_per_action", steps_per_action), ("max_steps", max_steps)):
            if value < 1:
                raise ValueError(f"{name}: {value} must be at least 1")
        if not (math.isfinite(shaping) and shaping >= 0.0):
            raise ValueError(f"shaping: {shaping} must be finite and >= 0")
        if not (math.isfinite(ee_reach) and ee_reach > 0.0):
            raise ValueError(f"ee_reach: {ee_reach} must be finite and > 0")
        self.action_type = action_type
        self.steps_per_action = steps_per_action
        self.max_steps = max_steps
        self.shaping = shaping
        self.idle_steps = idle_steps
        self.render_mode = render_mode
        self.window = SampleWindow(samples)
        self.server: EmbeddedServer | None = None
        if connect is None:
            self.server = EmbeddedServer(scene, extra_args=list(server_args)).start()
            connect, token = self.server.zenoh_endpoint, None
        try:
            self.client = Client.zenoh([connect], token=token, client_id=client_id)
            info = self.client.info()
        except BaseException:
            self.close()
            raise
        self.scene = info["scene"]
        self.control_dt = float(info["control_dt"])
        self.joint_handles: list[int] = list(info["joint_handles"])
        lower = np.asarray(info["joint_lower"], dtype=np.float32)
        upper = np.asarray(info["joint_upper"], dtype=np.float32)
        n, k = len(lower), samples

        def unbounded(*shape: int) -> spaces.Box:
            return spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)

        self._spaces = spaces.Dict(
            {
                "joint_position": spaces.Box(lower - JOINT_MARGIN, upper + JOINT_MARGIN),
                "joint_velocity": unbounded(n),
                "ee_position": unbounded(3),
                "time": unbounded(1),
                "ball": unbounded(k, 3),
                "ball_velocity": unbounded(k, 3),
                "ball_valid": spaces.MultiBinary(k),
                "hand": unbounded(k, 3),
                "hand_velocity": unbounded(k, 3),
                "hand_valid": spaces.MultiBinary(k),
                "sample_age": spaces.Box(0.0, np.inf, shape=(k,), dtype=np.float32),
                "sample_valid": spaces.MultiBinary(k),
            }
        )
        self.observation_space = self._spaces
        self._obs_low = lower - JOINT_MARGIN
        self._obs_high = upper + JOINT_MARGIN
        if action_type == "joint":
            self.action_space = spaces.Box(lower, upper, dtype=np.float32)
        else:
            base = self._arm_base()
            low = base - ee_reach
            low[2] = max(low[2], 0.0)
            self.action_space = spaces.Box(low, base + ee_reach, dtype=np.float32)
        self._t_start = 0.0
        self._start_step = 0
        self._reply: dict[str, Any] = {}
        self.server_seed: int | None = None
        self.throw_seed: int | None = None

    def _arm_base(self) -> NDArray[np.float32]:
        """World position (m) of the first controlled joint (the arm's shoulder)."""
        pose = self.client.pose(self.joint_handles[0])
        return np.asarray(pose["position"], dtype=np.float32)

    # Gymnasium API -----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        """Start a new throw.

        Parameters
        ----------
        seed : int, optional
            The server's reset seed (0 <= seed < 2**63), which fixes the throw and the
            tracker's noise; without one, the next draw of the environment's generator
            (itself seeded by the last ``seed``).
        options : dict, optional
            Unused.
        """
        super().reset(seed=seed)
        if seed is not None and not 0 <= seed <= MAX_SEED:
            raise ValueError(f"seed: {seed} is outside [0, 2**63)")
        self.server_seed = int(seed) if seed is not None else int(self.np_random.integers(MAX_SEED))
        self.client.reset(seed=self.server_seed)
        self.client.start()
        self.window.clear()
        reply = self.client.step(n=self.idle_steps)
        self.window.add(reply["tracker"])
        throw = self.client.throw()
        self._t_start = float(throw["start_time"])
        self._start_step = int(reply["step"])
        self.throw_seed = throw["seed"]
        self._reply = reply
        return self._observation(), self._info([], None)

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[dict[str, NDArray[Any]], float, bool, bool, dict[str, Any]]:
        """Apply ``action`` as targets and advance ``steps_per_action`` control steps."""
        target = self._check_action(action)
        if self.action_type == "joint":
            reply = self.client.step(
                n=self.steps_per_action, positions=target, handles=self.joint_handles
            )
        else:
            reply = self.client.step(n=self.steps_per_action, ee_position=target.tolist())
        self._reply = reply
        self.window.add(reply["tracker"])
        events = reply["events"]
        outcome = next((e["type"] for e in events if e["type"] in ("catch", "floor")), None)
        reward = 1.0 if outcome == "catch" else 0.0
        if self.shaping > 0.0:
            ball = self.window.latest_ball()
            if ball is not None:
                reward -= self.shaping * float(np.linalg.norm(ball - reply["ee_position"]))
        terminated = outcome is not None
        truncated = not terminated and int(reply["step"]) - self._start_step >= self.max_steps
        return self._observation(), reward, terminated, truncated, self._info(events, outcome)

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """The scene camera's RGB image, (H, W, 3) uint8, with ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array":
            return None
        from catchsim_client.images import decode_rgb

        return decode_rgb(self.client.camera_image(depth=False)["rgb"])

    def close(self) -> None:
        """Close the connection and stop the embedded server (idempotent)."""
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
        if self.server is not None:
            self.server.stop()
            self.server = None

    @property
    def last_reply(self) -> dict[str, Any]:
        """The server's reply to the last ``step`` (or the idle steps of :meth:`reset`)."""
        return self._reply

    # helpers -----------------------------------------------------------------------------
    def _check_action(self, action: Any) -> NDArray[np.float64]:
        shape = self.action_space.shape
        a = np.asarray(action, dtype=float)
        if a.shape != shape:
            raise ValueError(f"action: shape {a.shape}, the action space is {shape}")
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ValueError(f"action[{int(bad[0])}] = {a[bad[0]]} is not finite")
        space = self.action_space
        assert isinstance(space, spaces.Box)
        return np.clip(a, space.low, space.high)

    def _observation(self) -> dict[str, NDArray[Any]]:
        reply = self._reply
        now = float(reply["time"])
        joints = reply["joints"]
        obs = self.window.arrays(now)
        position = np.asarray(joints["positions"], dtype=np.float32)
        obs["joint_position"] = np.clip(position, self._obs_low, self._obs_high)
        obs["joint_velocity"] = np.asarray(joints["velocities"], dtype=np.float32)
        obs["ee_position"] = np.asarray(reply["ee_position"], dtype=np.float32)
        obs["time"] = np.array([now - self._t_start], dtype=np.float32)
        return {key: obs[key] for key in self._spaces.spaces}

    def _info(self, events: list[dict[str, Any]], outcome: str | None) -> dict[str, Any]:
        return {
            "time": float(self._reply["time"]) - self._t_start,
            "step": int(self._reply["step"]),
            "events": [e["type"] for e in events],
            "outcome": outcome,
            "server_seed": self.server_seed,
        }
