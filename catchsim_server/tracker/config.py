"""The tracker's camera and noise settings, as a scene section (``camera:``).

Kept apart from ``tracker.py`` so a scene can be validated without importing the renderer.
Defaults follow a Kinect-v1-like depth camera (57 x 43 deg field of view, 0.4 to 8 m) run at
160 x 120 and 30 Hz, 4 m to the side of the throw so the thrower and the catch zone are both
in view.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from catchsim_server.constants import Vec3
from catchsim_server.tracker.noise import NoisePower


class NoiseConfig(BaseModel):
    """Measurement noise of the 3-D points the tracker reports.

    ``depth``: sigma_z = sigma0 + k z^2 along the optical axis (z in m) and lateral noise
    sigma_xy = lateral_k z (~0.8 px at a 585 px focal length); ``snr``: docs/method.md's white
    Gaussian noise at ``snr_db`` per coordinate series against its ``power``: ``variation``
    (its variance, independent of where the world origin is) or ``measured`` (its mean
    square, the dissertation's rule); ``none``: exact.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    model: Literal["depth", "snr", "none"] = "depth"
    snr_db: float = Field(40.0, ge=0, le=120, description="dB, for model 'snr'")
    power: NoisePower = Field(
        "variation",
        description="for model 'snr': the SNR against each series' variance ('variation') or "
        "its mean square ('measured', the dissertation's)",
    )
    sigma0: float = Field(0.0, ge=0, le=0.1, description="m, for model 'depth'")
    k: float = Field(1.425e-3, ge=0, le=0.1, description="1/m, sigma_z = sigma0 + k z^2")
    lateral_k: float = Field(
        1.4e-3, ge=0, le=0.1, description="m/m, sigma_x = sigma_y = lateral_k z, for 'depth'"
    )


class CameraConfig(BaseModel):
    """A pinhole depth camera rendered headless by PyBullet (TinyRenderer)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    name: str = "depth_camera"
    enabled: bool = True
    mode: Literal["render", "ideal"] = Field(
        "render", description="'render' detects in images; 'ideal' uses truth plus noise"
    )
    width: int = Field(160, ge=16, le=1920, description="px")
    height: int = Field(120, ge=12, le=1080, description="px")
    fov_deg: float = Field(43.0, gt=5, lt=170, description="vertical field of view, deg")
    near: float = Field(0.4, gt=0, description="m")
    far: float = Field(8.0, gt=0, le=100, description="m")
    rate_hz: float = Field(30.0, gt=0, le=1000, description="frames per second")
    latency: float = Field(0.0, ge=0, le=1, description="delay before a sample is reported, s")
    position: Vec3 = Field([2.0, -4.0, 1.5], description="optical centre, world, m")
    target: Vec3 = Field([2.0, 0.0, 1.3], description="a point on the optical axis, world, m")
    up: Vec3 = [0.0, 0.0, 1.0]
    velocity_window: int = Field(
        5, ge=2, le=50, description="samples in the causal line fit giving velocities"
    )
    noise: NoiseConfig = NoiseConfig()

    @model_validator(mode="after")
    def _near_far(self) -> CameraConfig:
        if self.near >= self.far:
            raise ValueError(f"near ({self.near}) must be below far ({self.far})")
        if self.position == self.target:
            raise ValueError("position and target must differ")
        return self
