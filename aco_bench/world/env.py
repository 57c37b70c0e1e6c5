"""The town world as a gymnasium environment.

Observation (dict): ``image`` (H, W, 3) uint8 from the ego camera (absent with ``camera=None``);
``speed`` (1,) [m/s]; ``command`` (int, :class:`~aco_bench.world.route.Command`);
``state`` (len(STATE_FIELDS),) float32 — ego pose, route look-ahead points, leader gap, next
traffic light — the privileged vector the expert drives from. Action: ``Box([-1,0,0],[1,1,1])`` =
steer (positive right), throttle, brake; out-of-range values are clipped, and the clipped value is
what is applied and reported in ``info["applied_action"]``.

``reset(seed=S)`` makes the episode reproducible: the route (unless ``options["route"]`` names
one), the weather (unless ``options["weather"]`` or the ``weather`` argument names one; drawn from
the scenario's weather split), SUMO's seed, the traffic and the rain streaks all derive from ``S``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from aco_bench.errors import ConfigError
from aco_bench.world.camera import CameraConfig
from aco_bench.world.ego import EgoParams, EgoState, clip_action, step_ego
from aco_bench.world.infractions import EpisodeJudge, StepOutcome
from aco_bench.world.network import TownNetwork, town_network_path
from aco_bench.world.route import Command, Route, build_route
from aco_bench.world.scenario import INFRACTIONS, Scenario, load_scenario
from aco_bench.world.traffic import STEP_LENGTH, SumoSession
from aco_bench.world.types import ActorState
from aco_bench.world.weather import WeatherSpec, load_weather, weathers_for_split

LOOKAHEAD_M = (2.0, 5.0, 10.0, 20.0, 30.0)  # [m] route points given in the ego frame
LEADER_RANGE_M = 50.0
PEDESTRIAN_RANGE_M = 30.0
LIGHT_RANGE_M = 100.0

#: Names of the ``state`` vector's entries, in order (units in brackets).
STATE_FIELDS: tuple[str, ...] = (
    "x", "y", "cos_yaw", "sin_yaw",  # ego pose [m], heading
    "speed",  # [m/s]
    "wheel_angle",  # [rad], left positive
    *[f"route_{axis}_{int(d)}m" for d in LOOKAHEAD_M for axis in ("x", "y")],  # ego frame [m], x fwd, y left
    "lateral_error",  # [m] left of the route positive
    "heading_error",  # [rad] ego yaw minus route direction
    "speed_limit",  # [m/s]
    "leader_gap",  # [m] bumper to bumper along the route, LEADER_RANGE_M if none
    "leader_speed",  # [m/s], 0 if none
    "pedestrian_gap",  # [m] to the nearest pedestrian on the path, PEDESTRIAN_RANGE_M if none
    "light_red", "light_yellow", "light_green",  # next signal on the route (all 0: none in range)
    "light_distance",  # [m] to its stop line, LIGHT_RANGE_M if none
    "distance_to_goal",  # [m] along the route
    "in_junction",  # 1 inside a junction on the route
)
STATE_INDEX = {name: i for i, name in enumerate(STATE_FIELDS)}


def _light_class(ch: str | None) -> int:
    """0 red, 1 yellow, 2 green, -1 none."""
    if ch is None:
        return -1
    if ch in "ru":
        return 0
    if ch == "y":
        return 1
    return 2


def step_info(env: Any, outcome: StepOutcome, applied: np.ndarray, proj: Any) -> dict[str, Any]:
    """The ``info`` dict every scenario family returns from ``step`` (see docs/WORLD.md): the judge's
    outcome, the applied action and the ego's pose. ``env`` needs ``ego``, ``judge``, ``route``,
    ``route_index``, ``weather`` and the arc length ``_s`` [m]."""
    assert env.ego is not None and env.judge is not None and env.route is not None
    info: dict[str, Any] = {
        "time_s": env.judge.t,
        "time_limit_s": env.judge.time_limit,
        "speed": env.ego.speed,
        "command": int(env.route.command_at(env._s)),
        "route_completion": outcome.route_completion,
        "distance_to_goal": outcome.distance_to_goal,
        "lateral_error": proj.lateral,
        "success": outcome.success,
        "cause": outcome.cause,
        "infractions": outcome.counts,
        "collided_with": outcome.collided_with,
        "at_fault_collisions": outcome.at_fault_collisions,
        "reward_terms": outcome.reward_terms,
        "applied_action": applied,
        "ego_pose": (env.ego.x, env.ego.y, env.ego.yaw),
        "route_index": env.route_index,
        "weather": env.weather.name if env.weather is not None else None,
    }
    for name in INFRACTIONS:
        info[name] = outcome.flags[name]
    return info


def draw_episode(env: Any, options: dict[str, Any] | None, n_seeds: int) -> tuple[int, list[int], WeatherSpec]:
    """The reset options every scenario family accepts, drawn from ``env.np_random`` in one order
    (so the same seed gives the same episode): the route index (``options['route']`` or drawn),
    ``n_seeds`` seeds for the family's simulators, then the weather (``options['weather']``, the
    env's fixed one, or drawn from ``env.weathers``). ``env`` needs ``np_random``, ``route_specs``,
    ``weathers`` and ``_fixed_weather``."""
    options = dict(options or {})
    route_index = options.pop("route", None)
    weather_name = options.pop("weather", None)
    if options:
        raise ValueError(f"unknown reset option(s): {sorted(options)}; known: route, weather")
    if route_index is None:
        route_index = int(env.np_random.integers(len(env.route_specs)))
    if not 0 <= int(route_index) < len(env.route_specs):
        raise ValueError(f"route index {route_index} out of range: the suite has {len(env.route_specs)} routes")
    seeds = [int(env.np_random.integers(0, 2**31 - 1)) for _ in range(n_seeds)]
    if weather_name is not None:
        weather = load_weather(str(weather_name))
    elif env._fixed_weather is not None:
        weather = env._fixed_weather
    else:
        weather = load_weather(env.weathers[int(env.np_random.integers(len(env.weathers)))])
    return int(route_index), seeds, weather


class TownEnv(gym.Env):
    """A SUMO town driven by one ego car; see the module docstring for the contract."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / STEP_LENGTH))}

    def __init__(self, scenario: str | Scenario = "town01-navigation", *, camera: CameraConfig | None = CameraConfig(),
                 renderer: str = "tiny", weather: str | None = None, density: str | None = None,
                 cache_dir: str | Path | None = None, ego_params: EgoParams = EgoParams(),
                 render_mode: str | None = None, scene_seed: int = 0):
        """``camera=None`` gives a state-only world (no pybullet); ``weather`` fixes one preset for
        every episode; ``density`` overrides the scenario's traffic density (empty/regular/dense);
        ``scene_seed`` picks the town's look (building sizes and colours, trees), fixed per town."""
        super().__init__()
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        cache = None if cache_dir is None else Path(cache_dir)
        self.network = TownNetwork(town_network_path(self.scenario.town, self.scenario.town_dir, cache))
        self.route_specs = self.scenario.routes()
        if density is not None and density not in self.scenario.town.densities:
            raise ConfigError(f"unknown density '{density}'; known: {', '.join(self.scenario.town.densities)}")
        self.density_name = density or self.scenario.spec.density
        self.ego_params = ego_params
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unknown render_mode '{render_mode}'; known: rgb_array")
        self.render_mode = render_mode
        self.weathers = weathers_for_split(self.scenario.spec.weathers)
        self._fixed_weather: WeatherSpec | None = load_weather(weather) if weather is not None else None
        self.weather: WeatherSpec | None = self._fixed_weather
        self.camera = camera
        self.scene = None
        if camera is not None:
            from aco_bench.world.scene import TownScene  # pybullet only when a camera is asked for

            self.scene = TownScene(self.network, camera, renderer=renderer, seed=scene_seed, cache_dir=cache)
        self.renderer_name = self.scene.renderer_name if self.scene is not None else "none"
        self.session = SumoSession(self.network)
        spaces = {
            "speed": gym.spaces.Box(0.0, np.inf, (1,), np.float32),
            "command": gym.spaces.Discrete(len(Command)),
            "state": gym.spaces.Box(-np.inf, np.inf, (len(STATE_FIELDS),), np.float32),
        }
        if camera is not None:
            spaces["image"] = gym.spaces.Box(0, 255, (camera.height, camera.width, 3), np.uint8)
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = gym.spaces.Box(np.array([-1, 0, 0], np.float32), np.array([1, 1, 1], np.float32))
        self._routes: dict[int, Route] = {}
        self.route: Route | None = None
        self.route_index = -1
        self.ego: EgoState | None = None
        self.judge: EpisodeJudge | None = None
        self._s = 0.0
        self._actors: list[ActorState] = []
        self._light_char: str | None = None
        self._image: np.ndarray | None = None
        self.last_outcome: StepOutcome | None = None

    # ------------------------------------------------------------------ episode
    def _route(self, index: int) -> Route:
        if index not in self._routes:
            spec = self.route_specs[index]
            edges, _ = self.session.find_route(spec.start, spec.goal)
            self._routes[index] = build_route(self.network, edges, spec.start_pos, spec.goal_pos)
        return self._routes[index]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.route_index, (sumo_seed, scene_seed), self.weather = draw_episode(self, options, 2)
        self.session.start(sumo_seed)
        self.route = self._route(self.route_index)
        x, y = self.route.start
        yaw = self.route.heading_at(self.route.start_s)
        self.ego = EgoState(x, y, yaw)
        spec = self.route_specs[self.route_index]
        self.session.insert_ego(self.route.edges, spec.start_pos, self.ego.pose)
        density = self.scenario.town.densities[self.density_name]
        self.session.populate(density.vehicles, density.pedestrians)
        self.session.refresh_context()
        self.judge = EpisodeJudge(self.route, self.scenario.suite, self.network, self.scenario.spec.reward,
                                  self.ego_params, STEP_LENGTH)
        self._s = self.route.start_s
        self._actors = self.session.actors
        self._light_char = self._next_light_char()
        self.last_outcome = None
        if self.scene is not None:
            self.scene.reset(scene_seed)
            self.scene.set_weather(self.weather)
        obs = self._observation()
        info = {"route_index": self.route_index, "route_length_m": self.route.length,
                "time_limit_s": self.judge.time_limit, "sumo_seed": sumo_seed,
                "scenario": self.scenario.name, "pedestrians_supported": self.session.pedestrians_supported,
                "weather": self.weather.name, "density": self.density_name, "renderer": self.renderer_name}
        return obs, info

    def step(self, action):
        if self.ego is None or self.judge is None or self.route is None:
            raise RuntimeError("call reset() before step()")
        if self.judge.done:
            raise RuntimeError("the episode has ended; call reset()")
        applied = clip_action(action)
        light_before = self._light_char
        step_ego(self.ego, applied, STEP_LENGTH, self.ego_params)
        self.session.step(self.ego.pose, self.ego.speed)
        proj = self.route.project(self.ego.x, self.ego.y, self._s)
        self._s = proj.s
        self._actors = self.session.actors
        outcome = self.judge.update(self.ego, proj, self._actors, light_before)
        self._light_char = self._next_light_char()
        self.last_outcome = outcome
        obs = self._observation(proj)
        info = self._info(outcome, applied, proj)
        return obs, outcome.reward, outcome.terminated, outcome.truncated, info

    def close(self) -> None:
        self.session.close()
        if self.scene is not None:
            self.scene.close()

    def render(self) -> np.ndarray | None:
        """The last camera image (``render_mode='rgb_array'``), or None without a camera."""
        return None if self._image is None else self._image.copy()

    # ------------------------------------------------------------------ observation
    def _next_light_char(self) -> str | None:
        assert self.route is not None
        light = self.route.next_light(self._s)
        if light is None or light.s - self._s > LIGHT_RANGE_M:
            return None
        state = self.session.traffic_light_state(light.tls_id)
        return state[light.link_index] if light.link_index < len(state) else None

    def _path_gaps(self) -> tuple[float, float, float]:
        """(leader gap [m], leader speed [m/s], pedestrian gap [m]) along the route ahead."""
        leader_gap, leader_speed, ped_gap = LEADER_RANGE_M, 0.0, PEDESTRIAN_RANGE_M
        if not self._actors:
            return leader_gap, leader_speed, ped_gap
        assert self.route is not None and self.ego is not None
        ex, ey = self.ego.x, self.ego.y
        c, s = math.cos(self.ego.yaw), math.sin(self.ego.yaw)
        half_len = 0.5 * self.ego_params.length
        reach = LEADER_RANGE_M + 10.0
        s_mid, s_half = self._s + 0.5 * LEADER_RANGE_M, 0.5 * LEADER_RANGE_M + 5.0
        for a in self._actors:
            dx, dy = a.x - ex, a.y - ey
            # Only actors roughly ahead and in range can be on the path ahead (cheap pre-filter).
            if dx * dx + dy * dy > reach * reach or dx * c + dy * s < -5.0:
                continue
            p = self.route.project(a.x, a.y, s_mid, s_half, s_half)
            ahead, d = p.s - self._s, abs(p.lateral)
            if ahead <= 0.0:
                continue
            if a.kind == "vehicle":
                if d < 0.5 * a.width + 0.5 * self.ego_params.width - 0.3:
                    gap = ahead - half_len - 0.5 * a.length
                    if gap < leader_gap:
                        leader_gap, leader_speed = max(gap, 0.0), a.speed
            elif d < 0.5 * self.ego_params.width + 0.6 and ahead - half_len < ped_gap:
                ped_gap = max(ahead - half_len, 0.0)
        return leader_gap, leader_speed, ped_gap

    def _observation(self, proj=None) -> dict[str, Any]:
        assert self.ego is not None and self.route is not None
        ego, route = self.ego, self.route
        if proj is None:
            proj = route.project(ego.x, ego.y, self._s)
        c, s = math.cos(ego.yaw), math.sin(ego.yaw)
        pts = route.points_at(self._s + np.asarray(LOOKAHEAD_M)) - (ego.x, ego.y)
        local = np.stack([pts[:, 0] * c + pts[:, 1] * s, -pts[:, 0] * s + pts[:, 1] * c], axis=1).reshape(-1)
        leader_gap, leader_speed, ped_gap = self._path_gaps()
        light = route.next_light(self._s)
        cls = _light_class(self._light_char)
        onehot = [0.0, 0.0, 0.0]
        if cls >= 0:
            onehot[cls] = 1.0
        light_dist = min(max(light.s - self._s, 0.0), LIGHT_RANGE_M) if (light is not None and cls >= 0) else LIGHT_RANGE_M
        heading_err = math.atan2(math.sin(ego.yaw - proj.heading), math.cos(ego.yaw - proj.heading))
        state = np.array([
            ego.x, ego.y, c, s, ego.speed, ego.wheel_angle, *local, proj.lateral, heading_err,
            route.speed_limit_at(self._s), leader_gap, leader_speed, ped_gap, *onehot, light_dist,
            max(route.goal_s - self._s, 0.0), 1.0 if route.in_junction(self._s) else 0.0,
        ], dtype=np.float32)
        obs = {"speed": np.array([ego.speed], np.float32), "command": int(route.command_at(self._s)), "state": state}
        if self.scene is not None:
            self.scene.update(ego.pose, self._actors, self.session.all_traffic_light_states())
            self._image = self.scene.render()
            obs["image"] = self._image
        return obs

    def _info(self, outcome: StepOutcome, applied: np.ndarray, proj) -> dict[str, Any]:
        return step_info(self, outcome, applied, proj)

    # ------------------------------------------------------------------ access for the expert and tests
    @property
    def actors(self) -> list[ActorState]:
        """SUMO vehicles and pedestrians near the ego at the current step (ground truth)."""
        return list(self._actors)

    @property
    def route_s(self) -> float:
        """[m] the ego's arc length along the current route."""
        return self._s


ENV_NAMESPACE = "aco_bench"
ENV_VERSION = 0


def env_id(scenario: str) -> str:
    """The gymnasium id of a registered scenario, e.g. ``aco_bench/town01-navigation-v0``."""
    return f"{ENV_NAMESPACE}/{scenario}-v{ENV_VERSION}"


def register_envs() -> list[str]:
    """Register every scenario under a versioned gymnasium id (idempotent); returns the ids."""
    from aco_bench.world.scenario import scenario_files

    ids = []
    for name in scenario_files():
        eid = env_id(name)
        if eid not in gym.registry:
            gym.register(id=eid, entry_point="aco_bench.world.env:TownEnv", kwargs={"scenario": name})
        ids.append(eid)
    return ids


register_envs()
