"""Typed hand-offs inside the world: poses of the ego and of SUMO actors at one step.

Angles are radians in the math convention (0 = east/+x, counter-clockwise positive); positions
are SUMO network coordinates in metres and refer to the *centre* of the footprint (SUMO itself
reports the front bumper of vehicles; :mod:`aco_bench.world.traffic` converts).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

ActorKind = Literal["vehicle", "pedestrian"]


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: centre (x, y) [m] and heading yaw [rad]."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class ActorState:
    """One SUMO vehicle or pedestrian at one step (footprint centre, heading, size, colour)."""

    actor_id: str
    kind: ActorKind
    x: float  # [m]
    y: float  # [m]
    yaw: float  # [rad]
    speed: float  # [m/s]
    length: float  # [m] along yaw
    width: float  # [m]
    height: float  # [m]
    color: tuple[int, int, int]  # RGB 0-255
