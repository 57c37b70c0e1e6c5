"""Each infraction fires in a constructed situation, with real SUMO; SUMO traffic brakes behind the ego."""

from __future__ import annotations

import math
from pathlib import Path

import libsumo
import numpy as np
import pytest

from aco_bench.world.env import TownEnv
from aco_bench.world.route import Command
from helpers import pursuit_action

BRAKE = np.array([0.0, 0.0, 1.0], np.float32)


def _scenario_file(tmp_path: Path, suite: str, density: str = "empty", town: str = "town01") -> str:
    path = tmp_path / f"custom-{suite}.yaml"
    path.write_text(f"name: custom-{suite}\ntown: {town}\nrole: train\ndensity: {density}\n"
                    f"suite: {suite}\nweathers: train\n")
    return str(path)


def _run(env: TownEnv, obs, policy, steps: int):
    infos = []
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(policy(obs))
        infos.append(info)
        if term or trunc:
            break
    return obs, infos


def test_collision_with_parked_vehicle_counted_and_ends_nocrash_episode(tmp_path: Path) -> None:
    for scenario, ends in (("town01-straight", False), (_scenario_file(tmp_path, "nocrash"), True)):
        env = TownEnv(scenario, camera=None)
        try:
            obs, _ = env.reset(seed=0, options={"route": 0})
            edge = env.route.edges[0]
            spec = env.route_specs[0]
            env.session.add_parked_vehicle("parked", edge, spec.start_pos + 30.0)
            _, infos = _run(env, obs, lambda o: pursuit_action(o, target_speed=5.0), 250)
        finally:
            env.close()
        hits = [i for i in infos if i["collision_vehicle"]]
        assert hits, "driving into a parked car must be a collision"
        assert hits[0]["collided_with"] == ("parked",)
        assert infos[-1]["infractions"]["collision_vehicle"] == 1  # one event, however many steps of contact
        if ends:
            assert infos[-1]["cause"] == "collision_vehicle" and len(infos) == infos.index(hits[0]) + 1
        else:
            assert infos[-1]["cause"] != "collision_vehicle"


def test_off_road_when_steering_off_the_lane() -> None:
    env = TownEnv("town01-straight", camera=None)
    try:
        obs, _ = env.reset(seed=0, options={"route": 0})
        _, infos = _run(env, obs, lambda o: np.array([0.6, 0.5, 0.0], np.float32), 120)
    finally:
        env.close()
    first = next(i for i, info in enumerate(infos) if info["off_road"])
    assert not any(info["off_road"] for info in infos[:5])
    assert infos[first]["infractions"]["off_road"] == 1
    assert infos[-1]["cause"] == "off_route"  # then > 6 m from the route ends the episode


def test_wrong_way_in_the_opposite_lane() -> None:
    env = TownEnv("town01-straight", camera=None)
    try:
        obs, _ = env.reset(seed=0, options={"route": 0})
        _, infos = _run(env, obs, lambda o: pursuit_action(o, 4.0), 20)
        assert not any(i["opposite_lane"] for i in infos)
        # Move the ego one lane width to its left (the oncoming lane under right-hand traffic).
        c, s = math.cos(env.ego.yaw), math.sin(env.ego.yaw)
        env.ego.x -= 3.2 * s
        env.ego.y += 3.2 * c
        _, infos = _run(env, obs, lambda o: np.array([0.0, 0.3, 0.0], np.float32), 10)
    finally:
        env.close()
    assert all(i["opposite_lane"] for i in infos)
    assert not any(i["off_road"] for i in infos)
    assert infos[-1]["infractions"]["opposite_lane"] == 1


def _route_with_light(env: TownEnv) -> int:
    for k in range(len(env.route_specs)):
        env.reset(seed=0, options={"route": k})
        if env.route.lights and env.route.lights[0].s - env.route.start_s < 150.0:
            return k
    raise AssertionError("no route with a traffic light near its start")


def _force(tls_id: str, char: str) -> None:
    n = len(libsumo.trafficlight.getRedYellowGreenState(tls_id))
    libsumo.trafficlight.setRedYellowGreenState(tls_id, char * n)


def test_running_a_red_light_and_waiting_at_one() -> None:
    env = TownEnv("town01-navigation", camera=None)
    try:
        k = _route_with_light(env)
        # 1) Blind driver, light held red: a red-light infraction when crossing the stop line.
        obs, _ = env.reset(seed=0, options={"route": k})
        light = env.route.lights[0]
        infos = []
        for _ in range(600):
            _force(light.tls_id, "r")
            obs, _, term, trunc, info = env.step(pursuit_action(obs, 6.0, obey_lights=False))
            infos.append(info)
            if env.judge.best_s > light.s + 10 or term or trunc:
                break
        assert sum(i["red_light"] for i in infos) == 1
        assert infos[-1]["infractions"]["red_light"] == 1
        # 2) Obedient driver: waits 40 s at red (never "stuck"), then crosses on green: no infraction.
        obs, _ = env.reset(seed=0, options={"route": k})
        infos = []
        for step in range(1200):
            _force(light.tls_id, "r" if step < 600 else "G")
            obs, _, term, trunc, info = env.step(pursuit_action(obs, 6.0))
            infos.append(info)
            if env.judge.best_s > light.s + 10 or term or trunc:
                break
        waited = [i for i in infos[:600] if i["speed"] < 0.05]
        assert len(waited) * 0.1 > 30.0
        assert not any(i["stuck"] or i["red_light"] for i in infos)
        assert env.judge.best_s > light.s
    finally:
        env.close()


def test_standing_still_is_stuck_after_30_s() -> None:
    env = TownEnv("town01-straight", camera=None)
    try:
        obs, _ = env.reset(seed=0, options={"route": 0})
        _, infos = _run(env, obs, lambda o: BRAKE, 400)
    finally:
        env.close()
    assert infos[-1]["cause"] == "stuck"
    assert infos[-1]["time_s"] == pytest.approx(30.0, abs=0.15)
    assert not any(i["stuck"] for i in infos[:-1])


def test_sumo_traffic_brakes_behind_a_stopped_ego() -> None:
    env = TownEnv("town01-straight", camera=None)
    try:
        obs, _ = env.reset(seed=0, options={"route": 0})
        start = env.network.net.getEdge(env.route.edges[0])
        upstream = next(e for e in start.getIncoming() if e.getFunction() == "" and e.getFromNode() != start.getToNode())
        libsumo.route.add("follow_route", [upstream.getID(), start.getID()])
        libsumo.vehicle.add("follower", "follow_route", typeID="car", depart="now", departPos="5", departSpeed="max")
        gaps, speeds = [], []
        for _ in range(400):
            obs, _, _, _, info = env.step(BRAKE)
            assert not info["collision_vehicle"]
            follower = [a for a in env.actors if a.actor_id == "follower"]
            if follower:
                f = follower[0]
                gaps.append(math.hypot(f.x - env.ego.x, f.y - env.ego.y) - 0.5 * (f.length + 4.5))
                speeds.append(f.speed)
            if info["time_s"] > 25:
                break
    finally:
        env.close()
    assert gaps and max(speeds) > 3.0, "the follower must have approached at speed"
    assert speeds[-1] < 0.1 and 0.3 < gaps[-1] < 6.0, (speeds[-1], gaps[-1])


def test_commands_switch_before_junctions() -> None:
    env = TownEnv("town01-one-turn", camera=None)
    try:
        obs, _ = env.reset(seed=0, options={"route": 0})
        route = env.route
        turns = [(a, b, c) for a, b, c in route.commands if c in (Command.LEFT, Command.RIGHT)]
        assert len(turns) == 1
        s_from, s_to, cmd = turns[0]
        assert route.command_at(s_from - 0.5) != cmd and route.command_at(s_from + 0.5) == cmd
        assert route.command_at(s_to + 0.5) == Command.FOLLOW_LANE
        seen = []
        _, infos = _run(env, obs, lambda o: (seen.append(o["command"]), pursuit_action(o))[1], 2000)
    finally:
        env.close()
    assert int(cmd) in seen and seen[0] == Command.FOLLOW_LANE
