"""Scenario, town and suite settings, and the registry that finds them by name.

Layout of the data folder (``scenarios/``):

- ``scenarios/<name>.yaml``: one scenario each (a town, its role, a traffic density, a route
  suite, a weather split); ``aco-bench scenarios`` lists them.
- ``scenarios/towns/<name>.yaml``: towns (how to generate or where to read the SUMO network,
  traffic densities, stored route suites).
- ``scenarios/suites/<name>.yaml``: route-suite rules (which route set, timeout, what ends an episode).

``--scenario`` takes a registered name or the path of a scenario YAML file; a scenario's ``town``
is a registered town name or a path (relative to the scenario file) to a town YAML file.

Other scenario families register a name prefix in :data:`FAMILIES` (``highway:`` →
:mod:`aco_bench.highway.scenarios`); their scenarios resolve through the same :func:`load_scenario`
and are listed by :func:`list_scenarios` after the towns.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import pydantic

from aco_bench.config import StrictModel, load_yaml_model
from aco_bench.errors import ConfigError, UnknownNameError
from aco_bench.paths import scenarios_dir

DENSITIES = ("empty", "regular", "dense")
ROLES = ("train", "test")
WEATHER_SPLITS = ("train", "test")
ROUTE_SETS = ("straight", "one-turn", "navigation")

#: Infractions an episode may be ended by (per suite); success and timeout always end it.
INFRACTIONS = (
    "collision_vehicle",
    "collision_pedestrian",
    "off_road",
    "opposite_lane",
    "red_light",
    "stuck",
    "off_route",
)


# --------------------------------------------------------------------------- towns
class GridLayout(StrictModel):
    """netgenerate ``--grid``: ``x_number`` × ``y_number`` junctions, streets ``length`` m long."""

    kind: Literal["grid"]
    x_number: int = pydantic.Field(ge=2, le=30)
    y_number: int = pydantic.Field(ge=2, le=30)
    length: float = pydantic.Field(gt=20, le=1000)  # [m]


class SpiderLayout(StrictModel):
    """netgenerate ``--spider``: ``arms`` radial roads crossing ``circles`` rings ``radius`` m apart."""

    kind: Literal["spider"]
    arms: int = pydantic.Field(ge=3, le=20)
    circles: int = pydantic.Field(ge=1, le=20)
    radius: float = pydantic.Field(gt=20, le=1000)  # [m] distance between rings
    omit_center: bool = True


class RandomLayout(StrictModel):
    """netgenerate ``--rand``: a random network grown ``iterations`` times (seeded)."""

    kind: Literal["random"]
    iterations: int = pydantic.Field(ge=5, le=2000)
    min_distance: float = pydantic.Field(default=60.0, gt=10)  # [m]
    max_distance: float = pydantic.Field(default=140.0, gt=10)  # [m]
    grid: bool = True  # place nodes on a regular grid of spacing min_distance
    seed: int = 0


Layout = Annotated[Union[GridLayout, SpiderLayout, RandomLayout], pydantic.Field(discriminator="kind")]


class GeneratedNetwork(StrictModel):
    """Parameters handed to SUMO's ``netgenerate``; the result is cached by their hash."""

    layout: Layout
    lanes_per_direction: int = pydantic.Field(default=1, ge=1, le=4)
    speed_limit: float = pydantic.Field(default=8.33, gt=0, le=40)  # [m/s]
    sidewalks: bool = True
    crossings: bool = True
    #: ``four_way``: traffic lights at junctions with four or more incoming roads, priority
    #: junctions elsewhere (T-junctions); ``none``: priority junctions only.
    traffic_lights: Literal["four_way", "none"] = "four_way"
    #: Signal cycle length; SUMO's 90 s default makes red waits longer than CoRL2017's time limit
    #: allows on short routes (CARLA's town lights cycle in well under a minute).
    tls_cycle_s: float = pydantic.Field(default=40.0, ge=10.0, le=300.0)  # [s]
    junction_radius: float = pydantic.Field(default=6.0, gt=0, le=50)  # [m] turning radius


class Density(StrictModel):
    """Background traffic kept in the town (topped up as trips end)."""

    vehicles: int = pydantic.Field(ge=0, le=2000)
    pedestrians: int = pydantic.Field(ge=0, le=5000)


def _nocrash_densities() -> dict[str, Density]:
    # NoCrash, Town01: empty 0/0, regular 20 vehicles / 50 pedestrians, dense 100 / 250.
    return {
        "empty": Density(vehicles=0, pedestrians=0),
        "regular": Density(vehicles=20, pedestrians=50),
        "dense": Density(vehicles=100, pedestrians=250),
    }


class RouteSpec(StrictModel):
    """One start/goal pair: lane positions are metres from the start of the edge."""

    start: str  # SUMO edge id
    start_pos: float = pydantic.Field(ge=0)  # [m]
    goal: str  # SUMO edge id
    goal_pos: float = pydantic.Field(ge=0)  # [m]


class TownSpec(StrictModel):
    """A town: its SUMO network (generated or read from a file), traffic densities and routes."""

    name: str
    description: str = ""
    generate: GeneratedNetwork | None = None
    net_file: str | None = None  # path to a .net.xml, relative to the town file
    densities: dict[str, Density] = pydantic.Field(default_factory=_nocrash_densities)
    #: Route sets (``straight``, ``one-turn``, ``navigation``) written by ``aco-bench routes --write``.
    routes: dict[str, list[RouteSpec]] = pydantic.Field(default_factory=dict)

    @pydantic.model_validator(mode="after")
    def _one_source(self) -> "TownSpec":
        if (self.generate is None) == (self.net_file is None):
            raise ValueError("give exactly one of 'generate' (netgenerate parameters) or 'net_file'")
        missing = [d for d in DENSITIES if d not in self.densities]
        if missing:
            raise ValueError(f"densities must define {', '.join(DENSITIES)}; missing {', '.join(missing)}")
        unknown = [r for r in self.routes if r not in ROUTE_SETS]
        if unknown:
            raise ValueError(f"unknown route set(s) {unknown}; known: {', '.join(ROUTE_SETS)}")
        return self


# --------------------------------------------------------------------------- suites
class SuiteSpec(StrictModel):
    """Rules of a route suite (CoRL2017 or NoCrash style)."""

    name: str
    routes: Literal["straight", "one-turn", "navigation"]
    timeout_speed_kmh: float = pydantic.Field(gt=0)  # time limit = route length at this speed ...
    timeout_slack_s: float = pydantic.Field(ge=0)  # ... plus this many seconds
    terminate_on: list[Literal[INFRACTIONS]] = pydantic.Field(default_factory=list)  # type: ignore[valid-type]
    success_radius_m: float = pydantic.Field(default=5.0, gt=0)
    off_route_m: float = pydantic.Field(default=6.0, gt=0)
    stuck_s: float = pydantic.Field(default=30.0, gt=0)


# --------------------------------------------------------------------------- reward
class RewardSpec(StrictModel):
    """DI-drive-like reward terms for RL, all per step (dt = 0.1 s) unless said otherwise."""

    goal: float = 10.0  # once, on success
    progress: float = 1.0  # per metre of route progress
    speed: float = 0.05  # per step inside the speed band, scaled down linearly outside it
    speed_band_kmh: tuple[float, float] = (15.0, 30.0)
    heading: float = 0.05  # times cos(heading error to the route) - 1 (<= 0)
    lateral: float = 0.02  # per metre of distance to the route centre line (penalty)
    failure: float = 10.0  # once, when an infraction ends the episode (penalty)


# --------------------------------------------------------------------------- scenarios
class ScenarioSpec(StrictModel):
    """A benchmark scenario: a town in a role, with traffic, a route suite and a weather split."""

    name: str
    family: Literal["town"] = "town"
    town: str  # registered town name, or path to a town YAML (relative to this file)
    role: Literal["train", "test"]
    density: Literal["empty", "regular", "dense"]
    suite: str
    weathers: Literal["train", "test"]
    description: str = ""
    reward: RewardSpec = RewardSpec()


class Scenario(pydantic.BaseModel):
    """A resolved scenario: its spec plus the town and suite it names."""

    model_config = pydantic.ConfigDict(frozen=True, arbitrary_types_allowed=True)

    spec: ScenarioSpec
    town: TownSpec
    town_dir: Path  # folder of the town file: net_file paths are relative to it
    town_path: Path
    suite: SuiteSpec

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def density(self) -> Density:
        return self.town.densities[self.spec.density]

    def routes(self) -> list[RouteSpec]:
        """The stored start/goal pairs of this scenario's suite."""
        routes = self.town.routes.get(self.suite.routes, [])
        if not routes:
            raise ConfigError(
                f"{self.town_path}: town '{self.town.name}' has no '{self.suite.routes}' routes; "
                f"write them with: aco-bench routes --town {self.town_path} --write"
            )
        return routes


# --------------------------------------------------------------------------- registry
def _registered(folder: Path) -> dict[str, Path]:
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))} if folder.is_dir() else {}


def scenario_files(root: Path | None = None) -> dict[str, Path]:
    """Registered scenario names → files (``scenarios/*.yaml``)."""
    return _registered(root or scenarios_dir())


def town_files(root: Path | None = None) -> dict[str, Path]:
    """Registered town names → files (``scenarios/towns/*.yaml``)."""
    return _registered((root or scenarios_dir()) / "towns")


def suite_files(root: Path | None = None) -> dict[str, Path]:
    """Registered suite names → files (``scenarios/suites/*.yaml``)."""
    return _registered((root or scenarios_dir()) / "suites")


def _looks_like_path(ref: str) -> bool:
    return ref.endswith((".yaml", ".yml")) or "/" in ref or "\\" in ref


def _check_name(model_name: str, path: Path, kind: str) -> None:
    if model_name != path.stem:
        raise ConfigError(f"{path}: name: {kind} name '{model_name}' must match the file name '{path.stem}'")


def load_town(ref: str, relative_to: Path | None = None) -> tuple[TownSpec, Path]:
    """Load a town by registered name or YAML path; returns the spec and its file path."""
    if _looks_like_path(ref):
        path = Path(ref)
        if not path.is_absolute() and relative_to is not None:
            path = relative_to / path
        if not path.is_file():
            raise ConfigError(f"town file not found: {path}")
    else:
        known = town_files()
        if ref not in known:
            raise UnknownNameError(f"unknown town '{ref}'; known towns: {', '.join(known) or '(none)'}")
        path = known[ref]
    return load_yaml_model(path, TownSpec), path


def load_suite(name: str) -> SuiteSpec:
    """Load a registered route suite by name."""
    known = suite_files()
    if name not in known:
        raise UnknownNameError(f"unknown suite '{name}'; known suites: {', '.join(known) or '(none)'}")
    suite = load_yaml_model(known[name], SuiteSpec)
    _check_name(suite.name, known[name], "suite")
    return suite


# --------------------------------------------------------------------------- other families
#: Scenario families besides the towns: name prefix → module providing ``scenario_names() -> list[str]``
#: and ``load_scenario(name)`` (a scenario with the same attributes as :class:`Scenario`: ``name``,
#: ``spec`` with role/density/suite/weathers/family, ``town.name``, ``suite``, ``routes()``).
FAMILIES: dict[str, str] = {"highway:": "aco_bench.highway.scenarios"}


def _family_module(ref: str) -> Any | None:
    for prefix, module in FAMILIES.items():
        if ref.startswith(prefix):
            return importlib.import_module(module)
    return None


def load_scenario(ref: str) -> Scenario:
    """Resolve a scenario by registered name (of any family) or by the path of a scenario YAML file."""
    family = _family_module(ref)
    if family is not None:
        return family.load_scenario(ref)
    if _looks_like_path(ref) or Path(ref).is_file():
        path = Path(ref)
        if not path.is_file():
            raise ConfigError(f"scenario file not found: {path}")
    else:
        known = scenario_files()
        if ref not in known:
            raise UnknownNameError(f"unknown scenario '{ref}'; known scenarios: {', '.join(known) or '(none)'}")
        path = known[ref]
    spec = load_yaml_model(path, ScenarioSpec)
    town, town_path = load_town(spec.town, relative_to=path.parent)
    return Scenario(spec=spec, town=town, town_dir=town_path.parent, town_path=town_path, suite=load_suite(spec.suite))


def list_scenarios() -> list[Scenario]:
    """Every registered scenario, resolved: the towns (sorted by name), then each family's."""
    towns = [load_scenario(str(p)) for _, p in sorted(scenario_files().items())]
    others = [load_scenario(name) for module in FAMILIES.values()
              for name in importlib.import_module(module).scenario_names()]
    return towns + others
