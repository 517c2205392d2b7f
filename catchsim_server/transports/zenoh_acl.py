"""zenoh access control rules of a token-protected server session.

zenoh 1.x ``access_control`` (rules, subjects, policies; default deny): the server's session
exchanges, with sessions authenticated as :data:`~catchsim_server.transports.zenoh_config.
AUTH_USER`, only the messages its role needs, on its own key space ``catchsim/<scene>/**``:

* in: queries (the commands, and the scene discovery query ``catchsim/*/cmd/info``) and
  subscriber declarations (the state and tracker streams);
* out: publications (state, tracker samples), replies, its queryable's declaration and its
  liveliness token ``catchsim/<scene>/<zenoh id>/alive`` (a session's liveliness query for
  it is answered from the token declarations it has received, so no ingress rule is needed).

Everything else is dropped: publications, queryables, replies and liveliness arriving at
the server, queries outside its commands (``**``, ``catchsim/**``, another scene's keys),
and any message on a transport whose peer did not authenticate. A message's key expression
must lie within a rule's (zenoh checks inclusion, not intersection), so a subscriber on
``catchsim/**`` is not admitted either.

usrpwd authenticates the session that opens a transport to the one that accepts it, so
only transports the server accepts carry the user name; those it opens itself (a
``--connect`` endpoint, or a peer learnt by gossip) match no subject and get nothing.
"""

from __future__ import annotations

from typing import Any

from catchsim_server.transports.zenoh_config import AUTH_USER

DISCOVERY_KEY = "catchsim/*/cmd/info"
"""The query a client sends to find the scene a server serves (``ZenohWire._discover``)."""


def server_access_control(prefix: str) -> dict[str, Any]:
    """The ``access_control`` config of the server serving the key space ``prefix/**``.

    Parameters
    ----------
    prefix : str
        The scene's key prefix, ``catchsim/<scene>``.

    Returns
    -------
    dict
        JSON-able value for zenoh's ``access_control`` config key.
    """
    space = f"{prefix}/**"
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            {
                "id": "clients-in",
                "messages": ["query", "declare_subscriber"],
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": [space, DISCOVERY_KEY],
            },
            {
                "id": "server-out",
                "messages": ["put", "reply", "declare_queryable", "liveliness_token"],
                "flows": ["egress"],
                "permission": "allow",
                "key_exprs": [space],
            },
        ],
        "subjects": [{"id": "authenticated", "usernames": [AUTH_USER]}],
        "policies": [{"rules": ["clients-in", "server-out"], "subjects": ["authenticated"]}],
    }
