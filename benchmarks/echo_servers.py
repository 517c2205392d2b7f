"""Raw echo servers, the floors of ``step_latency.py``: the transport and nothing else.

    python benchmarks/echo_servers.py zenoh tcp/127.0.0.1:PORT
    python benchmarks/echo_servers.py zenoh-polled tcp/127.0.0.1:PORT
    python benchmarks/echo_servers.py http 127.0.0.1:PORT
    python benchmarks/echo_servers.py zmq 127.0.0.1:PORT
    python benchmarks/echo_servers.py zmq-wait 127.0.0.1:PORT SECONDS
    python benchmarks/echo_servers.py zmq-step 127.0.0.1:PORT

``zenoh``: a queryable on ``bench/echo/plain`` whose callback replies with the query's
payload, the plain way. ``zenoh-polled`` (on ``bench/echo/polled``): the scene server's way,
a queryable channel that one thread pulls from, polling without sleeping for 2 ms after each
query and blocking in the channel otherwise.
``http``: an ``async`` FastAPI route returning the request body.
``zmq``: a pyzmq REP socket that decodes each CBOR request and answers CoppeliaSim's
``{"ret": []}`` in CBOR (what ``sim.step`` returns), blocking in ``recv`` between requests.
``zmq-wait``: the same echo, holding each reply back for ``SECONDS`` of busy-waiting (no
work, nothing touched): the wire's cost when a reply takes as long as a step.
``zmq-step``: the same echo running the in-process ``step {n: 1}`` of ``catch_6dof``
(camera off) before each reply, and polling the socket without sleeping for 2 ms after it
as ``catchsim-server`` does: the simplest ZMQ server of the step, with no event loop, no
other transport and no adapter.
"""

from __future__ import annotations

import sys
import threading
import time


def serve_zenoh(endpoint: str, polled: bool) -> None:
    import zenoh

    from catchsim_server.transports.zenoh_config import zenoh_config

    session = zenoh.open(zenoh_config("peer", [endpoint], []))

    def echo(query: zenoh.Query) -> None:
        with query:
            query.reply(query.key_expr, query.payload.to_bytes())

    if not polled:
        session.declare_queryable("bench/echo/plain", echo)
        print("echo ready", flush=True)
        threading.Event().wait()
    queries = session.declare_queryable("bench/echo/polled", zenoh.handlers.FifoChannel(256))
    print("echo ready", flush=True)
    while True:
        echo(queries.recv())
        busy_until = time.monotonic() + 2e-3
        while time.monotonic() < busy_until:
            query = queries.try_recv()
            if query is not None:
                echo(query)
                busy_until = time.monotonic() + 2e-3


def serve_http(address: str) -> None:
    import uvicorn
    from fastapi import FastAPI, Request
    from fastapi.responses import Response

    app = FastAPI()

    @app.post("/echo")
    async def echo(request: Request) -> Response:
        return Response(await request.body(), media_type="application/json")

    host, port = address.rsplit(":", 1)
    config = uvicorn.Config(app, host=host, port=int(port), log_level="warning")
    server = uvicorn.Server(config)

    def announce() -> None:
        while not server.started:
            threading.Event().wait(0.01)
        print("echo ready", flush=True)

    threading.Thread(target=announce, daemon=True).start()
    server.run()


def serve_zmq(address: str, wait: float = 0.0, step: bool = False) -> None:
    import cbor2
    import zmq

    run = None
    if step:
        from catchsim_server.dispatch import run_json
        from catchsim_server.registry import CallMeta, prepare
        from catchsim_server.scene import load_scene
        from catchsim_server.service import Service

        scene = load_scene("catch_6dof")
        camera = scene.camera.model_copy(update={"enabled": False})
        service = Service(scene.model_copy(update={"camera": camera}))
        service.state = "running"

        def run() -> None:
            run_json(service, prepare("step", b'{"n":1}', CallMeta(), None))

    sock = zmq.Context.instance().socket(zmq.REP)
    sock.bind(f"tcp://{address}")
    print("echo ready", flush=True)
    busy_until = 0.0
    while True:
        raw = None
        while raw is None and time.monotonic() < busy_until:
            try:
                raw = sock.recv(zmq.NOBLOCK)
            except zmq.Again:
                pass
        cbor2.loads(sock.recv() if raw is None else raw)
        if wait:
            until = time.perf_counter() + wait
            while time.perf_counter() < until:
                pass
        if run is not None:
            run()
        sock.send(cbor2.dumps({"ret": []}))
        if run is not None:
            busy_until = time.monotonic() + 2e-3


if __name__ == "__main__":
    kind, where = sys.argv[1], sys.argv[2]
    if kind == "http":
        serve_http(where)
    elif kind == "zmq":
        serve_zmq(where)
    elif kind == "zmq-wait":
        serve_zmq(where, wait=float(sys.argv[3]))
    elif kind == "zmq-step":
        serve_zmq(where, step=True)
    else:
        serve_zenoh(where, polled=kind == "zenoh-polled")
