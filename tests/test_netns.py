"""Two servers in network namespaces of their own, joined by a zenoh router: two hosts on one
machine. Each server serves loopback only inside its namespace and connects out to the
router over a veth link; a study in the root namespace finds both through the router and
shards its trials over them.

Needs root and ``ip netns``; skipped, saying why, where either is missing.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import zenoh

from catchsim_client.discovery import scene_with_id
from catchsim_client.embedded import EmbeddedServer, free_port, start_until_ready, stop_process

SCENE = "catch_6dof"
PREFIX = "10.213"
"""First octets of the /30 links (private, unlikely to be routed here)."""
TIMING = {"client_step_ms", "step_call_ms"}
"""Wall-clock columns of the per-throw rows: everything else must match."""


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=False)


def _must(*args: str) -> None:
    done = _ip(*args)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")


@dataclass(frozen=True)
class Host:
    """A namespace standing in for a host: its name and the two ends of its link, /30.

    Attributes
    ----------
    netns : str
        ``ip netns`` name.
    router_ip : str
        Root-namespace end of the veth link (where the router listens for this host).
    host_ip : str
        The namespace's end.
    """

    netns: str
    router_ip: str
    host_ip: str


def _free_third_octet() -> int:
    """A third octet whose 10.213.x.0/29 no interface of the root namespace uses."""
    used = _ip("-4", "-o", "addr", "show").stdout
    free = [x for x in range(256) if f" {PREFIX}.{x}." not in used]
    if not free:
        raise RuntimeError(f"every {PREFIX}.x.0/29 is in use")
    return random.choice(free)


@pytest.fixture
def hosts() -> Iterator[tuple[Host, Host]]:
    """Two namespaces with loopback up and a veth link each to the root namespace.

    No default route inside them: a namespace reaches its own loopback and its link's far
    end only, so the other namespace is out of its reach except through the router.
    """
    if os.geteuid() != 0:
        pytest.skip(f"network namespaces need root (uid {os.geteuid()})")
    if shutil.which("ip") is None:
        pytest.skip("iproute2's ip is not installed")
    tag = uuid.uuid4().hex[:6]
    third = _free_third_octet()
    made: list[Host] = []
    links: list[str] = []
    try:
        for k, name in enumerate("ab"):
            netns, link = f"catchsim-{tag}-{name}", f"cs{tag}{name}"
            done = _ip("netns", "add", netns)
            if done.returncode != 0:
                pytest.skip(f"ip netns add is not possible here: {done.stderr.strip()}")
            host = Host(netns, f"{PREFIX}.{third}.{4 * k + 1}", f"{PREFIX}.{third}.{4 * k + 2}")
            made.append(host)
            done = _ip("link", "add", link, "type", "veth", "peer", "name", "eth0", "netns", netns)
            if done.returncode != 0:
                pytest.skip(f"a veth link cannot be made here: {done.stderr.strip()}")
            links.append(link)
            _must("addr", "add", f"{host.router_ip}/30", "dev", link)
            _must("link", "set", link, "up")
            _must("-n", netns, "link", "set", "lo", "up")
            _must("-n", netns, "addr", "add", f"{host.host_ip}/30", "dev", "eth0")
            _must("-n", netns, "link", "set", "eth0", "up")
        yield made[0], made[1]
    finally:
        # deleting a namespace deletes the veth end in it, and with it the pair
        for host in made:
            _ip("netns", "delete", host.netns)
        for link in links:
            if _ip("link", "show", link).returncode == 0:
                _ip("link", "delete", link)


@pytest.fixture
def router(hosts: tuple[Host, Host]) -> Iterator[str]:
    """A zenoh router in the root namespace (the part ``zenohd`` plays between hosts),
    listening on each host's link and on loopback; yields its loopback endpoint."""
    port = free_port()
    listen = [f"tcp/127.0.0.1:{port}", *(f"tcp/{h.router_ip}:{port}" for h in hosts)]
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    yield listen[0]
    session.close()


class NamespacedServer:
    """``catchsim-server`` started with ``ip netns exec`` inside ``host``'s namespace.

    HTTP, ZMQ and the zenoh listener bind the namespace's 127.0.0.1 (the ports are free
    there: the namespace is new); zenoh connects out to the router over the host's link.
    No token: a token-protected server refuses ``--connect``.
    """

    def __init__(self, host: Host, scene: str, router_port: int) -> None:
        self.host = host
        # ports also free in the root namespace a moment ago: a locator of this server
        # that leaks there by gossip finds no one else's server behind it
        self.http_port, zenoh_port, zmq_port = free_port(), free_port(), free_port()
        self.http_url = f"http://127.0.0.1:{self.http_port}"
        self.cmd = [
            *("ip", "netns", "exec", host.netns, sys.executable, "-m", "catchsim_server.cli"),
            *("--scene", scene, "--seed", "0", "--camera", "ideal"),
            *("--http", f"127.0.0.1:{self.http_port}", "--zmq", f"127.0.0.1:{zmq_port}"),
            *("--listen", f"tcp/127.0.0.1:{zenoh_port}"),
            *("--mode", "client", "--connect", f"tcp/{host.router_ip}:{router_port}"),
        ]
        self.output: list[str] = []
        self.process: subprocess.Popen[str] | None = None

    def __enter__(self) -> NamespacedServer:
        env = {k: v for k, v in os.environ.items() if k != "CATCHSIM_TOKEN"}
        try:
            self.process = start_until_ready(self.cmd, env, 60.0, self.output)
        except RuntimeError as exc:
            raise RuntimeError(f"server in {self.host.netns}: {exc}") from None
        return self

    def __exit__(self, *exc: object) -> None:
        stop_process(self.process)

    def in_netns(self, *cmd: str) -> str:
        """Run ``cmd`` in the server's namespace; its stdout."""
        done = subprocess.run(
            ["ip", "netns", "exec", self.host.netns, *cmd],
            capture_output=True,
            text=True,
            check=True,
            timeout=60,
        )
        return done.stdout

    def scene(self) -> str:
        """The server's scene id, asked over its HTTP on the namespace's loopback."""
        script = (
            "import sys; from catchsim_client.client import Client\n"
            "with Client.http(sys.argv[1]) as c: print(c.info()['scene'])"
        )
        return self.in_netns(sys.executable, "-c", script, self.http_url).strip()


def _listening(server: NamespacedServer) -> set[str]:
    """Local addresses of the TCP sockets listening in the server's namespace."""
    lines = server.in_netns("ss", "-Htln").splitlines()
    return {line.split()[3].rsplit(":", 1)[0] for line in lines}


def _peers(server: NamespacedServer) -> set[str]:
    """Remote ends of the established TCP connections in the server's namespace."""
    return {line.split()[4] for line in server.in_netns("ss", "-Htn").splitlines()}


def _counted(opener: Callable[[], Any], ran: list[int]) -> Callable[[], Any]:
    """``opener`` noting in ``ran`` each trial its server finishes."""

    @contextmanager
    def open_worker() -> Iterator[Callable[[Any], Any]]:
        with opener() as run:

            def counted(trial: Any) -> Any:
                result = run(trial)
                ran.append(trial.seed)
                return result

            yield counted

    return open_worker


def test_a_study_shards_over_two_servers_in_their_own_network_namespaces(
    hosts: tuple[Host, Host], router: str, tmp_path: Path
) -> None:
    from catchsim_client.control.strategies import OraclePredictor
    from catchsim_client.discovery import discover_servers
    from catchsim_client.experiments.catch6 import ServerRun, trial_rows, trial_seeds
    from catchsim_client.experiments.catch6_trial import Catch6Trial, Catch6Worker
    from catchsim_client.experiments.shards import ServerSpec, client_opener, gather, open_shards
    from catchsim_server.scene import load_scene

    port = int(router.rsplit(":", 1)[1])
    scenes = [SCENE, str(scene_with_id(SCENE, f"{SCENE}_2", tmp_path))]
    worker = Catch6Worker({"oracle": OraclePredictor()}, load_scene(SCENE))
    trials = [Catch6Trial("oracle", s) for s in trial_seeds(0, 4)]
    with (
        NamespacedServer(hosts[0], scenes[0], port) as a,
        NamespacedServer(hosts[1], scenes[1], port) as b,
    ):
        for server in (a, b):
            # serving loopback only inside its namespace, reached over its link to the router
            assert _listening(server) == {"127.0.0.1"}, server.in_netns("ss", "-Htln")
            assert f"{server.host.router_ip}:{port}" in _peers(server)
        served = [a.scene(), b.scene()]
        found = discover_servers([router])
        args = argparse.Namespace(servers=None, ray=None, discover=router, connect=None)
        with open_shards(args, ServerSpec(SCENE), worker, len(trials), SCENE) as openers:
            assert len(openers) == 2
            # the openers go in the order of the servers found: by scene id
            ran: list[list[int]] = [[], []]
            sharded = gather(trials, [_counted(o, r) for o, r in zip(openers, ran, strict=True)])
    with EmbeddedServer(SCENE, extra_args=["--camera", "ideal"]) as local:
        direct = gather(trials, [client_opener(worker, [local.zenoh_endpoint])])

    assert served == [SCENE, f"{SCENE}_2"]
    assert [s.scene for s in found] == served
    # the server of each namespace ran trials, every trial once
    assert all(ran) and sorted(ran[0] + ran[1]) == sorted(t.seed for t in trials), ran
    assert [log.seed for log in sharded] == [t.seed for t in trials]
    rows = [
        [
            repr({k: v for k, v in r.items() if k not in TIMING})
            for r in trial_rows({"ideal": ServerRun({"oracle": logs}, 1.0, 0.0)})
        ]
        for logs in (sharded, direct)
    ]
    assert rows[0] == rows[1]
