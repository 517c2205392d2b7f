"""How calls reach the service loop: HTTP in its handlers, zenoh queries polled from a
channel after each call (busy-polling) or handed over by a watcher thread when idle."""

from __future__ import annotations

import threading
import time

import pytest

from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.wire import RemoteError


@pytest.mark.parametrize("busy_poll", ["0", "0.002"])
@pytest.mark.slow
def test_calls_across_transports_and_idle_gaps_are_all_served(busy_poll: str) -> None:
    """Each gap leaves the loop in another state: polling after a call (a zenoh query must
    be polled, an HTTP request served between polls), or blocked with the watcher thread
    waiting in the zenoh channel (a query must be handed over, HTTP must wake the loop)."""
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
    with Client.zenoh([server.zenoh_endpoint], client_id="prober", token=server.token) as z:
        with pytest.raises(RemoteError) as err:
            z.call("_wake")
    assert err.value.code == "not_found"


def test_http_reads_while_another_client_steps_over_zenoh(server: EmbeddedServer) -> None:
    """Both transports at once: every zenoh step and every HTTP read is served, in order."""
    with (
        Client.zenoh([server.zenoh_endpoint], client_id="stepper", token=server.token) as z,
        Client.http(server.http_url, client_id="reader", token=server.token) as h,
    ):
        z.reset(seed=3)
        z.start()
        steps: list[int] = []

        def step_300() -> None:
            steps.extend(z.step()["step"] for _ in range(300))

        stepper = threading.Thread(target=step_300)
        stepper.start()
        seen = [h.info(refresh=True)["step"] for _ in range(60)]
        stepper.join(timeout=60)
        assert steps == list(range(1, 301))
        assert seen == sorted(seen) and all(0 <= s <= 300 for s in seen)
        assert h.info(refresh=True)["step"] == 300
        z.stop()
        z.call("release_control")  # the session's other tests step as another client
