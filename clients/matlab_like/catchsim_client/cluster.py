"""Ray for the optional ``cluster`` extra: one way to find the module and to join a cluster,
shared by the sharded studies and the cross-validation sweep."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

MISSING = "--ray needs Ray: pip install 'catchsim[cluster]' (or pip install ray)"


def import_ray() -> Any:
    """The ``ray`` module, or SystemExit naming the extra that brings it."""
    try:
        import ray
    except ImportError:
        raise SystemExit(MISSING) from None
    return ray


@contextmanager
def ray_session(address: str) -> Iterator[Any]:
    """The ``ray`` module, joined to the cluster at ``address`` for the ``with`` block.

    ``address``: ``auto``, ``local`` (a Ray instance started here) or a cluster address;
    unused when Ray is already initialised in this process (the caller's ``ray.init``
    stands, and is left running).
    """
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        ray.init(
            address=None if address == "local" else address,
            include_dashboard=False,
            log_to_driver=False,
        )
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()
