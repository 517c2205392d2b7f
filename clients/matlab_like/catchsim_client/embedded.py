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
from collections.abc import Sequence

READY = "catchsim-server ready"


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
    ) -> None:
        self.scene = scene
        self.seed = seed
        self.token = token
        self.extra_args = list(extra_args)
        self.startup_timeout = startup_timeout
        self.process: subprocess.Popen[str] | None = None
        self.output: list[str] = []

    def start(self) -> EmbeddedServer:
        """Start the server and wait for its ready line."""
        http_port, zenoh_port, self.zmq_port = free_port(), free_port(), free_port()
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
        env = dict(os.environ)
        env.pop("CATCHSIM_TOKEN", None)
        if self.token is not None:
            cmd += ["--token", self.token]
        self.process = start_until_ready(cmd, env, self.startup_timeout, self.output)
        return self

    def stop(self) -> None:
        """Terminate the server (kill it if it does not exit within 5 s)."""
        stop_process(self.process)

    def __enter__(self) -> EmbeddedServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
