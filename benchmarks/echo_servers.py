"""Raw echo servers, the floors of ``step_latency.py``: the transport and nothing else.

    python benchmarks/echo_servers.py zenoh tcp/127.0.0.1:PORT
    python benchmarks/echo_servers.py http 127.0.0.1:PORT

The zenoh echo hands each query to a worker thread and replies from there, as the scene
server does; the HTTP echo is an ``async`` FastAPI route returning the request body.
"""

from __future__ import annotations

import queue
import sys
import threading


def serve_zenoh(endpoint: str) -> None:
    import zenoh

    from catchsim_server.transports.zenoh_config import zenoh_config

    session = zenoh.open(zenoh_config("peer", [endpoint], []))
    jobs: queue.SimpleQueue = queue.SimpleQueue()

    def worker() -> None:
        while True:
            jobs.get()()

    def on_query(query: zenoh.Query) -> None:
        def job() -> None:
            query.reply("bench/echo", query.payload.to_bytes())
            query.drop()

        jobs.put(job)

    threading.Thread(target=worker, daemon=True).start()
    session.declare_queryable("bench/echo", on_query)
    print("echo ready", flush=True)
    threading.Event().wait()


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


if __name__ == "__main__":
    kind, where = sys.argv[1], sys.argv[2]
    serve_zenoh(where) if kind == "zenoh" else serve_http(where)
