"""Routes along the SUMO network: the centre-line polyline the ego should follow, progress along
it, the high-level command at each point, and the traffic lights on the way.

Commands follow CARLA's planner: at a junction where the route has a choice of roads, the command
(LEFT / RIGHT / STRAIGHT) is issued ``switch_m`` metres before the junction and held until the
route leaves it; everywhere else it is FOLLOW_LANE.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Sequence

import numpy as np

from aco_bench.errors import ConfigError
from aco_bench.world.network import TownNetwork

COMMAND_SWITCH_M = 15.0  # [m] before a junction where its command becomes active


class Command(IntEnum):
    """High-level navigation command (CILRS branch index)."""

    FOLLOW_LANE = 0
    LEFT = 1
    RIGHT = 2
    STRAIGHT = 3


_DIRECTION_TO_COMMAND = {"l": Command.LEFT, "L": Command.LEFT, "t": Command.LEFT,
                         "r": Command.RIGHT, "R": Command.RIGHT, "s": Command.STRAIGHT}


@dataclass(frozen=True)
class TrafficLightStop:
    """A signalised stop line on the route: arc length ``s`` [m], SUMO tls id and link index."""

    s: float
    tls_id: str
    link_index: int


@dataclass(frozen=True)
class Projection:
    """Where a point lies relative to the route."""

    s: float  # [m] arc length of the nearest route point
    lateral: float  # [m] signed offset, positive = left of the route direction
    heading: float  # [rad] route direction there
    segment: int  # index of the nearest segment


class Route:
    """A route polyline with arc length, commands and traffic-light stops.

    ``points``: (N, 2) [m]; ``s``: (N,) cumulative arc length [m]; ``commands``: list of
    (s_from, s_to, Command) intervals; ``lights``: signalised stop lines, sorted by ``s``.
    """

    def __init__(self, edges: Sequence[str], points: np.ndarray, commands: list[tuple[float, float, Command]],
                 lights: list[TrafficLightStop], start_s: float, goal_s: float, junctions: list[tuple[float, float]],
                 speed_limits: list[tuple[float, float]], junction_major: list[bool] | None = None):
        self.edges = tuple(edges)
        #: per junction: True where the route has right of way (major link or signalised)
        self.junction_major = junction_major if junction_major is not None else [True] * len(junctions)
        self.speed_limits = speed_limits  # (s_from [m], limit [m/s]) per lane, in route order
        self.points = points
        seg = np.diff(points, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.seg_dir = seg / np.maximum(self.seg_len, 1e-9)[:, None]
        self.s = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        # Plain-float copies for the per-step queries below: on the 1-10 segments a query touches,
        # Python arithmetic is several times faster than numpy's per-call overhead.
        self._s = self.s.tolist()
        self._pts = points.tolist()
        self._dir = self.seg_dir.tolist()
        self._len = self.seg_len.tolist()
        self.commands = commands
        self.lights = lights
        self.start_s = start_s  # [m] where the ego starts
        self.goal_s = goal_s  # [m] the goal
        self.junctions = junctions  # (s_in, s_out) of each junction on the route
        self.goal = self.point_at(goal_s)
        self.start = self.point_at(start_s)

    @property
    def length(self) -> float:
        """[m] from start to goal along the route."""
        return self.goal_s - self.start_s

    def _segment(self, s: float) -> int:
        return min(max(bisect.bisect_right(self._s, s) - 1, 0), len(self._len) - 1)

    def point_at(self, s: float) -> tuple[float, float]:
        """(x, y) [m] at arc length ``s`` (clamped to the polyline)."""
        s = min(max(s, 0.0), self._s[-1])
        i = self._segment(s)
        t = s - self._s[i]
        p, d = self._pts[i], self._dir[i]
        return (p[0] + d[0] * t, p[1] + d[1] * t)

    def points_at(self, s_values) -> np.ndarray:
        """(K, 2) points at arc lengths ``s_values`` (clamped)."""
        return np.array([self.point_at(float(v)) for v in s_values])

    def heading_at(self, s: float) -> float:
        d = self._dir[self._segment(s)]
        return math.atan2(d[1], d[0])

    def project(self, x: float, y: float, s_hint: float, behind: float = 15.0, ahead: float = 40.0) -> Projection:
        """Nearest route point to (x, y) among segments within [s_hint-behind, s_hint+ahead]."""
        lo = self._segment(s_hint - behind)
        hi = max(min(bisect.bisect_right(self._s, s_hint + ahead), len(self._len)), lo + 1)
        best = (math.inf, 0, 0.0, 0.0)
        for i in range(lo, hi):
            p, d, L = self._pts[i], self._dir[i], self._len[i]
            rx, ry = x - p[0], y - p[1]
            t = min(max(rx * d[0] + ry * d[1], 0.0), L)
            ex, ey = rx - d[0] * t, ry - d[1] * t
            dist2 = ex * ex + ey * ey
            if dist2 < best[0]:
                best = (dist2, i, t, d[0] * ry - d[1] * rx)
        dist2, i, t, cross = best
        d = self._dir[i]
        return Projection(self._s[i] + t, math.copysign(math.sqrt(dist2), cross), math.atan2(d[1], d[0]), i)

    def speed_limit_at(self, s: float) -> float:
        """[m/s] speed limit of the lane at arc length ``s``."""
        limit = self.speed_limits[0][1]
        for s_from, v in self.speed_limits:
            if s_from > s:
                break
            limit = v
        return limit

    def command_at(self, s: float) -> Command:
        for s_from, s_to, cmd in self.commands:
            if s_from <= s < s_to:
                return cmd
        return Command.FOLLOW_LANE

    def next_light(self, s: float) -> TrafficLightStop | None:
        """The first signalised stop line at or ahead of ``s`` (with 1 m tolerance behind)."""
        for light in self.lights:
            if light.s >= s - 1.0:
                return light
        return None

    def in_junction(self, s: float) -> bool:
        return any(a <= s <= b for a, b in self.junctions)


def _lane_chain(network: TownNetwork, edges: Sequence[str]) -> list:
    """Lanes to drive on each edge so that each connection to the next edge exists (backward pass)."""
    net = network.net
    edge_objs = [net.getEdge(e) for e in edges]
    car_lanes = [[l for l in e.getLanes() if l.allows("passenger")] for e in edge_objs]
    for e, lanes in zip(edges, car_lanes):
        if not lanes:
            raise ConfigError(f"route edge '{e}' has no lane for passenger cars")
    chosen = [None] * len(edges)
    chosen[-1] = car_lanes[-1][0]  # rightmost car lane at the goal
    conns: list = [None] * (len(edges) - 1)
    for i in range(len(edges) - 2, -1, -1):
        options = [c for c in edge_objs[i].getOutgoing().get(edge_objs[i + 1], []) if c.getFromLane().allows("passenger")]
        if not options:
            raise ConfigError(f"route edges '{edges[i]}' → '{edges[i + 1]}' are not connected")
        matching = [c for c in options if c.getToLane() is chosen[i + 1]]
        conn = min(matching or options, key=lambda c: c.getFromLane().getIndex())
        conns[i] = conn
        chosen[i] = conn.getFromLane()
    return list(zip(chosen, conns + [None]))


def _internal_shape(network: TownNetwork, conn) -> list[tuple[float, float]]:
    """The centre line through the junction for a connection (following chained internal lanes)."""
    via = conn.getViaLaneID()
    pts: list[tuple[float, float]] = []
    seen = 0
    while via and seen < 8:
        lane = network.net.getLane(via)
        pts.extend((p[0], p[1]) for p in lane.getShape())
        nxt = [c for c in lane.getOutgoing() if c.getViaLaneID()]
        via = nxt[0].getViaLaneID() if nxt else ""
        seen += 1
    return pts


def _dedupe(points: list[tuple[float, float]]) -> np.ndarray:
    out = [points[0]]
    for p in points[1:]:
        if math.hypot(p[0] - out[-1][0], p[1] - out[-1][1]) > 1e-3:
            out.append(p)
    return np.asarray(out, dtype=np.float64)


def build_route(network: TownNetwork, edges: Sequence[str], start_pos: float, goal_pos: float,
                switch_m: float = COMMAND_SWITCH_M) -> Route:
    """The route polyline for ``edges`` from ``start_pos`` m on the first edge to ``goal_pos`` m on the last."""
    chain = _lane_chain(network, edges)
    pts: list[tuple[float, float]] = []
    lane_start_s: list[float] = []
    commands: list[tuple[float, float, Command]] = []
    lights: list[TrafficLightStop] = []
    junctions: list[tuple[float, float]] = []
    junction_major: list[bool] = []

    def cur_len() -> float:
        if len(pts) < 2:
            return 0.0
        arr = np.asarray(pts)
        return float(np.hypot(*np.diff(arr, axis=0).T).sum())

    for i, (lane, conn) in enumerate(chain):
        lane_start_s.append(cur_len() if pts else 0.0)
        pts.extend((p[0], p[1]) for p in lane.getShape())
        if conn is None:
            continue
        s_in = cur_len()
        pts.extend(_internal_shape(network, conn))
        s_out = cur_len()
        junctions.append((s_in, s_out))
        junction_major.append(bool(conn.getTLSID()) or conn.getState() == "M")
        from_edge = lane.getEdge()
        choices = {e for e in from_edge.getOutgoing() if e.getFunction() == "" and e.allows("passenger")
                   and e.getToNode() != from_edge.getFromNode()}
        if len(choices) > 1:
            cmd = _DIRECTION_TO_COMMAND.get(conn.getDirection(), Command.STRAIGHT)
            commands.append((s_in - switch_m, s_out, cmd))
        if conn.getTLSID():
            lights.append(TrafficLightStop(s_in, conn.getTLSID(), int(conn.getTLLinkIndex())))
    points = _dedupe(pts)
    route_len = float(np.hypot(*np.diff(points, axis=0).T).sum())
    first_len = float(chain[0][0].getLength())
    last_lane_len = float(chain[-1][0].getLength())
    if not 0.0 <= start_pos <= first_len:
        raise ConfigError(f"start_pos {start_pos} m is outside edge '{edges[0]}' (length {first_len:.1f} m)")
    if not 0.0 <= goal_pos <= last_lane_len:
        raise ConfigError(f"goal_pos {goal_pos} m is outside edge '{edges[-1]}' (length {last_lane_len:.1f} m)")
    # Lane lengths in SUMO may differ slightly from the geometric shape length: scale positions.
    first_geo = float(np.hypot(*np.diff(np.asarray(chain[0][0].getShape()), axis=0).T).sum())
    last_geo = route_len - lane_start_s[-1]
    start_s = start_pos * first_geo / max(first_len, 1e-6)
    goal_s = lane_start_s[-1] + goal_pos * last_geo / max(last_lane_len, 1e-6)
    if goal_s <= start_s:
        raise ConfigError(f"route {edges[0]}@{start_pos} → {edges[-1]}@{goal_pos}: goal is not ahead of the start")
    speed_limits = [(s0, float(lane.getSpeed())) for s0, (lane, _) in zip(lane_start_s, chain)]
    return Route(edges, points, commands, lights, start_s, goal_s, junctions, speed_limits, junction_major)
