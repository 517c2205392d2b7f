"""Inverse kinematics of the catch-zone centre, as a query: it changes nothing."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

import numpy as np
from pydantic import Field

from catchsim_server.commands.models import (
    APPROACH_DESCRIPTION,
    MAX_COORD,
    MAX_IK_TARGETS,
    IKResult,
    approach_vector,
    ik_result,
)
from catchsim_server.constants import Vec3
from catchsim_server.errors import CommandError
from catchsim_server.registry import Request, Response, command

if TYPE_CHECKING:
    from catchsim_server.service import Service


class SolveIKRequest(Request):
    targets: Annotated[list[Vec3], Field(min_length=1, max_length=MAX_IK_TARGETS)] = Field(
        description="wanted catch-zone centres, world, m; each seeded with the one before"
    )
    seed: Annotated[list[float], Field(max_length=32)] | None = Field(
        None,
        description="start of the first target, rad, one per controlled joint, within "
        "limits; the current posture if omitted",
    )
    approach: Vec3 | None = Field(None, description=APPROACH_DESCRIPTION)
    tolerance: Annotated[float, Field(gt=0.0, le=1.0)] = Field(
        0.001, description="reachable means residual <= tolerance, m"
    )


class SolveIKResponse(Response):
    results: list[IKResult] = Field(description="one per target, in order")
    joint_handles: list[int] = Field(description="the joints of positions, in control order")


def _targets(values: list[list[float]]) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    i, j = np.unravel_index(int(np.argmax(np.abs(array))), array.shape)
    if abs(array[i, j]) > MAX_COORD:
        raise CommandError(
            "invalid_argument",
            f"targets[{i}][{j}] = {array[i, j]} m exceeds {MAX_COORD}",
            f"targets.{i}.{j}",
        )
    return array


def _seed(s: Service, values: list[float] | None) -> np.ndarray | None:
    if values is None:
        return None
    lim = s.world.limits
    if len(values) != len(lim.lower):
        raise CommandError(
            "invalid_argument",
            f"seed has {len(values)} positions for {len(lim.lower)} controlled joints",
            "seed",
        )
    array = np.asarray(values, dtype=float)
    outside = np.flatnonzero((array < lim.lower) | (array > lim.upper))
    if outside.size:
        k = int(outside[0])
        raise CommandError(
            "invalid_argument",
            f"seed[{k}] = {array[k]} rad is outside the joint's limits "
            f"[{lim.lower[k]}, {lim.upper[k]}]",
            f"seed.{k}",
        )
    return array


@command("solve_ik", SolveIKRequest, SolveIKResponse)
def solve_ik(s: Service, req: SolveIKRequest) -> SolveIKResponse:
    """Joint positions putting the catch-zone centre on targets (changes nothing)."""
    targets = _targets(req.targets)
    seed = _seed(s, req.seed)
    approach = approach_vector(req.approach, "approach")
    solutions = s.solve_ik(targets, seed, approach, req.tolerance)
    return SolveIKResponse(
        results=[ik_result(x) for x in solutions], joint_handles=s.world.joint_handles
    )
