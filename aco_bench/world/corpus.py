"""The ``sim`` frame corpus for pretraining: the noisy expert driving many generated towns.

This is the harness's stand-in for the ACO paper's YouTube corpus (and, for the ``labelled`` role,
for its NuScenes frame pairs with steering). It implements the contract of
:func:`aco_bench.pretrain.corpus.sim_source`:

- a pool of towns is generated with ``netgenerate`` from seeded random parameters (grid and spider
  layouts of varied size, block length and speed limit; never the test town's parameters), each
  with its own look (``scene_seed``: building sizes and colours, trees);
- each drive is the noisy PID expert (:mod:`aco_bench.expert`) on random routes of one town in
  regular traffic, under one of *all* weather presets (training and test: pretraining must not see
  the test *town*, the weathers are fair game as the YouTube corpus has every weather);
- ``role='corpus'`` yields one pair per ``1/sample_hz`` s, ``'labelled'`` / ``'probe'`` every
  consecutive 10 Hz pair; ``steer`` is the mean *executed* steering between the two frames (what
  caused the motion that optical flow sees), in [-1, 1] with right positive.

Each episode starts with an unrecorded warm-up of 0–``WARMUP_S`` s (random), so that short drives
do not all show the same start from standstill on a straight. Pairs never span an episode
boundary. Same arguments ⇒ same frames (TinyRenderer).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from aco_bench.errors import ConfigError
from aco_bench.expert import NoisyExpert, PIDExpert, load_expert_settings
from aco_bench.paths import cache_root
from aco_bench.world.camera import CameraConfig
from aco_bench.world.network import TownNetwork, town_network_path
from aco_bench.world.routegen import generate_route_sets
from aco_bench.world.scenario import (
    GeneratedNetwork,
    GridLayout,
    Scenario,
    ScenarioSpec,
    SpiderLayout,
    TownSpec,
    load_scenario,
    load_suite,
)
from aco_bench.world.weather import weather_files

SIM_HZ = 10  # world steps per second (dt = 0.1 s)
_VERSION = 1  # bump when the frames a given identity yields change
_ROLE_CODE = {"corpus": 11, "labelled": 12, "probe": 13}
DRIVES_PER_TOWN = 5
MAX_TOWNS = 8
ROUTES_PER_TOWN = 4  # per route set (straight / one-turn / navigation)
WARMUP_S = 20.0  # [s] longest unrecorded warm-up at the start of an episode
TEST_SCENARIO = "town02-navigation"  # whose town pretraining must never see


def random_town(rng: np.random.Generator, index: int) -> GeneratedNetwork:
    """Seeded netgenerate parameters: grid towns at even indices, spider towns at odd ones."""
    if index % 2 == 0:
        layout: GridLayout | SpiderLayout = GridLayout(
            kind="grid", x_number=int(rng.integers(3, 6)), y_number=int(rng.integers(3, 5)),
            length=float(np.round(rng.uniform(70.0, 120.0), 1)))
    else:
        layout = SpiderLayout(kind="spider", arms=int(rng.integers(4, 7)), circles=int(rng.integers(2, 5)),
                              radius=float(np.round(rng.uniform(45.0, 75.0), 1)))
    return GeneratedNetwork(layout=layout, speed_limit=float(rng.choice([8.33, 11.11])))


@dataclass(frozen=True)
class CorpusTown:
    scenario: Scenario
    scene_seed: int


def build_town_pool(n_towns: int, seed: int, cache_dir: Path | None = None) -> list[CorpusTown]:
    """``n_towns`` generated towns with in-memory route sets, as resolved scenarios."""
    forbidden = load_scenario(TEST_SCENARIO).town.generate
    suite = load_suite("navigation")
    pool: list[CorpusTown] = []
    k = 0
    while len(pool) < n_towns:
        rng = np.random.default_rng([seed, 0xC0, k])
        gen = random_town(rng, k)
        k += 1
        if k > 20 * n_towns:
            raise ConfigError(f"could not generate {n_towns} corpus towns with full route sets")
        if gen == forbidden:
            continue
        net_path = town_network_path(TownSpec(name="probe", generate=gen), Path("."), cache_dir)
        try:
            routes = generate_route_sets(TownNetwork(net_path), seed=k, per_set=ROUTES_PER_TOWN)
        except ValueError:  # too small for every route set: draw another
            continue
        name = f"corpus-{len(pool)}"
        town = TownSpec(name=name, description="generated for the sim pretraining corpus", generate=gen, routes=routes)
        spec = ScenarioSpec(name=name, town=name, role="train", density="regular", suite=suite.name, weathers="train")
        folder = cache_dir or cache_root()
        pool.append(CorpusTown(Scenario(spec=spec, town=town, town_dir=folder, town_path=folder / f"{name}.yaml",
                                        suite=suite), int(rng.integers(1, 2**31 - 1))))
    return pool


class SimDrives:
    """A :class:`~aco_bench.pretrain.corpus.PairSource` of expert drives in generated towns."""

    kind = "sim"

    def __init__(self, role: str, n_drives: int, seconds: float, seed: int = 0, sample_hz: float = 1.0,
                 pair_dt: float = 0.1, cache_dir: Path | None = None) -> None:
        from aco_bench.pretrain.corpus import drive_schedule

        self._gap, self._period = drive_schedule(self.kind, role, n_drives, seconds, sample_hz, pair_dt, SIM_HZ)
        self.role, self.n_drives, self.seconds, self.seed = role, int(n_drives), float(seconds), int(seed)
        self.sample_hz, self.pair_dt = float(sample_hz), float(pair_dt)
        self.cache_dir = cache_dir
        self.n_towns = min(MAX_TOWNS, -(-self.n_drives // DRIVES_PER_TOWN))
        self.expert_settings = load_expert_settings("default")

    def identity(self) -> dict[str, Any]:
        return {"kind": self.kind, "version": _VERSION, "role": self.role, "n_drives": self.n_drives,
                "seconds": self.seconds, "seed": self.seed, "pair_dt": self.pair_dt,
                "sample_hz": self.sample_hz if self.role == "corpus" else SIM_HZ, "towns": self.n_towns,
                "expert": self.expert_settings.digest(), "weathers": sorted(weather_files())}

    def approx_len(self) -> int:
        return self.n_drives * len(range(0, int(round(self.seconds * SIM_HZ)) - self._gap + 1, self._period))

    def pairs(self, size: tuple[int, int]) -> Iterator["FramePair"]:
        from aco_bench.envs import make_env
        from aco_bench.pretrain.corpus import FramePair

        h, w = size
        weathers = sorted(weather_files())
        pool = build_town_pool(self.n_towns, self.seed, self.cache_dir)
        for t, town in enumerate(pool):
            env = make_env(town.scenario, camera=CameraConfig(height=h, width=w), scene_seed=town.scene_seed,
                           cache_dir=self.cache_dir)
            try:
                expert = NoisyExpert(PIDExpert(self.expert_settings, env), self.expert_settings.noise)
                for d in range(t, self.n_drives, self.n_towns):
                    yield from self._drive(env, expert, d, weathers[d % len(weathers)], FramePair)
            finally:
                env.close()

    def _drive(self, env: Any, expert: NoisyExpert, d: int, weather: str, pair_cls: type) -> Iterator[Any]:
        """One drive of ``seconds``: episodes on random routes, back to back; pairs within episodes."""
        rng = np.random.default_rng([self.seed, _ROLE_CODE[self.role], d])
        total = int(round(self.seconds * SIM_HZ))
        t0 = failed_warmups = 0
        while t0 < total:
            ep_seed = int(rng.integers(0, 2**31 - 1))
            obs, _ = env.reset(seed=ep_seed, options={"route": int(rng.integers(len(env.route_specs))), "weather": weather})
            expert.reset(ep_seed)
            done = False
            for _ in range(int(rng.integers(0, int(WARMUP_S * SIM_HZ) + 1))):
                obs, _, term, trunc, _ = env.step(expert.act(obs).executed)
                if term or trunc:
                    done = True
                    break
            if done:
                failed_warmups += 1
                if failed_warmups > 50:
                    raise ConfigError(f"sim corpus: episodes in {env.scenario.name} keep ending during warm-up")
                continue
            frames, steers = [obs["image"]], []
            while t0 + len(steers) < total:
                step = expert.act(obs)
                obs, _, term, trunc, info = env.step(step.executed)
                frames.append(obs["image"])
                steers.append(float(info["applied_action"][0]))
                if term or trunc:
                    break
            for i in range(0, len(steers) - self._gap + 1):
                if (t0 + i) % self._period == 0:
                    yield pair_cls(frames[i], frames[i + self._gap], d, (t0 + i) / SIM_HZ,
                                   float(np.mean(steers[i:i + self._gap])))
            t0 += max(1, len(steers))


def sim_pair_source(role: str, *, n_drives: int, seconds: float, seed: int, sample_hz: float,
                    pair_dt: float) -> SimDrives:
    """Entry point looked up by :func:`aco_bench.pretrain.corpus.sim_source`."""
    return SimDrives(role, n_drives, seconds, seed=seed, sample_hz=sample_hz, pair_dt=pair_dt)
