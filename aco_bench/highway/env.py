"""highway-env maps behind the town world's contract (:class:`aco_bench.world.env.TownEnv`).

Observation, action, ``info``, reset options and the attributes consumers read (``route_specs``,
``route_s``, ``route``, ``actors``, ``ego``, ``weathers``, ``density_name``, ``renderer_name``)
are the town world's; ``docs/HIGHWAY.md`` documents the mapping. In short:

- frames: aco-bench's (x east, y north, yaw CCW) = highway-env's (x, -y, -heading);
- ``image``: highway-env's top-down ``rgb_array`` render, rotated so the ego drives up the image
  (it sits at 3/4 of the height) and resized with opencv to the camera resolution;
- action ``[steer (+ = right), throttle, brake]`` goes through the town ego's actuators (steering
  rate limit, throttle/brake/resistance accelerations, no reversing), then onto highway-env's
  ``ContinuousAction`` as the acceleration that gives the same new speed and the wheel angle that
  gives the same path curvature on highway-env's 5 m bicycle;
- the episode is judged by the town's :class:`~aco_bench.world.infractions.EpisodeJudge` on the
  highway-env road geometry: success, route completion, collisions, off-road, timeout mean the same.

Speed settings (highway-env's ``-fast`` style): simulation frequency = policy frequency = 10 Hz
(one integration step per action; highway-env's default is 15 Hz), fewer vehicles at ``regular``
density, highway-env's own observation reduced to 3 vehicles and its duration limit disabled.
"""

from __future__ import annotations

import math
import os
from typing import Any

# highway-env draws with pygame: render offscreen. SDL's "dummy" driver gives all-zero frames with
# highway-env 1.12.1 (shared/NOTES.md), so it is replaced too.
if os.environ.get("SDL_VIDEODRIVER", "dummy") == "dummy":
    os.environ["SDL_VIDEODRIVER"] = "offscreen"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import cv2  # noqa: E402
import gymnasium as gym  # noqa: E402
import highway_env  # noqa: E402,F401  (registers highway-env's ids)
import numpy as np  # noqa: E402
from highway_env.road.regulation import RegulatedRoad  # noqa: E402
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle  # noqa: E402

from aco_bench.errors import ConfigError  # noqa: E402
from aco_bench.highway.scenarios import HighwayRoute, HighwayScenario, load_scenario  # noqa: E402
from aco_bench.world.camera import CameraConfig  # noqa: E402
from aco_bench.world.ego import EgoParams, EgoState, clip_action  # noqa: E402
from aco_bench.world.env import (  # noqa: E402
    LEADER_RANGE_M, LIGHT_RANGE_M, LOOKAHEAD_M, PEDESTRIAN_RANGE_M, STATE_FIELDS, draw_episode, step_info)
from aco_bench.world.infractions import EpisodeJudge, StepOutcome  # noqa: E402
from aco_bench.world.route import COMMAND_SWITCH_M, Command, Projection, Route  # noqa: E402
from aco_bench.world.types import ActorState  # noqa: E402
from aco_bench.world.weather import WeatherSpec, load_weather, weathers_for_split  # noqa: E402

DT = 0.1  # [s] one env step = one highway-env policy step = one simulation step
HW_LENGTH, HW_WIDTH = 5.0, 2.0  # [m] highway-env's vehicle footprint (its bicycle has lf = lr = 2.5 m)
ACCEL_RANGE = 10.5  # [m/s^2] ContinuousAction acceleration_range = [-x, x] (covers brake + resistance)
STEER_RANGE = 1.0  # [rad] ContinuousAction steering_range = [-x, x] (covers the town ego's 0.6 rad)
VIEW_WIDTH_M = 80.0  # [m] ground width shown across the image
EGO_ROW = 0.75  # the ego's position down the image (fraction of the height)
SUPERSAMPLE = 2  # render at this multiple of the output resolution, then INTER_AREA down
BACKGROUND = (100, 100, 100)  # highway-env's background grey

#: highway-env settings shared by every map (the speed settings; see the module docstring).
FAMILY_CONFIG: dict[str, Any] = {
    "simulation_frequency": 10,  # [Hz]
    "policy_frequency": 10,  # [Hz]
    "duration": 1e9,  # [s] the judge's time limit decides
    "observation": {"type": "Kinematics", "vehicles_count": 3},
    "offscreen_rendering": True,
    "render_agent": False,
    "centering_position": [0.5, 0.5],
    "offroad_terminal": False,
}


def make_highway_env(env_id: str, config: dict[str, Any], render_mode: str | None = None) -> gym.Env:
    """highway-env's own env class of ``env_id``, built with ``config``. Its reward is not used (the
    judge gives aco-bench's): the roundabout's and merge's reward terms test ``action in [0, 2]``,
    which fails for continuous actions, so a subclass returns zero reward terms."""
    cls = gym.envs.registration.load_env_creator(gym.spec(env_id).entry_point)
    quiet = type(f"{cls.__name__}WithoutReward", (cls,), {"_reward": lambda self, action: 0.0,
                                                           "_rewards": lambda self, action: {}})
    return quiet(config=config, render_mode=render_mode)


def _to_ours(x: float, y: float) -> tuple[float, float]:
    return float(x), -float(y)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class RoadGeometry:
    """The judge's view of highway-env's road (the town's ``TownNetwork`` interface), in aco-bench's
    frame: drivable = inside some lane (highway-env's ``on_lane``) or inside a junction area (the
    convex hull of the junction lanes' edges, as SUMO's junction shapes are drivable in the towns);
    lane direction = the nearest lane's outside junction areas, NaN inside them."""

    def __init__(self, network, junction_from: tuple[str, ...] = ()):
        self.network = network
        self.lanes = network.lanes_list()
        self.junctions = []
        for prefix in junction_from:
            edge_pts = [lane.position(float(s), side * 0.5 * lane.width_at(float(s)))
                        for (a, _, _), lane in zip(network.lanes_dict(), network.lanes_dict().values())
                        if a.startswith(prefix)
                        for s in np.linspace(0.0, lane.length, 12) for side in (-1.0, 1.0)]
            if edge_pts:
                pts = np.array([_to_ours(*p) for p in edge_pts], np.float32)
                self.junctions.append(cv2.convexHull(pts))

    def in_junction(self, x: float, y: float) -> bool:
        return any(cv2.pointPolygonTest(h, (float(x), float(y)), False) >= 0 for h in self.junctions)

    def is_drivable(self, x: float, y: float) -> bool:
        p = np.array([x, -y])
        return any(lane.on_lane(p) for lane in self.lanes) or self.in_junction(x, y)

    def heading_at(self, x: float, y: float) -> float:
        if self.in_junction(x, y):
            return math.nan
        p = np.array([x, -y])
        lane = self.network.get_lane(self.network.get_closest_lane_index(p))
        return -float(lane.heading_at(lane.local_coordinates(p)[0]))


class HighwayJudge(EpisodeJudge):
    """The town's judge, plus highway-env's own crash flag: when highway-env's collision model (which
    sweeps footprints over the step and pushes the cars apart) reports the ego crashed, the nearest
    vehicle counts as touched even if the footprints no longer overlap."""

    hw_crash_partner: str | None = None  # set by the env each step

    def _collisions(self, ego: EgoState, actors) -> tuple[list[str], list[str]]:
        vehicles, pedestrians = super()._collisions(ego, actors)
        if self.hw_crash_partner is not None and self.hw_crash_partner not in vehicles:
            vehicles.append(self.hw_crash_partner)
        return vehicles, pedestrians


def build_route(network, spec: HighwayRoute, start_xy: tuple[float, float], step_m: float = 1.0) -> Route:
    """The route polyline (aco-bench frame) along ``spec.lanes`` of a highway-env road network."""
    pts: list[tuple[float, float]] = []
    lane_start: list[float] = []
    limits: list[tuple[float, float]] = []
    for key in spec.lanes:
        lane = network.get_lane(key)
        lane_start.append(float(np.hypot(*np.diff(np.asarray(pts), axis=0).T).sum()) if len(pts) > 1 else 0.0)
        limits.append((lane_start[-1], float(lane.speed_limit)))
        for s in np.linspace(0.0, lane.length, max(2, int(math.ceil(lane.length / step_m)) + 1)):
            p = _to_ours(*lane.position(float(s), 0.0))
            if not pts or math.hypot(p[0] - pts[-1][0], p[1] - pts[-1][1]) > 1e-3:
                pts.append(p)
    points = np.asarray(pts)
    total = float(np.hypot(*np.diff(points, axis=0).T).sum())
    ends = lane_start[1:] + [total]
    junctions, commands = [], []
    if spec.junction is not None:
        s_in, s_out = lane_start[spec.junction[0]], ends[spec.junction[1]]
        junctions.append((s_in, s_out))
        commands.append((s_in - COMMAND_SWITCH_M, s_out, spec.command))
    edges = [f"{a}>{b}:{i}" for a, b, i in spec.lanes]
    goal_s = min(lane_start[-1] + spec.goal_m, total)
    probe = Route(edges, points, [], [], 0.0, total, [], limits)
    start_s = probe.project(*start_xy, 0.0, 0.0, total).s
    return Route(edges, points, commands, [], start_s, goal_s, junctions, limits, [False] * len(junctions))


class HighwayEnv(gym.Env):
    """A highway-env map driven through the town world's observation/action contract."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / DT))}

    def __init__(self, scenario: str | HighwayScenario = "highway:intersection", *,
                 camera: CameraConfig | None = CameraConfig(), weather: str | None = None,
                 density: str | None = None, render_mode: str | None = None):
        """``camera=None`` gives a state-only world (nothing is drawn); ``weather`` fixes one preset
        (a colour grade of the top-down view); ``density`` overrides the scenario's traffic."""
        super().__init__()
        self.scenario = scenario if isinstance(scenario, HighwayScenario) else load_scenario(scenario)
        hw_map = self.scenario.town
        self.density_name = density or self.scenario.spec.density
        if self.density_name not in hw_map.densities:
            raise ConfigError(f"unknown density '{self.density_name}' for highway map '{hw_map.name}'; "
                              f"known: {', '.join(hw_map.densities)}")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unknown render_mode '{render_mode}'; known: rgb_array")
        self.render_mode = render_mode
        self.route_specs = self.scenario.routes()
        self.weathers = weathers_for_split(self.scenario.spec.weathers)
        self._fixed_weather: WeatherSpec | None = load_weather(weather) if weather is not None else None
        self.weather: WeatherSpec | None = self._fixed_weather
        self.camera = camera
        self.renderer_name = "highway-env-pygame" if camera is not None else "none"
        self.ego_params = EgoParams(length=HW_LENGTH, width=HW_WIDTH)
        self.hw_config = self._hw_config(camera)
        self.hw = make_highway_env(hw_map.env_id, self.hw_config, "rgb_array" if camera is not None else None)
        spaces = {
            "speed": gym.spaces.Box(0.0, np.inf, (1,), np.float32),
            "command": gym.spaces.Discrete(len(Command)),
            "state": gym.spaces.Box(-np.inf, np.inf, (len(STATE_FIELDS),), np.float32),
        }
        if camera is not None:
            spaces["image"] = gym.spaces.Box(0, 255, (camera.height, camera.width, 3), np.uint8)
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = gym.spaces.Box(np.array([-1, 0, 0], np.float32), np.array([1, 1, 1], np.float32))
        self.route: Route | None = None
        self.route_index = -1
        self.ego: EgoState | None = None
        self.judge: HighwayJudge | None = None
        self._s = 0.0
        self._actors: list[ActorState] = []
        self._ids: dict[int, str] = {}
        self._image: np.ndarray | None = None
        self.last_outcome: StepOutcome | None = None

    def _hw_config(self, camera: CameraConfig | None) -> dict[str, Any]:
        hw_map = self.scenario.town
        config = {**FAMILY_CONFIG, **hw_map.config, **hw_map.densities[self.density_name]}
        config["action"] = {"type": "ContinuousAction", "longitudinal": True, "lateral": True, "dynamical": False,
                            "acceleration_range": [-ACCEL_RANGE, ACCEL_RANGE],
                            "steering_range": [-STEER_RANGE, STEER_RANGE]}
        if camera is not None:
            # A square render around the ego, big enough for the rotated crop, SUPERSAMPLE x the output.
            px_per_m = SUPERSAMPLE * camera.width / VIEW_WIDTH_M
            view_h = VIEW_WIDTH_M * camera.height / camera.width
            reach = math.hypot(0.5 * VIEW_WIDTH_M, max(EGO_ROW, 1 - EGO_ROW) * view_h)
            side = int(math.ceil(2 * reach * px_per_m)) + 2
            config.update(screen_width=side, screen_height=side, scaling=px_per_m)
        return config

    @property
    def _vehicle(self):
        return self.hw.vehicle

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.route_index, (hw_seed,), self.weather = draw_episode(self, options, 1)
        spec = self.route_specs[self.route_index]
        extra = {"destination": spec.destination} if self.scenario.town.name == "intersection" else {}
        self.hw.reset(seed=hw_seed, options={"config": extra} if extra else None)
        v = self._vehicle
        v.speed = min(float(v.speed), self.ego_params.max_speed)
        x, y = _to_ours(*v.position)
        self.ego = EgoState(x, y, _wrap(-float(v.heading)), float(v.speed), 0.0)
        self.route = build_route(self.hw.road.network, spec, (x, y))
        self.judge = HighwayJudge(self.route, self.scenario.suite, RoadGeometry(self.hw.road.network, self.scenario.town.junction_from),
                                  self.scenario.spec.reward, self.ego_params, DT)
        self._s = self.route.start_s
        self._ids = {}
        self._actors = self._read_actors()
        self.last_outcome = None
        obs = self._observation()
        info = {"route_index": self.route_index, "route_length_m": self.route.length,
                "time_limit_s": self.judge.time_limit, "highway_seed": hw_seed, "scenario": self.scenario.name,
                "pedestrians_supported": False, "weather": self.weather.name, "density": self.density_name,
                "renderer": self.renderer_name}
        return obs, info

    def _hw_action(self, applied: np.ndarray) -> np.ndarray:
        """The town ego's actuators, then highway-env's normalised ``[acceleration, steering]``."""
        assert self.ego is not None
        p, ego = self.ego_params, self.ego
        steer, throttle, brake = (float(a) for a in applied)
        target = -steer * p.max_steer  # [rad] left positive
        ego.wheel_angle += min(max(target - ego.wheel_angle, -p.max_steer_rate * DT), p.max_steer_rate * DT)
        v = float(self._vehicle.speed)
        resist = (p.rolling if v > 0.0 else 0.0) + p.drag * v * v
        v_new = min(max(v + (throttle * p.max_accel - brake * p.max_decel - resist) * DT, 0.0), p.max_speed)
        accel = (v_new - v) / DT
        # Same path curvature: sin(beta) / lr equal, with beta = atan(tan(delta) / 2) on both bicycles.
        sin_beta = math.sin(math.atan(0.5 * math.tan(ego.wheel_angle))) * (0.5 * HW_LENGTH) / (0.5 * p.wheelbase)
        delta_hw = math.atan(2.0 * math.tan(math.asin(min(max(sin_beta, -0.99), 0.99))))
        # highway-env's y points down: a left (CCW) turn in aco-bench's frame is a negative steering angle there.
        return np.array([accel / ACCEL_RANGE, -delta_hw / STEER_RANGE], np.float32)

    def step(self, action):
        if self.ego is None or self.judge is None or self.route is None:
            raise RuntimeError("call reset() before step()")
        if self.judge.done:
            raise RuntimeError("the episode has ended; call reset()")
        applied = clip_action(action)
        self.hw.step(self._hw_action(applied))
        v = self._vehicle
        road = self.hw.road
        if not v.crashed:
            # Background cars that crashed into each other are removed (the towns' SUMO traffic never
            # crashes among itself; left standing, they jam highway-env's intersection for good).
            road.vehicles = [o for o in road.vehicles if o is v or not o.crashed]
            self._yield_to_ego(road, v)
        self.ego.x, self.ego.y = _to_ours(*v.position)
        self.ego.yaw = _wrap(-float(v.heading))
        self.ego.speed = max(float(v.speed), 0.0)
        proj = self.route.project(self.ego.x, self.ego.y, self._s)
        self._s = proj.s
        self._actors = self._read_actors()
        self.judge.hw_crash_partner = self._crash_partner() if v.crashed else None
        outcome = self.judge.update(self.ego, proj, self._actors, None)
        self.last_outcome = outcome
        obs = self._observation(proj)
        info = self._info(outcome, applied, proj)
        return obs, outcome.reward, outcome.terminated, outcome.truncated, info

    def close(self) -> None:
        self.hw.close()

    def render(self) -> np.ndarray | None:
        """The last image (``render_mode='rgb_array'``), or None without a camera."""
        return None if self._image is None else self._image.copy()

    # ------------------------------------------------------------------ observation
    def _read_actors(self) -> list[ActorState]:
        ego = self._vehicle
        out = []
        for v in self.hw.road.vehicles:
            if v is ego:
                continue
            aid = self._ids.setdefault(id(v), f"hw{len(self._ids)}")
            x, y = _to_ours(*v.position)
            out.append(ActorState(aid, "vehicle", x, y, _wrap(-float(v.heading)), float(v.speed),
                                  float(v.LENGTH), float(v.WIDTH), 1.5, (200, 200, 0)))
        return out

    def _yield_to_ego(self, road, ego) -> None:
        """Background cars whose next 3 s conflict with an ego already inside a junction give way to
        it, with highway-env's own yielding (as the towns' SUMO traffic keeps clear of the ego);
        otherwise highway-env's priorities ignore the ego and its cross traffic drives into it."""
        assert self.judge is not None and self.ego is not None
        if not isinstance(road, RegulatedRoad) or not self.judge.network.in_junction(self.ego.x, self.ego.y):
            return
        for o in road.vehicles:
            if o is ego or not isinstance(o, ControlledVehicle) or isinstance(o, MDPVehicle):
                continue
            if RegulatedRoad.is_conflict_possible(o, ego):
                o.color, o.target_speed = RegulatedRoad.YIELDING_COLOR, 0.0
                o.is_yielding, o.yield_timer = True, 0

    def _crash_partner(self) -> str | None:
        """The id of the nearest crashed vehicle (highway-env's crash partner of the ego)."""
        assert self.ego is not None
        crashed = {id(o) for o in self.hw.road.vehicles if o.crashed}
        near = [a for a in self._actors if any(self._ids.get(k) == a.actor_id for k in crashed)]
        if not near:
            return None
        return min(near, key=lambda a: math.hypot(a.x - self.ego.x, a.y - self.ego.y)).actor_id

    def _leader(self) -> tuple[float, float]:
        """(gap [m] bumper to bumper, speed [m/s]) of the nearest vehicle on the route ahead."""
        assert self.route is not None and self.ego is not None
        gap, speed = LEADER_RANGE_M, 0.0
        half = 0.5 * self.ego_params.length
        s_mid, s_half = self._s + 0.5 * LEADER_RANGE_M, 0.5 * LEADER_RANGE_M + 5.0
        for a in self._actors:
            if math.hypot(a.x - self.ego.x, a.y - self.ego.y) > LEADER_RANGE_M + 10.0:
                continue
            p = self.route.project(a.x, a.y, s_mid, s_half, s_half)
            ahead = p.s - self._s
            if ahead > 0.0 and abs(p.lateral) < 0.5 * (a.width + self.ego_params.width) - 0.3:
                g = ahead - half - 0.5 * a.length
                if g < gap:
                    gap, speed = max(g, 0.0), a.speed
        return gap, speed

    def _observation(self, proj: Projection | None = None) -> dict[str, Any]:
        assert self.ego is not None and self.route is not None
        ego, route = self.ego, self.route
        if proj is None:
            proj = route.project(ego.x, ego.y, self._s)
        c, s = math.cos(ego.yaw), math.sin(ego.yaw)
        pts = route.points_at(self._s + np.asarray(LOOKAHEAD_M)) - (ego.x, ego.y)
        local = np.stack([pts[:, 0] * c + pts[:, 1] * s, -pts[:, 0] * s + pts[:, 1] * c], axis=1).reshape(-1)
        leader_gap, leader_speed = self._leader()
        state = np.array([
            ego.x, ego.y, c, s, ego.speed, ego.wheel_angle, *local, proj.lateral, _wrap(ego.yaw - proj.heading),
            route.speed_limit_at(self._s), leader_gap, leader_speed, PEDESTRIAN_RANGE_M, 0.0, 0.0, 0.0, LIGHT_RANGE_M,
            max(route.goal_s - self._s, 0.0), 1.0 if route.in_junction(self._s) else 0.0,
        ], dtype=np.float32)
        obs = {"speed": np.array([ego.speed], np.float32), "command": int(route.command_at(self._s)), "state": state}
        if self.camera is not None:
            self._image = self._render_view()
            obs["image"] = self._image
        return obs

    def _render_view(self) -> np.ndarray:
        """highway-env's top-down render, ego-up, cropped and resized to (H, W, 3) uint8."""
        assert self.camera is not None and self.ego is not None
        frame = self.hw.render()
        w, h = SUPERSAMPLE * self.camera.width, SUPERSAMPLE * self.camera.height
        cx, cy = 0.5 * frame.shape[1], 0.5 * frame.shape[0]
        c, s = math.cos(self.ego.yaw), math.sin(self.ego.yaw)
        fx, fy = c, -s  # ego forward in image pixels (y down)
        rx, ry = s, c  # ego right
        u0, v0 = 0.5 * w, EGO_ROW * h  # the ego's pixel in the crop
        m = np.array([[rx, -fx, cx - u0 * rx + v0 * fx], [ry, -fy, cy - u0 * ry + v0 * fy]])
        crop = cv2.warpAffine(frame, m, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=BACKGROUND)
        img = cv2.resize(crop, (self.camera.width, self.camera.height), interpolation=cv2.INTER_AREA)
        if self.weather is not None:
            img = self._grade(img, self.weather)
        return np.ascontiguousarray(img, dtype=np.uint8)

    @staticmethod
    def _grade(img: np.ndarray, weather: WeatherSpec) -> np.ndarray:
        """The weather as a colour grade of the top-down view: light colour x brightness, darker when
        wet, a haze towards the horizon colour with fog (highway-env has no weather of its own)."""
        gain = np.asarray(weather.light_color) * weather.brightness * (1.0 - 0.25 * weather.wetness)
        haze = min(0.6, 40.0 * weather.fog_density)
        out = img.astype(np.float32) * gain * (1.0 - haze) + haze * np.asarray(weather.sky_horizon, np.float32)
        return np.clip(out, 0, 255).astype(np.uint8)

    def _info(self, outcome: StepOutcome, applied: np.ndarray, proj: Projection) -> dict[str, Any]:
        return {**step_info(self, outcome, applied, proj), "highway_crashed": bool(self._vehicle.crashed)}

    # ------------------------------------------------------------------ access for the expert and tests
    @property
    def actors(self) -> list[ActorState]:
        """highway-env's other vehicles at the current step (ground truth, aco-bench frame)."""
        return list(self._actors)

    @property
    def route_s(self) -> float:
        """[m] the ego's arc length along the current route."""
        return self._s
