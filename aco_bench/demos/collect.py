"""Drive the noisy expert and record demonstrations (``aco-bench demos``).

A set is keyed by a content hash of what produced it — scenario, town, suite, density, weathers,
camera, expert settings, base seed and the recording recipe — so the same request reuses it and a
larger request extends it. Episode *i* uses seed ``seed + i``, route ``i mod #routes`` and weather
``i mod #weathers`` (the scenario's split unless given), so sets are deterministic and resumable.
"""

from __future__ import annotations

import errno
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from aco_bench import __version__
from aco_bench.demos.store import EpisodeEntry, check_episode, episode_name, read_index, write_episode, write_index
from aco_bench.demos.store import DatasetError
from aco_bench.errors import AcoBenchError, ConfigError
from aco_bench.expert import NoisyExpert, PIDExpert, load_expert_settings
from aco_bench.paths import run_root
from aco_bench.utils.io import content_hash
from aco_bench.world.camera import CameraConfig
from aco_bench.envs import make_env
from aco_bench.world.env import TownEnv
from aco_bench.world.scenario import INFRACTIONS, load_scenario
from aco_bench.world.weather import weathers_for_split

RECIPE = 1  # bump when what is recorded changes


@dataclass(frozen=True)
class DemoRequest:
    """What to record: ``episodes`` noisy-expert episodes of ``scenario``."""

    scenario: str
    episodes: int = 50
    seed: int = 0
    expert: str = "default"
    camera: CameraConfig = field(default_factory=CameraConfig)
    weathers: tuple[str, ...] | None = None  # default: the scenario's weather split
    density: str | None = None  # default: the scenario's density

    def key(self) -> dict:
        scen = load_scenario(self.scenario)
        settings = load_expert_settings(self.expert)
        return {
            "recipe": RECIPE, "scenario": scen.spec.model_dump(mode="json"), "town": scen.town.model_dump(mode="json"),
            "suite": scen.suite.model_dump(mode="json"), "density": self.density or scen.spec.density,
            "weathers": list(self.weathers or weathers_for_split(scen.spec.weathers)),
            "camera": self.camera.model_dump(mode="json"), "expert": settings.digest(), "seed": self.seed,
        }


def demo_set_dir(request: DemoRequest, run_dir: str | os.PathLike[str] | None = None) -> Path:
    """``<run dir>/demos/<scenario>-<hash>`` (a family prefix's ``:`` becomes ``-``)."""
    name = Path(request.scenario).stem.replace(":", "-")
    return run_root(run_dir) / "demos" / f"{name}-{content_hash(request.key())}"


def _check_writable(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"output folder {folder} is not writable: {exc.strerror or exc}") from None


def record_episode(env: TownEnv, expert: NoisyExpert, seed: int, route: int, weather: str) -> tuple[dict, dict]:
    """Drive one episode with the noisy expert; returns (arrays, attributes)."""
    obs, info = env.reset(seed=seed, options={"route": route, "weather": weather})
    expert.reset(seed)
    rows: dict[str, list] = {k: [] for k in ("image", "speed", "command", "action_clean", "action_executed",
                                             "noise_lateral", "noise_longitudinal", "ego_pose", "state", "infractions")}
    flags = np.zeros(len(INFRACTIONS), bool)
    while True:
        step = expert.act(obs)
        rows["image"].append(obs["image"])
        rows["speed"].append(float(obs["speed"][0]))
        rows["command"].append(int(obs["command"]))
        rows["action_clean"].append(step.clean)
        rows["state"].append(obs["state"])
        rows["noise_lateral"].append(step.lateral_noise)
        rows["noise_longitudinal"].append(step.longitudinal_noise)
        rows["ego_pose"].append((env.ego.x, env.ego.y, env.ego.yaw))
        obs, _, term, trunc, info = env.step(step.executed)
        rows["action_executed"].append(info["applied_action"])
        rows["infractions"].append([info[k] for k in INFRACTIONS])
        if term or trunc:
            break
    arrays = {
        "image": np.stack(rows["image"]).astype(np.uint8),
        "speed": np.asarray(rows["speed"], np.float32),
        "command": np.asarray(rows["command"], np.int8),
        "action_clean": np.stack(rows["action_clean"]).astype(np.float32),
        "action_executed": np.stack(rows["action_executed"]).astype(np.float32),
        "noise_lateral": np.asarray(rows["noise_lateral"], bool),
        "noise_longitudinal": np.asarray(rows["noise_longitudinal"], bool),
        "ego_pose": np.asarray(rows["ego_pose"], np.float32),
        "state": np.stack(rows["state"]).astype(np.float32),
        "infractions": np.asarray(rows["infractions"], bool).reshape(-1, len(INFRACTIONS)) | flags,
    }
    attrs = {"seed": seed, "route_index": route, "weather": weather, "cause": str(info["cause"]),
             "route_completion": float(info["route_completion"]), "at_fault_collisions": int(info["at_fault_collisions"])}
    return arrays, attrs


def collect_demos(request: DemoRequest, run_dir: str | os.PathLike[str] | None = None, out: Path | None = None,
                  progress: bool = True) -> Path:
    """Record (or reuse, or resume) the set for ``request``; returns its folder."""
    if request.episodes <= 0:
        raise ConfigError(f"--episodes must be positive, got {request.episodes}")
    folder = out if out is not None else demo_set_dir(request, run_dir)
    _check_writable(folder / "episodes")
    for stale in (folder / "episodes").glob(".*.tmp.h5"):  # left by a killed run: never trusted
        stale.unlink()
    meta, entries = read_index(folder)
    key = request.key()
    if meta and meta.get("key") != key:
        raise ConfigError(f"{folder} holds demonstrations of another request; choose another --out")
    meta = {"key": key, "aco_bench_version": __version__, "scenario": request.scenario}
    done = {e.file: e for e in entries}
    settings = load_expert_settings(request.expert)
    scen = load_scenario(request.scenario)
    weathers = list(request.weathers or weathers_for_split(scen.spec.weathers))
    todo = [i for i in range(request.episodes) if episode_name(i) not in done or not (folder / episode_name(i)).is_file()]
    entries = [done[episode_name(i)] for i in range(request.episodes) if episode_name(i) in done and i not in todo]
    bar = tqdm(total=request.episodes, initial=request.episodes - len(todo), unit="ep", desc="demos", disable=not progress)
    bar.set_postfix(transitions=sum(e.transitions for e in entries))
    if not todo:
        bar.close()
        return folder
    env = make_env(scen, camera=request.camera, density=request.density)
    try:
        expert = NoisyExpert(PIDExpert(settings, env), settings.noise)
        for i in todo:
            seed, route, weather = request.seed + i, i % len(env.route_specs), weathers[i % len(weathers)]
            arrays, attrs = record_episode(env, expert, seed, route, weather)
            attrs.update({"scenario": request.scenario, "town": scen.town.name, "density": env.density_name,
                          "expert_hash": settings.digest(), "aco_bench_version": __version__,
                          "renderer": env.renderer_name, "camera": request.camera.model_dump(mode="json")})
            path = folder / episode_name(i)
            try:
                write_episode(path, arrays, attrs)
            except (OSError, RuntimeError) as exc:  # h5py reports a failed flush as RuntimeError
                if getattr(exc, "errno", None) == errno.ENOSPC or "No space left on device" in str(exc):
                    raise AcoBenchError(
                        f"disk full while writing {path.name}: that episode was discarded; {folder}/index.json "
                        f"still lists the {len(entries)} complete episodes, and the same command resumes") from exc
                raise
            entries.append(EpisodeEntry(episode_name(i), seed, route, weather, len(arrays["speed"]),
                                        attrs["cause"], attrs["route_completion"]))
            entries.sort(key=lambda e: e.file)
            write_index(folder, meta, entries)
            bar.update(1)
            bar.set_postfix(transitions=sum(e.transitions for e in entries))
    finally:
        env.close()
        bar.close()
    return folder


def verify_set(folder: Path) -> int:
    """Check every indexed episode; returns the transition count (DatasetError naming a bad file)."""
    _, entries = read_index(folder)
    if not entries:
        raise DatasetError(f"{folder}: no demonstrations (missing or empty index.json)")
    return sum(check_episode(folder / e.file) for e in entries)
