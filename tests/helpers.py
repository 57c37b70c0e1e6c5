"""Test-only driving helpers (the real expert lives in aco_bench/expert)."""

from __future__ import annotations

import math

import numpy as np

from aco_bench.world.env import STATE_INDEX as I


def pursuit_action(obs: dict, target_speed: float = 6.0, stop: bool = False, obey_lights: bool = True) -> np.ndarray:
    """Pure pursuit on the 5 m look-ahead point, a P speed controller, stops at red lights (steer + = right)."""
    st = obs["state"]
    x, y = st[I["route_x_5m"]], st[I["route_y_5m"]]
    curvature = 2.0 * y / max(x * x + y * y, 1e-6)
    wheel = math.atan(2.7 * curvature)
    steer = float(np.clip(-wheel / 0.6, -1.0, 1.0))
    bend = abs(st[I["route_y_10m"]])
    v = float(st[I["speed"]])
    red = (st[I["light_red"]] or st[I["light_yellow"]]) and 0.5 < st[I["light_distance"]] < max(8.0, 2.0 * v)
    stop = stop or (bool(red) and obey_lights)
    target = 0.0 if stop else target_speed * (0.5 if bend > 2.0 else 1.0)
    err = target - v
    return np.array([steer, float(np.clip(0.4 * err, 0, 1)), float(np.clip(-0.5 * err, 0, 1)) if not stop else 1.0],
                    np.float32)
