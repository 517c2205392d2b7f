"""Shared fixtures: real servers as subprocesses, real zenoh sessions and HTTP clients."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer


@pytest.fixture(scope="session")
def server() -> Iterator[EmbeddedServer]:
    """One catch_6dof server for the session; tests reset it to the state they need."""
    with EmbeddedServer("catch_6dof", seed=3) as srv:
        yield srv


@pytest.fixture(scope="session")
def zclient(server: EmbeddedServer) -> Iterator[Client]:
    with Client.zenoh([server.zenoh_endpoint], client_id="tester") as c:
        yield c


@pytest.fixture(scope="session")
def hclient(server: EmbeddedServer) -> Iterator[Client]:
    with Client.http(server.http_url, client_id="tester") as c:
        yield c


@pytest.fixture(params=["zenoh", "http"])
def client(request: pytest.FixtureRequest, zclient: Client, hclient: Client) -> Client:
    """The same tests over both transports (same client id, so they share the lease)."""
    c = zclient if request.param == "zenoh" else hclient
    c.call("release_control")
    c.stop()
    c.set_synchronous(True)
    return c
