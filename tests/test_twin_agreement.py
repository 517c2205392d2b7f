"""The kinematic twin (``catchsim_client.control.sim3r``) against a served ``catch_3r`` scene.

Both judge a throw with :class:`catchsim_server.catching.CatchRule` built from the scene.
The oracle drives the arm in both (it needs no network and no tracker): the true flight
from ``get_ground_truth`` on the server, ``trial_from_throw`` of the same seeded throw in
the twin.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

from catchsim_client.client import Client
from catchsim_client.control.arm3r import Arm3R
from catchsim_client.control.catch_point import select_catch_point
from catchsim_client.control.ik import STOP_TOLERANCE, ik_step
from catchsim_client.control.sim3r import CATCH_RULE, simulate_trial
from catchsim_client.control.strategies import OraclePredictor
from catchsim_client.control.trial import trial_from_throw
from catchsim_client.embedded import EmbeddedServer
from catchsim_client.experiments.server_trial import (
    IDLE_STEPS,
    MAX_STEPS,
    TrialLog,
    run_server_trial,
    truth_from_ground_truth,
)
from catchsim_server.scene import load_scene, scene_path, scenes_dir
from catchsim_server.thrower import throw_from_seed, throw_seed

SCENE = load_scene("catch_3r")
QDOT_MAX = 3.0
SEEDS = range(30)
"""Reset seeds of the agreement test (their first throws, ``throw_seed(seed, 0)``)."""
REPLAY_SEEDS = range(6)
"""Reset seeds of the exact replay (each costs one request per physics step of flight)."""
ALLOWED_DISAGREEMENTS = 2


@pytest.fixture(scope="module")
def catch_3r() -> Iterator[Client]:
    """A ``catch_3r`` server in synchronous mode (its seed is reset per trial)."""
    with EmbeddedServer("catch_3r", seed=0) as srv, Client.zenoh([srv.zenoh_endpoint]) as c:
        c.set_synchronous(True)
        yield c
        c.stop()


def _server_trial(client: Client, seed: int) -> TrialLog:
    dt = float(client.info()["control_dt"])
    return run_server_trial(
        client, OraclePredictor(), seed, Arm3R(), QDOT_MAX, STOP_TOLERANCE, dt=dt
    )


def _twin_trial(seed: int):
    trial = trial_from_throw(throw_from_seed(throw_seed(seed, 0), SCENE.throws))
    return simulate_trial(trial, OraclePredictor(), Arm3R(), qdot_max=QDOT_MAX)


def test_the_twin_applies_the_served_scenes_catch_rule(catch_3r: Client) -> None:
    assert CATCH_RULE.radius == catch_3r.info()["catch_radius"] == SCENE.catch.radius
    assert CATCH_RULE.ball_radius == SCENE.ball.radius


@pytest.mark.slow
def test_twin_and_server_give_the_same_outcomes_on_the_same_throws(catch_3r: Client) -> None:
    """The oracle on 30 seeded throws, in the twin and closed loop over zenoh.

    Measured over seeds 0 to 299: 300 of 300 outcomes equal; of the 287 catches, 285 on
    the same 2.5 ms physics step and 2 one step apart (seeds 96 and 230: the twin's hand
    is inside the radius a step earlier, at 4.98 and 4.88 cm). Seeds 0 to 29 here: 30 of 30
    outcomes and all 28 catch steps equal.

    Equality is not guaranteed, since the paths differ. The twin's joints take the
    commanded velocity at once; on the server, q2 lags 6e-4 to 8e-4 rad in the first tick
    from rest (its 50 N m motor effort cannot give links 2 and 3 the commanded 3 rad/s in
    one physics step; with a 5000 N m effort the lag is 3e-6 rad), and q3 drifts about
    6.5e-6 rad per tick under the links' weight. The loop reads the measured joints, so
    the paths drift apart: joints up to 0.065 rad apart, and the ball-to-hand distances at
    a common catch step 0.13 mm apart on average, over 1 mm in 4 of 285, 13 mm at most
    (seed 242, where the nearest reachable point the oracle heads for moves by 1.2 cm).
    The twin started with q2 7e-4 rad low reproduces seed 242's distance and the joint
    gaps of seeds 8 and 33, so the first-tick lag is the main cause. An outcome can flip
    only when the closest approach passes within about a millimetre of the 5 cm radius;
    the allowance of 2 of 30 (outcomes, and catch steps one step apart) covers such a
    throw under other float rounding. A clock or sampling error fails by far more:
    judging every 10 ms instead of every physics step moves 14 of the 28 catches by more
    than one step.
    """
    logs = [_server_trial(catch_3r, seed) for seed in SEEDS]
    twins = [_twin_trial(seed) for seed in SEEDS]
    for log, twin in zip(logs, twins, strict=True):
        assert log.outcome in ("catch", "floor")
        # the same throw: the twin's first judged step follows the server's release step
        assert log.release_time == pytest.approx(twin.release_time, abs=SCENE.physics.physics_dt)
    server = np.array([log.success for log in logs])
    twin = np.array([r.success for r in twins])
    # both outcomes occur, so agreement is not one outcome everywhere
    assert server.any() and not server.all()
    assert np.sum(server != twin) <= ALLOWED_DISAGREEMENTS
    both = server & twin
    server_t = np.array([log.event_time for log in logs])[both]
    twin_t = np.array([r.catch_time for r in twins])[both]
    moved = np.abs(server_t - twin_t)
    assert np.sum(moved > 1e-9) <= ALLOWED_DISAGREEMENTS
    assert moved.max() <= SCENE.physics.physics_dt + 1e-9


def _fine_scene(tmp: Path) -> Path:
    """``catch_3r`` with one physics step per control step, physics unchanged."""
    data = yaml.safe_load(scene_path("catch_3r").read_text())
    data["robot"]["urdf"] = str((scenes_dir() / data["robot"]["urdf"]).resolve())
    data["physics"]["control_dt"] = data["physics"]["physics_dt"]
    path = tmp / "catch_3r_fine.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _fine_trial(client: Client, seed: int, arm: Arm3R) -> dict:
    """The oracle at 100 Hz on a server stepped one physics step per request.

    Each 10 ms command is sent with the first of its physics steps and held by the motors
    for the others, as ``catch_3r`` holds it over one control step. From the tick of the
    release on, the catch-zone centre (the ``end_effector`` link's pose) and the joints are
    read after every physics step.
    """
    h = float(client.info()["control_dt"])
    substeps = SCENE.physics.substeps
    dt = substeps * h
    client.reset(seed=seed)
    client.start()
    reply = client.step(n=IDLE_STEPS * substeps)
    t_start = float(client.call("throw")["start_time"])
    gt = client.call("get_ground_truth")
    truth = truth_from_ground_truth(gt, t_start)
    release = float(gt["release_time"]) - t_start
    q = np.asarray(reply["joints"]["positions"], dtype=float)
    ee = client.call("get_object_handle", name="end_effector")["handle"]
    target = None
    times, hands, joints, events = [], [], [], []
    for k in range(MAX_STEPS):
        t = k * dt
        catch_point = select_catch_point(arm, truth, t, arm.forward(q))
        if catch_point is not None:
            target = catch_point.position
        q_next = q if target is None else ik_step(arm, q, target, dt, QDOT_MAX, STOP_TOLERANCE)
        qdot = (q_next - q) / dt
        fine = t + dt >= release - h
        for i in range(substeps if fine else 1):
            n = 1 if fine else substeps
            reply = client.step(n=n, velocities=qdot) if i == 0 else client.step()
            q = np.asarray(reply["joints"]["positions"], dtype=float)
            if fine:
                times.append(float(reply["time"]) - t_start)
                hands.append(client.pose(ee)["position"])
                joints.append(q)
            events.extend(reply["events"])
            if any(e["type"] in ("catch", "floor") for e in events):
                return {
                    "truth": truth,
                    "times": np.array(times),
                    "hands": np.array(hands),
                    "joints": np.array(joints),
                    "events": events,
                    "t_start": t_start,
                }
    raise AssertionError(f"seed {seed}: no outcome in {MAX_STEPS} control steps")


@pytest.mark.slow
def test_the_servers_hand_path_under_the_twins_rule_gives_the_servers_outcome(
    catch_3r: Client, tmp_path: Path
) -> None:
    """Identical paths, identical outcomes: the design's guarantee, asserted exactly.

    The server's catch-zone centre at every physics step and the true ball at the same
    instants (the world keeps the flight on the parabola at every step, to 1e-14 m) go
    through the twin's rule; it must end on the server's step with the server's outcome
    and distance. The fine server runs ``catch_3r``'s physics: its events equal those of
    the ``catch_3r`` server for the same seeds. The twin's forward kinematics of the
    measured joints gives the same hand to within 1e-7 m (measured: at most 4.5e-8 m,
    single-precision rounding in PyBullet's model of the URDF).
    """
    arm = Arm3R()
    with (
        EmbeddedServer(str(_fine_scene(tmp_path)), seed=0) as srv,
        Client.zenoh([srv.zenoh_endpoint]) as fine,
    ):
        fine.set_synchronous(True)
        runs = [_fine_trial(fine, seed, arm) for seed in REPLAY_SEEDS]
        fine.stop()
    outcomes = []
    for seed, run in zip(REPLAY_SEEDS, runs, strict=True):
        release = next(e for e in run["events"] if e["type"] == "release")
        end = next(e for e in run["events"] if e["type"] in ("catch", "floor"))
        t_release = release["time"] - run["t_start"]
        t_end = end["time"] - run["t_start"]
        after = run["times"] > t_release + 1e-9
        times, hands = run["times"][after], run["hands"][after]
        ball = run["truth"].position(np.concatenate([[t_release], times]))
        index, outcome, distances = CATCH_RULE.first_outcome(ball, hands)
        assert outcome == end["type"], seed
        assert times[index] == pytest.approx(t_end, abs=1e-9)
        assert distances[-1] == pytest.approx(end["distance"], abs=1e-12)
        assert np.abs(arm.forward(run["joints"][after]) - hands).max() < 1e-7
        outcomes.append(outcome)

        served = _server_trial(catch_3r, seed)
        assert (served.outcome, served.event_time) == (end["type"], pytest.approx(t_end, abs=1e-9))
        assert served.event_distance == pytest.approx(end["distance"], abs=1e-12)
    assert "catch" in outcomes
