"""Finding catchsim servers on a zenoh network by their liveliness tokens: ``catchsim servers``.

Every server declares ``catchsim/<scene>/<zenoh id>/alive`` while it serves (zenoh drops
the token when the server's session ends, cleanly or not). A session connected to any
point of the network (a router that the servers' hosts reach, or the servers' own
endpoints) asks for ``catchsim/*/*/alive`` and gets one token per live server.

    catchsim servers --connect tcp/10.0.0.5:7447

A study given ``--discover ENDPOINT`` shards its trials over the servers found this way
(:func:`study_servers`). Its clients address a server by its scene id, the one part of the
key space that tells servers apart, so each server of the study needs a scene id of its
own on that network: ``catch_6dof``, ``catch_6dof_2``, ... (a copy of the scene file with
the id changed; the id does not enter the simulation). Two servers of one scene id would
both run every command sent to it, so the study refuses them.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml
import zenoh

from catchsim_server.transports.zenoh_config import (
    LIVELINESS_QUERY,
    open_session,
    parse_liveliness_key,
)

TOKEN_ENV = "CATCHSIM_TOKEN"


@dataclass(frozen=True, order=True)
class FoundServer:
    """A server that declared its liveliness token: its scene id and zenoh id."""

    scene: str
    zid: str


def discover_servers(
    connect: Sequence[str], token: str | None = None, timeout: float = 2.0
) -> list[FoundServer]:
    """The servers whose liveliness tokens a session connected to ``connect`` sees.

    A peer session connects in the background and a router learns the servers' tokens as
    they connect to it, so a single query right after opening may see none or some: the
    query is repeated until two answers 0.2 s apart agree on a non-empty set, or until
    ``timeout``.

    Parameters
    ----------
    connect : sequence of str
        zenoh endpoints (a router, or servers' own endpoints).
    token : str, optional
        The deployment's token (a token-protected server admits only sessions with it).
    timeout : float, s
        How long to wait for the tokens.

    Returns
    -------
    list of FoundServer
        Sorted by scene id, then zenoh id.
    """
    deadline = time.monotonic() + timeout
    session = open_session("peer", (), list(connect), token=token)
    try:
        previous: set[FoundServer] | None = None
        found: set[FoundServer] = set()
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            found = _alive(session, min(left, 1.0))
            if found and found == previous:
                break
            previous = found
            time.sleep(min(0.2, max(deadline - time.monotonic(), 0.0)))
    finally:
        session.close()
    return sorted(found if found else previous or set())


def _alive(session: zenoh.Session, timeout: float) -> set[FoundServer]:
    found = set()
    for reply in session.liveliness().get(LIVELINESS_QUERY, timeout=timeout):
        if reply.ok is None:
            continue
        parsed = parse_liveliness_key(str(reply.ok.key_expr))
        if parsed is not None:
            found.add(FoundServer(*parsed))
    return found


def scene_with_id(scene: str, scene_id: str, folder: Path) -> Path:
    """A copy of scene ``scene`` (a name in ``scenes/`` or a path) under the id ``scene_id``,
    written to ``folder``: what each server of a study sharing one zenoh network serves, so
    that every server has a key space of its own (the id does not enter the simulation)."""
    from catchsim_server.scene import scene_path

    data = yaml.safe_load(scene_path(scene).read_text())
    data["id"] = scene_id
    path = folder / f"{scene_id}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def study_servers(found: Sequence[FoundServer], scene_id: str) -> list[FoundServer]:
    """The servers of ``found`` a study of scene ``scene_id`` shards over.

    Keeps the scene ids ``scene_id`` and ``scene_id_<suffix>``.

    Raises
    ------
    SystemExit
        None was found, or two servers share a scene id.
    """
    keep = [s for s in found if s.scene == scene_id or s.scene.startswith(f"{scene_id}_")]
    if not keep:
        seen = ", ".join(f"{s.scene} ({s.zid})" for s in found) or "none"
        raise SystemExit(f"--discover: no {scene_id} server found (servers seen: {seen})")
    ids = [s.scene for s in keep]
    shared = sorted({i for i in ids if ids.count(i) > 1})
    if shared:
        raise SystemExit(
            f"--discover: several servers serve scene id {', '.join(shared)}: each would run "
            f"every command sent to it; give each server a scene id of its own "
            f"({scene_id}_2, {scene_id}_3, ...: a copy of the scene file with its id changed)"
        )
    return keep


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``catchsim servers``."""
    parser.add_argument(
        "--connect",
        action="append",
        required=True,
        metavar="ENDPOINT",
        help="zenoh endpoint to ask (a router, or a server), repeatable",
    )
    parser.add_argument(
        "--timeout", type=float, default=2.0, help="seconds to wait for the tokens (default 2)"
    )


def run(args: argparse.Namespace) -> int:
    """``catchsim servers``: one line per server found, ``<scene id> <zenoh id>``."""
    found = discover_servers(args.connect, os.environ.get(TOKEN_ENV) or None, args.timeout)
    for server in found:
        print(f"{server.scene} {server.zid}")
    if not found:
        print(f"no catchsim server found via {', '.join(args.connect)}")
    return 0
