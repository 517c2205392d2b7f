"""Servers found by their liveliness tokens: through their own endpoints and through a zenoh
router, with and without a token, and a study sharded over the servers found."""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from catchsim_client.cli import main
from catchsim_client.discovery import FoundServer, discover_servers, scene_with_id, study_servers
from catchsim_client.embedded import EmbeddedServer, free_port

SCENE = "catch_6dof"
OFF = ["--camera", "off"]


@pytest.fixture
def router() -> Iterator[str]:
    """A zenoh router on a free loopback port (the part ``zenohd`` plays between hosts)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    yield endpoint
    session.close()


def test_two_servers_are_found_by_liveliness_and_a_token_guards_them() -> None:
    with (
        EmbeddedServer(SCENE, extra_args=OFF) as a,
        EmbeddedServer(SCENE, extra_args=OFF, token="s3cret") as b,
    ):
        both = [a.zenoh_endpoint, b.zenoh_endpoint]
        open_only = discover_servers(both)
        with_token = discover_servers([b.zenoh_endpoint], token="s3cret")
        wrong = discover_servers([b.zenoh_endpoint], token="other")
    assert len(open_only) == 1 and open_only[0].scene == SCENE
    assert len(with_token) == 1 and with_token[0].scene == SCENE
    assert with_token[0].zid != open_only[0].zid
    assert wrong == []
    # gone with its server
    assert discover_servers([a.zenoh_endpoint], timeout=0.5) == []


def test_servers_behind_a_router_are_listed_and_a_study_shards_over_them(
    router: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from catchsim_client.control.strategies import OraclePredictor
    from catchsim_client.experiments.catch6 import trial_seeds
    from catchsim_client.experiments.catch6_trial import Catch6Trial, Catch6Worker
    from catchsim_client.experiments.shards import ServerSpec, client_opener, gather, open_shards
    from catchsim_server.scene import load_scene

    ideal = ["--camera", "ideal", "--connect", router]
    second = str(scene_with_id(SCENE, f"{SCENE}_2", tmp_path))
    with (
        EmbeddedServer(SCENE, extra_args=ideal) as a,
        EmbeddedServer(second, extra_args=ideal) as b,
    ):
        assert main(["servers", "--connect", router]) == 0
        listed = capsys.readouterr().out.split()
        worker = Catch6Worker({"oracle": OraclePredictor()}, load_scene(SCENE))
        trials = [Catch6Trial("oracle", s) for s in trial_seeds(0, 4)]
        args = argparse.Namespace(servers=None, ray=None, discover=router, connect=None)
        with open_shards(args, ServerSpec(SCENE), worker, len(trials), SCENE) as openers:
            assert len(openers) == 2
            sharded = gather(trials, openers)
        direct = gather(trials, [client_opener(worker, [a.zenoh_endpoint])])
        b_direct = gather(trials[:1], [client_opener(worker, [b.zenoh_endpoint])])
    assert sorted(listed[0::2]) == [SCENE, f"{SCENE}_2"] and len(listed) == 4
    assert [log.seed for log in sharded] == [t.seed for t in trials]
    for x, y in zip(sharded, direct, strict=True):
        assert (x.outcome, x.event_time, x.closest_approach()) == (
            y.outcome,
            y.event_time,
            y.closest_approach(),
        )
    # the copy under another id is the same simulation
    assert b_direct[0].closest_approach() == direct[0].closest_approach()


def test_a_study_refuses_two_servers_of_one_scene_id_and_finds_none_of_another() -> None:
    twins = [FoundServer(SCENE, "a1"), FoundServer(SCENE, "b2"), FoundServer("catch_3r", "c3")]
    with pytest.raises(SystemExit, match="scene id of its own"):
        study_servers(twins, SCENE)
    with pytest.raises(SystemExit, match="no catch_6dof server"):
        study_servers([FoundServer("catch_3r", "c3")], SCENE)
    assert study_servers(twins, "catch_3r") == [FoundServer("catch_3r", "c3")]
