"""zenoh session configuration shared by the server and its clients.

Flags follow the zenoh-python examples: ``--mode``, ``--connect``, ``--listen``. Multicast
scouting is off unless asked for, since endpoints are explicit and loopback by default.

With a token, sessions authenticate each other with zenoh's user/password transport
authentication (``transport/auth/usrpwd``) under the user :data:`AUTH_USER` and the token as
password: a session without them cannot open a transport with the server's, so it neither
sees the server's publications and queries nor reaches its queryable. zenoh reads the
``user:password`` dictionary from a file when the session opens; :func:`open_session`
writes it to a private temporary file (mode 0600) and removes it once the session is open.
A server's session also takes access control rules (:mod:`.zenoh_acl`).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from typing import Any

import zenoh

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
AUTH_USER = "catchsim"
"""The zenoh user name every session of a token-protected deployment presents."""
LIVELINESS_QUERY = "catchsim/*/*/alive"
"""The liveliness tokens of every catchsim server (:func:`liveliness_key`)."""


def liveliness_key(scene_id: str, zid: str) -> str:
    """``catchsim/<scene>/<zenoh id>/alive``: the liveliness token a server declares while it
    serves, inside its own key space (so a token-protected server's access rules admit it)."""
    return f"catchsim/{scene_id}/{zid}/alive"


def parse_liveliness_key(key: str) -> tuple[str, str] | None:
    """``(scene id, zenoh id)`` of a :func:`liveliness_key`; None for any other key."""
    parts = key.split("/")
    if len(parts) != 4 or parts[0] != "catchsim" or parts[3] != "alive":
        return None
    return parts[1], parts[2]


def check_token(token: str) -> None:
    """Raise ValueError unless ``token`` can be a zenoh password (one line, not empty)."""
    if not token:
        raise ValueError("token: must not be empty")
    if "\n" in token or "\r" in token:
        raise ValueError("token: must not contain line breaks")


def zenoh_config(
    mode: str = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    multicast_scouting: bool = False,
    token: str | None = None,
    dictionary_file: str | None = None,
    access_control: dict[str, Any] | None = None,
) -> zenoh.Config:
    """A zenoh config with explicit endpoints.

    Parameters
    ----------
    mode : {"peer", "client"}
    listen, connect : sequence of str
        Endpoints such as ``tcp/127.0.0.1:7447``; a peer given no listen endpoint listens on
        a free loopback port only (zenoh's own default is every interface).
    multicast_scouting : bool
        Whether to discover peers by UDP multicast.
    token : str, optional
        Present ``AUTH_USER`` with this password to the sessions this one opens.
    dictionary_file : str, optional
        Path of a ``user:password`` file: sessions opened towards this one must present a
        pair from it. :func:`open_session` writes one from the token.
    access_control : dict, optional
        zenoh ``access_control`` rules. The session then opens no transport by gossip
        (autoconnect off): such transports would carry no authenticated user, and the
        rules would let nothing through them.
    """
    if mode not in ("peer", "client"):
        raise ValueError(f"zenoh mode must be 'peer' or 'client', not '{mode}'")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    # zenoh's default peer listener is tcp/[::]:0, every interface: keep a session that was
    # given no listen endpoint on loopback, as every catchsim endpoint is unless told otherwise
    listen = list(listen) or (["tcp/127.0.0.1:0"] if mode == "peer" else [])
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    if token is not None:
        check_token(token)
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(AUTH_USER))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(token))
    if dictionary_file is not None:
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(dictionary_file))
    if access_control is not None:
        conf.insert_json5("access_control", json.dumps(access_control))
        conf.insert_json5("scouting/gossip/autoconnect", json.dumps([]))
    return conf


def open_session(
    mode: str = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    multicast_scouting: bool = False,
    token: str | None = None,
    access_control: dict[str, Any] | None = None,
) -> zenoh.Session:
    """Open a zenoh session, authenticated by ``token`` when one is given.

    Both ends get the dictionary, not only the server: a client peer also accepts
    transports (zenoh peers listen on a random port by default), and those must present
    the token too.

    Parameters
    ----------
    mode, listen, connect, multicast_scouting
        As for :func:`zenoh_config`.
    token : str, optional
        The deployment's shared token; None: no transport authentication.
    access_control : dict, optional
        zenoh ``access_control`` rules (needs a token: the rules admit its user).

    Raises
    ------
    ValueError
        A bad mode or token.
    zenoh.ZError
        zenoh could not open the session (a busy listen port, say).
    """
    if token is None:
        if access_control is not None:
            raise ValueError("token: access control rules admit the token's user; give one")
        return zenoh.open(zenoh_config(mode, listen, connect, multicast_scouting))
    check_token(token)
    fd, path = tempfile.mkstemp(prefix="catchsim-zenoh-", suffix=".txt")  # mode 0600
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(f"{AUTH_USER}:{token}\n")
        # zenoh reads the dictionary while opening: the secret need not outlive this call
        return zenoh.open(
            zenoh_config(mode, listen, connect, multicast_scouting, token, path, access_control)
        )
    finally:
        os.unlink(path)
