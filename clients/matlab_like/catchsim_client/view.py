"""A live view of a scene server in rerun: the arm, the ball and its trail, the tracker.

:class:`RerunView` logs one frame per control step, on the ``step`` timeline (and
``sim_time``, s), to a rerun viewer it spawns or to an ``.rrd`` file:

=========================  ==============================================================
entity                     what
=========================  ==============================================================
``world/arm/links``        link frame origins (points) and the chain through them (line)
``world/arm/catch_zone``   catch-zone centre
``world/ball``             the ball (true position, from ``get_link_poses``)
``world/ball/trail``       its path since the throw started
``world/hand``             the thrower's hand
``world/tracker/ball``     the tracker's valid ball measurements since the throw started
``world/tracker/hand``     the tracker's valid hand measurements since the throw started
``world/prediction``       a client's predicted flight (:meth:`RerunView.log_prediction`)
``world/catch_point``      its chosen catch point
``camera/rgb``             the scene camera's image, every ``camera_every`` steps
``events``                 release, catch and floor events (text)
=========================  ==============================================================

Frames are logged by the caller, one per step reply (:meth:`RerunView.log_step`), so a
recording holds exactly the steps it was given; ``catchsim view --connect`` is such a
caller that follows a server someone else drives.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from catchsim_client.client import Client
from catchsim_client.embedded import free_port
from catchsim_client.images import decode_rgb

BALL_COLOUR = (255, 120, 0)
TRACKER_COLOUR = (0, 160, 255)
ARM_COLOUR = (200, 200, 200)
PREDICTION_COLOUR = (255, 0, 255)


def spawn_viewer(startup_timeout: float = 20.0) -> tuple[subprocess.Popen[bytes], str]:
    """Start a rerun viewer bound to 127.0.0.1 on a free port; returns it and its gRPC URL.

    ``rerun.spawn`` would bind the viewer's server on all interfaces (0.0.0.0:9876), so the
    viewer is started here with ``--bind 127.0.0.1`` instead.
    """
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    port = free_port()
    viewer = subprocess.Popen(
        [exe, "--bind", "127.0.0.1", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + startup_timeout
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            if viewer.poll() is not None or time.monotonic() > deadline:
                viewer.kill()
                raise RuntimeError(
                    "the rerun viewer did not start (it needs a display); record with "
                    "--record FILE.rrd and open the file with `rerun FILE.rrd` elsewhere"
                ) from None
            time.sleep(0.1)
    return viewer, f"rerun+http://127.0.0.1:{port}/proxy"


def blueprint() -> Any:
    """The layout: the 3-D scene large, from beside the arm toward the thrower; the camera
    image and the event log beside it; following the newest step, so a live view keeps up
    and a recording opens where it ends."""
    import rerun.blueprint as rrb

    scene = rrb.Spatial3DView(
        origin="world",
        name="scene",
        eye_controls=rrb.EyeControls3D(
            position=(1.4, -4.6, 2.6), look_target=(1.6, 0.0, 1.0), eye_up=(0.0, 0.0, 1.0)
        ),
    )
    side = rrb.Vertical(
        rrb.Spatial2DView(origin="camera", name="scene camera"),
        rrb.TextLogView(origin="events", name="events"),
        row_shares=[2, 1],
    )
    return rrb.Blueprint(
        rrb.Horizontal(scene, side, column_shares=[3, 1]),
        rrb.TimePanel(timeline="frame"),
        collapse_panels=True,
    )


class RerunView:
    """Stream a scene to rerun, one frame per logged step.

    Parameters
    ----------
    client : Client
        Connected to the server shown (reads only: ``get_link_poses``,
        ``get_camera_image``).
    record : str or Path, optional
        Write the frames to this ``.rrd`` file instead of a viewer.
    spawn : bool
        Start a rerun viewer, bound to 127.0.0.1 (with ``record``: both); it keeps running
        after :meth:`close`, as a viewer window does.
    camera_every : int
        Log the camera image every this many steps (0: never).
    application_id : str
    """

    def __init__(
        self,
        client: Client,
        record: str | Path | None = None,
        spawn: bool = False,
        camera_every: int = 10,
        application_id: str = "catchsim",
    ) -> None:
        import rerun as rr

        if camera_every < 0:
            raise ValueError(f"camera_every: {camera_every} must be >= 0")
        self._rr = rr
        self.client = client
        self.camera_every = camera_every
        if record is None and not spawn:
            raise ValueError("RerunView: give record (an .rrd file), spawn=True or both")
        self.rec = rr.RecordingStream(application_id)
        sinks: list[Any] = []
        if record is not None:
            Path(record).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(record)))
        self.viewer: subprocess.Popen[bytes] | None = None
        if spawn:
            self.viewer, url = spawn_viewer()
            sinks.append(rr.GrpcSink(url))
        self.rec.set_sinks(*sinks)
        self.rec.send_blueprint(blueprint())
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._trail: list[list[float]] = []
        self._seen: dict[str, list[list[float]]] = {"ball": [], "hand": []}
        self._last_step = -1
        self.frames = 0

    def log_step(self, reply: dict[str, Any] | None = None) -> None:
        """Log the scene as it is now, with a step reply's tracker samples and events.

        A server step already logged is not logged again (no frame): a view that follows
        another client's steps can read the poses twice between two of its steps.

        Parameters
        ----------
        reply : dict, optional
            The ``step`` reply that led here (its ``tracker`` and ``events``); without
            one only the poses and the camera are logged.
        """
        rr, rec = self._rr, self.rec
        poses = self.client.link_poses()
        step = int(poses["step"])
        if step == self._last_step:
            return
        rec.set_time("frame", sequence=self.frames)
        rec.set_time("step", sequence=step)
        rec.set_time("sim_time", duration=float(poses["time"]))
        links = np.array([link["position"] for link in poses["links"]])
        rec.log("world/arm/links", rr.Points3D(links, radii=0.02, colors=ARM_COLOUR))
        rec.log("world/arm/chain", rr.LineStrips3D([links], radii=0.012, colors=ARM_COLOUR))
        rec.log("world/arm/catch_zone", rr.Points3D([poses["ee_position"]], radii=0.05))
        rec.log("world/ball", rr.Points3D([poses["ball"]], radii=0.035, colors=BALL_COLOUR))
        rec.log("world/hand", rr.Points3D([poses["hand"]], radii=0.04, colors=(120, 200, 90)))
        if step < self._last_step:  # the server was reset: a new run
            self.new_throw()
        self._last_step = step
        self._trail.append(poses["ball"])
        rec.log("world/ball/trail", rr.LineStrips3D([self._trail], colors=BALL_COLOUR))
        if reply is not None:
            self._log_reply(reply)
        if self.camera_every and step % self.camera_every == 0:
            self._log_camera()
        self.frames += 1

    def _log_reply(self, reply: dict[str, Any]) -> None:
        rr, rec = self._rr, self.rec
        for point in ("ball", "hand"):
            seen = self._seen[point]
            seen.extend(s[point] for s in reply.get("tracker", []) if s.get(f"{point}_valid"))
            rec.log(
                f"world/tracker/{point}",
                rr.Points3D(np.reshape(seen, (-1, 3)), radii=0.02, colors=TRACKER_COLOUR),
            )
        for event in reply.get("events", []):
            rec.log("events", rr.TextLog(f"{event['type']} at {event['time']:.2f} s"))

    def _log_camera(self) -> None:
        try:
            image = self.client.camera_image(depth=False)
        except Exception:  # a scene without a camera: the rest of the view still works
            self.camera_every = 0
            return
        self.rec.log("camera/rgb", self._rr.Image(decode_rgb(image["rgb"])))

    def new_throw(self) -> None:
        """Start a new ball trail and tracker history (call at a throw's start)."""
        self._trail.clear()
        for seen in self._seen.values():
            seen.clear()

    def log_prediction(
        self,
        path: Sequence[Sequence[float]] | NDArray[np.float64],
        catch_point: Sequence[float] | NDArray[np.float64] | None = None,
    ) -> None:
        """Log a client's predicted ball path (m, world) and catch point at the current step."""
        rr, rec = self._rr, self.rec
        rec.log(
            "world/prediction", rr.LineStrips3D([np.asarray(path, float)], colors=(255, 0, 255))
        )
        if catch_point is not None:
            rec.log(
                "world/catch_point",
                rr.Points3D([np.asarray(catch_point, float)], radii=0.05, colors=PREDICTION_COLOUR),
            )

    def close(self) -> None:
        """Flush and close the recording."""
        self.rec.flush()
        self.rec.disconnect()


def follow(
    client: Client,
    view: RerunView,
    steps: int | None = None,
    timeout: float = 10.0,
) -> int:
    """Follow a server that another client drives: log a frame per published step.

    The server publishes its state on ``catchsim/<scene>/state`` every control step; each
    arrival that is newer than the last frame logs one (so frames are dropped, never
    repeated, when the server steps faster than this loop reads).

    Parameters
    ----------
    client : Client
    view : RerunView
    steps : int, optional
        Stop after this many frames (forever if omitted).
    timeout : float, s
        Stop when no state arrives for this long.

    Returns
    -------
    frames : int
    """
    import queue

    states: queue.Queue[dict[str, Any]] = queue.Queue(maxsize=1000)

    def put(state: dict[str, Any]) -> None:
        try:
            states.put_nowait(state)
        except queue.Full:
            pass  # the view is behind: the newest state will be read next

    unsubscribe = client.subscribe_state(put)
    last = -1
    try:
        while steps is None or view.frames < steps:
            try:
                state = states.get(timeout=timeout)
            except queue.Empty:
                break
            while not states.empty():
                state = states.get_nowait()
            if int(state.get("step", -1)) == last:
                continue
            last = int(state.get("step", -1))
            view.log_step(state)
    finally:
        unsubscribe()
    return view.frames


def add_arguments(parser: Any) -> None:
    """Flags of ``catchsim view``."""
    parser.add_argument("--connect", required=True, help="zenoh endpoint of a running server")
    parser.add_argument("--token", default=None, help="the server's token, if it has one")
    parser.add_argument("--record", default=None, help="write the frames to this .rrd file")
    parser.add_argument(
        "--spawn", action="store_true", help="spawn a rerun viewer (the default without --record)"
    )
    parser.add_argument("--steps", type=int, default=None, help="stop after this many frames")
    parser.add_argument(
        "--timeout", type=float, default=10.0, help="stop when the server is idle this long (s)"
    )
    parser.add_argument(
        "--camera-every", type=int, default=10, help="camera image every N steps (0: none)"
    )


def run(args: Any) -> int:
    """``catchsim view``: follow a running server in rerun."""
    with Client.zenoh([args.connect], token=args.token, client_id="viewer") as client:
        view = RerunView(
            client,
            record=args.record,
            spawn=args.spawn or args.record is None,
            camera_every=args.camera_every,
        )
        try:
            frames = follow(client, view, steps=args.steps, timeout=args.timeout)
        finally:
            view.close()
    print(f"{frames} frames" + (f" -> {args.record}" if args.record else ""))
    return 0
