"""The server's command line: ready line, bad scenes, busy ports, bad flags, signals."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from catchsim_client.embedded import free_port
from catchsim_client.wire import ZenohWire
from catchsim_server.scene import SceneError, load_scene

CLI = [sys.executable, "-m", "catchsim_server.cli"]


def cli(*args: str) -> list[str]:
    """The server's command line with ``args``, its ZMQ transport on a free port (the
    default, 23000, may be taken by another server on this machine)."""
    return [*CLI, "--zmq", f"127.0.0.1:{free_port()}", *args]


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cli(*args), capture_output=True, text=True, timeout=60)


def test_bad_scene_names_file_field_and_reason(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        (Path(load_scene("catch_6dof").source))
        .read_text()
        .replace("control_dt: 0.01", "control_dt: 0.011")
    )
    with pytest.raises(SceneError) as err:
        load_scene(bad)
    message = str(err.value)
    assert str(bad) in message and "physics" in message and "integer multiple" in message
    done = run_cli(
        "--scene",
        str(bad),
        "--http",
        f"127.0.0.1:{free_port()}",
        "--listen",
        f"tcp/127.0.0.1:{free_port()}",
    )
    assert done.returncode != 0
    assert "bad scene" in done.stderr and "integer multiple" in done.stderr


@pytest.mark.parametrize(
    "text, field",
    [
        (
            "id: x\nrobot: {urdf: a.urdf, joints: [], home: [], end_effector_link: l}\n",
            "robot.joints",
        ),
        ("id: Bad-Id\n", "id"),
        ("- just\n- a list\n", "mapping"),
        ("id: [unclosed\n", "YAML"),
    ],
)
def test_scene_errors(tmp_path: Path, text: str, field: str) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(SceneError, match=field):
        load_scene(path)


def test_unknown_scene_lists_the_shipped_ones() -> None:
    done = run_cli("--scene", "no_such_scene", "--no-zenoh")
    assert done.returncode != 0 and "catch_6dof" in done.stderr


def test_busy_http_port_fails_clearly() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        done = run_cli("--http", f"127.0.0.1:{port}", "--listen", f"tcp/127.0.0.1:{free_port()}")
    assert done.returncode != 0 and "cannot bind HTTP" in done.stderr


def test_busy_zenoh_port_fails_clearly() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        done = run_cli("--no-http", "--listen", f"tcp/127.0.0.1:{port}")
    assert done.returncode != 0 and "cannot open zenoh" in done.stderr


def test_busy_zmq_port_fails_clearly() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        done = run_cli("--no-http", "--no-zenoh", "--zmq", f"127.0.0.1:{port}")
    assert done.returncode != 0 and "cannot bind ZMQ to 127.0.0.1:" in done.stderr


def test_nothing_to_serve_fails_clearly() -> None:
    done = run_cli("--no-http", "--no-zenoh", "--no-zmq")
    assert done.returncode != 0 and "leave nothing to serve" in done.stderr


def test_help_lists_the_contract_flags() -> None:
    done = run_cli("--help")
    for flag in (
        "--scene",
        "--http",
        "--listen",
        "--connect",
        "--mode",
        "--no-http",
        "--no-zenoh",
        "--zmq",
        "--no-zmq",
        "--token",
        "--seed",
    ):
        assert flag in done.stdout


@pytest.mark.parametrize(
    ("flag", "value"),
    [
        ("--busy-poll", "-1"),
        ("--busy-poll", "nan"),
        ("--busy-poll", "soon"),
        ("--lease-timeout", "0"),
        ("--lease-timeout", "-5"),
        ("--lease-timeout", "inf"),
        ("--lease-timeout", "nan"),
    ],
)
def test_bad_durations_fail_clearly(flag: str, value: str) -> None:
    done = run_cli(flag, value, "--no-zenoh")
    assert done.returncode != 0 and f"argument {flag}: must be a" in done.stderr


@pytest.mark.parametrize(
    ("transports", "sig"),
    [
        ("both", signal.SIGINT),
        ("both", signal.SIGTERM),
        ("zenoh only", signal.SIGINT),
        ("zenoh only", signal.SIGTERM),
    ],
)
def test_server_stops_on_a_signal(transports: str, sig: signal.Signals) -> None:
    http = ["--no-http"] if transports == "zenoh only" else ["--http", f"127.0.0.1:{free_port()}"]
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        cli("--camera", "off", "--listen", endpoint, *http),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        while not (line := proc.stdout.readline()).startswith("catchsim-server ready"):
            assert line, "server exited before it was ready"
        wire = ZenohWire([endpoint], client_id="signalled")
        try:
            wire.call("start", {})
            wire.call("step", {"n": 3})
        finally:
            wire.close()
        time.sleep(0.2)  # idle: the loop blocks, which must not hide the signal
        proc.send_signal(sig)
        assert proc.wait(timeout=15) == 0
        assert "Traceback" not in proc.stdout.read()
    finally:
        proc.kill()
        proc.wait()


def _stderr_of_a_ready_server(*args: str) -> str:
    """Start the server, wait for its ready line, stop it and return what it wrote to stderr."""
    env = {k: v for k, v in os.environ.items() if k != "CATCHSIM_TOKEN"}
    proc = subprocess.Popen(
        cli("--camera", "off", *args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        while not (line := proc.stdout.readline()).startswith("catchsim-server ready"):
            assert line, f"server exited before it was ready: {proc.stderr.read()}"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0
        return proc.stderr.read()
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize(
    ("where", "token", "warned"),
    [
        ("http", None, "http 0.0.0.0:"),
        ("zenoh", None, "zenoh tcp/0.0.0.0:"),
        ("zenoh", "secret", None),
        ("zmq", None, "zmq 0.0.0.0:"),
        ("loopback", None, None),
    ],
)
def test_serving_beyond_loopback_without_a_token_warns(
    where: str, token: str | None, warned: str | None
) -> None:
    port = free_port()
    args = {
        "http": ["--no-zenoh", "--http", f"0.0.0.0:{port}"],
        "zenoh": ["--no-http", "--listen", f"tcp/0.0.0.0:{port}"],
        "zmq": ["--no-http", "--no-zenoh", "--zmq", f"0.0.0.0:{port}"],
        "loopback": ["--http", f"127.0.0.1:{port}", "--listen", f"tcp/127.0.0.1:{free_port()}"],
    }[where]
    stderr = _stderr_of_a_ready_server(*args, *(["--token", token] if token else []))
    warnings = [line for line in stderr.splitlines() if "warning" in line]
    if warned is None:
        assert warnings == []
    else:
        assert len(warnings) == 1, stderr
        assert warnings[0].startswith("catchsim-server: warning:")
        assert warned in warnings[0] and "no token" in warnings[0]
