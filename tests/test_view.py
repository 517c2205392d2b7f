"""The rerun view: a recording read back with rerun's own reader."""

from __future__ import annotations

import threading
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import pytest

rr_chunk = pytest.importorskip("rerun.chunk")

from catchsim_client.client import Client  # noqa: E402
from catchsim_client.embedded import EmbeddedServer  # noqa: E402
from catchsim_client.view import RerunView, follow  # noqa: E402

CAUGHT_SEED = 600_000
"""A throw through the arm's reach (the catch6 tests' seed)."""


@pytest.fixture(scope="module")
def viewed() -> Iterator[EmbeddedServer]:
    with EmbeddedServer("catch_6dof", seed=4) as srv:
        yield srv


def steps_per_entity(path: Path) -> dict[str, set[int]]:
    """Entity path -> the ``step`` values it has data at, from the .rrd file."""
    seen: dict[str, set[int]] = defaultdict(set)
    for chunk in rr_chunk.RrdReader(path).stream():
        if chunk.is_static or "step" not in chunk.timeline_names:
            continue
        column = chunk.to_record_batch().column("step").to_pylist()
        seen[chunk.entity_path].update(int(v) for v in column)
    return seen


def test_recording_holds_the_entities_and_a_frame_per_step(
    viewed: EmbeddedServer, tmp_path: Path
) -> None:
    path = tmp_path / "throw.rrd"
    with Client.zenoh([viewed.zenoh_endpoint], client_id="driver") as c:
        view = RerunView(c, record=path, camera_every=10)
        c.reset(seed=4)
        c.start()
        c.step(n=5)
        c.throw()
        view.new_throw()
        n = 60
        for _ in range(n):
            view.log_step(c.step(n=1))
        view.log_prediction([[3.0, 0.0, 1.5], [1.0, 0.0, 1.4], [0.4, 0.0, 1.2]], [0.4, 0.0, 1.2])
        view.close()
        c.stop()
    seen = steps_per_entity(path)
    steps = set(range(6, 6 + n))
    for entity in (
        "/world/arm/links",
        "/world/arm/chain",
        "/world/arm/catch_zone",
        "/world/ball",
        "/world/ball/trail",
        "/world/hand",
        "/world/tracker/ball",
        "/world/tracker/hand",
    ):
        assert seen[entity] == steps, entity
    assert seen["/camera/rgb"] == {s for s in steps if s % 10 == 0}
    assert seen["/world/prediction"] == {6 + n - 1}
    assert seen["/world/catch_point"] == {6 + n - 1}


def test_follow_records_a_server_driven_by_another_client(
    viewed: EmbeddedServer, tmp_path: Path
) -> None:
    path = tmp_path / "follow.rrd"
    with Client.zenoh([viewed.zenoh_endpoint], client_id="watcher") as watcher:
        view = RerunView(watcher, record=path, camera_every=0)
        frames: list[int] = []
        thread = threading.Thread(
            target=lambda: frames.append(follow(watcher, view, steps=20, timeout=20.0))
        )
        thread.start()
        with Client.zenoh([viewed.zenoh_endpoint], client_id="driver") as driver:
            driver.reset(seed=5)
            driver.start()
            for _ in range(2000):
                driver.step(n=1)
                if not thread.is_alive():
                    break
        thread.join(30)
        view.close()
    assert frames == [20]
    seen = steps_per_entity(path)
    assert len(seen["/world/ball"]) == 20


def test_catchsim_view_command_records(viewed: EmbeddedServer, tmp_path: Path) -> None:
    import subprocess
    import sys

    path = tmp_path / "cli.rrd"
    cmd = [sys.executable, "-m", "catchsim_client.cli", "view", "--connect"]
    cmd += [viewed.zenoh_endpoint, "--record", str(path), "--steps", "10", "--timeout", "30"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with Client.zenoh([viewed.zenoh_endpoint], client_id="driver-cli") as driver:
            driver.reset(seed=6)
            driver.start()
            for _ in range(20000):
                driver.step(n=1)
                if proc.poll() is not None:
                    break
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert f"10 frames -> {path}" in out
    assert len(steps_per_entity(path)["/world/arm/links"]) == 10


def test_demo_writes_a_video_and_a_recording(viewed: EmbeddedServer, tmp_path: Path) -> None:
    import csv

    from PIL import Image

    from catchsim_client.cli import main as catchsim_main

    out = tmp_path / "demo"
    video, rrd = out / "demo.gif", out / "demo.rrd"
    argv = ["demo", "--connect", viewed.zenoh_endpoint, "--out", str(out)]
    argv += ["--video", str(video), "--video-every", "3", "--record", str(rrd)]
    assert catchsim_main(argv) == 0
    with (out / "steps.csv").open() as f:
        steps = len(list(csv.DictReader(f)))
    with Image.open(video) as gif:
        assert gif.size == (640, 480)
        assert gif.n_frames == (steps + 2) // 3
    assert len(steps_per_entity(rrd)["/world/ball"]) == steps


def test_video_refuses_other_formats(tmp_path: Path) -> None:
    import numpy as np

    from catchsim_client.video import write_video

    frame = np.zeros((12, 16, 3), np.uint8)
    with pytest.raises(ValueError, match="not .gif or .mp4"):
        write_video([frame], tmp_path / "x.avi", 10.0)
    with pytest.raises(ValueError, match="no frames"):
        write_video([], tmp_path / "x.gif", 10.0)


def test_a_catch6_trial_logs_every_step_and_every_plan(tmp_path: Path) -> None:
    from catchsim_client.control.catch6 import (
        Catch6Controller,
        demonstration_dmp,
        xarm6_region,
    )
    from catchsim_client.control.strategies import ClassicalStrategy
    from catchsim_client.experiments.catch6 import idle_steps
    from catchsim_client.experiments.catch6_trial import run_catch6_trial, server_reach
    from catchsim_client.experiments.server_trial import ReleaseDetector
    from catchsim_server.scene import load_scene

    scene = load_scene("catch_6dof")
    path = tmp_path / "trial.rrd"
    with (
        EmbeddedServer("catch_6dof", seed=0, extra_args=["--camera", "ideal"]) as srv,
        Client.zenoh([srv.zenoh_endpoint]) as client,
    ):
        info = client.info()
        reach, calls = server_reach(client)
        qdot_max = info["joint_max_velocity"]
        controller = Catch6Controller(
            demonstration_dmp(n_dims=len(qdot_max)),
            reach,
            qdot_max,
            xarm6_region(scene.robot.base_position),
            info["control_dt"],
        )
        view = RerunView(client, record=path, camera_every=0)
        log = run_catch6_trial(
            client,
            ClassicalStrategy(5),
            controller,
            CAUGHT_SEED,
            idle_steps(scene),
            ReleaseDetector(min_samples=5),
            calls,
            view,
        )
        view.close()
        client.stop()
    seen = steps_per_entity(path)
    assert len(seen["/world/arm/links"]) == len(log.wire_step_s) > 50
    assert len(log.plan_t) > 3
    assert len(seen["/world/prediction"]) == len(seen["/world/catch_point"]) == len(log.plan_t)
