"""Studies sharded over several real servers: the same per-throw results on 1 and 2 servers,
and a server killed mid-study loses no trial and runs none twice."""

from __future__ import annotations

import csv
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from catchsim_client.client import Client
from catchsim_client.control.strategies import OraclePredictor
from catchsim_client.experiments.catch6 import SCENE, ServerRun, trial_rows, trial_seeds
from catchsim_client.experiments.catch6_trial import Catch6Log, Catch6Trial, Catch6Worker
from catchsim_client.experiments.shards import (
    AllServersLost,
    ServerLost,
    client_opener,
    embedded_servers,
    gather,
)
from catchsim_server.scene import load_scene

TIMING = {"client_step_ms", "step_call_ms"}
"""Wall-clock columns of the per-throw rows: everything else must match."""


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]


@pytest.mark.slow
def test_a_20_throw_study_gives_the_same_rows_on_one_and_on_two_servers(tmp_path: Path) -> None:
    from catchsim_client.cli import main

    argv = ["experiment", "catch6", "--quick", "--trials", "20", "--methods", "oracle"]
    argv += ["--no-ideal", "--cache", str(tmp_path / "cache")]
    for n in (1, 2):
        assert main([*argv, "--servers", str(n), "--out", str(tmp_path / f"s{n}")]) == 0
    one, two = _rows(tmp_path / "s1" / "trials.csv"), _rows(tmp_path / "s2" / "trials.csv")
    assert len(one) == 20 and [r["trial"] for r in one] == [str(i) for i in range(20)]
    assert one == two
    # the throws differ from each other: identical rows are not identical by emptiness
    assert len({r["throw_seed"] for r in one}) == 20
    assert len({r["closest_approach_m"] for r in one}) > 10


class _Recording:
    """A worker that notes which trials its server started and finished (by label)."""

    def __init__(self, inner: Catch6Worker, label: int, journal: list[tuple[str, int, int]]):
        self.inner, self.label, self.journal = inner, label, journal

    @contextmanager
    def __call__(self, client: Client) -> Iterator[Callable[[Catch6Trial], Catch6Log]]:
        with self.inner(client) as run:

            def recorded(trial: Catch6Trial) -> Catch6Log:
                self.journal.append(("start", self.label, trial.seed))
                log = run(trial)
                self.journal.append(("end", self.label, trial.seed))
                return log

            yield recorded


def _running(journal: list[tuple[str, int, int]], label: int) -> bool:
    started = sum(1 for e in journal if e[:2] == ("start", label))
    ended = sum(1 for e in journal if e[:2] == ("end", label))
    return started > ended


@pytest.mark.slow
def test_a_server_killed_mid_study_has_its_trial_rerun_on_the_other() -> None:
    scene = load_scene(SCENE)
    worker = Catch6Worker({"oracle": OraclePredictor()}, scene)
    seeds = trial_seeds(0, 10)
    trials = [Catch6Trial("oracle", s, count_reachable=False) for s in seeds]
    ideal = ("--camera", "ideal")  # no rendering: the same loop, faster
    with embedded_servers(1, SCENE, extra_args=ideal) as (server,):
        reference = gather(trials, [client_opener(worker, [server.zenoh_endpoint])])

    journal: list[tuple[str, int, int]] = []
    killed: list[int] = []
    with embedded_servers(2, SCENE, extra_args=ideal) as servers:
        victim = servers[1]

        def kill_when_busy() -> None:
            # kill it while a trial runs on it, not between two
            deadline = time.monotonic() + 30
            while not _running(journal, 1) and time.monotonic() < deadline:
                time.sleep(0.002)
            assert victim.process is not None
            victim.process.send_signal(signal.SIGKILL)
            killed.append(sum(1 for e in journal if e[:2] == ("end", 1)))

        def on_result(i: int, log: Catch6Log) -> None:
            if i == 2:
                threading.Thread(target=kill_when_busy, daemon=True).start()

        openers = [
            client_opener(
                _Recording(worker, k, journal),
                [s.zenoh_endpoint],
                alive=lambda s=s: s.process is not None and s.process.poll() is None,
            )
            for k, s in enumerate(servers)
        ]
        logs = gather(trials, openers, on_result=on_result)

    assert killed, "the victim was killed"
    started_on_victim = [e[2] for e in journal if e[:2] == ("start", 1)]
    ended_on_victim = [e[2] for e in journal if e[:2] == ("end", 1)]
    unfinished = [s for s in started_on_victim if s not in ended_on_victim]
    assert len(unfinished) == 1, journal  # killed mid-trial
    ended_on_other = [e[2] for e in journal if e[:2] == ("end", 0)]
    assert unfinished[0] in ended_on_other  # rerun on the survivor
    # every trial once, in order, and each the same as on one server
    assert sorted(ended_on_victim + ended_on_other) == sorted(seeds)
    assert [log.seed for log in logs] == seeds
    assert _per_throw(logs) == _per_throw(reference)


def _per_throw(logs: list[Catch6Log]) -> list[str]:
    """The study's per-throw rows without the timing columns, as text (NaN == NaN)."""
    rows = trial_rows({"ideal": ServerRun({"oracle": logs}, 1.0, 0.0)})
    return [repr({k: v for k, v in r.items() if k not in TIMING}) for r in rows]


def _opener(outcomes: list[str], ran: list[tuple[str, int]], name: str) -> Callable:
    """An opener whose worker returns ``trial * 10``, or loses its server at the trials
    listed in ``outcomes`` ("lost" at position i: the i-th trial it takes)."""

    @contextmanager
    def open_worker() -> Iterator[Callable[[int], int]]:
        taken = iter(outcomes)

        def run(trial: int) -> int:
            what = next(taken, "ok")
            if what == "lost":
                raise ServerLost(name)
            if what == "bug":
                raise ValueError(f"trial {trial} failed")
            ran.append((name, trial))
            return trial * 10

        yield run

    return open_worker


def test_gather_reruns_a_lost_servers_trial_and_keeps_the_order() -> None:
    ran: list[tuple[str, int]] = []
    openers = [_opener(["ok", "lost"], ran, "a"), _opener([], ran, "b")]
    assert gather(list(range(8)), openers) == [10 * i for i in range(8)]
    assert sorted(t for _, t in ran) == list(range(8))


def test_gather_raises_when_every_server_is_lost_and_on_a_failing_trial() -> None:
    ran: list[tuple[str, int]] = []
    with pytest.raises(AllServersLost, match="every server was lost"):
        gather(list(range(5)), [_opener(["ok", "lost"], ran, "a"), _opener(["lost"], ran, "b")])
    with pytest.raises(ValueError, match="trial"):
        gather(list(range(5)), [_opener(["ok", "bug"], ran, "a"), _opener([], ran, "b")])
    with pytest.raises(ValueError, match="openers"):
        gather([1], [])
