"""Ego vehicle dynamics: a kinematic bicycle model at the centre of gravity, 10 Hz.

Action convention (CARLA's): ``steer`` in [-1, 1], positive = turn *right*; ``throttle`` and
``brake`` in [0, 1]. Poses are footprint centres, yaw in the math convention (CCW positive).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aco_bench.world.types import Pose2D


@dataclass(frozen=True)
class EgoParams:
    """Physical limits of the ego car."""

    length: float = 4.5  # [m]
    width: float = 1.9  # [m]
    wheelbase: float = 2.7  # [m], centre of gravity half-way
    max_steer: float = 0.6  # [rad] front-wheel angle at |steer| = 1
    max_steer_rate: float = 2.0  # [rad/s]
    max_accel: float = 3.5  # [m/s^2] at throttle = 1
    max_decel: float = 8.0  # [m/s^2] at brake = 1
    rolling: float = 0.15  # [m/s^2] rolling resistance when moving
    drag: float = 0.003  # [1/m] aerodynamic drag coefficient: decel = drag * v^2
    max_speed: float = 25.0  # [m/s]


@dataclass
class EgoState:
    """Mutable ego state: pose, speed [m/s] and front-wheel angle [rad, left positive]."""

    x: float
    y: float
    yaw: float
    speed: float = 0.0
    wheel_angle: float = 0.0

    @property
    def pose(self) -> Pose2D:
        return Pose2D(self.x, self.y, self.yaw)


def clip_action(action: np.ndarray | list[float] | tuple[float, ...]) -> np.ndarray:
    """Validate and clip an action (steer, throttle, brake) to its box.

    Raises ValueError naming the component if any is NaN or infinite, or if the shape is wrong.
    Returns a new float32 array: the values that will be applied *and* recorded.
    """
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != (3,):
        raise ValueError(f"action must have 3 components (steer, throttle, brake), got shape {np.shape(action)}")
    for name, v in zip(("steer", "throttle", "brake"), a):
        if not math.isfinite(v):
            raise ValueError(f"action component '{name}' is {v}; actions must be finite")
    return np.array([min(max(a[0], -1.0), 1.0), min(max(a[1], 0.0), 1.0), min(max(a[2], 0.0), 1.0)], np.float32)


def step_ego(state: EgoState, action: np.ndarray, dt: float, params: EgoParams) -> None:
    """Advance ``state`` in place by ``dt`` seconds under a clipped ``action``."""
    steer, throttle, brake = float(action[0]), float(action[1]), float(action[2])
    # Steering actuator: rate-limited towards the commanded angle (right-positive steer → negative angle).
    target = -steer * params.max_steer
    max_delta = params.max_steer_rate * dt
    state.wheel_angle += min(max(target - state.wheel_angle, -max_delta), max_delta)
    # Longitudinal: throttle accelerates, brake and resistance decelerate; no reversing.
    v = state.speed
    resist = (params.rolling if v > 0.0 else 0.0) + params.drag * v * v
    accel = throttle * params.max_accel - brake * params.max_decel - resist
    v_new = min(max(v + accel * dt, 0.0), params.max_speed)
    v_mid = 0.5 * (v + v_new)
    # Kinematic bicycle about the centre of gravity (lf = lr = wheelbase / 2).
    beta = math.atan(0.5 * math.tan(state.wheel_angle))
    state.x += v_mid * math.cos(state.yaw + beta) * dt
    state.y += v_mid * math.sin(state.yaw + beta) * dt
    yaw = state.yaw + v_mid / (0.5 * params.wheelbase) * math.sin(beta) * dt
    state.yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    state.speed = v_new


def footprint(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    """(4, 2) corners of an oriented rectangle centred at (x, y)."""
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = length / 2.0, width / 2.0
    return np.array([[x + c * hl - s * hw, y + s * hl + c * hw], [x + c * hl + s * hw, y + s * hl - c * hw],
                     [x - c * hl + s * hw, y - s * hl - c * hw], [x - c * hl - s * hw, y - s * hl + c * hw]])
