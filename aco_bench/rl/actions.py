"""The PPO action parametrisation: a named, configured and recorded mapping, not a hidden heuristic.

``accel_steer``: the policy outputs ``(steer, accel)`` in [-1, 1]²; the world gets
``(steer, max(accel, 0), max(-accel, 0))`` — throttle and brake on one axis, so that a Gaussian
policy centred on zero does not brake (brake 8 m/s² vs throttle 3.5 m/s²) as often as it
accelerates on two independent axes and stands still. ``raw``: the world's own
``(steer, throttle, brake)`` box, unchanged.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from aco_bench.errors import UnknownNameError

ACTIONS = ("accel_steer", "raw")


def policy_action_space(kind: str, world_space: gym.spaces.Box) -> gym.spaces.Box:
    """The Box the policy acts in for parametrisation ``kind``."""
    if kind == "accel_steer":
        return gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    if kind == "raw":
        return world_space
    raise UnknownNameError(f"unknown action parametrisation '{kind}'; known: {', '.join(ACTIONS)}")


def to_world_action(kind: str, action: np.ndarray) -> np.ndarray:
    """Policy action → the world's ``(steer, throttle, brake)`` (3,) float32 (the world clips)."""
    a = np.asarray(action, dtype=np.float32).reshape(-1)
    if kind == "accel_steer":
        steer, accel = float(a[0]), float(a[1])
        return np.array([steer, max(accel, 0.0), max(-accel, 0.0)], np.float32)
    if kind == "raw":
        return a
    raise UnknownNameError(f"unknown action parametrisation '{kind}'; known: {', '.join(ACTIONS)}")


class PolicyAction(gym.ActionWrapper):
    """Lets a gymnasium env take the policy's actions of parametrisation ``kind``."""

    def __init__(self, env: gym.Env, kind: str):
        super().__init__(env)
        self.kind = kind
        self.action_space = policy_action_space(kind, env.action_space)

    def action(self, action: np.ndarray) -> np.ndarray:
        return to_world_action(self.kind, action)
