"""Shared fixtures: real servers as subprocesses, real zenoh sessions and HTTP clients."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from types import SimpleNamespace

import numpy as np
import pytest

from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer

REMOTE_ZENOH = "CATCHSIM_SERVER_ZENOH"
REMOTE_HTTP = "CATCHSIM_SERVER_HTTP"
REMOTE_TOKEN = "CATCHSIM_SERVER_TOKEN"


@pytest.fixture(scope="session")
def server() -> Iterator[EmbeddedServer | SimpleNamespace]:
    """One catch_6dof server (seed 3) for the session; tests reset it as they need.

    With ``CATCHSIM_SERVER_ZENOH`` and ``CATCHSIM_SERVER_HTTP`` set (the compose run in
    docker/), the tests talk to that server instead of starting one, presenting
    ``CATCHSIM_SERVER_TOKEN`` if set; ``server.token`` is what every call must present.
    """
    if os.environ.get(REMOTE_ZENOH) and os.environ.get(REMOTE_HTTP):
        yield SimpleNamespace(
            zenoh_endpoint=os.environ[REMOTE_ZENOH],
            http_url=os.environ[REMOTE_HTTP],
            token=os.environ.get(REMOTE_TOKEN) or None,
        )
        return
    with EmbeddedServer("catch_6dof", seed=3) as srv:
        yield srv


@pytest.fixture(scope="session")
def auth(server: EmbeddedServer | SimpleNamespace) -> dict[str, str]:
    """HTTP headers that present the server's token, for tests that call it with httpx."""
    return {"authorization": f"Bearer {server.token}"} if server.token else {}


@pytest.fixture(scope="session")
def zclient(server: EmbeddedServer) -> Iterator[Client]:
    with Client.zenoh([server.zenoh_endpoint], client_id="tester", token=server.token) as c:
        yield c


@pytest.fixture(scope="session")
def hclient(server: EmbeddedServer) -> Iterator[Client]:
    with Client.http(server.http_url, client_id="tester", token=server.token) as c:
        yield c


@pytest.fixture(params=["zenoh", "http"])
def client(request: pytest.FixtureRequest, zclient: Client, hclient: Client) -> Client:
    """The same tests over both transports (same client id, so they share the lease)."""
    c = zclient if request.param == "zenoh" else hclient
    c.call("release_control")
    c.stop()
    c.set_synchronous(True)
    return c


@pytest.fixture
def linear_throws() -> Callable[[int, int], tuple[np.ndarray, np.ndarray]]:
    """``make(n, seed) -> (X, Y)``: n synthetic throws for the network sweeps' tests.

    X, shape (n, 4, 6), holds four samples (m, m/s) on the straight line to the release
    state Y, shape (n, 6), plus 1 mm / 1 mm/s of noise, so a network can learn Y from X.
    """

    def make(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        rng = np.random.default_rng(seed)
        Y = np.column_stack([rng.uniform(2.5, 3.5, (n, 3)), rng.uniform(-3, 3, (n, 3))])
        t = np.arange(4)[None, :, None] * 0.01
        pos = Y[:, None, :3] - Y[:, None, 3:] * (0.2 - t)
        X = np.concatenate([pos, np.broadcast_to(Y[:, None, 3:], pos.shape)], axis=2)
        return X + rng.normal(0, 1e-3, X.shape), Y

    return make
