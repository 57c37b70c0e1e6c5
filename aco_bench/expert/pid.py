"""The rule-based PID expert: follows the route, keeps the speed limit, stops at red lights, follows
leaders at a safe gap and yields to pedestrians and to priority traffic at junctions.

It reads the ``state`` observation (see :data:`aco_bench.world.env.STATE_FIELDS`) and, for
junction right-of-way, the world's ground truth through :class:`WorldView` — never the image.
"""

from __future__ import annotations

import math
from typing import Protocol, Sequence

import numpy as np

from aco_bench.expert.settings import ExpertSettings
from aco_bench.world.env import LOOKAHEAD_M, STATE_INDEX as I
from aco_bench.world.route import Route
from aco_bench.world.types import ActorState

DT = 0.1  # [s] control period
HALF_LENGTH = 2.25  # [m] ego centre to front bumper
MAX_STEER_RAD = 0.6  # front-wheel angle at |steer| = 1 (EgoParams.max_steer)
STOPPED_MPS = 0.01  # [m/s] below this the ego stands (it cannot roll: no slopes, no reversing)
DEADLOCK_S = 6.0  # [s] after which the expert goes when everyone around it stands still
# [s] constant-velocity predictions of nearby actors (pedestrians further: they walk into stopped cars)
PREDICT_TIMES = {"vehicle": (0.0, 0.5, 1.0, 1.5, 2.0, 2.5), "pedestrian": (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)}
PREDICT_RANGE_M = 30.0  # [m] of path ahead checked for predicted conflicts


class WorldView(Protocol):
    """Ground truth the expert may read (``TownEnv`` provides it)."""

    @property
    def actors(self) -> Sequence[ActorState]: ...

    @property
    def route(self) -> Route | None: ...

    @property
    def route_s(self) -> float: ...


class PID:
    """A textbook PID with integral clamping."""

    def __init__(self, kp: float, ki: float, kd: float, i_limit: float = 2.0):
        self.kp, self.ki, self.kd, self.i_limit = kp, ki, kd, i_limit
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.prev: float | None = None

    def __call__(self, error: float, dt: float = DT) -> float:
        self.integral = min(max(self.integral + error * dt, -self.i_limit), self.i_limit)
        deriv = 0.0 if self.prev is None else (error - self.prev) / dt
        self.prev = error
        return self.kp * error + self.ki * self.integral + self.kd * deriv


class PIDExpert:
    """Clean expert: ``predict(obs) -> action`` (steer + = right, throttle, brake), float32 (3,)."""

    def __init__(self, settings: ExpertSettings, world: WorldView | None = None):
        self.settings = settings
        self.world = world
        lat, lon = settings.lateral, settings.longitudinal
        self._lat = PID(lat.kp, lat.ki, lat.kd, i_limit=0.5)
        self._lon = PID(lon.kp, lon.ki, lon.kd, i_limit=3.0)
        self._wait_s = 0.0
        self.last_target_speed = 0.0

    def reset(self, seed: int | None = None) -> None:
        """Clear the controllers' memory (the clean expert is deterministic: ``seed`` is unused)."""
        self._lat.reset()
        self._lon.reset()
        self._wait_s = 0.0

    # ------------------------------------------------------------------ lateral
    def _lookahead_point(self, st: np.ndarray, dist: float) -> tuple[float, float]:
        pts = [(d, st[I[f"route_x_{int(d)}m"]], st[I[f"route_y_{int(d)}m"]]) for d in LOOKAHEAD_M]
        if dist <= pts[0][0]:
            return float(pts[0][1]), float(pts[0][2])
        for (d0, x0, y0), (d1, x1, y1) in zip(pts, pts[1:]):
            if dist <= d1:
                t = (dist - d0) / (d1 - d0)
                return float(x0 + t * (x1 - x0)), float(y0 + t * (y1 - y0))
        return float(pts[-1][1]), float(pts[-1][2])

    def _steer(self, st: np.ndarray) -> float:
        lat = self.settings.lateral
        v = float(st[I["speed"]])
        dist = min(lat.lookahead_base_m + lat.lookahead_per_mps * v, lat.lookahead_max_m)
        x, y = self._lookahead_point(st, dist)
        alpha = math.atan2(y, max(x, 0.1))  # [rad] angle to the look-ahead point, left positive
        # The error is the pure-pursuit wheel angle towards that point (normalised to the steering
        # range): kp = 1 is geometric pure pursuit; ki and kd trim steady drift and oscillation.
        error = math.atan(2.0 * 2.7 * math.sin(alpha) / max(math.hypot(x, y), 1.0)) / MAX_STEER_RAD
        u = self._lat(error)
        return float(min(max(-u, -1.0), 1.0))

    # ------------------------------------------------------------------ longitudinal
    def _stop_speed(self, distance: float) -> float:
        """Highest speed [m/s] from which the ego stops within ``distance`` m at comfort deceleration."""
        return math.sqrt(2.0 * self.settings.speeds.comfort_decel * max(distance, 0.0))

    def _conflict_distance(self) -> float:
        """[m] along the route to the nearest point where an actor is predicted (constant velocity,
        up to PREDICT_S seconds) to stand on the ego's path, from ground truth; inf if none.

        This is how the expert yields to pedestrians stepping onto a crossing and to traffic
        crossing its path at junctions. Actors that stand still are not predicted to move; if
        everyone around has waited for DEADLOCK_S, the expert goes.
        """
        world = self.world
        route = None if world is None else world.route
        if world is None or route is None:
            return math.inf
        s = world.route_s
        best = math.inf
        c_ahead = route.point_at(s + 0.5 * PREDICT_RANGE_M)
        for a in world.actors:
            if math.hypot(a.x - c_ahead[0], a.y - c_ahead[1]) > 0.5 * PREDICT_RANGE_M + 10.0:
                continue
            moving = a.speed > 0.2
            if not moving and self._wait_s > DEADLOCK_S:
                continue
            # Lateral clearance: half widths plus a margin (wider for walking pedestrians, whose
            # path is least predictable; a standing pedestrian on the kerb is not in the way).
            margin = 0.8 if (a.kind == "pedestrian" and moving) else 0.3
            half = 0.5 * (a.width if a.kind == "vehicle" else 0.6) + 0.95 + margin
            vx, vy = a.speed * math.cos(a.yaw), a.speed * math.sin(a.yaw)
            for t in PREDICT_TIMES[a.kind] if moving else (0.0,):
                px, py = a.x + vx * t, a.y + vy * t
                p = route.project(px, py, s + 0.5 * PREDICT_RANGE_M, 0.5 * PREDICT_RANGE_M + 2.0, 0.5 * PREDICT_RANGE_M)
                ahead = p.s - s - HALF_LENGTH - (0.5 * a.length if a.kind == "vehicle" else 0.3)
                if abs(p.lateral) < half and -HALF_LENGTH < ahead < best:
                    best = max(ahead, 0.0)
                    break
        return best

    def target_speed(self, st: np.ndarray, command: int) -> float:
        sp, gaps = self.settings.speeds, self.settings.gaps
        v = float(st[I["speed"]])
        target = min(sp.cruise_mps, sp.limit_factor * float(st[I["speed_limit"]]))
        bend = abs(float(st[I["route_y_10m"]]))
        if command in (1, 2) or bend > 2.0 or st[I["in_junction"]] > 0.5 and bend > 1.0:
            target = min(target, sp.turn_mps)
        # Red (or yellow we can stop for): stop with the bumper stop_line_m before the line.
        light_d = float(st[I["light_distance"]]) - HALF_LENGTH
        red, yellow = st[I["light_red"]] > 0.5, st[I["light_yellow"]] > 0.5
        if (red or (yellow and light_d > v * v / (2 * sp.comfort_decel))) and light_d > -0.5:
            target = min(target, self._stop_speed(light_d - gaps.stop_line_m))
        # Leader: keep min gap + headway.
        gap = float(st[I["leader_gap"]])
        desired = gaps.min_gap_m + gaps.headway_s * v
        if gap < desired + 20.0:
            target = min(target, float(st[I["leader_speed"]]) + self._stop_speed(gap - gaps.min_gap_m) * 0.5,
                         self._stop_speed(gap - gaps.min_gap_m))
        # Pedestrian on the path (e.g. on a crossing): stop before them.
        target = min(target, self._stop_speed(float(st[I["pedestrian_gap"]]) - gaps.pedestrian_m))
        # Anyone predicted onto the path ahead (crossing pedestrians, cross traffic) from ground truth.
        conflict = self._conflict_distance()
        if conflict < math.inf:
            target = min(target, self._stop_speed(conflict - gaps.pedestrian_m))
        return max(target, 0.0)

    def predict(self, obs: dict) -> np.ndarray:
        st = obs["state"]
        command = int(obs["command"])
        steer = self._steer(st)
        v = float(st[I["speed"]])
        target = self.target_speed(st, command)
        self.last_target_speed = target
        self._wait_s = self._wait_s + DT if v < 0.2 else 0.0
        lon = self.settings.longitudinal
        if target < 0.05:
            self._lon.reset()
            brake = lon.standstill_brake if v < STOPPED_MPS else (1.0 if v < 1.0 else 0.6)
            return np.array([steer, 0.0, brake], np.float32)
        err = target - v
        u = self._lon(err)
        if u >= 0.0:
            throttle, brake = min(u, lon.max_throttle), 0.0
        elif -err < lon.coast_band:
            throttle, brake = 0.0, 0.0
        else:
            throttle, brake = 0.0, min(-u, 1.0)
        return np.array([steer, throttle, brake], np.float32)
