"""``catchsim-server``: serve a scene over zenoh, HTTP and CoppeliaSim's ZMQ remote API.

    catchsim-server --scene catch_6dof --http 127.0.0.1:8000 --listen tcp/127.0.0.1:7447 \
        --zmq 127.0.0.1:23000

Prints one line starting with ``catchsim-server ready`` when every transport serves, and
exits non-zero with a one-line message on a bad scene or a busy port. The token may also
come from the environment variable ``CATCHSIM_TOKEN``. Serving beyond loopback (an HTTP or
ZMQ address or a zenoh listen endpoint that is not 127.0.0.1, ::1 or localhost) without one is
refused unless ``--allow-unauthenticated`` says so, which then prints a one-line warning.
"""

from __future__ import annotations

import argparse
import asyncio
import ipaddress
import math
import os
import signal
import socket
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from catchsim_server.scene import SceneError, load_scene

if TYPE_CHECKING:
    import zenoh
    import zmq

    from catchsim_server.service import Service
    from catchsim_server.service_loop import ServiceLoop

TOKEN_ENV = "CATCHSIM_TOKEN"
ALLOW_OPEN = "--allow-unauthenticated"


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) < 65536:
        raise argparse.ArgumentTypeError(f"'{text}' is not HOST:PORT")
    return host or "127.0.0.1", int(port)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="catchsim-server", description=__doc__.splitlines()[0])
    p.add_argument(
        "--scene",
        default="catch_6dof",
        help="scene NAME (a file in scenes/) or PATH (default: %(default)s)",
    )
    p.add_argument(
        "--http",
        type=_host_port,
        default=("127.0.0.1", 8000),
        metavar="HOST:PORT",
        help="HTTP bind address (default: 127.0.0.1:8000)",
    )
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="zenoh listen endpoint, repeatable (default: tcp/127.0.0.1:7447)",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to, repeatable",
    )
    p.add_argument("--mode", choices=["peer", "client"], default="peer", help="zenoh mode")
    p.add_argument(
        "--multicast-scouting",
        action="store_true",
        help="discover zenoh peers by multicast (off: endpoints are explicit)",
    )
    p.add_argument("--no-http", action="store_true", help="do not serve HTTP")
    p.add_argument("--no-zenoh", action="store_true", help="do not serve zenoh")
    p.add_argument(
        "--zmq",
        type=_host_port,
        default=("127.0.0.1", 23000),
        metavar="HOST:PORT",
        help="CoppeliaSim ZMQ remote API bind address (default: 127.0.0.1:23000)",
    )
    p.add_argument("--no-zmq", action="store_true", help="do not serve the ZMQ remote API")
    p.add_argument(
        "--token",
        default=os.environ.get(TOKEN_ENV),
        help=f"shared token every call must present; zenoh sessions must also authenticate "
        f"with it (user 'catchsim', the token as password) (default: ${TOKEN_ENV})",
    )
    p.add_argument(
        ALLOW_OPEN,
        action="store_true",
        help="serve beyond loopback without a token (refused otherwise): anyone who reaches "
        "the server can then read and drive it",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of throws and noise")
    p.add_argument(
        "--lease-timeout",
        type=_seconds(zero_ok=False),
        default=10.0,
        help="seconds the control lease outlives its holder's last command",
    )
    p.add_argument(
        "--busy-poll",
        type=_seconds(zero_ok=True),
        default=2e-3,
        metavar="SECONDS",
        help="after each call, poll for the next one this long without sleeping: a client "
        "stepping faster than this gets a round trip about a third shorter over HTTP and "
        "half over zenoh, for one core kept busy meanwhile (0: never spin; default: 0.002)",
    )
    p.add_argument(
        "--camera",
        choices=["scene", "off", "ideal", "render"],
        default="scene",
        help="override the scene's tracker camera: off, ideal (truth plus noise, no "
        "rendering) or render (default: as the scene says)",
    )
    p.add_argument(
        "--free-running",
        action="store_true",
        help="start in free-running (real-time) mode instead of synchronous",
    )
    return p


def _seconds(zero_ok: bool) -> Callable[[str], float]:
    """An argparse type for a duration in s: finite, and > 0 (or >= 0 if ``zero_ok``)."""
    bound = ">= 0" if zero_ok else "> 0"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number of seconds, not '{text}'") from None
        if not math.isfinite(value) or value < 0 or (value == 0 and not zero_ok):
            raise argparse.ArgumentTypeError(f"must be a finite number {bound}, not {text}")
        return value

    return parse


def _bind(host: str, port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def _is_loopback(host: str) -> bool:
    """Whether ``host`` (an IP literal, possibly bracketed, or a name) is loopback only."""
    host = host.strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # another host name: it may resolve to any interface


def _zenoh_host(endpoint: str) -> str | None:
    """Host of a zenoh locator ``proto/host:port[#config]``; None if it has no IP host."""
    proto, sep, rest = endpoint.partition("/")
    if not sep or proto not in ("tcp", "udp", "tls", "quic", "ws"):
        return None  # unixsock-stream, serial, ...: not reachable over the network
    host, sep, _ = rest.split("#", 1)[0].split("?", 1)[0].rpartition(":")
    return host if sep else None


def _exposed(args: argparse.Namespace, listen: Sequence[str]) -> list[str]:
    """The addresses this run serves on that are not loopback only."""
    exposed = []
    if not args.no_http and not _is_loopback(args.http[0]):
        exposed.append(f"http {args.http[0]}:{args.http[1]}")
    if not args.no_zmq and not _is_loopback(args.zmq[0]):
        exposed.append(f"zmq {args.zmq[0]}:{args.zmq[1]}")
    if not args.no_zenoh:
        for endpoint in listen:
            host = _zenoh_host(endpoint)
            if host is not None and not _is_loopback(host):
                exposed.append(f"zenoh {endpoint}")
    return exposed


def _fail(message: str) -> int:
    print(f"catchsim-server: {message}", file=sys.stderr, flush=True)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.no_http and args.no_zenoh and args.no_zmq:
        return _fail("--no-http, --no-zenoh and --no-zmq leave nothing to serve")
    if args.token and args.connect and not args.no_zenoh:
        # usrpwd vouches for the session that opens a transport, not the one it opens it to
        return _fail(
            "--connect with a token: zenoh authenticates the peers that connect to the "
            "server, not those it connects to, so its access rules would serve none of "
            "them; have clients connect to its --listen endpoint"
        )
    # the default listen endpoint is loopback, so only explicit ones can expose the server
    exposed = _exposed(args, args.listen or [])
    if exposed and not args.token and not args.allow_unauthenticated:
        return _fail(
            f"refusing to serve {', '.join(exposed)} beyond loopback without a token: set "
            f"--token (or {TOKEN_ENV}), or pass {ALLOW_OPEN} to let anyone who reaches it in"
        )
    try:
        scene = load_scene(args.scene)
    except SceneError as exc:
        return _fail(f"bad scene: {exc}")
    if args.camera != "scene":
        camera = scene.camera.model_copy(
            update={"enabled": False}
            if args.camera == "off"
            else {"enabled": True, "mode": args.camera}
        )
        scene = scene.model_copy(update={"camera": camera})

    sock = None
    if not args.no_http:
        try:
            sock = _bind(*args.http)
        except OSError as exc:
            return _fail(f"cannot bind HTTP to {args.http[0]}:{args.http[1]}: {exc.strerror}")

    zmq_socket = None
    if not args.no_zmq:
        import zmq

        from catchsim_server.transports.zmq import bind as bind_zmq

        try:
            zmq_socket = bind_zmq(*args.zmq)
        except zmq.ZMQError as exc:
            return _fail(f"cannot bind ZMQ to {args.zmq[0]}:{args.zmq[1]}: {exc.strerror}")

    from catchsim_server.service import Service

    try:
        service = Service(scene, seed=args.seed, token=args.token, lease_timeout=args.lease_timeout)
    except ValueError as exc:
        return _fail(f"bad scene: {exc}")
    service.synchronous = not args.free_running

    session = None
    zenoh_desc = "off"
    if not args.no_zenoh:
        import zenoh

        from catchsim_server.transports.zenoh import key_prefix
        from catchsim_server.transports.zenoh_acl import server_access_control
        from catchsim_server.transports.zenoh_config import DEFAULT_LISTEN, open_session

        listen = args.listen or [DEFAULT_LISTEN]
        rules = server_access_control(key_prefix(scene.id)) if args.token else None
        try:
            session = open_session(
                args.mode,
                listen,
                args.connect,
                args.multicast_scouting,
                token=args.token,
                access_control=rules,
            )
        except ValueError as exc:
            service.close()
            return _fail(f"bad --{exc}")
        except zenoh.ZError as exc:
            service.close()
            return _fail(f"cannot open zenoh on {', '.join(listen)}: {exc}")
        zenoh_desc = ",".join(listen)

    if exposed and not args.token:
        print(
            f"catchsim-server: warning: serving {', '.join(exposed)} beyond loopback with no "
            f"token ({ALLOW_OPEN}): anyone who reaches it can drive the simulation",
            file=sys.stderr,
            flush=True,
        )
    ready = f"catchsim-server ready scene={scene.id} zenoh={zenoh_desc}"
    if sock is None:
        ready += " http=off"
    else:
        ready += f" http=http://{args.http[0]}:{args.http[1]}"
    ready += " zmq=off" if zmq_socket is None else f" zmq=tcp://{args.zmq[0]}:{args.zmq[1]}"
    # SIGTERM ends the server like SIGINT: uvicorn shuts down gracefully, then re-raises the
    # signal to this handler, and the finally-blocks close zenoh and physics
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        with asyncio.Runner(loop_factory=_loop_factory()) as aio:
            aio.run(_serve(service, session, sock, args.busy_poll, ready, zmq_socket))
    except KeyboardInterrupt:
        pass
    finally:
        if session is not None:
            session.close()
        service.close()
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _loop_factory() -> Callable[[], asyncio.AbstractEventLoop] | None:
    try:
        import uvloop
    except ImportError:  # uvloop is optional (not on Windows): asyncio's own loop
        return None
    return uvloop.new_event_loop


async def _serve(
    service: Service,
    session: zenoh.Session | None,
    sock: socket.socket | None,
    busy_poll: float,
    ready: str,
    zmq_socket: zmq.Socket | None = None,
) -> None:
    """Serve ``service`` on this event loop until interrupted: zenoh on ``session``, HTTP on
    ``sock``, the ZMQ remote API on ``zmq_socket`` (any may be None)."""
    from catchsim_server.service_loop import ServiceLoop

    runner = ServiceLoop(service, asyncio.get_running_loop(), busy_poll)
    transport = None
    if session is not None:
        from catchsim_server.transports.zenoh import ZenohTransport

        transport = ZenohTransport(runner, session)
    zmq_transport = None
    if zmq_socket is not None:
        from catchsim_server.transports.zmq import ZmqTransport

        zmq_transport = ZmqTransport(runner, zmq_socket)
    try:
        if sock is None:
            stop = asyncio.Event()
            loop = asyncio.get_running_loop()
            # the loop's own handlers: a Python-level one would wait for the idle loop to
            # run Python code again, which without HTTP's timers it never does
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.add_signal_handler(sig, stop.set)
            print(ready, flush=True)
            await stop.wait()
        else:
            await _serve_http(runner, sock, ready)
    finally:
        if zmq_transport is not None:
            zmq_transport.close()
        if transport is not None:
            transport.close()
        runner.close()


async def _serve_http(runner: ServiceLoop, sock: socket.socket, ready: str) -> None:
    import uvicorn

    from catchsim_server.transports.http import create_app

    config = uvicorn.Config(
        create_app(runner), log_level="warning", access_log=False, lifespan="on"
    )
    server = uvicorn.Server(config)

    async def announce() -> None:
        while not server.started and not server.should_exit:
            await asyncio.sleep(0.01)
        if server.started:
            print(ready, flush=True)

    announcing = asyncio.create_task(announce())
    try:
        await server.serve(sockets=[sock])
    finally:
        announcing.cancel()


if __name__ == "__main__":
    sys.exit(main())
