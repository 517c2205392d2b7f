"""zenoh session configuration shared by the server and its clients.

Flags follow the zenoh-python examples: ``--mode``, ``--connect``, ``--listen``. Multicast
scouting is off unless asked for, since endpoints are explicit and loopback by default.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import zenoh

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def zenoh_config(
    mode: str = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    multicast_scouting: bool = False,
) -> zenoh.Config:
    """A zenoh config with explicit endpoints.

    Parameters
    ----------
    mode : {"peer", "client"}
    listen, connect : sequence of str
        Endpoints such as ``tcp/127.0.0.1:7447``.
    multicast_scouting : bool
        Whether to discover peers by UDP multicast.
    """
    if mode not in ("peer", "client"):
        raise ValueError(f"zenoh mode must be 'peer' or 'client', not '{mode}'")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    return conf
