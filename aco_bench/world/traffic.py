"""The libsumo session: one SUMO simulation, owned by one object, with the ego and background traffic.

libsumo keeps one simulation per *process* (a second ``libsumo.start`` silently replaces the
first), so :class:`SumoSession` refuses to start while another session of the same process holds
SUMO, and parallel environments must live in separate processes (e.g. SB3's ``SubprocVecEnv``).

The ego is a SUMO vehicle moved every step with ``vehicle.moveToXY(..., keepRoute=2)``, the way
CARLA's SUMO co-simulation does it, so SUMO traffic car-follows it and yields to it. SUMO's
vehicle position is the *front bumper*; this module converts to and from footprint centres.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import libsumo
import numpy as np
from libsumo import constants as tc

from aco_bench.errors import ConfigError, SimulatorError
from aco_bench.world.network import TownNetwork, sumo_binary
from aco_bench.world.types import ActorState, Pose2D

EGO_ID = "ego"
STEP_LENGTH = 0.1  # [s] SUMO step = env step (10 Hz control)
CONTEXT_RADIUS = 100.0  # [m] actors reported around the ego every step (camera culls beyond)
TOP_UP_EVERY = 10  # [steps] how often background traffic is topped up

#: Background vehicle types: (name, length [m], width [m], height [m]).
VEHICLE_TYPES = (("car", 4.5, 1.8, 1.5), ("compact", 3.9, 1.7, 1.45), ("van", 5.2, 2.0, 2.1))
EGO_SIZE = (4.5, 1.9, 1.5)  # length, width, height [m]
PEDESTRIAN_SIZE = (0.5, 0.6, 1.75)  # length, width, height [m]

#: The one live session of this process, if any (libsumo itself is process-global state; this
#: weak reference only lets a second session fail loudly instead of replacing the first).
_LIVE: "weakref.ReferenceType[SumoSession] | None" = None


def sumo_angle(yaw: float) -> float:
    """Math yaw [rad] (0 = east, CCW) → SUMO angle [deg] (0 = north, clockwise)."""
    return (90.0 - math.degrees(yaw)) % 360.0


def math_yaw(angle_deg: float) -> float:
    """SUMO angle [deg] → math yaw [rad] in (-pi, pi]."""
    yaw = math.radians(90.0 - angle_deg)
    return math.atan2(math.sin(yaw), math.cos(yaw))


@dataclass(frozen=True)
class ActorInfo:
    """Static per-actor properties, read once when SUMO first reports the actor."""

    kind: str
    length: float
    width: float
    height: float
    color: tuple[int, int, int]


class SumoSession:
    """One libsumo simulation: network, seed, ego vehicle and background traffic.

    ``start(seed, ego_edges, ego_pos, n_vehicles, n_pedestrians)`` (re)loads the simulation;
    ``step(ego_pose, ego_speed)`` moves the ego and advances SUMO by one 0.1 s step;
    ``actors`` lists the vehicles and pedestrians within ``CONTEXT_RADIUS`` of the ego.
    """

    def __init__(self, network: TownNetwork):
        self.network = network
        self._loaded = False
        self._actor_info: dict[str, ActorInfo] = {}
        self._rng = np.random.default_rng(0)
        self._vehicle_routes: list[tuple[str, ...]] = []
        self._walk_routes: list[tuple[str, tuple[object, ...]]] = []  # (start edge, SUMO stages)
        self._n_vehicles = 0
        self._n_pedestrians = 0
        self._serial = 0
        self.step_count = 0
        self._context: dict[str, dict[int, object]] = {}
        # Pedestrians walk on sidewalks only: a network without sidewalk lanes (e.g. many OSM
        # conversions) gets no pedestrians rather than people walking on the carriageway.
        self.pedestrians_supported = bool(self._sidewalk_edges())

    def _sidewalk_edges(self) -> list[str]:
        """Normal edges with a lane for pedestrians that cars may not use (a sidewalk)."""
        return [e.getID() for e in self.network.net.getEdges(withInternal=False)
                if e.getFunction() == "" and any(l.allows("pedestrian") and not l.allows("passenger")
                                                 for l in e.getLanes())]

    # ------------------------------------------------------------------ lifecycle
    def _sumo_args(self, seed: int) -> list[str]:
        return [
            sumo_binary("sumo"), "-n", str(self.network.net_file),
            "--step-length", str(STEP_LENGTH), "--seed", str(int(seed)),
            "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
            "--collision.action", "none",  # collisions are judged by aco-bench, not SUMO
            # Background vehicles jammed for 25 s are teleported: it resolves the gridlocks that
            # remote-controlled egos can cause at junctions before the 30 s stuck rule fires.
            "--time-to-teleport", "25", "--ignore-route-errors", "true",
            "--default.action-step-length", "0.1",
            "--pedestrian.model", "striping",
        ]

    def _acquire(self) -> None:
        global _LIVE
        live = _LIVE() if _LIVE is not None else None
        if live is not None and live is not self and live._loaded:
            raise SimulatorError(
                "another SUMO simulation is already running in this process (libsumo allows one per "
                "process); close that environment first, or run environments in separate processes "
                "(e.g. stable_baselines3 SubprocVecEnv)"
            )
        _LIVE = weakref.ref(self)

    def start(self, seed: int) -> None:
        """(Re)load the network with SUMO seed ``seed``; traffic is empty until added."""
        self._acquire()
        args = self._sumo_args(seed)
        try:
            if self._loaded:
                libsumo.load(args[1:])
            else:
                if libsumo.simulation.isLoaded():
                    libsumo.close()
                libsumo.start(args)
        except Exception as exc:  # libsumo raises its own TraCIException / FatalTraCIError
            self._loaded = False
            raise SimulatorError(f"SUMO failed to load {self.network.net_file}: {exc}") from exc
        self._loaded = True
        self._rng = np.random.default_rng(seed)
        self._actor_info.clear()
        self._serial = 0
        self.step_count = 0
        self._context = {}
        for name, length, width, height in VEHICLE_TYPES:
            libsumo.vehicletype.copy("DEFAULT_VEHTYPE", name)
            libsumo.vehicletype.setLength(name, length)
            libsumo.vehicletype.setWidth(name, width)
            libsumo.vehicletype.setHeight(name, height)
            libsumo.vehicletype.setMinGap(name, 2.0)
        libsumo.vehicletype.copy("DEFAULT_VEHTYPE", EGO_ID)
        libsumo.vehicletype.setLength(EGO_ID, EGO_SIZE[0])
        libsumo.vehicletype.setWidth(EGO_ID, EGO_SIZE[1])
        libsumo.vehicletype.setHeight(EGO_ID, EGO_SIZE[2])
        libsumo.vehicletype.setColor(EGO_ID, (255, 255, 255, 255))

    def close(self) -> None:
        """End the simulation (safe to call twice)."""
        global _LIVE
        if self._loaded:
            try:
                libsumo.close()
            finally:
                self._loaded = False
                if _LIVE is not None and _LIVE() is self:
                    _LIVE = None

    def __del__(self) -> None:  # best effort; envs call close() explicitly
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ routing
    def find_route(self, start: str, goal: str) -> tuple[tuple[str, ...], float]:
        """SUMO's router for the ego: edges and length [m]; ConfigError if unreachable or unknown."""
        edges = {e.getID() for e in self.network.vehicle_edges()}
        for name, edge in (("start", start), ("goal", goal)):
            if edge not in edges:
                raise ConfigError(f"route {name} edge '{edge}' is not a road of {self.network.net_file.name}")
        try:
            stage = libsumo.simulation.findRoute(start, goal, vType=EGO_ID)
        except Exception as exc:
            raise ConfigError(f"SUMO cannot route from '{start}' to '{goal}': {exc}") from exc
        if not stage.edges:
            raise ConfigError(f"route from '{start}' to '{goal}' is unreachable in {self.network.net_file.name}")
        return tuple(stage.edges), float(stage.length)

    def _prepare_pools(self) -> None:
        """Seeded pools of background vehicle routes and pedestrian walks (SUMO's routers)."""
        edges = [e.getID() for e in self.network.vehicle_edges()]
        self._vehicle_routes = []
        tries = 0
        while len(self._vehicle_routes) < 60 and tries < 600:
            tries += 1
            a, b = self._rng.choice(len(edges), 2, replace=False)
            stage = libsumo.simulation.findRoute(edges[a], edges[b], vType="car")
            if stage.edges and stage.length > 80.0:
                self._vehicle_routes.append(tuple(stage.edges))
        walk_edges = self._sidewalk_edges()
        self._walk_routes = []
        tries = 0
        while walk_edges and len(walk_edges) > 1 and len(self._walk_routes) < 60 and tries < 600:
            tries += 1
            a, b = self._rng.choice(len(walk_edges), 2, replace=False)
            stages = libsumo.simulation.findIntermodalRoute(walk_edges[a], walk_edges[b], modes="")
            if stages and all(s.edges for s in stages):
                self._walk_routes.append((walk_edges[a], tuple(stages)))

    # ------------------------------------------------------------------ actors
    def insert_ego(self, edges: Sequence[str], pos: float, pose: Pose2D) -> None:
        """Add the ego on ``edges`` at ``pos`` m of the first edge and place it exactly at ``pose``."""
        libsumo.route.add("ego_route", list(edges))
        libsumo.vehicle.add(EGO_ID, "ego_route", typeID=EGO_ID, depart="now",
                            departPos=f"{max(pos, 0.0):.2f}", departSpeed="0", departLane="best")
        for _ in range(200):  # insertion may be delayed by SUMO: poll until the ego appears
            libsumo.simulationStep()
            self.step_count += 1
            if EGO_ID in libsumo.vehicle.getIDList():
                break
        else:
            raise SimulatorError("SUMO did not insert the ego vehicle within 20 s of simulated time")
        libsumo.vehicle.setSpeedMode(EGO_ID, 0)
        libsumo.vehicle.setLaneChangeMode(EGO_ID, 0)
        self.move_ego(pose, 0.0)
        libsumo.simulationStep()
        self.step_count += 1
        libsumo.vehicle.subscribeContext(EGO_ID, tc.CMD_GET_VEHICLE_VARIABLE, CONTEXT_RADIUS,
                                         [tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_SPEED])
        libsumo.vehicle.subscribeContext(EGO_ID, tc.CMD_GET_PERSON_VARIABLE, CONTEXT_RADIUS,
                                         [tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_SPEED])

    def populate(self, n_vehicles: int, n_pedestrians: int) -> None:
        """Set the background traffic targets and insert the first wave (spread over the town)."""
        self._n_vehicles = n_vehicles
        self._n_pedestrians = n_pedestrians if self.pedestrians_supported else 0
        if n_vehicles or self._n_pedestrians:
            self._prepare_pools()
        self._top_up(initial=True)

    def _top_up(self, initial: bool = False) -> None:
        missing = self._n_vehicles - (libsumo.vehicle.getIDCount() - 1)
        if missing > 0 and self._vehicle_routes:
            for _ in range(missing):
                route = self._vehicle_routes[int(self._rng.integers(len(self._vehicle_routes)))]
                vtype = VEHICLE_TYPES[int(self._rng.integers(len(VEHICLE_TYPES)))][0]
                self._serial += 1
                rid = f"r{self._serial}"
                libsumo.route.add(rid, list(route))
                libsumo.vehicle.add(f"v{self._serial}", rid, typeID=vtype, depart="now",
                                    departPos="random_free" if initial else "base",
                                    departSpeed="max", departLane="best")
                color = tuple(int(c) for c in self._rng.integers(30, 235, 3))
                libsumo.vehicle.setColor(f"v{self._serial}", (*color, 255))
        missing = self._n_pedestrians - libsumo.person.getIDCount()
        if missing > 0 and self._walk_routes:
            for _ in range(missing):
                a, stages = self._walk_routes[int(self._rng.integers(len(self._walk_routes)))]
                self._serial += 1
                pid = f"p{self._serial}"
                start_len = self.network.net.getEdge(a).getLength()
                pos = float(self._rng.uniform(0.0, start_len)) if initial else 0.0
                libsumo.person.add(pid, a, pos, depart=-3)  # -3: depart now
                for stage in stages:
                    libsumo.person.appendStage(pid, stage)

    def move_ego(self, pose: Pose2D, speed: float) -> None:
        """Place the ego (footprint centre ``pose``) for the next step; SUMO takes its front bumper."""
        half = EGO_SIZE[0] / 2.0
        fx = pose.x + half * math.cos(pose.yaw)
        fy = pose.y + half * math.sin(pose.yaw)
        libsumo.vehicle.moveToXY(EGO_ID, "", -1, fx, fy, sumo_angle(pose.yaw), keepRoute=2)
        libsumo.vehicle.setSpeed(EGO_ID, max(speed, 0.0))

    def step(self, pose: Pose2D, speed: float) -> None:
        """Move the ego to ``pose`` and advance SUMO one step; tops up traffic every few steps."""
        self.move_ego(pose, speed)
        try:
            libsumo.simulationStep()
        except Exception as exc:
            raise SimulatorError(f"SUMO step failed: {exc}") from exc
        self.step_count += 1
        self._context = libsumo.vehicle.getContextSubscriptionResults(EGO_ID) or {}
        if self.step_count % TOP_UP_EVERY == 0 and (self._n_vehicles or self._n_pedestrians):
            self._top_up()

    def refresh_context(self) -> None:
        """Re-read the actors around the ego without stepping (after reset)."""
        self._context = libsumo.vehicle.getContextSubscriptionResults(EGO_ID) or {}

    def ego_present(self) -> bool:
        return EGO_ID in self._context or EGO_ID in libsumo.vehicle.getIDList()

    def _info(self, actor_id: str) -> ActorInfo:
        info = self._actor_info.get(actor_id)
        if info is None:
            if actor_id in libsumo.person.getIDList():  # asked once per actor, when first seen
                length, width, height = PEDESTRIAN_SIZE
                info = ActorInfo("pedestrian", length, width, height, (200, 120, 60))
            else:
                vtype = libsumo.vehicle.getTypeID(actor_id)
                size = next((t[1:] for t in VEHICLE_TYPES if t[0] == vtype), EGO_SIZE)
                rgba = libsumo.vehicle.getColor(actor_id)
                info = ActorInfo("vehicle", *size, (int(rgba[0]), int(rgba[1]), int(rgba[2])))
            self._actor_info[actor_id] = info
        return info

    @property
    def actors(self) -> list[ActorState]:
        """Vehicles and pedestrians within ``CONTEXT_RADIUS`` of the ego (footprint centres)."""
        out = []
        for actor_id, values in self._context.items():
            if actor_id == EGO_ID:
                continue
            info = self._info(actor_id)
            (x, y) = values[tc.VAR_POSITION]  # type: ignore[misc]
            yaw = math_yaw(float(values[tc.VAR_ANGLE]))  # type: ignore[arg-type]
            if info.kind == "vehicle":  # SUMO reports the front bumper
                x -= info.length / 2.0 * math.cos(yaw)
                y -= info.length / 2.0 * math.sin(yaw)
            out.append(ActorState(actor_id, info.kind, float(x), float(y), yaw,
                                  float(values[tc.VAR_SPEED]), info.length, info.width,  # type: ignore[arg-type]
                                  info.height, info.color))
        out.sort(key=lambda a: a.actor_id)
        return out

    def traffic_light_state(self, tls_id: str) -> str:
        return libsumo.trafficlight.getRedYellowGreenState(tls_id)

    def all_traffic_light_states(self) -> dict[str, str]:
        return {t: libsumo.trafficlight.getRedYellowGreenState(t) for t in self.network.traffic_light_ids()}

    # ------------------------------------------------------------------ test helpers (public: used by tests/expert)
    def add_parked_vehicle(self, actor_id: str, edge: str, pos: float, lane: int = -1) -> None:
        """A stopped vehicle at ``pos`` m along ``edge`` (for constructed test situations)."""
        lanes = [l for l in self.network.net.getEdge(edge).getLanes() if l.allows("passenger")]
        lane_idx = lanes[0].getIndex() if lane < 0 else lane
        libsumo.route.add(f"{actor_id}_route", [edge])
        libsumo.vehicle.add(actor_id, f"{actor_id}_route", typeID="car", depart="now",
                            departPos=f"{pos:.2f}", departLane=str(lane_idx), departSpeed="0")
        libsumo.vehicle.setSpeed(actor_id, 0.0)
