"""The highway-env family behind the town world's contract: registry, env checker, determinism,
the mapping of actions and frames, the expert, and the main job on ``highway:intersection``."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from aco_bench.envs import make_env
from aco_bench.errors import UnknownNameError
from aco_bench.evaluate.runner import run_episode
from aco_bench.expert import NoisyExpert, PIDExpert, load_expert_settings
from aco_bench.highway.scenarios import MAPS, command_for_turn, scenario_names
from aco_bench.il.profiles import eval_sets_for, get_il_profile
from aco_bench.results.store import ResultsStore
from aco_bench.world.camera import CameraConfig
from aco_bench.world.env import STATE_FIELDS, STATE_INDEX as I
from aco_bench.world.route import Command
from aco_bench.world.scenario import INFRACTIONS, load_scenario

SMALL = CameraConfig(width=96, height=48)
NAMES = scenario_names()


def test_registry_lists_the_family_and_rejects_unknown_names() -> None:
    assert {"highway:intersection", "highway:roundabout", "highway:merge"} <= set(NAMES)
    out = subprocess.run([sys.executable, "-m", "aco_bench", "scenarios"], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    rows = {line.split()[0]: line.split() for line in out[1:]}
    assert rows["highway:intersection"][1:] == ["intersection", "train", "regular", "highway-intersection", "train"]
    assert rows["highway:intersection-test"][2] == "test" and rows["highway:intersection-test"][5] == "test"
    assert "town01-straight" in rows  # the towns are still listed, first
    with pytest.raises(UnknownNameError) as err:
        load_scenario("highway:parking-lot")
    assert "highway:intersection" in str(err.value) and "highway:merge" in str(err.value)


def test_route_commands_match_the_geometry() -> None:
    env = make_env("highway:intersection", camera=None)
    try:
        for k in range(3):
            env.reset(seed=0, options={"route": k})
            route = env.route
            s_in, s_out = route.junctions[0]
            turn = command_for_turn(route.heading_at(s_in - 1.0), route.heading_at(s_out + 1.0))
            assert env.route_specs[k].command == turn
            assert route.command_at(s_in - 5.0) == turn and route.command_at(route.start_s) == Command.FOLLOW_LANE
    finally:
        env.close()
    assert [r.command for r in load_scenario("highway:intersection").routes()[:3]] == [
        Command.LEFT, Command.STRAIGHT, Command.RIGHT]


@pytest.mark.parametrize("name", NAMES)
def test_check_env(name: str) -> None:
    env = make_env(name, camera=SMALL)
    try:
        check_env(env, skip_render_check=True)
        obs, info = env.reset(seed=1)
        assert obs["image"].shape == (48, 96, 3) and obs["image"].dtype == np.uint8 and obs["image"].std() > 1.0
        assert obs["state"].shape == (len(STATE_FIELDS),) and info["renderer"] == "highway-env-pygame"
        obs, _, _, _, info = env.step(np.array([0.0, 0.3, 0.0], np.float32))
        assert set(INFRACTIONS) <= set(info) and {"route_completion", "success", "cause", "weather"} <= set(info)
    finally:
        env.close()


def test_same_seed_same_frames() -> None:
    def roll(seed: int) -> list[np.ndarray]:
        env = make_env("highway:intersection", camera=SMALL)
        try:
            obs, _ = env.reset(seed=seed, options={"route": 1})
            frames = [obs["image"]]
            for t in range(15):
                obs, *_ = env.step(np.array([0.1 * math.sin(t), 0.5, 0.0], np.float32))
                frames.append(obs["image"])
            return frames
        finally:
            env.close()

    a, b, c = roll(3), roll(3), roll(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_action_mapping_steer_right_is_right_and_brake_stops() -> None:
    env = make_env("highway:intersection", camera=None)
    try:
        obs, _ = env.reset(seed=0, options={"route": 1})
        yaw0 = env.ego.yaw
        for _ in range(3):
            obs, *_ = env.step([0.2, 0.0, 0.0])
        assert env.ego.yaw < yaw0 - 0.02 and obs["state"][I["wheel_angle"]] < 0  # clockwise = right
        obs, _ = env.reset(seed=0, options={"route": 1})
        for _ in range(40):
            obs, _, term, trunc, info = env.step([0.0, 0.0, 1.0])
            assert not (term or trunc), info["cause"]
        assert float(obs["speed"][0]) == 0.0  # braking stops, never reverses
    finally:
        env.close()


def test_expert_succeeds_on_intersection_episodes() -> None:
    env = make_env("highway:intersection", camera=None)
    try:
        expert = PIDExpert(load_expert_settings(), env)
        records = [run_episode(env, expert, seed=k, route=k)[0] for k in range(3)]  # left, straight, right
    finally:
        env.close()
    assert all(r.error is None for r in records), records[0].error
    assert [r.cause for r in records] == ["success"] * 3, [(r.cause, r.infractions) for r in records]


def test_noisy_expert_runs_and_labels_are_clean() -> None:
    settings = load_expert_settings()
    env = make_env("highway:intersection", camera=None)
    try:
        noisy = NoisyExpert(PIDExpert(settings, env), settings.noise)
        obs, _ = env.reset(seed=5, options={"route": 2})
        noisy.reset(5)
        step = noisy.act(obs)
        assert step.executed.shape == step.clean.shape == (3,)
    finally:
        env.close()


def test_smoke_profile_evaluates_on_the_family_test_twin() -> None:
    profile = get_il_profile("smoke")
    assert eval_sets_for(profile, "town01-straight") == profile.eval_sets
    (es,) = eval_sets_for(profile, "highway:intersection")
    assert es.scenario == "highway:intersection-test" and es.routes == (0, 1)
    assert set(MAPS) == {"intersection", "roundabout", "merge"}


def test_main_job_smoke_on_highway_intersection(tmp_path: Path) -> None:
    """`aco-bench run --scenario highway:intersection --encoder random --il-fraction 1.0 --profile smoke`."""
    run_dir = tmp_path / "runs"
    proc = subprocess.run([sys.executable, "-m", "aco_bench", "run", "--scenario", "highway:intersection",
                           "--encoder", "random", "--il-fraction", "1.0", "--profile", "smoke", "--seeds", "0",
                           "--run-dir", str(run_dir)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "| random | 1 | 1 |" in proc.stdout
    (run,) = ResultsStore(run_dir / "results.sqlite").runs(task="il")
    assert run["status"] == "finished" and run["renderer"] == "highway-env-pygame"
    episodes = ResultsStore(run_dir / "results.sqlite").episodes(run["run_key"])
    assert len(episodes) == 2 and all(e["scenario"] == "highway:intersection-test" for e in episodes)
    assert [p.name.startswith("highway-intersection-") for p in (run_dir / "demos").iterdir()] == [True]
