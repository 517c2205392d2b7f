"""The 6-DOF catch: catch-point choice and the re-targeted DMP on synthetic input, a catch
over the real server (zenoh, ideal tracker), and the quick study end to end."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from catchsim_client.control.catch6 import (
    Catch6Controller,
    IKBatch,
    Region,
    choose_catch,
    demonstration_dmp,
    path_joint_velocity,
    path_samples,
    time_needed,
)
from catchsim_client.control.strategies import DelayedOracle, Observations
from catchsim_client.predictors.parabola import Parabola

SHOULDER = np.array([0.0, 0.0, 0.867])
REACH = 0.7


def sphere_reach(targets: np.ndarray, seed: np.ndarray, approach: object) -> IKBatch:
    """Input data for the controller: a 'posture' that is the point itself, reachable inside
    a 0.7 m sphere (joint distance = Cartesian distance, so travel times are easy to state)."""
    d = np.linalg.norm(targets - SHOULDER, axis=1)
    return IKBatch(
        positions=targets.copy(), reachable=d <= REACH, residual=np.maximum(d - REACH, 0)
    )


def _flight() -> Parabola:
    """A throw from 3.5 m that passes 0.35 m in front of the shoulder at shoulder height."""
    return Parabola.from_release([3.5, 0.0, 1.2], [-5.0, 0.0, 2.0], 0.0)


def test_the_earliest_sample_reached_in_time_is_chosen() -> None:
    flight = _flight()
    region = Region(SHOULDER, 0.9)
    t, p = path_samples(flight, 0.0, region, spacing=0.01)
    assert len(t) > 0 and np.all(np.linalg.norm(p - SHOULDER, axis=1) <= 0.9)
    ik = sphere_reach(p, np.zeros(3), None)
    start = SHOULDER + [0.3, 0.0, 0.0]
    fast = choose_catch(t, p, flight.velocity(t), ik, start, np.full(3, 10.0), 0.0, margin=1.0)
    assert fast is not None and fast.on_time
    # fast arm: the first reachable sample
    assert fast.time == pytest.approx(t[np.argmax(ik.reachable)])
    slow = choose_catch(t, p, flight.velocity(t), ik, start, np.full(3, 0.5), 0.0, margin=1.0)
    assert slow is not None and slow.on_time and slow.time > fast.time
    # the slow arm's choice is the first on-time one: every earlier reachable one is late
    need = time_needed(start, ik.positions, np.full(3, 0.5), 1.0)
    earlier = ik.reachable & (t < slow.time)
    assert np.all(t[earlier] < need[earlier])
    assert slow.time >= slow.time_needed


def test_no_reachable_sample_gives_none_and_a_late_arm_gets_its_best_effort() -> None:
    flight = _flight()
    t, p = path_samples(flight, 0.0, Region(SHOULDER, 0.9), spacing=0.01)
    unreachable = IKBatch(p.copy(), np.zeros(len(t), dtype=bool), np.ones(len(t)))
    v = flight.velocity(t)
    assert choose_catch(t, p, v, unreachable, SHOULDER, np.ones(3), 0.0) is None
    ik = sphere_reach(p, np.zeros(3), None)
    late = choose_catch(t, p, v, ik, SHOULDER + [0, 0, -5.0], np.ones(3), 0.0)
    assert late is not None and not late.on_time
    slack = (t - 0.0) - time_needed(SHOULDER + [0, 0, -5.0], ik.positions, np.ones(3))
    assert late.time == pytest.approx(t[ik.reachable][np.argmax(slack[ik.reachable])])


def test_the_nearest_rule_takes_the_on_time_sample_needing_the_least_joint_time() -> None:
    flight = _flight()
    t, p = path_samples(flight, 0.0, Region(SHOULDER, 0.9), spacing=0.01)
    ik = sphere_reach(p, np.zeros(3), None)
    v = flight.velocity(t)
    # the hand waits 2 cm off the middle of the reachable stretch
    middle = np.flatnonzero(ik.reachable)[ik.reachable.sum() // 2]
    start = p[middle] + [0.0, 0.0, 0.02]
    qdot = np.full(3, 2.0)
    near = choose_catch(t, p, v, ik, start, qdot, 0.0, margin=2.0, rule="nearest")
    first = choose_catch(t, p, v, ik, start, qdot, 0.0, margin=2.0, rule="earliest")
    assert near is not None and first is not None and near.on_time and first.on_time
    need = time_needed(start, ik.positions, qdot, 2.0)
    on_time = ik.reachable & (t >= need)
    assert near.time_needed == pytest.approx(need[on_time].min())
    # the earliest on-time sample is the path's entry, the nearest the one by the hand
    assert near.time > first.time and near.time_needed < first.time_needed


def test_path_joint_velocity_differences_consecutive_postures_but_not_across_a_branch() -> None:
    t = np.arange(5) * 0.01
    q = np.outer(t, [1.0, -2.0])
    np.testing.assert_allclose(path_joint_velocity(t, q), np.tile([1.0, -2.0], (5, 1)))
    flipped = q.copy()
    flipped[3:, 0] += 3.0  # another IK branch from sample 3 on
    qd = path_joint_velocity(t, flipped)
    # samples 2 and 3 keep their one-sided difference on their own branch
    np.testing.assert_allclose(qd[2], [1.0, -2.0])
    np.testing.assert_allclose(qd[3], [1.0, -2.0])
    assert path_joint_velocity(t[:1], q[:1]).shape == (1, 2)


def test_a_path_that_misses_the_region_gives_no_samples() -> None:
    far = Parabola.from_release([3.5, 3.0, 1.2], [-5.0, 0.0, 2.0], 0.0)
    t, p = path_samples(far, 0.0, Region(SHOULDER, 0.9))
    assert t.shape == (0,) and p.shape == (0, 3)


@pytest.mark.parametrize("space", ["joint", "cartesian"])
def test_the_dmp_meets_a_retargeted_catch_point_on_time_with_the_final_velocity(
    space: str,
) -> None:
    dt = 0.01
    # in the sphere model a posture is its point, so both spaces must give the same move
    controller = Catch6Controller(
        demonstration_dmp(),
        sphere_reach,
        np.full(3, 10.0),
        Region(SHOULDER, 0.9),
        dt,
        space=space,
        rule="earliest",
    )
    ee = SHOULDER + [0.3, 0.0, 0.0]
    first = controller.plan(_flight(), 0.0, ee, ee)
    assert first is not None
    # half-way, a corrected prediction: the ball arrives 10 cm higher
    corrected = Parabola.from_release([3.5, 0.0, 1.3], [-5.0, 0.0, 2.0], 0.0)
    y, t = ee, 0.0
    positions = []
    while t < first.time - 1e-9:
        if abs(t - 0.2) < 1e-9:
            target = controller.plan(corrected, t, y, y)
        y = controller.command()
        t = round(t + dt, 10)
        positions.append(y)
    assert target.position[2] != pytest.approx(first.position[2])
    k = int(round(target.time / dt)) - 1
    assert np.linalg.norm(positions[k] - target.position) < 0.01
    velocity = (positions[k] - positions[k - 1]) / dt
    if space == "cartesian":
        wanted = controller.final_velocity(target.ball_velocity)
    else:
        wanted = controller.final_joint_velocity(target.joint_velocity)
        # the path's joint velocity is the ball's here (posture = point)
        np.testing.assert_allclose(target.joint_velocity, target.ball_velocity, atol=1e-6)
    assert np.linalg.norm(velocity - wanted) < 0.1 * np.linalg.norm(wanted) + 0.02


def test_the_final_velocity_is_a_capped_fraction_of_the_ball_velocity() -> None:
    controller = Catch6Controller(
        demonstration_dmp(), sphere_reach, np.ones(3), Region(SHOULDER, 0.9), 0.01
    )
    slow = controller.final_velocity(np.array([-2.0, 0.0, 0.0]))
    np.testing.assert_allclose(slow, [-0.4, 0.0, 0.0])
    fast = controller.final_velocity(np.array([-6.0, 0.0, -8.0]))
    assert np.linalg.norm(fast) == pytest.approx(controller.max_final_speed)


CAUGHT_SEED = 600_000
"""Reset seed of the fair throw (trial 0 of the study's base seed 0): aimed inside the
scene's aim sphere, its true flight passes 0.27 m from the xArm6's shoulder, deep inside
the 0.8 m reach, about 1 s after the throw; the test checks both before judging the catch."""


def test_a_throw_through_the_reach_is_caught_over_zenoh_with_the_ideal_tracker() -> None:
    from catchsim_client.client import Client
    from catchsim_client.control.catch6 import xarm6_region
    from catchsim_client.control.strategies import ClassicalStrategy
    from catchsim_client.embedded import EmbeddedServer
    from catchsim_client.experiments.catch6 import idle_steps
    from catchsim_client.experiments.catch6_trial import (
        reachable_samples,
        run_catch6_trial,
        server_reach,
    )
    from catchsim_client.experiments.server_trial import ReleaseDetector
    from catchsim_server.scene import load_scene

    scene = load_scene("catch_6dof")
    region = xarm6_region(scene.robot.base_position)
    with (
        EmbeddedServer("catch_6dof", seed=0, extra_args=["--camera", "ideal"]) as srv,
        Client.zenoh([srv.zenoh_endpoint]) as client,
    ):
        client.set_synchronous(True)
        info = client.info()
        reach, calls = server_reach(client)
        qdot_max = info["joint_max_velocity"]
        controller = Catch6Controller(
            demonstration_dmp(n_dims=len(qdot_max)), reach, qdot_max, region, info["control_dt"]
        )
        log = run_catch6_trial(
            client,
            ClassicalStrategy(5),
            controller,
            CAUGHT_SEED,
            idle_steps(scene),
            ReleaseDetector(min_samples=5),
            calls,
        )
        reached = reachable_samples(reach, region, log.truth, log.q[0])
        # the same throw 2 m to the robot's side never comes within reach
        aside = dataclasses.replace(log.truth, p0=log.truth.p0 + [0.0, 2.0, 0.0])
        missed = reachable_samples(reach, region, aside, log.q[0])
        client.stop()
    t = np.linspace(log.truth.t0, log.truth.time_at_height(0.0), 400)
    nearest = np.linalg.norm(log.truth.position(t) - region.center, axis=1).min()
    assert log.inside_aim and nearest < 0.5
    assert log.outcome == "catch", (log.outcome, log.closest_approach())
    assert log.closest_approach() <= info["catch_radius"]
    # one solve_ik per re-plan, none once the plan is frozen just before the catch
    assert len(log.plan_t) > 3 and 0 < len(log.ik_call_s) <= len(log.plan_t)
    # the hand moved: the catch is not a ball falling into a resting hand
    assert np.linalg.norm(log.ee[-1] - log.ee[0]) > 0.05
    assert reached > 0 and missed == 0


@pytest.mark.slow
def test_the_quick_study_runs_end_to_end(tmp_path: Path) -> None:
    from catchsim_client.cli import main

    out = tmp_path / "out"
    methods = ("classical", "oracle", "oracle_from_m")
    argv = ["experiment", "catch6", "--quick", "--trials", "2", "--methods", ",".join(methods)]
    argv += ["--train-noise", "camera"]
    assert main([*argv, "--out", str(out), "--cache", str(tmp_path / "cache")]) == 0
    assert json.loads((out / "summary.json").read_text())["train_noise"] == "camera"
    manifests = (tmp_path / "cache" / "datasets").glob("*/manifest.json")
    modes = {json.loads(m.read_text())["noise"]["mode"] for m in manifests}
    assert modes == {"depth"}
    with (out / "trials.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {(r["perception"], r["method"]) for r in rows} == {
        (p, m) for p in ("camera", "ideal") for m in methods
    }
    assert len(rows) == 12
    # counted once per throw, the same for every method and perception of that throw
    per_seed = {(r["seed"], r["flight_reachable_samples"]) for r in rows}
    assert len(per_seed) == 2 and all(int(n) >= 0 for _, n in per_seed)
    assert all(r["outcome"] in ("catch", "floor") for r in rows)
    success = (out / "success.md").read_text()
    assert "ci95_low" in success
    for name in ("example_path.png", "joints.png", "dmp_goals.png", "success.png"):
        assert (out / name).stat().st_size > 0
    with (out / "success.csv").open() as fh:
        table = list(csv.DictReader(fh))
    for row in table:
        assert float(row["ci95_low"]) <= float(row["success"]) <= float(row["ci95_high"])
        assert 0 <= int(row["reachable_caught"]) <= int(row["reachable_n"]) <= 2


def test_camera_training_noise_needs_the_sensor_setting(tmp_path: Path) -> None:
    from catchsim_client.cli import main

    argv = ["experiment", "catch6", "--quick", "--train-noise", "camera", "--noise"]
    with pytest.raises(SystemExit, match="needs --noise sensor"):
        main([*argv, "dissertation", "--out", str(tmp_path), "--cache", str(tmp_path)])
    assert not (tmp_path / "datasets").exists()


def test_the_network_window_is_an_option_and_must_be_positive() -> None:
    from catchsim_client.cli import build_parser
    from catchsim_client.experiments.catch6 import L_CAMERA, study_config
    from catchsim_server.scene import load_scene

    def config(*flags: str) -> int:
        argv = ["experiment", "catch6", *flags]
        return study_config(build_parser(argv).parse_args(argv), scene).L

    scene = load_scene("catch_6dof")
    assert config() == L_CAMERA and config("--phase-a-samples", "6") == 6
    with pytest.raises(SystemExit, match="at least 1"):
        config("--phase-a-samples", "0")


def test_validation_throws_never_overlap_the_study_throws() -> None:
    from catchsim_client.experiments.catch6 import trial_seeds

    for seed in (0, 3):
        study, validation = trial_seeds(seed, 500), trial_seeds(seed, 500, validation=True)
        assert len(set(validation)) == 500 and not set(study) & set(validation)
        assert validation == trial_seeds(seed + 1, 500)


def _observations(n_phase_a: int, n_flight: int, truth: Parabola) -> Observations:
    return Observations(
        t=0.5,
        phase_a=np.zeros((n_phase_a, 6)),
        phase_a_t=np.linspace(0.0, 0.3, n_phase_a),
        flight=np.zeros((n_flight, 3)),
        flight_t=np.linspace(0.4, 0.5, n_flight),
        truth=truth,
    )


def test_the_delayed_oracle_starts_when_the_real_predictor_would() -> None:
    truth = _flight()
    perfect_anticipation = DelayedOracle(phase_a_samples=10, flight_samples=6)
    assert perfect_anticipation(0, _observations(9, 0, truth)) is None
    assert perfect_anticipation(0, _observations(10, 0, truth)) is truth
    # a throw with a short phase A: the flight samples start it, as they switch anticipation
    assert perfect_anticipation(0, _observations(7, 5, truth)) is None
    assert perfect_anticipation(0, _observations(7, 6, truth)) is truth
    perfect_fit = DelayedOracle(phase_a_samples=None, flight_samples=5)
    assert perfect_fit(0, _observations(30, 4, truth)) is None
    assert perfect_fit(0, _observations(30, 5, truth)) is truth
    with pytest.raises(ValueError):
        DelayedOracle(None, 0)


def test_the_ideal_scene_file_carries_the_snr_power_rule(tmp_path: Path) -> None:
    from catchsim_client.experiments.catch6 import write_ideal_scene
    from catchsim_client.experiments.server_catch import write_scene
    from catchsim_server.scene import load_scene

    for power in ("variation", "measured"):
        for write in (write_ideal_scene, write_scene):
            noise = load_scene(write(tmp_path / power, power)).camera.noise
            assert (noise.model, noise.snr_db, noise.power) == ("snr", 40.0, power)


def test_the_fused_filter_takes_each_perception_rows_noise_model() -> None:
    from catchsim_client.experiments.catch6 import fused_noise
    from catchsim_client.predictors.fused import CameraNoise, SnrNoise
    from catchsim_server.scene import load_scene

    scene = load_scene("catch_6dof")
    camera = fused_noise(scene, "camera")
    assert isinstance(camera, CameraNoise)
    assert camera.camera_position == tuple(scene.camera.position)
    assert camera.k == scene.camera.noise.k
    ideal = fused_noise(scene, "ideal")
    assert isinstance(ideal, SnrNoise)
    assert (ideal.snr_db, ideal.rate_hz) == (40.0, scene.camera.rate_hz)
    assert ideal.power == "variation"
    assert fused_noise(scene, "ideal", "measured").power == "measured"
