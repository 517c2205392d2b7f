"""Tracker costs: render + detect ms per frame, and simulated seconds per wall second.

Prints a table: TinyRenderer frames of the camera world (ball and hand) with segmentation
detection at 160x120, 320x240 and 640x480, next to a frame of the full scene (what
``get_camera_image`` draws); then ``catch_6dof`` run synchronously in process over seeded
throws with the camera at 30 Hz and 160x120 in render mode, in ideal mode and with no camera,
against the target of 3 x real time.

Usage: ``python benchmarks/tracker.py [--frames N] [--seconds S]``
"""

from __future__ import annotations

import argparse
import time

from catchsim_server.scene import Scene, load_scene
from catchsim_server.service import Service
from catchsim_server.tracker.render import detect, render_scene

TARGET_REAL_TIME = 3.0
RESOLUTIONS = ((160, 120), (320, 240), (640, 480))


def _scene(**camera) -> Scene:
    scene = load_scene("catch_6dof")
    return scene.model_copy(update={"camera": scene.camera.model_copy(update=camera)})


def frame_costs(width: int, height: int, frames: int) -> tuple[float, float]:
    """ms per frame: camera world render + detect of both bodies, and a full-scene render."""
    service = Service(_scene(width=width, height=height))
    renderer = service.tracker.renderer
    start = time.perf_counter()
    for _ in range(frames):
        frame = renderer.render()
        for copy in renderer.copies.values():
            detect(frame, copy)
    light = (time.perf_counter() - start) / frames * 1e3
    start = time.perf_counter()
    for _ in range(max(1, frames // 4)):
        render_scene(service.world.client_id, service.tracker.camera)
    full = (time.perf_counter() - start) / max(1, frames // 4) * 1e3
    service.close()
    return light, full


def real_time_factor(scene: Scene, seconds: float) -> float:
    """Simulated seconds per wall second over back-to-back seeded throws."""
    service = Service(scene, seed=1)
    service.start()
    steps = int(round(seconds / scene.physics.control_dt))
    start = time.perf_counter()
    done = 0
    while done < steps:
        if service.task.phase not in ("phase_a", "flight"):
            service.task.start_throw(service.task.next_seeded_throw(), service.time)
        service.advance(10)
        done += 10
    wall = time.perf_counter() - start
    service.close()
    return done * scene.physics.control_dt / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated s per run")
    args = parser.parse_args()
    print("render + detect per frame (TinyRenderer)")
    print(f"{'resolution':>12} {'camera world ms':>16} {'full scene ms':>14}")
    for width, height in RESOLUTIONS:
        light, full = frame_costs(width, height, args.frames)
        print(f"{f'{width}x{height}':>12} {light:16.2f} {full:14.2f}")
    print()
    print(f"catch_6dof, synchronous, in process, {args.seconds:g} simulated s")
    print(f"{'camera':>28} {'sim s / wall s':>15} {'target':>8} {'ok':>4}")
    runs = {
        "render 160x120 @ 30 Hz": _scene(),
        "ideal @ 30 Hz": _scene(mode="ideal"),
        "none": _scene(enabled=False),
    }
    for name, scene in runs.items():
        factor = real_time_factor(scene, args.seconds)
        ok = "yes" if factor >= TARGET_REAL_TIME else "NO"
        print(f"{name:>28} {factor:15.1f} {f'>= {TARGET_REAL_TIME:g}':>8} {ok:>4}")


if __name__ == "__main__":
    main()
