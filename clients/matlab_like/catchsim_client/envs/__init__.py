"""Gymnasium environments of catchsim.

Importing this module registers ``Catch-v0`` under two ids::

    import gymnasium as gym
    env = gym.make("catchsim_client.envs:Catch-v0")   # imports this module, then makes
    env = gym.make("catchsim/Catch-v0")               # once catchsim_client.envs is imported

Gymnasium 1.x reads no plugin entry points (0.26's ``gymnasium.envs`` group is gone), so
the namespaced id needs this module imported first, or the module prefix:
``gym.make("catchsim_client.envs:catchsim/Catch-v0")``.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from catchsim_client.envs.catch import CatchEnv

__all__ = ["CatchEnv", "ENV_IDS"]

ENTRY_POINT = "catchsim_client.envs.catch:CatchEnv"
ENV_IDS = ("catchsim/Catch-v0", "Catch-v0")
"""The registered ids (the same environment)."""

for _id in ENV_IDS:
    if _id not in registry:
        # The environment truncates on its own (max_steps), so no TimeLimit wrapper.
        register(id=_id, entry_point=ENTRY_POINT, max_episode_steps=None)
