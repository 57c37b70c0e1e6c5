"""The episode judge: infractions, termination, route completion and the RL reward, in one place.

Each step :meth:`EpisodeJudge.update` looks at the ego, the actors around it and the next traffic
light on the route, and returns a :class:`StepOutcome`. What ends an episode is set per suite
(``SuiteSpec.terminate_on``); success (within ``success_radius_m`` of the goal) ends it as
``terminated``, the time limit (route length at ``timeout_speed_kmh`` + ``timeout_slack_s``) as
``truncated``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from aco_bench.world.ego import EgoParams, EgoState, footprint
from aco_bench.world.network import TownNetwork
from aco_bench.world.route import Projection, Route
from aco_bench.world.scenario import INFRACTIONS, RewardSpec, SuiteSpec
from aco_bench.world.types import ActorState

RED = "r"  # SUMO's red signal character
WAIT_AT_LIGHT_M = 20.0  # [m] before a red stop line where standing still is not "stuck"
PROGRESS_EPS_M = 0.5  # [m] progress that resets the stuck timer
OPPOSITE_ANGLE = math.radians(120.0)  # heading difference to a lane's direction that counts as wrong-way


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex quadrilaterals (4, 2).

    Written out rather than using shapely: it runs for every nearby actor at every step, and a
    four-axis test on two rectangles is ~20x cheaper than building shapely polygons.
    """
    for poly in (a, b):
        for i in range(4):
            ex = poly[(i + 1) % 4, 0] - poly[i, 0]
            ey = poly[(i + 1) % 4, 1] - poly[i, 1]
            nx, ny = -ey, ex
            pa = a[:, 0] * nx + a[:, 1] * ny
            pb = b[:, 0] * nx + b[:, 1] * ny
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


@dataclass
class StepOutcome:
    """What the judge found at one step (flags are for this step; ``counts`` are cumulative)."""

    flags: dict[str, bool]
    counts: dict[str, int]
    route_completion: float  # [0, 1]
    distance_to_goal: float  # [m] straight-line
    success: bool
    terminated: bool
    truncated: bool
    cause: str | None  # "success", "timeout" or an infraction name, on the final step
    reward: float
    reward_terms: dict[str, float] = field(default_factory=dict)
    collided_with: tuple[str, ...] = ()
    at_fault_collisions: int = 0  # cumulative: contacts where the moving ego hit an actor ahead of it


class EpisodeJudge:
    """Judges one episode on one route under one suite's rules."""

    def __init__(self, route: Route, suite: SuiteSpec, network: TownNetwork, reward: RewardSpec,
                 ego_params: EgoParams, dt: float):
        self.route = route
        self.suite = suite
        self.network = network
        self.reward_spec = reward
        self.ego = ego_params
        self.dt = dt
        self.time_limit = route.length / (suite.timeout_speed_kmh / 3.6) + suite.timeout_slack_s
        self.terminate_on = set(suite.terminate_on)
        self.reset()

    def reset(self) -> None:
        self.t = 0.0
        self.best_s = self.route.start_s
        self.prev_s = self.route.start_s
        self.counts = {name: 0 for name in INFRACTIONS}
        self._prev_flags = {name: False for name in INFRACTIONS}
        self._contacts: set[str] = set()
        self.at_fault = 0
        self._stuck_ref = self.route.start_s
        self._stuck_timer = 0.0
        self.done = False

    # ------------------------------------------------------------------ individual checks
    def _collisions(self, ego: EgoState, actors: Sequence[ActorState]) -> tuple[list[str], list[str]]:
        mine = footprint(ego.x, ego.y, ego.yaw, self.ego.length, self.ego.width)
        vehicles, pedestrians = [], []
        reach = 0.5 * math.hypot(self.ego.length, self.ego.width)
        for a in actors:
            if math.hypot(a.x - ego.x, a.y - ego.y) > reach + 0.5 * math.hypot(a.length, a.width):
                continue
            if boxes_overlap(mine, footprint(a.x, a.y, a.yaw, a.length, a.width)):
                (vehicles if a.kind == "vehicle" else pedestrians).append(a.actor_id)
        return vehicles, pedestrians

    @staticmethod
    def _at_fault(ego: EgoState, other: ActorState) -> bool:
        """The ego caused a contact if it was moving and the other actor's centre lay within 60°
        of its heading (it drove into something in front, rather than being hit from the side or
        behind)."""
        dx, dy = other.x - ego.x, other.y - ego.y
        norm = math.hypot(dx, dy) or 1e-6
        return ego.speed > 0.5 and (dx * math.cos(ego.yaw) + dy * math.sin(ego.yaw)) / norm > math.cos(math.radians(60))

    def _off_road(self, ego: EgoState) -> bool:
        # Corners pulled in by 0.2 m so that brushing a lane edge is not off-road.
        c, s = math.cos(ego.yaw), math.sin(ego.yaw)
        hl, hw = 0.5 * self.ego.length - 0.2, 0.5 * self.ego.width - 0.2
        for fl, fw in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)):
            if not self.network.is_drivable(ego.x + c * fl - s * fw, ego.y + s * fl + c * fw):
                return True
        return False

    def _opposite_lane(self, ego: EgoState) -> bool:
        lane_dir = self.network.heading_at(ego.x, ego.y)
        if math.isnan(lane_dir) or ego.speed < 0.1:
            return False
        diff = abs(math.atan2(math.sin(ego.yaw - lane_dir), math.cos(ego.yaw - lane_dir)))
        return diff > OPPOSITE_ANGLE

    # ------------------------------------------------------------------ one step
    def update(self, ego: EgoState, proj: Projection, actors: Sequence[ActorState],
               light_state: str | None) -> StepOutcome:
        """Judge the step that just ended. ``light_state``: signal char of the next stop line on the
        route as seen *before* this step (None if there is none)."""
        self.t += self.dt
        s = proj.s
        flags = {name: False for name in INFRACTIONS}
        veh_hits, ped_hits = self._collisions(ego, actors)
        flags["collision_vehicle"] = bool(veh_hits)
        flags["collision_pedestrian"] = bool(ped_hits)
        flags["off_road"] = self._off_road(ego)
        flags["opposite_lane"] = self._opposite_lane(ego)
        flags["off_route"] = abs(proj.lateral) > self.suite.off_route_m
        light = self.route.next_light(self.prev_s)
        if light is not None and light_state == RED and self.prev_s < light.s <= s:
            flags["red_light"] = True
        # Stuck: no progress for stuck_s seconds, except while waiting at a red light.
        waiting = light is not None and light_state in (RED, "y", "u") and -1.0 <= light.s - s <= WAIT_AT_LIGHT_M
        if s > self._stuck_ref + PROGRESS_EPS_M or waiting:
            self._stuck_ref = max(s, self._stuck_ref) if not waiting else s
            self._stuck_timer = 0.0
        else:
            self._stuck_timer += self.dt
        flags["stuck"] = self._stuck_timer >= self.suite.stuck_s

        # Event counts: collisions per new actor touched; the others per onset.
        new_contacts = set(veh_hits) | set(ped_hits)
        for aid in new_contacts - self._contacts:
            self.counts["collision_vehicle" if aid in veh_hits else "collision_pedestrian"] += 1
            self.at_fault += self._at_fault(ego, next(a for a in actors if a.actor_id == aid))
        self._contacts = new_contacts
        for name in ("off_road", "opposite_lane", "off_route", "stuck"):
            if flags[name] and not self._prev_flags[name]:
                self.counts[name] += 1
        if flags["red_light"]:
            self.counts["red_light"] += 1
        self._prev_flags = flags

        # Progress and completion (monotone: the best arc length reached so far).
        progress = max(0.0, min(s, self.route.goal_s) - self.best_s)
        self.best_s = max(self.best_s, min(s, self.route.goal_s))
        self.prev_s = s
        gx, gy = self.route.goal
        dist_goal = math.hypot(ego.x - gx, ego.y - gy)
        success = dist_goal <= self.suite.success_radius_m
        completion = 1.0 if success else (self.best_s - self.route.start_s) / max(self.route.length, 1e-6)

        cause = None
        terminated = truncated = False
        if success:
            terminated, cause = True, "success"
        else:
            for name in INFRACTIONS:  # fixed priority order
                if flags[name] and name in self.terminate_on:
                    terminated, cause = True, name
                    break
            if not terminated and self.t >= self.time_limit - 1e-9:
                truncated, cause = True, "timeout"
        self.done = terminated or truncated

        terms = self._reward_terms(ego, proj, progress, success, terminated and not success)
        return StepOutcome(flags, dict(self.counts), float(min(max(completion, 0.0), 1.0)), dist_goal, success,
                           terminated, truncated, cause, float(sum(terms.values())), terms,
                           tuple(sorted(new_contacts)), self.at_fault)

    def _reward_terms(self, ego: EgoState, proj: Projection, progress: float, success: bool,
                      failed: bool) -> dict[str, float]:
        r = self.reward_spec
        v_kmh = ego.speed * 3.6
        lo, hi = r.speed_band_kmh
        if v_kmh < lo:
            speed_score = v_kmh / lo
        elif v_kmh > hi:
            speed_score = max(0.0, 1.0 - (v_kmh - hi) / hi)
        else:
            speed_score = 1.0
        heading_err = math.atan2(math.sin(ego.yaw - proj.heading), math.cos(ego.yaw - proj.heading))
        return {
            "progress": r.progress * progress,
            "speed": r.speed * speed_score,
            "heading": r.heading * (math.cos(heading_err) - 1.0),
            "lateral": -r.lateral * abs(proj.lateral),
            "goal": r.goal if success else 0.0,
            "failure": -r.failure if failed else 0.0,
        }
