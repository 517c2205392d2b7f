"""What zenoh's user/password transport authentication costs a remote ``step``.

    python benchmarks/zenoh_auth.py [--steps 2000] [--rounds 10]

Two ``catchsim-server`` processes on ``catch_6dof`` (camera off, synchronous), one started
with ``--token`` (sessions authenticate with zenoh's ``usrpwd``, each query carries the
token in its attachment) and one without; a ``ZenohWire`` to each calls ``step {n: 1}``
in interleaved rounds, so machine load hits both figures alike. Prints the medians and
their ratio (target: with token <= 1.2 x without). usrpwd authenticates when a transport
opens and adds nothing per message, so the ratio should sit near 1.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

from catchsim_client.embedded import EmbeddedServer
from catchsim_client.wire import ZenohWire

TOKEN = "benchmark-token"


def timed(fn: Callable[[], object], n: int) -> list[float]:
    """Durations (s) of ``n`` calls of ``fn``."""
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="calls per figure")
    parser.add_argument("--rounds", type=int, default=10, help="interleaved rounds")
    args = parser.parse_args()
    per_round = max(1, args.steps // args.rounds)
    camera_off = ["--camera", "off"]
    with (
        EmbeddedServer("catch_6dof", extra_args=camera_off) as open_srv,
        EmbeddedServer("catch_6dof", token=TOKEN, extra_args=camera_off) as guarded_srv,
    ):
        wires = {
            "without token": ZenohWire([open_srv.zenoh_endpoint], client_id="bench"),
            "with token": ZenohWire([guarded_srv.zenoh_endpoint], client_id="bench", token=TOKEN),
        }
        times: dict[str, list[float]] = {key: [] for key in wires}
        try:
            for wire in wires.values():
                wire.call("start", {})
                timed(lambda w=wire: w.call("step", {"n": 1}), 200)
            for _ in range(args.rounds):
                for key, wire in wires.items():
                    time.sleep(0.01)  # the other server's busy-polling ends first
                    times[key] += timed(lambda w=wire: w.call("step", {"n": 1}), per_round)
        finally:
            for wire in wires.values():
                wire.close()
    medians = {key: statistics.median(t) * 1e6 for key, t in times.items()}
    for key, us in medians.items():
        print(f"zenoh step {key:14s} median {us:7.1f} us over {len(times[key])} calls")
    ratio = medians["with token"] / medians["without token"]
    print(f"ratio with / without token: {ratio:.3f} (target <= 1.2)")


if __name__ == "__main__":
    main()
