"""A study's independent trials sharded over several scene servers, gathered in order.

Every trial of the server studies starts with ``reset {seed}``, which rebuilds the world
and reseeds the throws and the tracker noise, so a trial's result depends on its seed and
method only, not on the server it runs on or the trials that ran there before. The
trials can thus go to any number of servers: :func:`gather` hands them out one at a
time to one worker per server (a thread that owns one client of that server) and puts
the results back in the order of the trials, so the study's files are the same whatever
the sharding.

A worker whose server is lost (its process ended, or the wire reports the server
``unavailable``) gives its unfinished trial back and retires; another worker runs it.
A trial that fails for any other reason stops the study with that error: rerunning it
elsewhere would fail the same way.

Where the servers come from (:func:`open_shards`): ``--servers N`` embedded servers on
this machine (default: the number of cores, at most one per trial), ``--ray ADDRESS``
Ray actors that each own an embedded server (:mod:`.ray_shards`), or ``--discover
ENDPOINT`` every server whose liveliness token a zenoh session at ``ENDPOINT`` sees
(:mod:`.discovery`).
"""

from __future__ import annotations

import argparse
import logging
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import AbstractContextManager, ExitStack, contextmanager
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.wire import RemoteError

T = TypeVar("T")
R = TypeVar("R")

_log = logging.getLogger(__name__)

RunTrial = Callable[[T], R]
"""Runs one trial on the worker's server and returns its result."""
TrialWorker = Callable[[Client], AbstractContextManager[RunTrial[T, R]]]
"""Given a connected client, a context that sets the study up on it (synchronous mode,
the controller's parts) and yields its :data:`RunTrial`. Must pickle for Ray: a module-level
class or function, with picklable fields."""
Opener = Callable[[], AbstractContextManager[RunTrial[T, R]]]
"""Opens one worker: connects to its server and yields its :data:`RunTrial`, which raises
:class:`ServerLost` once the server is gone."""


class ServerLost(Exception):
    """A worker's server stopped answering; the trial it was running goes back to the queue."""


class AllServersLost(RuntimeError):
    """Every worker's server was lost with trials still unfinished."""


def is_unavailable(exc: BaseException) -> bool:
    """Whether ``exc`` says the server cannot be reached (as opposed to a refused call)."""
    return isinstance(exc, RemoteError) and exc.code == "unavailable"


@dataclass
class _Queue(Generic[T]):
    """Trials waiting for a worker, and how many are running (under one condition)."""

    waiting: list[tuple[int, T]]
    running: int = 0
    failed: BaseException | None = None
    cond: threading.Condition = field(default_factory=threading.Condition)

    def take(self) -> tuple[int, T] | None:
        """The next trial, waiting while a running one might still come back; None: done."""
        with self.cond:
            while not self.waiting and self.running and self.failed is None:
                self.cond.wait()
            if not self.waiting or self.failed is not None:
                return None
            self.running += 1
            return self.waiting.pop(0)

    def finish(self, give_back: tuple[int, T] | None = None) -> None:
        with self.cond:
            self.running -= 1
            if give_back is not None:
                self.waiting.insert(0, give_back)
            self.cond.notify_all()

    def fail(self, exc: BaseException) -> None:
        with self.cond:
            if self.failed is None:
                self.failed = exc
            self.cond.notify_all()


def gather(
    trials: Sequence[T],
    openers: Sequence[Opener[T, R]],
    on_result: Callable[[int, R], object] | None = None,
) -> list[R]:
    """Run ``trials`` over the workers of ``openers``; results in the order of ``trials``.

    Parameters
    ----------
    trials : sequence
        The trials' descriptions, each run once by ``RunTrial(trial)``.
    openers : sequence of Opener
        One per server.
    on_result : callable, optional
        Called with ``(index, result)`` as each trial ends (from the worker's thread,
        one call at a time), e.g. to advance a progress bar.

    Returns
    -------
    list
        ``results[i]`` is the result of ``trials[i]``.

    Raises
    ------
    AllServersLost
        Every server was lost before the trials were done.
    Exception
        The first error of a trial that failed on a server that was still there.
    """
    if not openers:
        raise ValueError("openers: at least one server is needed")
    queue: _Queue[T] = _Queue(list(enumerate(trials)))
    results: dict[int, R] = {}
    lost: list[str] = []
    lock = threading.Lock()

    def work(opener: Opener[T, R]) -> None:
        taken: tuple[int, T] | None = None
        try:
            with opener() as run_trial:
                while (taken := queue.take()) is not None:
                    result = run_trial(taken[1])
                    with lock:
                        if taken[0] in results:
                            raise RuntimeError(f"trial {taken[0]} ran twice")
                        results[taken[0]] = result
                        if on_result is not None:
                            on_result(taken[0], result)
                    queue.finish()
                    taken = None
        except ServerLost as exc:
            _log.warning("a server was lost (%s); its trial goes to the others", exc)
            with lock:
                lost.append(str(exc))
            if taken is not None:
                queue.finish(give_back=taken)
        except BaseException as exc:
            queue.fail(exc)
            if taken is not None:
                queue.finish()
            raise

    with ThreadPoolExecutor(len(openers), thread_name_prefix="catchsim-shard") as pool:
        futures = [pool.submit(work, opener) for opener in openers]
        errors = [f.exception() for f in futures]
    for error in errors:
        if error is not None:
            raise error
    if len(results) < len(trials):
        raise AllServersLost(
            f"{len(trials) - len(results)} of {len(trials)} trials unfinished: every server "
            f"was lost ({'; '.join(lost)})"
        )
    return [results[i] for i in range(len(trials))]


def client_opener(
    worker: TrialWorker[T, R],
    connect: Sequence[str],
    scene: str | None = None,
    alive: Callable[[], bool] = lambda: True,
    token: str | None = None,
) -> Opener[T, R]:
    """An :data:`Opener` for the server at ``connect`` (zenoh endpoints).

    Parameters
    ----------
    worker : TrialWorker
    connect : sequence of str
        zenoh endpoints that reach the server (its own, or a router's).
    scene : str, optional
        Its scene id (addresses that server alone on a shared zenoh network).
    alive : callable
        False once the server is known to be gone (an embedded server's process ended).
    token : str, optional
        The server's token.
    """

    @contextmanager
    def open_worker() -> Iterator[RunTrial[T, R]]:
        try:
            with Client.zenoh(list(connect), scene=scene, token=token) as client:
                with worker(client) as run_trial:

                    def run(trial: T) -> R:
                        try:
                            return run_trial(trial)
                        except Exception as exc:
                            if is_unavailable(exc) or not alive():
                                raise ServerLost(f"{', '.join(connect)}: {exc}") from exc
                            raise

                    yield run
        except ServerLost:
            raise
        except Exception as exc:
            # the set-up or the last calls of the worker can meet the lost server too
            if is_unavailable(exc) or not alive():
                raise ServerLost(f"{', '.join(connect)}: {exc}") from exc
            raise

    return open_worker


def default_servers(n_trials: int) -> int:
    """Embedded servers when ``--servers`` is not given: one per core, at most one per trial."""
    return max(1, min(os.cpu_count() or 1, n_trials))


@contextmanager
def embedded_servers(
    n: int, scene: str, seed: int = 0, extra_args: Sequence[str] = ()
) -> Iterator[list[EmbeddedServer]]:
    """``n`` embedded servers of ``scene``, started side by side and stopped at the end."""
    if n < 1:
        raise ValueError(f"servers: must be at least 1, not {n}")
    servers = [EmbeddedServer(scene, seed=seed, extra_args=extra_args) for _ in range(n)]
    with ExitStack() as stack:
        for server in servers:
            stack.callback(server.stop)
        with ThreadPoolExecutor(n) as pool:
            list(pool.map(EmbeddedServer.start, servers))
        yield servers


def add_shard_arguments(parser: argparse.ArgumentParser) -> None:
    """``--servers``, ``--ray`` and ``--discover``: where a study's trials run."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--servers",
        type=_positive_int,
        default=None,
        metavar="N",
        help="embedded servers to shard the trials over (default: one per core, at most one "
        "per trial); results are the same for any N",
    )
    where.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="shard over Ray actors, each with its own embedded server: 'auto' (a running "
        "cluster), 'local' (start Ray here) or a cluster address (needs the 'cluster' extra)",
    )
    where.add_argument(
        "--discover",
        metavar="ENDPOINT",
        help="shard over every catchsim server a zenoh session connected to ENDPOINT (a "
        "router, say) finds by liveliness",
    )
    parser.add_argument(
        "--ray-actors",
        type=_positive_int,
        default=None,
        metavar="N",
        help="with --ray: actors (default: the cluster's CPUs, at most one per trial)",
    )


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, not '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


@dataclass(frozen=True)
class ServerSpec:
    """How to start an embedded server: scene NAME or PATH, seed, more flags."""

    scene: str
    seed: int = 0
    extra_args: tuple[str, ...] = ()


@contextmanager
def open_shards(
    args: argparse.Namespace,
    spec: ServerSpec,
    worker: TrialWorker[T, R],
    n_trials: int,
    scene_id: str,
) -> Iterator[list[Opener[T, R]]]:
    """The openers of the servers the command line asks for (``--connect``, ``--discover``,
    ``--ray`` or ``--servers``), started here when they are embedded or Ray's.

    Parameters
    ----------
    args : argparse.Namespace
        Has ``servers``, ``ray``, ``ray_actors``, ``discover`` and ``connect``.
    spec : ServerSpec
        The embedded servers' scene and flags.
    worker : TrialWorker
    n_trials : int
        No more servers are started than there are trials.
    scene_id : str
        The scene id the study needs (``--discover`` keeps the servers whose scene id is
        it or starts with it and ``_``).
    """
    token = os.environ.get("CATCHSIM_TOKEN") or None
    chosen = [f for f in ("servers", "ray", "discover") if getattr(args, f, None) is not None]
    if getattr(args, "connect", None) and chosen:
        raise SystemExit(f"--connect drives one running server: drop --{chosen[0]}")
    if getattr(args, "connect", None):
        yield [client_opener(worker, [args.connect], token=token)]
    elif getattr(args, "discover", None):
        from catchsim_client.discovery import discover_servers, study_servers

        found = study_servers(discover_servers([args.discover], token=token), scene_id)
        print(f"discovered {len(found)} {scene_id} servers via {args.discover}")
        yield [client_opener(worker, [args.discover], s.scene, token=token) for s in found]
    elif getattr(args, "ray", None):
        from catchsim_client.experiments.ray_shards import ray_openers

        with ray_openers(args.ray, args.ray_actors, spec, worker, n_trials) as openers:
            yield openers
    else:
        n = args.servers if args.servers is not None else default_servers(n_trials)
        with embedded_servers(min(n, max(1, n_trials)), *_spec_args(spec)) as servers:
            yield [
                client_opener(
                    worker,
                    [s.zenoh_endpoint],
                    alive=_alive(s),
                )
                for s in servers
            ]


def _spec_args(spec: ServerSpec) -> tuple[str, int, tuple[str, ...]]:
    return spec.scene, spec.seed, spec.extra_args


def _alive(server: EmbeddedServer) -> Callable[[], bool]:
    def alive() -> bool:
        return server.process is not None and server.process.poll() is None

    return alive


def describe(openers: Sequence[Any]) -> str:
    """``"1 server"`` / ``"N servers"``."""
    return f"{len(openers)} server" + ("s" if len(openers) != 1 else "")
