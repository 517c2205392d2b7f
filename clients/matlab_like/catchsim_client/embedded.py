"""An embedded scene server: ``catchsim-server`` as a subprocess on free loopback ports.

Client commands given no server address start one of these and stop it afterwards, so
they need nothing running. Tests use it to talk to the real server over real sockets.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Sequence

READY = "catchsim-server ready"


BIND_ATTEMPTS = 3
"""Starts an :class:`EmbeddedServer` tries before it gives up on finding free ports."""
PORT_TAKEN = "Address already in use"
"""What the server's refusal to start says when a port it was given is taken."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_until_ready(
    cmd: Sequence[str], env: dict[str, str], timeout: float, output: list[str]
) -> subprocess.Popen[str]:
    """Start ``catchsim-server`` by ``cmd`` and wait (up to ``timeout`` s) for its ready line.

    Every line the process prints is appended to ``output``. A process that exits or stays
    silent past ``timeout`` is stopped, and RuntimeError carries its last 20 lines.
    """
    process = subprocess.Popen(
        list(cmd), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
    )
    stdout = process.stdout
    assert stdout is not None, "stdout=PIPE gives the process a readable stdout"
    ready = threading.Event()

    def read() -> None:
        for line in stdout:
            output.append(line.rstrip())
            if line.startswith(READY):
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    left = timeout
    while not ready.wait(0.05):
        if process.poll() is not None or left <= 0:
            stop_process(process)
            raise RuntimeError("catchsim-server did not start:\n" + "\n".join(output[-20:]))
        left -= 0.05
    return process


def stop_process(process: subprocess.Popen[str] | None) -> None:
    """Terminate ``process`` (kill it if it does not exit within 5 s)."""
    if process is not None and process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


class EmbeddedServer:
    """``catchsim-server`` in a subprocess, bound to 127.0.0.1 on free ports.

    Parameters
    ----------
    scene : str
        Scene NAME or PATH.
    seed : int
    token : str, optional
    extra_args : sequence of str
        More ``catchsim-server`` flags.
    startup_timeout : float, s
    ports : callable, optional
        ``ports() -> int``: the next port to try on 127.0.0.1, three per start (HTTP,
        zenoh, ZMQ); by default :func:`free_port`. A port found free can be taken before
        the server binds it (an outgoing connection's ephemeral port, say), so a start the
        server refuses with "Address already in use" is retried on fresh ports, up to
        :data:`BIND_ATTEMPTS` times.

    Attributes
    ----------
    http_url : str
        ``http://127.0.0.1:<port>``.
    zenoh_endpoint : str
        ``tcp/127.0.0.1:<port>``.
    zmq_port : int
        Port of CoppeliaSim's ZMQ remote API on 127.0.0.1 (``RemoteAPIClient("127.0.0.1",
        zmq_port)``).
    """

    def __init__(
        self,
        scene: str = "catch_6dof",
        seed: int = 0,
        token: str | None = None,
        extra_args: Sequence[str] = (),
        startup_timeout: float = 60.0,
        ports: Callable[[], int] = free_port,
    ) -> None:
        self.scene = scene
        self.seed = seed
        self.token = token
        self.extra_args = list(extra_args)
        self.startup_timeout = startup_timeout
        self.ports = ports
        self.process: subprocess.Popen[str] | None = None
        self.output: list[str] = []

    def start(self) -> EmbeddedServer:
        """Start the server and wait for its ready line (on fresh ports while one it was
        given turns out to be taken)."""
        attempt = 1
        while True:
            try:
                self.process = start_until_ready(
                    self._command(), self._env(), self.startup_timeout, self.output
                )
                return self
            except RuntimeError as exc:
                if PORT_TAKEN not in str(exc) or attempt == BIND_ATTEMPTS:
                    raise
                attempt += 1

    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env.pop("CATCHSIM_TOKEN", None)
        return env

    def _command(self) -> list[str]:
        """The server's command line, on three new ports."""
        http_port, zenoh_port, self.zmq_port = self.ports(), self.ports(), self.ports()
        self.http_url = f"http://127.0.0.1:{http_port}"
        self.zenoh_endpoint = f"tcp/127.0.0.1:{zenoh_port}"
        cmd = [
            sys.executable,
            "-m",
            "catchsim_server.cli",
            "--scene",
            self.scene,
            "--http",
            f"127.0.0.1:{http_port}",
            "--listen",
            self.zenoh_endpoint,
            "--zmq",
            f"127.0.0.1:{self.zmq_port}",
            "--seed",
            str(self.seed),
            *self.extra_args,
        ]
        if self.token is not None:
            cmd += ["--token", self.token]
        return cmd

    def stop(self) -> None:
        """Terminate the server (kill it if it does not exit within 5 s)."""
        stop_process(self.process)

    def __enter__(self) -> EmbeddedServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
