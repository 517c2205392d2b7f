"""How calls reach the service thread: zenoh queries pulled from a channel (busy-polled
after each call, blocking when idle) and HTTP calls pushed to a queue that wakes it."""

from __future__ import annotations

import time

import pytest

from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.wire import RemoteError


@pytest.mark.parametrize("busy_poll", ["0", "0.002"])
def test_calls_across_transports_and_idle_gaps_are_all_served(busy_poll: str) -> None:
    """Each gap leaves the thread in another wait: spinning, blocked in the zenoh channel
    (an HTTP call must wake it), waiting on its queue (a zenoh call must be polled)."""
    with (
        EmbeddedServer(
            "catch_6dof", extra_args=["--camera", "off", "--busy-poll", busy_poll]
        ) as srv,
        Client.zenoh([srv.zenoh_endpoint], client_id="one") as z,
        Client.http(srv.http_url, client_id="one") as h,
    ):
        z.start()
        expected = 0
        for gap in (0.0, 0.01, 0.05, 0.0, 1.2, 0.01):
            for first, second in ((z, h), (h, z)):
                time.sleep(gap)
                expected += 1
                assert first.step()["step"] == expected
                time.sleep(gap)
                expected += 2
                assert second.step(n=2)["step"] == expected
        assert z.call("get_lease")["holder"] == "one"


def test_the_wake_up_key_is_not_a_command(server: EmbeddedServer) -> None:
    with Client.zenoh([server.zenoh_endpoint], client_id="prober") as z:
        with pytest.raises(RemoteError) as err:
            z.call("_wake")
    assert err.value.code == "not_found"
