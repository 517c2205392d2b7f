"""The depth-camera tracker (placeholder until the rendering tracker lands: no samples)."""

from __future__ import annotations

from catchsim_server.scene import Scene
from catchsim_server.world import World


class Tracker:
    """Produces timestamped 3-D samples of the hand and the ball at the camera rate."""

    def __init__(self, world: World, scene: Scene, seed: int) -> None:
        self.world = world
        self.scene = scene
        self.seed = seed

    def after_physics_step(self, t: float, step: int) -> None:
        """Called after every physics step at simulation time ``t`` (s)."""

    def take_samples(self) -> list[dict]:
        """Samples produced since the last call."""
        return []
