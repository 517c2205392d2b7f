"""One throw of ``Catch-v0`` played by a scripted agent and shown in rerun.

The agent sees only the environment's observation (the tracker's samples, never the true
ball): once the ball has left the hand it fits the classical parabola
(:func:`~catchsim_client.predictors.classical.fit_parabola`, gravity fixed) to the ball
samples seen in flight, picks the point of the predicted path nearest the shoulder, and
sends it as the end-effector action. Each step goes to a :class:`~catchsim_client.view.RerunView`
with the predicted path and catch point, so the recording shows what the agent thought.

    python -m catchsim_client.view_demo --record results/view/throw.rrd [--seed 3] [--spawn]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from catchsim_client.envs import CatchEnv
from catchsim_client.predictors.classical import fit_parabola
from catchsim_client.view import RerunView

GRAVITY = 9.81
"""m/s^2, the fit's fixed vertical acceleration."""
OFF_HAND = 0.15
"""m: a ball sample this far from the hand's is taken as in flight."""
MIN_SAMPLES = 4
"""In-flight samples before the first fit."""


class ScriptedCatcher:
    """Classical-fit agent for ``Catch-v0`` with ``action_type="ee"``.

    Parameters
    ----------
    shoulder : ndarray, shape (3,), m
        Centre of the arm's reach (the first joint).
    reach : float, m
        Farthest catch point from the shoulder it aims at.
    """

    def __init__(self, shoulder: NDArray[np.float64], reach: float = 0.7) -> None:
        self.shoulder = shoulder
        self.reach = reach
        self.flight: dict[float, NDArray[np.float64]] = {}
        self.path: NDArray[np.float64] | None = None
        self.goal: NDArray[np.float64] | None = None

    def act(self, obs: dict[str, Any]) -> NDArray[np.float32]:
        """The end-effector target (m, world) for this observation."""
        now = float(obs["time"][0])
        for slot in np.flatnonzero(obs["ball_valid"]):
            ball = obs["ball"][slot].astype(float)
            hand = obs["hand"][slot].astype(float)
            if not obs["hand_valid"][slot] or np.linalg.norm(ball - hand) > OFF_HAND:
                self.flight[round(now - float(obs["sample_age"][slot]), 4)] = ball
        if len(self.flight) >= MIN_SAMPLES:
            times = np.array(sorted(self.flight))
            fit = fit_parabola(times, np.array([self.flight[t] for t in times]), GRAVITY)
            ahead = np.linspace(now, now + 1.5, 301)
            path = fit.position(ahead)
            path = path[path[:, 2] > 0.0]
            if len(path):
                self.path = path
                distance = np.linalg.norm(path - self.shoulder, axis=1)
                best = int(np.argmin(distance))
                if distance[best] <= self.reach:
                    self.goal = path[best]
        target = obs["ee_position"] if self.goal is None else self.goal
        return np.asarray(target, dtype=np.float32)


def play(seed: int, record: Path | None, spawn: bool) -> dict[str, Any]:
    """Play one throw; returns the outcome, steps and frames logged."""
    env = CatchEnv(action_type="ee")
    try:
        obs, _ = env.reset(seed=seed)
        view = RerunView(env.client, record=record, spawn=spawn, camera_every=5)
        view.new_throw()
        agent = ScriptedCatcher(np.asarray(env.client.pose(env.joint_handles[0])["position"]))
        info: dict[str, Any] = {}
        steps = 0
        for _ in range(env.max_steps):
            obs, _, terminated, truncated, info = env.step(agent.act(obs))
            steps += 1
            view.log_step(env.last_reply)
            if agent.path is not None:
                view.log_prediction(agent.path, agent.goal)
            if terminated or truncated:
                break
        view.close()
        return {"outcome": info.get("outcome"), "steps": steps, "frames": view.frames}
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3, help="reset seed (the throw)")
    parser.add_argument("--record", type=Path, default=None, help=".rrd file to write")
    parser.add_argument("--spawn", action="store_true", help="spawn a rerun viewer")
    args = parser.parse_args()
    if args.record is not None:
        args.record.parent.mkdir(parents=True, exist_ok=True)
    print(play(args.seed, args.record, args.spawn or args.record is None))


if __name__ == "__main__":
    main()
