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


def _stderr_of_a_ready_server(*args: str, token_env: str | None = None) -> str:
    """Start the server, wait for its ready line, stop it and return what it wrote to stderr
    (``token_env``: the value of CATCHSIM_TOKEN, unset if None)."""
    env = {k: v for k, v in os.environ.items() if k != "CATCHSIM_TOKEN"}
    if token_env is not None:
        env["CATCHSIM_TOKEN"] = token_env
    proc = subprocess.Popen(
        cli("--camera", "off", *args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None and proc.stderr is not None
        while not (line := proc.stdout.readline()).startswith("catchsim-server ready"):
            assert line, f"server exited before it was ready: {proc.stderr.read()}"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0
        return proc.stderr.read()
    finally:
        proc.kill()
        proc.wait()


def _exposing(where: str, port: int) -> list[str]:
    return {
        "http": ["--no-zenoh", "--http", f"0.0.0.0:{port}"],
        "zenoh": ["--no-http", "--listen", f"tcp/0.0.0.0:{port}"],
        "both": ["--http", f"0.0.0.0:{port}", "--listen", f"tcp/0.0.0.0:{free_port()}"],
        "zmq": ["--no-http", "--no-zenoh", "--zmq", f"0.0.0.0:{port}"],
        "loopback": ["--http", f"127.0.0.1:{port}", "--listen", f"tcp/127.0.0.1:{free_port()}"],
    }[where]


@pytest.mark.parametrize(
    ("where", "named"),
    [
        ("http", ["http 0.0.0.0:"]),
        ("zenoh", ["zenoh tcp/0.0.0.0:"]),
        ("both", ["http 0.0.0.0:", "zenoh tcp/0.0.0.0:"]),
        ("zmq", ["zmq 0.0.0.0:"]),
    ],
)
def test_serving_beyond_loopback_without_a_token_is_refused(where: str, named: list[str]) -> None:
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k != "CATCHSIM_TOKEN"}
    done = subprocess.run(
        cli("--camera", "off", *_exposing(where, port)),
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert done.returncode == 2
    assert "ready" not in done.stdout
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("catchsim-server: refusing to serve")
    assert "--allow-unauthenticated" in lines[0] and "--token" in lines[0]
    for address in named:
        assert address in lines[0]
    with socket.socket() as probe:  # nothing was left listening
        assert probe.connect_ex(("127.0.0.1", port)) != 0


@pytest.mark.parametrize(
    ("where", "how", "warned"),
    [
        ("http", "allow", "http 0.0.0.0:"),
        ("zenoh", "allow", "zenoh tcp/0.0.0.0:"),
        ("zmq", "allow", "zmq 0.0.0.0:"),
        ("zenoh", "token", None),
        ("both", "token env", None),
        ("loopback", None, None),
    ],
)
def test_serving_beyond_loopback_needs_a_token_or_the_explicit_flag(
    where: str, how: str | None, warned: str | None
) -> None:
    args = _exposing(where, free_port())
    if how == "allow":
        args.append("--allow-unauthenticated")
    elif how == "token":
        args += ["--token", "secret"]
    stderr = _stderr_of_a_ready_server(*args, token_env="secret" if how == "token env" else None)
    warnings = [line for line in stderr.splitlines() if "warning" in line]
    if warned is None:
        assert warnings == []
    else:
        assert len(warnings) == 1, stderr
        assert warnings[0].startswith("catchsim-server: warning:")
        assert warned in warnings[0] and "no token" in warnings[0]


def test_an_embedded_server_that_cannot_start_raises_with_its_output() -> None:
    from catchsim_client.embedded import EmbeddedServer

    server = EmbeddedServer("no_such_scene")
    with pytest.raises(RuntimeError, match="did not start") as excinfo:
        server.start()
    assert "no_such_scene" in str(excinfo.value)
    assert server.process is None or server.process.poll() is not None


@pytest.mark.parametrize("transport", ["http", "zenoh", "zmq"])
def test_an_embedded_server_retries_on_fresh_ports_when_one_is_taken(transport: str) -> None:
    from catchsim_client.embedded import EmbeddedServer, free_port

    # a port found free can be taken before the server binds it; here it is taken for sure
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        taken = held.getsockname()[1]
        first = [free_port() for _ in range(3)]
        first[("http", "zenoh", "zmq").index(transport)] = taken
        handed = iter([*first, *(free_port() for _ in range(3))])
        server = EmbeddedServer(
            "catch_3r", ports=lambda: next(handed), extra_args=["--camera", "off"]
        )
        try:
            server.start()
            refusals = [line for line in server.output if "Address already in use" in line]
            assert len(refusals) == 1 and str(taken) in refusals[0]
            assert taken not in (server.zmq_port, int(server.http_url.rsplit(":", 1)[1]))
            assert not server.zenoh_endpoint.endswith(f":{taken}")
            wire = ZenohWire([server.zenoh_endpoint], client_id="retried")
            try:
                assert wire.call("get_status", {})["step"] == 0
            finally:
                wire.close()
        finally:
            server.stop()
