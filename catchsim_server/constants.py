"""Physical constants and the field types every schema shares (scene files, commands).

PyBullet-free: the client imports this module too (see docs/server.md, "The shared
module set").
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

G = 9.810665
"""Gravity, m/s^2 (docs/method.md, section 1)."""

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
"""A 3-vector field (a JSON list of three numbers); the unit is the field's."""

Quat = Annotated[list[float], Field(min_length=4, max_length=4)]
"""A quaternion field, (x, y, z, w)."""
