"""A study's trials on Ray: actors that each own an embedded server and its client.

``--ray ADDRESS`` (``auto``: the cluster this machine belongs to, ``local``: a Ray instance
started here, or ``ray://host:port``) places one :class:`ShardActor` per CPU of the
cluster (or ``--ray-actors N``); each starts ``catchsim-server`` on its node's loopback
and runs the trials it is handed through a client of that server, exactly as a local
worker of :func:`~catchsim_client.experiments.shards.gather` does, which also schedules
the trials here: one thread of the driver per actor, one trial at a time. An actor that
dies (its node gone, or its server) counts as a lost server: its trial reruns on another.

Ray is the optional ``cluster`` extra (``pip install .[cluster]``); the nodes of a cluster
need catchsim installed in the same Python environment.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator, Sequence
from contextlib import ExitStack, contextmanager
from typing import Any

from catchsim_client.cluster import ray_session
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.experiments.shards import (
    Opener,
    R,
    RunTrial,
    ServerLost,
    ServerSpec,
    T,
    TrialWorker,
    client_opener,
)


class ShardActor:
    """One embedded server and one worker of it, living in a Ray actor.

    Parameters
    ----------
    spec : ServerSpec
        The server to start on the actor's node.
    worker : TrialWorker
        The study's worker, set up on a client of that server.
    """

    def __init__(self, spec: ServerSpec, worker: TrialWorker[Any, Any]) -> None:
        self._stack = ExitStack()
        self.server = EmbeddedServer(spec.scene, seed=spec.seed, extra_args=spec.extra_args)
        self._stack.callback(self.server.stop)
        self.server.start()
        process = self.server.process
        opener = client_opener(
            worker,
            [self.server.zenoh_endpoint],
            alive=lambda: process is not None and process.poll() is None,
        )
        self._run = self._stack.enter_context(opener())

    def run(self, trial: Any) -> Any:
        """Run one trial (raises ServerLost once the actor's server is gone)."""
        return self._run(trial)

    def where(self) -> str:
        """``host:pid`` of the actor, for the study's log."""
        return f"{socket.gethostname()}:{os.getpid()}"

    def close(self) -> None:
        """Stop the worker (it stops the simulation) and the server."""
        self._stack.close()


def actor_opener(ray: Any, actor: Any) -> Opener[Any, Any]:
    """An :data:`~catchsim_client.experiments.shards.Opener` that runs trials on ``actor``."""

    @contextmanager
    def open_worker() -> Iterator[RunTrial[Any, Any]]:
        def run(trial: Any) -> Any:
            try:
                return ray.get(actor.run.remote(trial))
            except ray.exceptions.RayActorError as exc:
                raise ServerLost(f"Ray actor died: {exc}") from exc
            except ray.exceptions.RayTaskError as exc:
                if isinstance(exc.cause, ServerLost):
                    raise ServerLost(str(exc.cause)) from exc
                raise exc.cause from exc

        yield run

    return open_worker


@contextmanager
def ray_openers(
    address: str,
    n_actors: int | None,
    spec: ServerSpec,
    worker: TrialWorker[T, R],
    n_trials: int,
) -> Iterator[list[Opener[T, R]]]:
    """One opener per :class:`ShardActor` on the Ray cluster at ``address``.

    Parameters
    ----------
    address : str
        ``auto``, ``local`` or a cluster address; unused when Ray is already initialised
        in this process (``ray.init(...)`` by the caller).
    n_actors : int, optional
        Default: the cluster's CPUs, at most one per trial.
    spec : ServerSpec
    worker : TrialWorker
    n_trials : int
    """
    with ray_session(address) as ray:
        actors: Sequence[Any] = []
        try:
            cpus = int(ray.cluster_resources().get("CPU", 1))
            n = n_actors or max(1, min(cpus, n_trials))
            remote = ray.remote(num_cpus=1, max_restarts=0)(ShardActor)
            actors = [remote.remote(spec, worker) for _ in range(n)]
            yield [actor_opener(ray, a) for a in actors]
        finally:
            for actor in actors:
                try:
                    ray.get(actor.close.remote(), timeout=30)
                except Exception:  # noqa: BLE001 - a dead actor has nothing left to close
                    pass
                ray.kill(actor)
