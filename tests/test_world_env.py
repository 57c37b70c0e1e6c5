"""The town world as a gymnasium Env: contract, determinism, clean drives, action handling (real SUMO)."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from aco_bench.world.env import STATE_FIELDS, TownEnv, env_id, register_envs
from aco_bench.world.scenario import scenario_files
from helpers import pursuit_action


@pytest.mark.parametrize("name", sorted(scenario_files()))
def test_check_env_every_registered_scenario(name: str) -> None:
    env = gym.make(env_id(name)).unwrapped
    try:
        check_env(env, skip_render_check=True)
        obs, info = env.reset(seed=3)
        assert obs["state"].shape == (len(STATE_FIELDS),)
        assert info["scenario"] == name
    finally:
        env.close()


def test_every_scenario_is_registered() -> None:
    ids = register_envs()
    assert ids and all(i in gym.registry for i in ids)
    assert env_id("town02-navigation") in ids


def _rollout(env: TownEnv, seed: int, steps: int) -> list:
    obs, info = env.reset(seed=seed)
    trace = [(obs, info["sumo_seed"], info["route_index"])]
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(pursuit_action(obs))
        trace.append((obs, reward, {k: v for k, v in info.items() if k != "applied_action"}))
        if term or trunc:
            break
    trace.append([(a.actor_id, round(a.x, 6), round(a.y, 6)) for a in env.actors])
    return trace


def _equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


def test_same_seed_same_actions_identical_trajectories() -> None:
    env = TownEnv("town01-navigation-dynamic")
    try:
        first = _rollout(env, seed=11, steps=80)
        second = _rollout(env, seed=11, steps=80)
        other = _rollout(env, seed=12, steps=80)
    finally:
        env.close()
    assert _equal(first, second)  # observations include the camera images: byte-identical
    assert "image" in first[1][0] and first[1][0]["image"].dtype == np.uint8
    assert not _equal(first, other)


def _drive_route(scenario: str, route: int, seed: int = 0, max_steps: int = 3000):
    env = TownEnv(scenario, camera=None)
    try:
        obs, info = env.reset(seed=seed, options={"route": route})
        completions, infos = [], []
        for _ in range(max_steps):
            obs, _, term, trunc, info = env.step(pursuit_action(obs))
            completions.append(info["route_completion"])
            infos.append(info)
            if term or trunc:
                break
    finally:
        env.close()
    return completions, infos


@pytest.mark.parametrize("scenario,route", [("town01-straight", 0), ("town01-one-turn", 1), ("town02-one-turn", 0)])
def test_clean_drive_reaches_goal_without_infractions(scenario: str, route: int) -> None:
    completions, infos = _drive_route(scenario, route)
    final = infos[-1]
    assert final["cause"] == "success", final
    assert completions[-1] == 1.0
    assert all(b >= a for a, b in zip(completions, completions[1:])), "route completion must be monotone"
    assert 0.0 <= completions[0] < 0.2
    assert all(v == 0 for v in final["infractions"].values()), final["infractions"]
    for info in infos:
        assert not any(info[k] for k in ("collision_vehicle", "off_road", "opposite_lane", "red_light", "off_route"))


def test_out_of_range_action_is_clipped_and_recorded() -> None:
    env = TownEnv("town01-straight", camera=None)
    try:
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.array([3.0, 7.0, -2.0]))
        assert info["applied_action"].tolist() == [1.0, 1.0, 0.0]
        with pytest.raises(ValueError, match="throttle"):
            env.step(np.array([0.0, np.nan, 0.0]))
        with pytest.raises(ValueError, match="steer"):
            env.step([np.inf, 0.0, 0.0])
        with pytest.raises(ValueError, match="3 components"):
            env.step([0.0, 0.0])
    finally:
        env.close()


def test_second_simulation_in_one_process_fails_loudly() -> None:
    first = TownEnv("town01-straight", camera=None)
    second = TownEnv("town01-straight", camera=None)
    try:
        first.reset(seed=0)
        from aco_bench.errors import SimulatorError

        with pytest.raises(SimulatorError, match="one per process"):
            second.reset(seed=0)
    finally:
        first.close()
        second.close()


def test_scenarios_command_lists_towns_densities_suites() -> None:
    out = subprocess.run([sys.executable, "-m", "aco_bench", "scenarios"], capture_output=True, text=True, check=True).stdout
    lines = out.strip().splitlines()
    assert lines[0].split() == ["name", "town", "role", "density", "suite", "weathers"]
    every = [line.split() for line in lines[1:]]
    rows = [r for r in every if not r[0].startswith("highway:")]
    assert {r[0] for r in every if r[0].startswith("highway:")} >= {"highway:intersection", "highway:roundabout", "highway:merge"}
    assert {r[0] for r in rows} == set(scenario_files())
    assert {r[1] for r in rows} == {"town01", "town02"}
    assert {r[2] for r in rows} == {"train", "test"}
    assert {r[3] for r in rows} == {"empty", "regular", "dense"}
    assert {"straight", "one-turn", "navigation", "navigation-dynamic", "nocrash"} <= {r[4] for r in rows}
    for r in rows:
        assert r[5] == ("test" if r[2] == "test" else "train")
