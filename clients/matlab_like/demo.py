"""``catchsim demo``: launch a ball at the arm and turn the arm to meet it, over zenoh.

Drives the server only through the remote-API functions, the way a dissertation MATLAB
script drove V-REP: handles, synchronous mode, a trigger per 10 ms step, joint targets,
streamed reads. Without ``--connect`` it starts its own server on free loopback ports.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from catchsim_client import remote_api as vrep
from catchsim_client.embedded import EmbeddedServer


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--connect",
        metavar="ENDPOINT",
        help="zenoh endpoint of a running server (default: start one)",
    )
    parser.add_argument("--scene", default="catch_6dof", help="scene for the embedded server")
    parser.add_argument("--flight-time", type=float, default=0.8, help="s (default: 0.8)")
    parser.add_argument(
        "--offset",
        type=float,
        default=0.15,
        help="lateral miss of the throw the arm must make up, m (default 0.15)",
    )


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
    cid = vrep.simxStart(endpoint, 0, True, True, 5000, 5)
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
        _, ee_pos = vrep.simxGetObjectPosition(cid, ee, -1, blocking)
        _, q1 = vrep.simxGetJointPosition(cid, joint1, blocking)
        ee_pos = np.array(ee_pos)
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
        for k in range(int(args.flight_time / 0.01) + 40):
            vrep.simxSetJointTargetPosition(cid, joint1, q1 + heading, vrep.simx_opmode_oneshot)
            vrep.simxSynchronousTrigger(cid)
            obs = vrep.simxGetLastObservation(cid)
            _, p = vrep.simxGetObjectPosition(cid, ball, -1, vrep.simx_opmode_buffer)
            _, q = vrep.simxGetJointPosition(cid, joint1, blocking)
            events = ", ".join(
                f"{e['type']} at {e['distance'] * 100:.1f} cm" for e in obs["events"]
            )
            if k % 5 == 0 or events:
                print(f"{obs['time']:6.2f} {p[0]:7.3f} {p[1]:7.3f} {p[2]:7.3f} {q:7.3f}  {events}")
            if any(e["type"] in ("catch", "floor") for e in obs["events"]):
                outcome = next(e["type"] for e in obs["events"] if e["type"] in ("catch", "floor"))
                break
        print(f"outcome: {'caught' if outcome == 'catch' else outcome}")
        vrep.simxStopSimulation(cid, blocking)
        return 0
    finally:
        vrep.simxFinish(cid)
