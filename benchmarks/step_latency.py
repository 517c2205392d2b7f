"""Remote ``step`` overhead against the same step in process, and the floors under it.

    python benchmarks/step_latency.py [--steps 2000]

Measured side by side in one run, medians over ``--steps`` calls of ``step {n: 1}`` on
``catch_6dof`` (camera off, synchronous, 100 Hz control = 4 physics steps per call):

* in process: the service's full command path (prepare, validate, handler, JSON) with no
  transport;
* zenoh and HTTP: the same command from another process to ``catchsim-server``, and, for
  context, afterwards and with its own echo and in-process rounds, to a server started with
  ``--busy-poll 0`` (its loop sleeps between calls), so that a second server does not run
  beside the headline figures;
* the in-process step again with a round trip's idling before each call, for context:
  the server's thread waits that long between steps and finds its caches cold;
* the zenoh step to a server started with ``--token`` (sessions authenticate with zenoh's
  usrpwd, its access rules are on, each query carries the token), in rounds interleaved
  with the same step to the server without a token, after the headline rounds;
* raw echoes, each returning a payload the size of a step reply: a zenoh queryable
  replying from its callback (the plain way), one served the server's way (a channel
  pulled by one thread that busy-polls after each query), and an async FastAPI route;
* ZMQ: ``sim.step()`` from the unmodified CoppeliaSim client (``RemoteAPIClient``) to the
  same server, against a raw pyzmq REQ/REP round trip of the same CBOR request and reply;
  for context, the same echo holding its reply back for one in-process step's time
  (busy-waiting, so the wire is measured with a step's pause in it), and the simplest ZMQ
  server of the step (a pyzmq REP loop running the in-process step, busy-polling like the
  server; no event loop, no other transport, no adapter).

Targets: zenoh step <= 1.3 x (raw zenoh queryable echo + in-process step), with the same
ratio against the polled echo printed as a tighter floor; HTTP step <= 1.3 x (FastAPI echo
+ in-process step); ZMQ ``sim.step()`` <= 1.3 x (raw CBOR REQ/REP echo + in-process step);
zenoh step with ``--token`` <= 1.2 x the same without; sim seconds per wall second over
zenoh >= 25, the median of ``--windows`` runs of ``--steps`` consecutive steps (all of them
printed).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cbor2
import httpx
import zmq
from coppeliasim_zmqremoteapi_client import RemoteAPIClient
from machine import cpu_name

from catchsim_client.embedded import EmbeddedServer, free_port
from catchsim_client.wire import ZenohWire
from catchsim_server.dispatch import run_json
from catchsim_server.registry import CallMeta, prepare
from catchsim_server.scene import load_scene
from catchsim_server.service import Service
from catchsim_server.transports.zenoh_config import open_session

HERE = Path(__file__).resolve().parent
IDLE_GAP = 4e-4
"""s of idling before each call of the context row: about one zenoh round trip."""
TOKEN = "benchmark-token"


def timed(fn, n: int, warmup: int = 200, gap: float = 0.0) -> list[float]:
    """Durations (s) of ``n`` calls of ``fn``, with ``gap`` s of idling before each."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(n):
        if gap:
            time.sleep(gap)
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def start_echo(kind: str, where: str, *extra: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, str(HERE / "echo_servers.py"), kind, where, *extra],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline().startswith("echo ready")
    return proc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="calls per figure")
    parser.add_argument(
        "--windows", type=int, default=5, help="runs of --steps steps for the real-time factor"
    )
    parser.add_argument(
        "--rounds",
        type=int,
        default=10,
        help="interleaved rounds, so machine load hits every figure alike",
    )
    args = parser.parse_args()
    per_round = max(1, args.steps // args.rounds)

    scene = load_scene("catch_6dof")
    scene = scene.model_copy(update={"camera": scene.camera.model_copy(update={"enabled": False})})
    local = Service(scene)
    local.state = "running"
    raw_step = b'{"n":1}'

    def local_once() -> bytes:
        return run_json(local, prepare("step", raw_step, CallMeta(), None))[1]

    size = len(local_once())
    payload = json.dumps({"pad": "x" * (size - 11)}).encode()

    zport, hport = free_port(), free_port()
    pport = free_port()
    zecho = start_echo("zenoh", f"tcp/127.0.0.1:{zport}")
    pecho = start_echo("zenoh-polled", f"tcp/127.0.0.1:{pport}")
    hecho = start_echo("http", f"127.0.0.1:{hport}")
    qport, wport, bport = free_port(), free_port(), free_port()
    qecho = start_echo("zmq", f"127.0.0.1:{qport}")
    step_time = statistics.median(timed(local_once, 500))
    wecho = start_echo("zmq-wait", f"127.0.0.1:{wport}", f"{step_time:.9f}")
    bare = start_echo("zmq-step", f"127.0.0.1:{bport}")
    # the ZMQ client has a lease of its own: a short one lapses between the rounds' blocks
    srv = EmbeddedServer(
        "catch_6dof", extra_args=["--camera", "off", "--lease-timeout", "0.005"]
    ).start()
    lazy = EmbeddedServer("catch_6dof", extra_args=["--camera", "off", "--busy-poll", "0"])
    guarded = EmbeddedServer("catch_6dof", token=TOKEN, extra_args=["--camera", "off"])
    times: dict[str, list[float]] = {}

    def rounds(figures: dict[str, Callable[[], object]], idle: bool) -> None:
        for fn in figures.values():
            time.sleep(0.01)  # past the short lease of the previous block's client
            timed(fn, 0, warmup=200)
        for _ in range(args.rounds):
            for key, fn in figures.items():
                # let the previous block's busy-polling end before this one starts
                time.sleep(0.01)
                times.setdefault(key, []).extend(timed(fn, per_round, warmup=10))
            if idle:
                # the server's thread idles between calls for a round trip; caches go cold
                times.setdefault("idle", []).extend(
                    timed(local_once, per_round, warmup=0, gap=IDLE_GAP)
                )

    def http_client(server: EmbeddedServer) -> httpx.Client:
        return httpx.Client(
            base_url=server.http_url,
            trust_env=False,
            headers={"content-type": "application/json", "x-catchsim-client": "bench"},
        )

    try:
        echo_session = open_session("peer", (), [f"tcp/127.0.0.1:{p}" for p in (zport, pport)])
        time.sleep(0.3)
        queriers = [
            echo_session.declare_querier(f"bench/echo/{kind}", timeout=5)
            for kind in ("plain", "polled")
        ]

        def echo_once(querier) -> Callable[[], None]:
            def once() -> None:
                for reply in querier.get(payload=payload):
                    reply.ok.payload.to_bytes()

            return once

        echo_http = httpx.Client(base_url=f"http://127.0.0.1:{hport}", trust_env=False)
        z = ZenohWire([srv.zenoh_endpoint], client_id="bench")
        h = http_client(srv)
        z.call("start", {})

        def hecho_once() -> bytes:
            return echo_http.post("/echo", content=payload).content

        step_request = {"func": "sim.step", "args": [True], "uuid": "bench", "argsL": 1}
        zmq_sockets = []

        def zmq_round_trip(port: int) -> Callable[[], object]:
            sock = zmq.Context.instance().socket(zmq.REQ)
            sock.connect(f"tcp://127.0.0.1:{port}")
            zmq_sockets.append(sock)

            def once() -> object:
                sock.send(cbor2.dumps(step_request))
                return cbor2.loads(sock.recv())

            return once

        coppelia = RemoteAPIClient("127.0.0.1", srv.zmq_port)
        sim = coppelia.require("sim")
        time.sleep(0.01)
        coppelia.setStepping(True)
        time.sleep(0.01)

        rounds(
            {
                "local": local_once,
                "zecho": echo_once(queriers[0]),
                "pecho": echo_once(queriers[1]),
                "hecho": hecho_once,
                "zstep": lambda: z.call("step", {"n": 1}),
                "hstep": lambda: h.post("/v1/step", content=raw_step).content,
                "qecho": zmq_round_trip(qport),
                "qwait": zmq_round_trip(wport),
                "qbare": zmq_round_trip(bport),
                "qstep": sim.step,
            },
            idle=True,
        )
        z.call("stop", {})
        z.call("start", {})
        realtime = []
        for _ in range(args.windows):
            wall = time.perf_counter()
            for _ in range(args.steps):
                z.call("step", {"n": 1})
            realtime.append(args.steps * 0.01 / (time.perf_counter() - wall))
        # the token's cost: a second server, so after the headline rounds, beside the first
        guarded.start()
        zg = ZenohWire([guarded.zenoh_endpoint], client_id="bench", token=TOKEN)
        zg.call("start", {})
        rounds(
            {
                "zstep_open": lambda: z.call("step", {"n": 1}),
                "zstep_token": lambda: zg.call("step", {"n": 1}),
            },
            idle=False,
        )
        for closable in (z, h, zg, *zmq_sockets):
            closable.close()
        del sim, coppelia
        srv.stop()
        guarded.stop()
        lazy.start()
        z0 = ZenohWire([lazy.zenoh_endpoint], client_id="bench")
        h0 = http_client(lazy)
        z0.call("start", {})
        rounds(
            {
                "local0": local_once,
                "hecho0": hecho_once,
                "zstep0": lambda: z0.call("step", {"n": 1}),
                "hstep0": lambda: h0.post("/v1/step", content=raw_step).content,
            },
            idle=False,
        )
        for querier in queriers:
            querier.undeclare()
        for closable in (echo_session, echo_http, z0, h0):
            closable.close()
    finally:
        zecho.terminate()
        pecho.terminate()
        hecho.terminate()
        for echo in (qecho, wecho, bare):
            echo.terminate()
        srv.stop()
        guarded.stop()
        lazy.stop()
        local.close()

    med = {k: statistics.median(v) * 1e6 for k, v in times.items()}
    z_ratio = med["zstep"] / (med["zecho"] + med["local"])
    p_ratio = med["zstep"] / (med["pecho"] + med["local"])
    windows = ", ".join(f"{x:.1f}" for x in realtime)
    h_ratio = med["hstep"] / (med["hecho"] + med["local"])
    q_ratio = med["qstep"] / (med["qecho"] + med["local"])
    rows = [
        ("in-process step (full command path)", f"{med['local']:.0f} us", ""),
        (
            f"  same, after {IDLE_GAP * 1e6:.0f} us idle each (as on the server)",
            f"{med['idle']:.0f} us",
            "context",
        ),
        (f"raw zenoh echo, callback ({size} B)", f"{med['zecho']:.0f} us", "floor"),
        (f"raw zenoh echo, polled channel ({size} B)", f"{med['pecho']:.0f} us", "floor"),
        (f"raw FastAPI echo ({size} B)", f"{med['hecho']:.0f} us", "floor"),
        ("raw pyzmq REQ/REP CBOR echo (sim.step's messages)", f"{med['qecho']:.0f} us", "floor"),
        ("zenoh step round trip", f"{med['zstep']:.0f} us", ""),
        ("HTTP step round trip", f"{med['hstep']:.0f} us", ""),
        (
            f"  same echo, reply held {step_time * 1e6:.0f} us (busy-waiting)",
            f"{med['qwait']:.0f} us",
            "context",
        ),
        ("  pyzmq REP loop running the in-process step", f"{med['qbare']:.0f} us", "context"),
        ("ZMQ sim.step() round trip (CoppeliaSim client)", f"{med['qstep']:.0f} us", ""),
        ("  zenoh step, server with --busy-poll 0", f"{med['zstep0']:.0f} us", "context"),
        ("  HTTP step, server with --busy-poll 0", f"{med['hstep0']:.0f} us", "context"),
        ("zenoh step, server without a token (token rounds)", f"{med['zstep_open']:.0f} us", ""),
        ("zenoh step, server with --token", f"{med['zstep_token']:.0f} us", ""),
        (
            "zenoh step with / without --token",
            f"{med['zstep_token'] / med['zstep_open']:.2f} x",
            "<= 1.2 x",
        ),
        ("zenoh step / (callback echo + in-process)", f"{z_ratio:.2f} x", "<= 1.3 x"),
        ("zenoh step / (polled echo + in-process)", f"{p_ratio:.2f} x", "tighter floor"),
        ("HTTP step / (FastAPI echo + in-process)", f"{h_ratio:.2f} x", "<= 1.3 x"),
        (
            "  same, server with --busy-poll 0",
            f"{med['hstep0'] / (med['hecho0'] + med['local0']):.2f} x",
            "context",
        ),
        ("ZMQ sim.step() / (ZMQ echo + in-process)", f"{q_ratio:.2f} x", "<= 1.3 x"),
        (
            "  held echo / (ZMQ echo + in-process)",
            f"{med['qwait'] / (med['qecho'] + med['local']):.2f} x",
            "context",
        ),
        (
            "  REP step loop / (ZMQ echo + in-process)",
            f"{med['qbare'] / (med['qecho'] + med['local']):.2f} x",
            "context",
        ),
        ("  ZMQ sim.step() / REP step loop", f"{med['qstep'] / med['qbare']:.2f} x", "context"),
        (
            "catch_6dof over zenoh, 100 Hz, no camera",
            f"{statistics.median(realtime):.1f} x real time (windows: {windows})",
            ">= 25 x",
        ),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"CPU: {cpu_name()}, load average {os.getloadavg()[0]:.1f}")
    print(f"| {'figure':<{width}} | measured | target |")
    print(f"|{'-' * (width + 2)}|----------|--------|")
    for name, value, target in rows:
        print(f"| {name:<{width}} | {value} | {target} |")
    print(
        f"\nmedians of {per_round * args.rounds} calls each in {args.rounds} interleaved rounds;"
        f" step reply {size} bytes"
    )


if __name__ == "__main__":
    main()
