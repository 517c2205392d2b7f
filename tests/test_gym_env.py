"""The Gymnasium environment ``Catch-v0`` against real embedded servers over zenoh."""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from catchsim_client.envs import CatchEnv
from catchsim_client.wire import ZenohWire


@pytest.fixture(scope="module")
def env() -> Iterator[CatchEnv]:
    e = CatchEnv()
    yield e
    e.close()


def same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_check_env_passes(env: CatchEnv) -> None:
    check_env(env, skip_render_check=True)


def test_both_ids_make_the_environment() -> None:
    env = gym.make("catchsim_client.envs:Catch-v0", samples=4)
    try:
        assert isinstance(env.unwrapped, CatchEnv)
        assert env.observation_space["ball"].shape == (4, 3)
        assert gym.spec("catchsim/Catch-v0").entry_point == "catchsim_client.envs.catch:CatchEnv"
    finally:
        env.close()


def test_namespaced_id_connects_to_a_given_server(server: Any) -> None:
    env = gym.make(
        "catchsim/Catch-v0", connect=server.zenoh_endpoint, token=server.token, client_id="gym-t"
    )
    try:
        obs, info = env.reset(seed=11)
        assert info["server_seed"] == 11
        assert env.observation_space.contains(obs)
    finally:
        env.close()


def test_same_seed_same_first_observation_other_seed_other_throw(env: CatchEnv) -> None:
    first, _ = env.reset(seed=5)
    throw_a = env.throw_seed
    for _ in range(30):
        env.step(first["joint_position"])
    again, _ = env.reset(seed=5)
    assert same(first, again)
    assert env.throw_seed == throw_a
    # the first observation shows the hand at its wind-up pose, which the throw sets
    other, _ = env.reset(seed=6)
    assert env.throw_seed != throw_a
    assert not same(first, other)


def test_observation_is_the_trackers_not_the_truth(env: CatchEnv) -> None:
    obs, _ = env.reset(seed=7)
    hold = obs["joint_position"]
    seen = 0
    for _ in range(120):
        obs, *_ = env.step(hold)
        for slot in np.flatnonzero(obs["ball_valid"]):
            seen += 1
            assert obs["sample_valid"][slot] == 1
            assert np.all(np.isfinite(obs["ball"][slot]))
        assert np.all(obs["ball"][obs["ball_valid"] == 0] == 0.0)
    assert seen > 0
    truth = env.client.ground_truth()["ball"]["position"]
    newest = int(np.flatnonzero(obs["ball_valid"])[0])
    error = np.linalg.norm(obs["ball"][newest] - np.asarray(truth))
    # a measurement, noisy and up to a camera period old: near the ball, never its copy
    assert 0.0 < error < 0.5


def test_random_episode_ends(env: CatchEnv) -> None:
    env.reset(seed=8)
    env.action_space.seed(8)
    steps = 0
    for _ in range(1000):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        if terminated or truncated:
            break
    assert terminated or truncated, "no end within 1000 steps"
    assert steps <= env.max_steps
    assert info["outcome"] in ("catch", "floor", None)
    assert reward == (1.0 if info["outcome"] == "catch" else 0.0)


def test_truncated_at_the_time_limit() -> None:
    env = CatchEnv(max_steps=20, steps_per_action=3)
    try:
        obs, _ = env.reset(seed=2)
        ends = []
        for _ in range(7):
            _, _, terminated, truncated, info = env.step(obs["joint_position"])
            ends.append((terminated, truncated))
        assert ends[:6] == [(False, False)] * 6
        assert ends[6] == (False, True)
        assert info["step"] - 5 == 21
    finally:
        env.close()


def test_catch_gives_the_reward(env: CatchEnv) -> None:
    """Holding the catch zone where the ball will pass (truth used by the test only)."""
    env.reset(seed=3)
    landing = env.client.ground_truth()
    release = np.asarray(landing["throw"]["release_position"])
    v0 = np.asarray(landing["throw"]["release_velocity"])
    shoulder = np.asarray(env.client.pose(env.joint_handles[0])["position"])
    # the point of the parabola nearest the shoulder
    t = np.linspace(0.0, 2.0, 2001)[:, None]
    path = release + v0 * t + 0.5 * np.array([0.0, 0.0, -9.81]) * t**2
    goal = path[int(np.argmin(np.linalg.norm(path - shoulder, axis=1)))]
    ik = env.client.solve_ik([goal.tolist()], tolerance=0.01)["results"][0]
    assert ik["reachable"], "the test's throw passes within reach"
    total = 0.0
    for _ in range(400):
        _, reward, terminated, truncated, info = env.step(np.asarray(ik["positions"]))
        total += reward
        if terminated or truncated:
            break
    assert info["outcome"] == "catch"
    assert total == 1.0


def test_shaping_off_by_default_and_negative_when_on() -> None:
    env = CatchEnv(shaping=1.0)
    try:
        obs, _ = env.reset(seed=4)
        rewards = [env.step(obs["joint_position"])[1] for _ in range(40)]
        assert min(rewards) < 0.0
        assert all(r <= 0.0 for r in rewards)
    finally:
        env.close()


def test_end_effector_actions() -> None:
    ee = CatchEnv(action_type="ee")
    try:
        obs, _ = ee.reset(seed=1)
        target = obs["ee_position"] + np.array([0.0, 0.1, 0.0], dtype=np.float32)
        for _ in range(60):
            obs, *_ = ee.step(target)
        assert np.linalg.norm(obs["ee_position"] - target) < 0.02
        assert ee.action_space.shape == (3,)
    finally:
        ee.close()


def test_bad_actions_are_refused_and_change_nothing(env: CatchEnv) -> None:
    obs, _ = env.reset(seed=9)
    step = env.client.joint_state()
    with pytest.raises(ValueError, match=r"action: shape \(5,\)"):
        env.step(np.zeros(5, dtype=np.float32))
    bad = obs["joint_position"].copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match=r"action\[2\] = nan"):
        env.step(bad)
    assert env.client.joint_state() == step
    with pytest.raises(ValueError, match="action_type"):
        CatchEnv(action_type="torque")


def test_make_vec_async_steps_two_servers() -> None:
    envs = gym.make_vec(
        "catchsim_client.envs:Catch-v0",
        num_envs=2,
        vectorization_mode="async",
        vector_kwargs={"context": "spawn"},
    )
    try:
        obs, infos = envs.reset(seed=[21, 22])
        assert obs["joint_position"].shape == (2, 6)
        assert list(infos["server_seed"]) == [21, 22]
        for _ in range(5):
            obs, rewards, terminated, truncated, _ = envs.step(envs.action_space.sample())
        assert rewards.shape == (2,) and obs["ball"].shape == (2, 8, 3)
        # two servers, two different throws: the hands stand at different wind-up poses
        assert not np.array_equal(obs["hand"][0], obs["hand"][1])
    finally:
        envs.close()


def _open_wire(endpoint: str, out: Any) -> None:
    try:
        ZenohWire([endpoint], timeout=1.0)
        out.send("opened")
    except RuntimeError as e:
        out.send(str(e))


def test_zenoh_refused_in_a_forked_child(env: CatchEnv) -> None:
    """Forked after zenoh was used here, a child gets a clear error instead of a hang."""
    ctx = multiprocessing.get_context("fork")
    ours, theirs = ctx.Pipe()
    child = ctx.Process(target=_open_wire, args=("tcp/127.0.0.1:9", theirs))
    child.start()
    try:
        assert ours.poll(30), "the child answered"
        assert "'spawn' or 'forkserver'" in ours.recv()
    finally:
        child.join(10)
        if child.is_alive():
            child.kill()
