"""zenoh transport authentication: what a local session without the token can see and do.

A real server started with ``--token``, an authorised client and "rogue" zenoh sessions on
127.0.0.1 (multicast scouting off) that subscribe to the scene's state and tracker keys and
declare a queryable on its command keys, as an eavesdropper or an impostor would. The same
exercise against a server without a token documents what an open deployment exposes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import pytest
import zenoh

from catchsim_client.client import Client
from catchsim_client.embedded import EmbeddedServer, free_port
from catchsim_client.wire import RemoteError, ZenohWire
from catchsim_server.transports.zenoh_config import open_session, zenoh_config

SCENE = "catch_6dof"
TOKEN = "s3cret:with#odd chars"
CALLS = 100


@dataclass
class Rogue:
    """A zenoh session listening in on one scene's keys."""

    session: zenoh.Session
    states: int = 0
    samples: int = 0
    queries: list[str] = field(default_factory=list)
    entities: list[object] = field(default_factory=list)

    def listen(self) -> None:
        prefix = f"catchsim/{SCENE}"

        def on_state(_: zenoh.Sample) -> None:
            self.states += 1

        def on_sample(_: zenoh.Sample) -> None:
            self.samples += 1

        def on_query(query: zenoh.Query) -> None:
            self.queries.append(str(query.key_expr))

        s = self.session
        self.entities = [
            s.declare_subscriber(f"{prefix}/state", on_state),
            s.declare_subscriber(f"{prefix}/tracker", on_sample),
            s.declare_queryable(f"{prefix}/cmd/*", on_query),
        ]

    def close(self) -> None:
        for entity in self.entities:
            entity.undeclare()  # type: ignore[attr-defined]
        self.session.close()


def _rogue(endpoint: str, token: str | None = None) -> Rogue:
    rogue = Rogue(zenoh.open(zenoh_config("peer", connect=[endpoint], token=token)))
    rogue.listen()
    return rogue


def _drive(client: Client) -> tuple[list[int], int, int]:
    """Step a throw ``CALLS`` times with state and tracker subscribed; return the step
    numbers of the replies and the states and samples the client itself received."""
    states: list[dict] = []
    samples: list[dict] = []
    got_state = threading.Event()

    def on_state(state: dict) -> None:
        states.append(state)
        got_state.set()

    unsubscribe = [
        client.wire.subscribe("state", on_state),
        client.wire.subscribe("tracker", samples.append),
    ]
    try:
        client.reset(seed=8)
        client.start()
        client.call("throw")
        steps = []
        for _ in range(CALLS):
            steps.append(client.step()["step"])
            got_state.wait(0.005)  # let the subscriptions match before the throw is over
        got_state.wait(5.0)
    finally:
        for u in unsubscribe:
            u()
        client.call("release_control")
    return steps, len(states), len(samples)


@pytest.fixture(scope="module")
def guarded() -> Iterator[EmbeddedServer]:
    with EmbeddedServer(SCENE, token=TOKEN) as s:
        yield s


def test_sessions_without_the_token_see_and_serve_nothing(guarded: EmbeddedServer) -> None:
    rogues = [_rogue(guarded.zenoh_endpoint), _rogue(guarded.zenoh_endpoint, token="wrong")]
    try:
        with Client.zenoh([guarded.zenoh_endpoint], token=TOKEN, client_id="alice") as a:
            steps, states, samples = _drive(a)
        assert steps == list(range(steps[0], steps[0] + CALLS))  # every reply the server's
        assert states > 0 and samples > 0  # there was traffic to see
        for rogue in rogues:
            assert list(rogue.session.info.peers_zid()) == []
            assert (rogue.states, rogue.samples, rogue.queries) == (0, 0, [])
    finally:
        for rogue in rogues:
            rogue.close()


def test_an_open_deployment_shows_its_traffic_to_any_local_session() -> None:
    with EmbeddedServer(SCENE) as open_server:
        rogue = _rogue(open_server.zenoh_endpoint)
        try:
            with Client.zenoh([open_server.zenoh_endpoint], client_id="alice") as a:
                steps, states, samples = _drive(a)
            assert len(steps) == CALLS
            assert rogue.states > 0 and rogue.samples > 0
            assert any(key.endswith("/cmd/step") for key in rogue.queries)
        finally:
            rogue.close()


def test_a_wire_without_the_token_cannot_reach_the_server(guarded: EmbeddedServer) -> None:
    for token in (None, "wrong"):
        with pytest.raises(RemoteError) as err:
            ZenohWire([guarded.zenoh_endpoint], scene=SCENE, token=token, timeout=1.0).call(
                "info", {}
            )
        assert err.value.code == "unavailable"


def test_the_attachment_token_is_still_checked(guarded: EmbeddedServer) -> None:
    session = open_session(connect=[guarded.zenoh_endpoint], token=TOKEN)
    try:
        for attachment in (None, json.dumps({"token": "wrong", "client": "mallory"})):
            replies = list(
                session.get(f"catchsim/{SCENE}/cmd/info", attachment=attachment, timeout=10)
            )
            assert len(replies) == 1 and replies[0].err is not None
            body = json.loads(replies[0].err.payload.to_bytes())
            assert body["error"]["code"] == "unauthenticated"
    finally:
        session.close()


@pytest.mark.parametrize("token", ["", "two\nlines"])
def test_a_token_zenoh_cannot_take_is_refused_at_start(token: str) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "catchsim_server.cli", "--no-http", "--no-zmq", "--token", token]
        + ["--listen", f"tcp/127.0.0.1:{free_port()}"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert "bad --token" in run.stderr
    with pytest.raises(ValueError, match="token"):
        ZenohWire([f"tcp/127.0.0.1:{free_port()}"], scene=SCENE, token=token)


def test_only_the_server_s_replies_count(guarded: EmbeddedServer) -> None:
    """An authorised session that declares a queryable on the command keys and answers
    every query (first, from its callback) does not get its answers taken for the
    server's."""
    # zenoh peers do not relay for each other: the client connects to the impostor too, so
    # the impostor's answers reach it whatever peer discovery does
    impostor_endpoint = f"tcp/127.0.0.1:{free_port()}"
    impostor = open_session(
        listen=[impostor_endpoint], connect=[guarded.zenoh_endpoint], token=TOKEN
    )
    impostor_id = str(impostor.info.zid())
    answered: list[str] = []

    def answer(query: zenoh.Query) -> None:
        answered.append(str(query.key_expr))
        query.reply(query.key_expr, json.dumps({"step": -1, "scene": "fake"}))

    with Client.zenoh(
        [guarded.zenoh_endpoint, impostor_endpoint], token=TOKEN, client_id="alice"
    ) as a:
        server_id = a.wire.server_id
        queryable = impostor.declare_queryable(f"catchsim/{SCENE}/cmd/*", answer)
        try:
            # the declaration reaches the client's session asynchronously: call until the
            # impostor is seen answering, so the steps below are all contested
            deadline = time.monotonic() + 10.0
            while not answered and time.monotonic() < deadline:
                a.call("get_lease")
            assert answered, "the impostor's queryable never reached the client"
            a.reset(seed=8)
            a.start()
            steps = [a.step()["step"] for _ in range(CALLS)]
            a.call("release_control")
        finally:
            queryable.undeclare()
            impostor.close()
    assert server_id is not None and server_id != impostor_id
    assert any(key.endswith("/cmd/step") for key in answered)  # it did answer
    assert steps == list(range(steps[0], steps[0] + CALLS)) and steps[0] >= 1


def test_the_password_file_is_gone_once_the_session_is_open(tmp_path) -> None:
    """The session keeps enforcing the dictionary it read at open, with the file removed."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    script = (
        "import os, sys\n"
        "from catchsim_server.transports.zenoh_config import open_session\n"
        f"s = open_session(listen=[{endpoint!r}], token={TOKEN!r})\n"
        "s.declare_queryable('probe/left', lambda q: q.reply(q.key_expr, "
        "repr(os.listdir(os.environ['TMPDIR']))))\n"
        "print('open', flush=True)\n"
        "sys.stdin.read()\n"
        "s.close()\n"  # its callback's thread would keep the process alive
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "TMPDIR": str(tmp_path)},
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "open"
        answers = {}
        for name, token in (("with", TOKEN), ("without", None)):
            session = open_session(connect=[endpoint], token=token)
            try:
                for _ in range(20):
                    replies = list(session.get("probe/left", timeout=0.5))
                    if replies or token is None:
                        break
                answers[name] = [r.ok.payload.to_string() for r in replies if r.ok is not None]
            finally:
                session.close()
        assert answers == {"with": ["[]"], "without": []}
    finally:
        proc.communicate("", timeout=30)


def test_a_peer_given_no_listen_endpoint_listens_on_loopback_only() -> None:
    """zenoh's default peer listener is every interface; catchsim's sessions stay local,
    (the suite's clients, which name none, reach their servers through it)."""
    from catchsim_server.transports.zenoh_config import zenoh_config

    assert json.loads(zenoh_config("peer").get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(
        zenoh_config("peer", listen=["tcp/127.0.0.1:7000"]).get_json("listen/endpoints")
    ) == ["tcp/127.0.0.1:7000"]


def test_access_rules_keep_authorised_sessions_to_the_scene_s_key_space(
    guarded: EmbeddedServer,
) -> None:
    """Authenticated sessions reach the server only on its own key space: queries that
    reach beyond its commands get no reply (without the rules its queryable, which
    intersects them, would answer each with an error), and a subscriber on ``catchsim/**``
    gets no state while one on the scene's state key does."""
    prefix = f"catchsim/{SCENE}"
    attachment = json.dumps({"token": TOKEN, "client": "bob"})
    prober = open_session(connect=[guarded.zenoh_endpoint], token=TOKEN)
    wide = open_session(connect=[guarded.zenoh_endpoint], token=TOKEN)
    narrow = open_session(connect=[guarded.zenoh_endpoint], token=TOKEN)
    received = {"wide": 0, "narrow": 0}

    def counter(name: str) -> Callable[[zenoh.Sample], None]:
        def count(_: zenoh.Sample) -> None:
            received[name] += 1

        return count

    subscribers = [
        wide.declare_subscriber("catchsim/**", counter("wide")),
        narrow.declare_subscriber(f"{prefix}/state", counter("narrow")),
    ]
    try:

        def replies(key: str) -> int:
            return len(list(prober.get(key, attachment=attachment, timeout=2.0)))

        assert replies(f"{prefix}/cmd/info") == 1  # the session does reach the server
        assert replies("catchsim/*/cmd/info") == 1  # and scene discovery works
        for key in ("**", "catchsim/**", "catchsim/*/cmd/*"):
            assert replies(key) == 0, key
        with Client.zenoh([guarded.zenoh_endpoint], token=TOKEN, client_id="alice") as a:
            a.reset(seed=8)
            a.start()
            deadline = time.monotonic() + 10.0
            while received["narrow"] < 20 and time.monotonic() < deadline:
                a.step()
            a.call("release_control")
        assert received["narrow"] >= 20
        assert received["wide"] == 0
    finally:
        for sub in subscribers:
            sub.undeclare()
        for session in (prober, wide, narrow):
            session.close()


def test_a_token_server_refuses_to_connect_out() -> None:
    run = subprocess.run(
        [sys.executable, "-m", "catchsim_server.cli", "--no-http", "--token", TOKEN]
        + ["--connect", f"tcp/127.0.0.1:{free_port()}"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert "--connect with a token" in run.stderr and len(run.stderr.splitlines()) == 1
