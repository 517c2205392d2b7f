"""Scene files: YAML in ``scenes/`` -> a validated, typed :class:`Scene`.

A scene fixes everything the server simulates: physics and control rates, gravity, the ball,
the robot (URDF, base pose, controlled joints with limits, home posture, catch zone), the
floor, the thrower's throw distribution, the tracker's camera and which privileged reads are
allowed. Units are SI (m, s, rad, kg); frames are world, z up, floor at z = 0.

A bad file raises :class:`SceneError` whose message names the file, the field and why.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from catchsim_server.constants import G, Vec3
from catchsim_server.thrower import ThrowDistribution
from catchsim_server.tracker.config import CameraConfig


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class PhysicsConfig(_Strict):
    """Integration and control rates."""

    physics_dt: float = Field(0.0025, gt=0, le=0.01, description="physics step, s")
    control_dt: float = Field(0.01, gt=0, le=0.1, description="control step, s (100 Hz)")
    gravity: float = Field(G, ge=0, le=20, description="gravity magnitude, m/s^2")

    @model_validator(mode="after")
    def _integer_substeps(self) -> PhysicsConfig:
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"control_dt ({self.control_dt}) must be an integer multiple of physics_dt "
                f"({self.physics_dt}); the ratio is {ratio:.6g}"
            )
        return self

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return round(self.control_dt / self.physics_dt)


class DragConfig(_Strict):
    """Quadratic air drag F = -1/2 rho Cd A |v| v, off by default as in docs/method.md."""

    enabled: bool = False
    drag_coefficient: float = Field(0.47, ge=0, le=2, description="Cd of a sphere, 1")
    air_density: float = Field(1.204, ge=0, le=2, description="rho, kg/m^3")


class BallConfig(_Strict):
    """The thrown ball: a rigid sphere."""

    name: str = "ball"
    radius: float = Field(0.035, gt=0.005, le=0.2, description="m")
    mass: float = Field(0.057, gt=0, le=5, description="kg")
    restitution: float = Field(0.6, ge=0, le=1, description="coefficient of restitution, 1")
    lateral_friction: float = Field(0.5, ge=0, le=2, description="1")
    color: Annotated[list[float], Field(min_length=4, max_length=4)] = [1.0, 0.55, 0.0, 1.0]
    drag: DragConfig = DragConfig()
    collide_with_robot: bool = Field(
        True,
        description="whether the ball bounces off the arm's links; off for point-ball studies",
    )


class JointConfig(_Strict):
    """One controlled joint; limits override the URDF's where given."""

    name: str = Field(description="joint name in the URDF, also its object name")
    lower: float | None = Field(None, description="position lower limit, rad")
    upper: float | None = Field(None, description="position upper limit, rad")
    max_velocity: float | None = Field(None, gt=0, le=50, description="rad/s")
    max_effort: float | None = Field(None, gt=0, le=1e4, description="N m")

    @model_validator(mode="after")
    def _ordered(self) -> JointConfig:
        if self.lower is not None and self.upper is not None and self.lower >= self.upper:
            raise ValueError(f"lower ({self.lower}) must be below upper ({self.upper})")
        return self


class RobotConfig(_Strict):
    """The catching arm."""

    name: str = "robot"
    urdf: str = Field(
        description="'pybullet_data:REL' for a file shipped with pybullet, else a path "
        "relative to the scene file"
    )
    base_position: Vec3 = [0.0, 0.0, 0.0]
    base_rpy: Vec3 = Field([0.0, 0.0, 0.0], description="base roll, pitch, yaw, rad")
    joints: list[JointConfig] = Field(min_length=1, max_length=12)
    home: list[float] = Field(description="home posture, rad, one per joint")
    end_effector_link: str = Field(description="URDF link carrying the catch zone")
    catch_offset: Vec3 = Field(
        [0.0, 0.0, 0.0], description="catch-zone centre in the end-effector link frame, m"
    )
    position_gain: float = Field(0.3, gt=0, le=1, description="PyBullet position gain, 1")

    @model_validator(mode="after")
    def _home_matches(self) -> RobotConfig:
        if len(self.home) != len(self.joints):
            raise ValueError(
                f"home has {len(self.home)} values but {len(self.joints)} joints are listed"
            )
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ValueError(f"joint names repeat: {names}")
        for joint, q in zip(self.joints, self.home, strict=True):
            if not math.isfinite(q):
                raise ValueError(f"home value of {joint.name} is not finite")
            if (joint.lower is not None and q < joint.lower) or (
                joint.upper is not None and q > joint.upper
            ):
                raise ValueError(f"home value {q} of {joint.name} is outside its limits")
        return self


class CatchConfig(_Strict):
    """The catch rule: the ball centre within ``radius`` of the catch-zone centre."""

    radius: float = Field(0.05, gt=0, le=0.5, description="m")


class PrivilegeConfig(_Strict):
    """Reads a real robot could not make."""

    allow_ground_truth: bool = True


class Scene(_Strict):
    """A validated scene.

    Attributes
    ----------
    id : str
        Scene id, used in zenoh key expressions (``catchsim/<id>/...``).
    source : Path
        The file it was read from (set by :func:`load_scene`).
    """

    id: Annotated[str, Field(pattern=r"^[a-z0-9_]+$", max_length=64)]
    description: str = ""
    physics: PhysicsConfig = PhysicsConfig()
    ball: BallConfig = BallConfig()
    robot: RobotConfig
    floor: bool = True
    catch: CatchConfig = CatchConfig()
    throws: ThrowDistribution = ThrowDistribution()
    camera: CameraConfig = CameraConfig()
    privileges: PrivilegeConfig = PrivilegeConfig()
    source: Path | None = Field(None, exclude=True)
    format: Literal[1] = 1

    def resolve_urdf(self) -> tuple[str, str | None]:
        """Return the robot URDF as ``(file, search_path)`` for ``pybullet.loadURDF``."""
        spec = self.robot.urdf
        if spec.startswith("pybullet_data:"):
            import pybullet_data

            return spec.split(":", 1)[1], pybullet_data.getDataPath()
        base = self.source.parent if self.source is not None else scenes_dir()
        return str((base / spec).resolve()), None


class SceneError(ValueError):
    """A scene file that cannot be used; the message names file, field and reason."""


def scenes_dir() -> Path:
    """Folder of the scenes shipped with catchsim (``scenes/`` in the source tree)."""
    return Path(str(resources.files("catchsim_scenes")))


def available_scenes() -> list[str]:
    """Names of the shipped scenes."""
    return sorted(p.stem for p in scenes_dir().glob("*.yaml"))


def scene_path(name_or_path: str | Path) -> Path:
    """Map a scene NAME (a file in ``scenes/``) or a PATH to the file."""
    candidate = Path(name_or_path)
    if candidate.suffix in {".yaml", ".yml"} or candidate.exists():
        return candidate
    return scenes_dir() / f"{name_or_path}.yaml"


def load_scene(name_or_path: str | Path) -> Scene:
    """Read and validate a scene.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped scene name (``catch_6dof``) or a path to a YAML file.

    Raises
    ------
    SceneError
        The file is missing, is not YAML, or a field is invalid.
    """
    path = scene_path(name_or_path)
    if not path.is_file():
        raise SceneError(
            f"{path}: no such scene file (shipped scenes: {', '.join(available_scenes())})"
        )
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise SceneError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise SceneError(f"{path}: the top level must be a mapping of fields")
    try:
        scene = Scene.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(
            f"field '{'.'.join(str(p) for p in err['loc']) or '<root>'}': {err['msg']}"
            for err in exc.errors()
        )
        raise SceneError(f"{path}: {problems}") from exc
    return scene.model_copy(update={"source": path.resolve()})
