"""The highway-env scenario family: ``highway:<name>`` scenarios, their maps, routes and suites.

A highway scenario looks like a town scenario to every consumer: it has ``name``, ``spec`` (role,
density, suite, weather split), ``town`` (here: the highway-env map) and ``suite`` (the same
:class:`~aco_bench.world.scenario.SuiteSpec` rules), and ``routes()``. The definitions live here,
beside the environment they configure (highway-env's maps are code, not SUMO networks), and this
module does not import highway-env: listing scenarios stays cheap.

Every scenario has a held-out twin (``<name>-test``: the test weathers and, where the map allows
it, denser traffic) that the IL profiles evaluate on when the demonstrations come from this family.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import pydantic

from aco_bench.config import StrictModel
from aco_bench.errors import UnknownNameError
from aco_bench.world.route import Command
from aco_bench.world.scenario import RewardSpec, SuiteSpec

PREFIX = "highway:"

LaneKey = tuple[str, str, int]  # highway-env lane index: (from node, to node, lane id)


@dataclass(frozen=True)
class HighwayRoute:
    """One route: the highway-env lanes driven in order, which of them form the junction (or the
    roundabout ring) where the command is given, and the goal ``goal_m`` metres along the last lane."""

    lanes: tuple[LaneKey, ...]
    junction: tuple[int, int] | None  # [first, last] index into ``lanes``; None: no junction (follow lane)
    goal_m: float  # [m] along the last lane
    command: Command  # at the junction (FOLLOW_LANE without one)

    @property
    def destination(self) -> str:
        """The last node of the route (highway-env's ``plan_route_to`` target)."""
        return self.lanes[-1][1]


class HighwayMap(StrictModel):
    """A highway-env map (the 'town' column of ``aco-bench scenarios``)."""

    name: str
    env_id: str  # highway-env's gymnasium id
    #: traffic density name -> highway-env config overrides (only densities the map supports)
    densities: dict[str, dict[str, Any]]
    #: config overrides applied to every scenario of the map (on top of the family's speed settings)
    config: dict[str, Any] = pydantic.Field(default_factory=dict)
    #: lanes leaving nodes with these prefixes form a junction area (drivable, no lane direction)
    junction_from: tuple[str, ...] = ()


class HighwayScenarioSpec(StrictModel):
    """A highway scenario: a map in a role, with a traffic density, a suite and a weather split."""

    name: str  # "highway:<name>"
    family: Literal["highway"] = "highway"
    town: str  # map name
    role: Literal["train", "test"]
    density: str
    suite: str
    weathers: Literal["train", "test"]
    test_scenario: str  # held-out twin used for evaluation (itself for a test scenario)
    description: str = ""
    reward: RewardSpec = RewardSpec()


class HighwayScenario(pydantic.BaseModel):
    """A resolved highway scenario (same attributes as :class:`aco_bench.world.scenario.Scenario`)."""

    model_config = pydantic.ConfigDict(frozen=True)

    spec: HighwayScenarioSpec
    town: HighwayMap
    suite: SuiteSpec

    @property
    def name(self) -> str:
        return self.spec.name

    def routes(self) -> list[HighwayRoute]:
        return list(ROUTES[self.town.name])


# --------------------------------------------------------------------------- maps and routes
# Intersection: the ego comes from the south (o0 -> ir0); il1/o1 is west (left), il2/o2 north
# (straight), il3/o3 east (right) in aco-bench's frame (x east, y north; highway-env's y is down).
_INTERSECTION = tuple(
    HighwayRoute((("o0", "ir0", 0), ("ir0", f"il{k}", 0), (f"il{k}", f"o{k}", 0)), (1, 1), 25.0, cmd)
    for k, cmd in ((1, Command.LEFT), (2, Command.STRAIGHT), (3, Command.RIGHT))
)
# Roundabout: the ego enters from the south and drives the outer ring lane counter-clockwise to the
# east (first exit: right), north (second: straight) or west (third: left) exit.
_RING = ("se", "ex", "ee", "nx", "ne", "wx", "we", "sx")


def _roundabout(exit_node: str, command: Command) -> HighwayRoute:
    ring = []
    for a, b in zip(_RING, _RING[1:]):
        ring.append((a, b, 1))
        if b == exit_node:
            break
    lanes = (("ser", "ses", 0), ("ses", "se", 0), *ring, (exit_node, exit_node + "s", 0),
             (exit_node + "s", exit_node + "r", 0))
    return HighwayRoute(lanes, (1, len(lanes) - 2), 25.0, command)


_ROUNDABOUT = (_roundabout("ex", Command.RIGHT), _roundabout("nx", Command.STRAIGHT), _roundabout("wx", Command.LEFT))
# Merge: the ego keeps the right lane of the main road past the on-ramp (no junction command).
_MERGE = (HighwayRoute((("a", "b", 1), ("b", "c", 1), ("c", "d", 1)), None, 20.0, Command.FOLLOW_LANE),)

#: Route sets per map: route ``k`` of a suite is ``ROUTES[map][k mod len]`` repeated to 12 entries,
#: so suites have enough distinct episodes (the traffic differs by the episode seed).
SUITE_SIZE = 12
ROUTES: dict[str, tuple[HighwayRoute, ...]] = {
    name: tuple(routes[k % len(routes)] for k in range(SUITE_SIZE))
    for name, routes in (("intersection", _INTERSECTION), ("roundabout", _ROUNDABOUT), ("merge", _MERGE))
}

MAPS: dict[str, HighwayMap] = {
    "intersection": HighwayMap(
        name="intersection", env_id="intersection-v0", junction_from=("ir",),
        # highway-env's default traffic is initial_vehicle_count=10, spawn_probability=0.6 ("dense").
        densities={"regular": {"initial_vehicle_count": 6, "spawn_probability": 0.25},
                   "dense": {"initial_vehicle_count": 10, "spawn_probability": 0.6}}),
    "roundabout": HighwayMap(name="roundabout", env_id="roundabout-v0", densities={"regular": {}}),
    "merge": HighwayMap(name="merge", env_id="merge-v0", densities={"regular": {}}),
}


def _suite(name: str, routes: str) -> SuiteSpec:
    # CoRL2017-style time limit; unlike the town suites, collisions end an episode (highway-env's own rule).
    return SuiteSpec(name=name, routes=routes, timeout_speed_kmh=10.0, timeout_slack_s=10.0,
                     terminate_on=["collision_vehicle", "off_road", "off_route", "stuck"], stuck_s=20.0)


SUITES: dict[str, SuiteSpec] = {
    "highway-intersection": _suite("highway-intersection", "one-turn"),
    "highway-roundabout": _suite("highway-roundabout", "one-turn"),
    "highway-merge": _suite("highway-merge", "straight"),
}


def _pair(map_name: str, train_density: str, test_density: str, text: str) -> list[HighwayScenarioSpec]:
    base, test = f"{PREFIX}{map_name}", f"{PREFIX}{map_name}-test"
    common = dict(town=map_name, suite=f"highway-{map_name}")
    return [HighwayScenarioSpec(name=base, role="train", density=train_density, weathers="train", test_scenario=test,
                                description=text, **common),
            HighwayScenarioSpec(name=test, role="test", density=test_density, weathers="test", test_scenario=test,
                                description=f"{text} (held out: test weathers, {test_density} traffic)", **common)]


SPECS: dict[str, HighwayScenarioSpec] = {s.name: s for s in [
    *_pair("intersection", "regular", "dense", "4-way priority intersection, left/straight/right"),
    *_pair("roundabout", "regular", "regular", "two-lane roundabout, first/second/third exit"),
    *_pair("merge", "regular", "regular", "main road past an on-ramp with a merging car"),
]}


# --------------------------------------------------------------------------- registry (family interface)
def is_highway(ref: object) -> bool:
    """True for a ``highway:`` name or a resolved :class:`HighwayScenario`."""
    return isinstance(ref, HighwayScenario) or (isinstance(ref, str) and ref.startswith(PREFIX))


def scenario_names() -> list[str]:
    """Registered highway scenario names, sorted."""
    return sorted(SPECS)


def load_scenario(ref: str) -> HighwayScenario:
    """Resolve ``highway:<name>``; an unknown name fails listing the known ones."""
    if ref not in SPECS:
        raise UnknownNameError(f"unknown highway scenario '{ref}'; known highway scenarios: {', '.join(scenario_names())}")
    spec = SPECS[ref]
    return HighwayScenario(spec=spec, town=MAPS[spec.town], suite=SUITES[spec.suite])


def command_for_turn(h_in: float, h_out: float) -> Command:
    """The command for a heading change [rad, CCW positive] from entering to leaving a junction:
    more than 45° left → LEFT, more than 45° right → RIGHT, else STRAIGHT (checks the route table)."""
    turn = math.degrees(math.atan2(math.sin(h_out - h_in), math.cos(h_out - h_in)))
    return Command.LEFT if turn > 45.0 else Command.RIGHT if turn < -45.0 else Command.STRAIGHT
