"""``catchsim demo``: launch a ball at the arm and turn the arm to meet it, over zenoh.

Drives the server only through the remote-API functions, the way a dissertation MATLAB
script drove V-REP: handles, synchronous mode, a trigger per 10 ms step, joint targets,
streamed reads. Without ``--connect`` it starts its own server on free loopback ports.

Writes to ``--out``: ``steps.csv`` (one row per 10 ms step: time, ball position, joint 1,
events), ``demo.png`` (ball height and joint 1 against time) and ``summary.md`` (launch and
outcome). ``--video FILE.gif`` adds what a 640x480 observer camera saw (one frame every
``--video-every`` steps, at real-time speed), ``--view`` / ``--record FILE.rrd`` the rerun
view (:mod:`catchsim_client.view`).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
from pathlib import Path
from typing import TypeVar

import numpy as np

from catchsim_client import remote_api as vrep
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.video import ObserverRecorder, write_video


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--connect",
        metavar="ENDPOINT",
        help="zenoh endpoint of a running server (default: start one)",
    )
    parser.add_argument(
        "--token",
        default=os.environ.get("CATCHSIM_TOKEN"),
        help="token of the running server (default: $CATCHSIM_TOKEN)",
    )
    parser.add_argument("--scene", default="catch_6dof", help="scene for the embedded server")
    parser.add_argument("--flight-time", type=float, default=0.8, help="s (default: 0.8)")
    parser.add_argument(
        "--offset",
        type=float,
        default=0.15,
        help="lateral miss of the throw the arm must make up, m (default 0.15)",
    )
    parser.add_argument(
        "--video",
        metavar="FILE",
        help="write what happened, seen by a 640x480 observer camera, to FILE.gif or .mp4",
    )
    parser.add_argument(
        "--video-every", type=int, default=2, help="a video frame every N steps (default 2)"
    )
    parser.add_argument("--view", action="store_true", help="show the run live in rerun")
    parser.add_argument("--record", metavar="FILE.rrd", help="record the run for rerun")


T = TypeVar("T")


def _value(result: tuple[int, T | None], what: str) -> T:
    """The value of a remote-API read, or a RuntimeError naming the read and its code."""
    rc, value = result
    if value is None:
        raise RuntimeError(f"reading {what} failed (remote API return code {rc})")
    return value


def _launch_velocity(start: np.ndarray, target: np.ndarray, t: float, g: float) -> np.ndarray:
    """Velocity that carries a drag-free ball from ``start`` to ``target`` in ``t`` s."""
    return (target - start) / t + np.array([0.0, 0.0, g * t / 2.0])


def run(args: argparse.Namespace) -> int:
    server = None
    endpoint = args.connect
    if endpoint is None:
        server = EmbeddedServer(args.scene, seed=args.seed).start()
        endpoint = server.zenoh_endpoint
        print(f"started an embedded server: zenoh {endpoint}, http {server.http_url}")
    try:
        return _demo(endpoint, args)
    finally:
        if server is not None:
            server.stop()


def _demo(endpoint: str, args: argparse.Namespace) -> int:
    cid = vrep.simxStart(endpoint, 0, True, True, 5000, 5, token=args.token)
    if cid == -1:
        print(f"no catchsim server answered at {endpoint}")
        return 1
    try:
        blocking = vrep.simx_opmode_blocking
        _, ball = vrep.simxGetObjectHandle(cid, "ball", blocking)
        _, ee = vrep.simxGetObjectHandle(cid, "end_effector", blocking)
        _, joint1 = vrep.simxGetObjectHandle(cid, "joint1", blocking)
        vrep.simxSynchronous(cid, True)
        vrep.simxStartSimulation(cid, blocking)
        ee_pos = np.array(
            _value(vrep.simxGetObjectPosition(cid, ee, -1, blocking), "the end effector")
        )
        q1 = _value(vrep.simxGetJointPosition(cid, joint1, blocking), "joint1")
        g = 9.810665
        # aim the ball beside the flange; the arm has to swing joint1 to meet it
        target = ee_pos + np.array([0.05, args.offset, 0.0])
        start = np.array([3.5, 0.0, 1.6])
        v0 = _launch_velocity(start, target, args.flight_time, g)
        vrep.simxSetObjectPosition(cid, ball, -1, start.tolist(), blocking)
        info = vrep._connections[cid].client.call(
            "set_object_velocity", handle=ball, linear=v0.tolist()
        )
        print(
            f"ball launched from {start.round(2).tolist()} at "
            f"{np.linalg.norm(info['linear']):.2f} m/s toward {target.round(3).tolist()}"
        )
        heading = math.atan2(target[1], target[0])
        vrep.simxGetObjectPosition(cid, ball, -1, vrep.simx_opmode_streaming)
        print(f"{'t (s)':>6} {'ball x':>7} {'ball y':>7} {'ball z':>7} {'joint1':>7}  events")
        outcome = "in flight"
        rows: list[tuple[float, float, float, float, float, str]] = []
        client = vrep._connections[cid].client
        recorder = None if args.video is None else ObserverRecorder(client)
        view = None
        if args.view or args.record:
            from catchsim_client.view import RerunView

            view = RerunView(client, record=args.record, spawn=args.view)
        for k in range(int(args.flight_time / 0.01) + 40):
            vrep.simxSetJointTargetPosition(cid, joint1, q1 + heading, vrep.simx_opmode_oneshot)
            vrep.simxSynchronousTrigger(cid)
            obs = vrep.simxGetLastObservation(cid)
            if obs is None:
                raise RuntimeError("the synchronous trigger left no step observation")
            p = _value(
                vrep.simxGetObjectPosition(cid, ball, -1, vrep.simx_opmode_buffer), "the ball"
            )
            q = _value(vrep.simxGetJointPosition(cid, joint1, blocking), "joint1")
            events = ", ".join(
                f"{e['type']} at {e['distance'] * 100:.1f} cm" for e in obs["events"]
            )
            rows.append((obs["time"], p[0], p[1], p[2], q, events))
            if recorder is not None and k % max(1, args.video_every) == 0:
                recorder.capture()
            if view is not None:
                view.log_step(obs)
            if k % 5 == 0 or events:
                print(f"{obs['time']:6.2f} {p[0]:7.3f} {p[1]:7.3f} {p[2]:7.3f} {q:7.3f}  {events}")
            if any(e["type"] in ("catch", "floor") for e in obs["events"]):
                outcome = next(e["type"] for e in obs["events"] if e["type"] in ("catch", "floor"))
                break
        print(f"outcome: {'caught' if outcome == 'catch' else outcome}")
        written = _write_outputs(Path(args.out), rows, start, v0, target, outcome)
        if recorder is not None:
            fps = 1.0 / (0.01 * max(1, args.video_every))
            written.append(write_video(recorder.frames, args.video, fps))
        if view is not None:
            view.close()
            if args.record:
                written.append(Path(args.record))
        print(f"wrote {', '.join(str(path) for path in written)}")
        vrep.simxStopSimulation(cid, blocking)
        return 0
    finally:
        vrep.simxFinish(cid)


def _write_outputs(
    out: Path,
    rows: list[tuple[float, float, float, float, float, str]],
    start: np.ndarray,
    v0: np.ndarray,
    target: np.ndarray,
    outcome: str,
) -> list[Path]:
    """Write the step log, a plot and a summary to ``out``.

    ``rows`` holds per step: time (s), ball x, y, z (m), joint 1 (rad), events (text);
    ``start``, ``target`` (m) and ``v0`` (m/s) are the launch, shape (3,) each.
    """
    from matplotlib.figure import Figure

    out.mkdir(parents=True, exist_ok=True)
    steps = out / "steps.csv"
    with steps.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["time_s", "ball_x_m", "ball_y_m", "ball_z_m", "joint1_rad", "events"])
        writer.writerows(rows)
    t, _, _, z, q, _ = zip(*rows, strict=True)
    fig = Figure(figsize=(6.0, 3.6))
    ax = fig.subplots()
    ax.plot(t, z, label="ball z (m)")
    ax.plot(t, q, label="joint 1 (rad)")
    ax.set_xlabel("time (s)")
    ax.legend()
    fig.tight_layout()
    plot = out / "demo.png"
    fig.savefig(plot, dpi=100)
    summary = out / "summary.md"
    summary.write_text(
        "# catchsim demo\n\n"
        f"- launch: from {start.round(3).tolist()} m at {v0.round(3).tolist()} m/s "
        f"({np.linalg.norm(v0):.2f} m/s) toward {target.round(3).tolist()} m\n"
        f"- steps: {len(rows)} of 10 ms, last at {rows[-1][0]:.2f} s\n"
        f"- outcome: {'caught' if outcome == 'catch' else outcome}"
        + (f" ({rows[-1][5]})" if rows[-1][5] else "")
        + "\n"
    )
    return [steps, plot, summary]
