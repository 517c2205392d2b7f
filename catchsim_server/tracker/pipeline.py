"""The depth-camera tracker: render -> detect -> deproject -> corrupt -> delay.

A pinhole depth camera (:class:`~catchsim_server.tracker.camera.PinholeCamera`, set by the
scene's ``camera:`` section) takes a frame at every camera tick ``k / rate_hz`` of the
simulation clock: at the first physics step at or after the tick, so a frame shows the
world at its capture time ``t`` (s), which is the sample's ``time``. The hand and the ball
are measured in each frame, noise is added, velocities are fitted, and the sample is held
back until the simulation reaches ``t + latency``.

Modes (``camera.mode``):

* ``render``: TinyRenderer draws the tracked bodies
  (:class:`~catchsim_server.tracker.render.CameraWorld`); each body's segmentation mask
  gives its centroid ``(u, v)`` and nearest axial depth ``z_min`` (linearised depth
  buffer); the centre's depth is ``z_min + support`` (the ball's radius; the palm's half
  extent along the optical axis), and ``(u, v, depth)`` is deprojected through the
  intrinsics and the inverse view matrix to the world frame. A mask touching the image
  border is a dropout (its centroid would be biased).
* ``ideal``: the true positions, with the same view test (projected inside the image,
  between near and far) and the same noise, without rendering.

Both modes drop an object whose centre ray is blocked by another body of the scene (the
arm, the floor): one ``rayTest`` in the physics world per object and frame.

Noise (``camera.noise.model``), from :mod:`catchsim_server.tracker.noise`, after detection:

* ``depth``: Kinect-like, axial ``sigma_z = sigma0 + k z^2`` and lateral
  ``sigma_xy = lateral_k z`` in the camera frame
  (:func:`~catchsim_server.tracker.noise.depth_noise_world`);
* ``snr``: docs/method.md's AWGN at ``snr_db`` per coordinate series against that series' power
  (``camera.noise.power``: its variance, the default, or its mean square, the dissertation's);
  online, the power is that of the true coordinates of the object's samples so far
  (:class:`~catchsim_server.tracker.noise.RunningSnrSigma`);
* ``none``.

Velocities: the slope of the least-squares line through the object's last
``velocity_window`` measured positions against their capture times (the uneven-time form of
:func:`~catchsim_server.tracker.ideal.causal_slope`, which it equals on even ticks; a lag of
about ``(window - 1) / 2`` frames). A dropout restarts the fit; the first sample of a run
has no velocity (``null``).

The ``hand`` point is the grip point (where the ball sits in the palm, the palm centre
minus the world's ``hand_offset``), so during phase A the hand track is the ball track, as
in the datasets of :mod:`catchsim_server.tracker.ideal`. Unlike those datasets, the server
reports every object it sees: the ball is valid in the hand too.

Sample (one dict per frame, world frame, JSON-ready):

================== ================= ==== =========================================
key                type              unit meaning
================== ================= ==== =========================================
``time``           float             s    capture time on the simulation clock
``step``           int               1    control step the frame was captured in
``frame``          int               1    camera tick index k (tick at k / rate_hz)
``available_step`` int               1    control step at whose end it was reported
``hand``           [x, y, z] | null  m    measured grip point
``hand_velocity``  [vx,vy,vz] | null m/s  fitted hand velocity
``hand_valid``     bool                   the hand was seen
``ball``           [x, y, z] | null  m    measured ball centre
``ball_velocity``  [vx,vy,vz] | null m/s  fitted ball velocity
``ball_valid``     bool                   the ball was seen
================== ================= ==== =========================================

Randomness: one generator seeded by ``SeedSequence((seed, 1))`` per tracker; the same seed
and commands give the same samples bit for bit.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from catchsim_server.scene import Scene
from catchsim_server.tracker.camera import PinholeCamera
from catchsim_server.tracker.noise import RunningSnrSigma, camera_rotation, depth_noise_world
from catchsim_server.tracker.render import (
    CameraWorld,
    Detection,
    Frame,
    detect,
    occluded,
    render_scene,
)
from catchsim_server.world import World

FloatArray = NDArray[np.float64]

HISTORY_SAMPLES = 4096
"""Reported samples kept for ``get_tracker_samples`` (~2 min at 30 Hz)."""
TRUTH_FRAMES = 1024
"""True states kept beside the samples, by frame, for in-process evaluation."""
_TICK_EPS = 1e-9
OBJECTS = ("hand", "ball")


def line_slope(times: FloatArray, values: FloatArray) -> FloatArray:
    """Slope of the least-squares line through ``values`` against ``times``.

    Parameters
    ----------
    times : ndarray, shape (n,), s, n >= 2, not all equal
    values : ndarray, shape (n, d)

    Returns
    -------
    slope : ndarray, shape (d,), units of ``values`` per s
    """
    centred = times - times.mean()
    return centred @ (values - values.mean(axis=0)) / (centred @ centred)


@dataclass
class Track:
    """The recent measurements of one object, for velocities, and its SNR noise level."""

    window: int
    snr: RunningSnrSigma
    times: deque = field(default_factory=deque)
    points: deque = field(default_factory=deque)

    def add(self, t: float, point: FloatArray) -> FloatArray | None:
        """Append a measured point; return the fitted velocity (m/s) or None for a first one."""
        self.times.append(t)
        self.points.append(point)
        while len(self.times) > self.window:
            self.times.popleft()
            self.points.popleft()
        if len(self.times) < 2:
            return None
        return line_slope(np.array(self.times), np.array(self.points))

    def drop(self) -> None:
        """A dropout: the next measurement starts a new fit."""
        self.times.clear()
        self.points.clear()


class Tracker:
    """Produces timestamped 3-D samples of the hand and the ball at the camera rate.

    Parameters
    ----------
    world : World
        The physics world (read only: poses, and ray tests for occlusion).
    scene : Scene
        Its ``camera`` section sets the camera, mode, noise and latency.
    seed : int
        Seeds the noise (``SeedSequence((seed, 1))``).
    """

    def __init__(self, world: World, scene: Scene, seed: int) -> None:
        self.world = world
        self.scene = scene
        self.seed = seed
        self.config = scene.camera
        self.camera = PinholeCamera(self.config)
        self._noise_rotation = (
            camera_rotation(self.camera.position, self.config.target)
            if self.config.enabled and self.config.noise.model == "depth"
            else None
        )
        self.rng = np.random.default_rng(np.random.SeedSequence((seed, 1)))
        self.bodies = {"hand": world.hand.body, "ball": world.ball.body}
        self.renderer = (
            CameraWorld(world.client_id, list(self.bodies.values()), self.camera)
            if self.config.enabled and self.config.mode == "render"
            else None
        )
        noise = self.config.noise
        self.tracks = {
            name: Track(self.config.velocity_window, RunningSnrSigma(noise.snr_db, noise.power))
            for name in OBJECTS
        }
        self.next_frame = 0
        self.history: deque[dict[str, Any]] = deque(maxlen=HISTORY_SAMPLES)
        self.truth: deque[dict[str, Any]] = deque(maxlen=TRUTH_FRAMES)
        self.last_frame: Frame | None = None
        self._delayed: deque[dict[str, Any]] = deque()
        self._ready: list[dict[str, Any]] = []

    # the service's interface ----------------------------------------------------------
    def after_physics_step(self, t: float, step: int) -> None:
        """Called after every physics step at simulation time ``t`` (s) in control step ``step``.

        Takes a frame when ``t`` has reached the next camera tick, and releases the samples
        whose latency has passed.
        """
        if not self.config.enabled:
            return
        rate = self.config.rate_hz
        if t + _TICK_EPS >= self.next_frame / rate:
            self._delayed.append(self._capture(t, step, self.next_frame))
            # a camera faster than physics takes one frame per step and skips missed ticks
            self.next_frame = math.floor(t * rate + _TICK_EPS) + 1
        latency = self.config.latency
        while self._delayed and self._delayed[0]["time"] + latency <= t + _TICK_EPS:
            sample = self._delayed.popleft()
            sample["available_step"] = step
            self._ready.append(sample)
            self.history.append(sample)

    def take_samples(self) -> list[dict[str, Any]]:
        """Samples reported since the last call, oldest first."""
        ready, self._ready = self._ready, []
        return ready

    # reads for commands -------------------------------------------------------------------
    def samples_since(self, step: int) -> list[dict[str, Any]]:
        """Kept samples reported at control step ``step`` or later, oldest first."""
        return [s for s in self.history if s["available_step"] >= step]

    def image(self) -> tuple[NDArray[np.uint8], FloatArray]:
        """RGB (H, W, 3) uint8 and axial depth (H, W) in m of the full scene, as seen now."""
        return render_scene(self.world.client_id, self.camera)

    def true_points(self) -> dict[str, FloatArray]:
        """True grip point and ball centre now, shape (3,) each, m, world."""
        world = self.world
        return {
            "hand": world.pose(world.hand.handle)[0] - world.hand_offset,
            "ball": world.pose(world.ball.handle)[0],
        }

    # one frame ----------------------------------------------------------------------------
    def _capture(self, t: float, step: int, frame: int) -> dict[str, Any]:
        truth = self.true_points()
        self.truth.append({"frame": frame, "time": t, **{k: v.tolist() for k, v in truth.items()}})
        measured = self.measure(truth)
        sample: dict[str, Any] = {"time": t, "step": step, "frame": frame}
        for name in OBJECTS:
            point = measured[name]
            if point is not None and self._occluded(name, truth[name]):
                point = None
            velocity = None
            track = self.tracks[name]
            if point is None:
                track.drop()
            else:
                point = self._corrupt(track, truth[name], point)
                velocity = track.add(t, point)
            sample[name] = None if point is None else point.tolist()
            sample[f"{name}_velocity"] = None if velocity is None else velocity.tolist()
            sample[f"{name}_valid"] = point is not None
        return sample

    def measure(self, truth: dict[str, FloatArray]) -> dict[str, FloatArray | None]:
        """Noise-free measurements of the hand (grip point) and ball now, m, world; None
        where not seen in view (occlusion by other bodies is not checked here).

        ``truth`` (from :meth:`true_points`) is used by the ``ideal`` mode only.
        """
        return self._render() if self.renderer is not None else self._ideal(truth)

    def _render(self) -> dict[str, FloatArray | None]:
        renderer = self.renderer
        assert renderer is not None, "render mode has a renderer"
        frame = renderer.render()
        self.last_frame = frame
        out: dict[str, FloatArray | None] = {}
        for name, body in self.bodies.items():
            found = detect(frame, renderer.copies[body])
            out[name] = self._deproject(renderer, name, body, found)
        return out

    def _deproject(
        self, renderer: CameraWorld, name: str, body: int, found: Detection | None
    ) -> FloatArray | None:
        if found is None or found.truncated:
            return None
        depth = found.z_min + renderer.support(body, self.camera.axis)
        point = self.camera.deproject(found.u, found.v, depth)
        if name == "hand":
            point = point - self.world.hand_offset
        return point

    def _ideal(self, truth: dict[str, FloatArray]) -> dict[str, FloatArray | None]:
        return {
            name: point.copy() if self.camera.in_view(point) else None
            for name, point in truth.items()
        }

    def _occluded(self, name: str, point: FloatArray) -> bool:
        world = self.world
        centre = point + world.hand_offset if name == "hand" else point
        clearance = self.scene.ball.radius if name == "ball" else 0.0
        return occluded(
            world.client_id,
            self.camera.position,
            centre,
            clearance,
            set(self.bodies.values()),
        )

    def _corrupt(self, track: Track, true: FloatArray, point: FloatArray) -> FloatArray:
        noise = self.config.noise
        if noise.model == "depth":
            return depth_noise_world(
                point,
                self.camera.position,
                self.config.target,
                self.rng,
                noise.sigma0,
                noise.k,
                noise.lateral_k,
                rotation=self._noise_rotation,
            )
        if noise.model == "snr":
            return point + track.snr.update(true) * self.rng.standard_normal(3)
        return point
