"""World speed: env steps/s in `regular` traffic on one core, and where the step time goes.

Usage: python benchmarks/world_speed.py [--steps 4000] [--camera-steps 600] [--scenario town01-navigation-dynamic]

Prints progress lines, then as its last line one JSON object:
  no_camera_steps_per_s  env.step() calls per second without a camera (resets excluded)
  share_sumo             share of that step time in the libsumo session (moveToXY + simulationStep + reads)
  share_dynamics         share in the ego's bicycle model
  share_infractions      share in the episode judge (infractions, completion, reward)
  camera_steps_per_s     env.step() per second with the 88x200 TinyRenderer camera, same traffic
  raw_render_fps         only getCameraImage of the same scene in a loop (the physical limit)
  camera_vs_render       camera_steps_per_s / raw_render_fps
  highway_steps_per_s    HighwayEnv (aco-bench's contract, 88x200 image) steps/s on --highway-scenario,
                         driven by the PID expert
  highway_bare_steps_per_s  highway-env's own env with the same config (same speed settings), no image,
                         a constant action, same run
  highway_ratio          highway_steps_per_s / highway_bare_steps_per_s
Targets: >= 2000 steps/s without a camera; >= 100 with it, and >= 0.7 x the raw render rate.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections import defaultdict

import numpy as np


def _timed(fn, bucket: dict, key: str):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            bucket[key] += time.perf_counter() - t0
    return wrapper


def _policy(state: np.ndarray, idx: dict) -> np.ndarray:
    """A cheap lane follower so the ego really drives through town (pure pursuit, 6 m/s)."""
    x, y = state[idx["route_x_5m"]], state[idx["route_y_5m"]]
    steer = -math.atan(2.7 * 2.0 * y / max(x * x + y * y, 1e-6)) / 0.6
    err = 6.0 - state[idx["speed"]]
    if state[idx["leader_gap"]] < 8.0 or (state[idx["light_red"]] and state[idx["light_distance"]] < 12.0):
        err = -10.0
    return np.array([min(max(steer, -1.0), 1.0), min(max(0.4 * err, 0.0), 1.0), min(max(-0.5 * err, 0.0), 1.0)],
                    np.float32)


def measure_world(scenario: str, steps: int) -> dict[str, float]:
    import aco_bench.world.env as env_mod
    from aco_bench.world.env import STATE_INDEX, TownEnv

    env = TownEnv(scenario, camera=None)
    bucket: dict[str, float] = defaultdict(float)
    env.session.step = _timed(env.session.step, bucket, "sumo")
    env_mod.step_ego = _timed(env_mod.step_ego, bucket, "dynamics")
    total = 0.0
    done_steps = 0
    episode = 0
    try:
        while done_steps < steps:
            obs, _ = env.reset(seed=episode, options={"route": episode % len(env.route_specs)})
            env.judge.update = _timed(env.judge.update, bucket, "infractions")
            episode += 1
            while done_steps < steps:
                action = _policy(obs["state"], STATE_INDEX)
                t0 = time.perf_counter()
                obs, _, term, trunc, _ = env.step(action)
                total += time.perf_counter() - t0
                done_steps += 1
                if term or trunc:
                    break
    finally:
        env.close()
    return {
        "no_camera_steps_per_s": round(done_steps / total, 1),
        "share_sumo": round(bucket["sumo"] / total, 3),
        "share_dynamics": round(bucket["dynamics"] / total, 3),
        "share_infractions": round(bucket["infractions"] / total, 3),
        "episodes": episode,
        "steps": done_steps,
    }


def measure_camera(scenario: str, steps: int) -> dict[str, float]:
    from aco_bench.world.env import STATE_INDEX, TownEnv
    from aco_bench.world.scene import measure_raw_render_fps

    env = TownEnv(scenario)
    total, done_steps, episode, raw = 0.0, 0, 0, []
    try:
        while done_steps < steps:
            obs, _ = env.reset(seed=episode, options={"route": episode % len(env.route_specs)})
            episode += 1
            while done_steps < steps:
                action = _policy(obs["state"], STATE_INDEX)
                t0 = time.perf_counter()
                obs, _, term, trunc, _ = env.step(action)
                total += time.perf_counter() - t0
                done_steps += 1
                if done_steps % 200 == 100:  # the same scene, as the env sees it, rendered raw
                    raw.append(measure_raw_render_fps(env.scene, n=50))
                if term or trunc:
                    break
    finally:
        env.close()
    cam = done_steps / total
    raw_fps = float(np.median(raw))
    return {"camera_steps_per_s": round(cam, 1), "raw_render_fps": round(raw_fps, 1),
            "camera_vs_render": round(cam / raw_fps, 3)}


def measure_highway(scenario: str, steps: int) -> dict[str, float]:
    from aco_bench.envs import make_env
    from aco_bench.highway.env import make_highway_env
    from aco_bench.expert import PIDExpert, load_expert_settings

    env = make_env(scenario)
    expert = PIDExpert(load_expert_settings(), env)
    total, done_steps, episode = 0.0, 0, 0
    try:
        while done_steps < steps:
            obs, _ = env.reset(seed=episode, options={"route": episode % len(env.route_specs)})
            expert.reset()
            episode += 1
            while done_steps < steps:
                t0 = time.perf_counter()
                obs, _, term, trunc, _ = env.step(expert.predict(obs))
                total += time.perf_counter() - t0
                done_steps += 1
                if term or trunc:
                    break
        config, env_id = dict(env.hw_config), env.scenario.town.env_id
    finally:
        env.close()
    for key in ("screen_width", "screen_height", "scaling"):
        config.pop(key, None)
    bare = make_highway_env(env_id, config)
    bare_total, bare_steps, episode = 0.0, 0, 0
    action = np.array([0.05, 0.0], np.float32)
    try:
        while bare_steps < steps:
            bare.reset(seed=episode)
            episode += 1
            while bare_steps < steps:
                t0 = time.perf_counter()
                _, _, term, trunc, _ = bare.step(action)
                bare_total += time.perf_counter() - t0
                bare_steps += 1
                if term or trunc or bare_steps % 300 == 0:
                    break
    finally:
        bare.close()
    hw, raw = done_steps / total, bare_steps / bare_total
    return {"highway_scenario": scenario, "highway_steps_per_s": round(hw, 1),
            "highway_bare_steps_per_s": round(raw, 1), "highway_ratio": round(hw / raw, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--camera-steps", type=int, default=600)
    parser.add_argument("--scenario", default="town01-navigation-dynamic")
    parser.add_argument("--highway-scenario", default="highway:intersection")
    parser.add_argument("--highway-steps", type=int, default=600)
    parser.add_argument("--only-highway", action="store_true", help="Skip the town measurements.")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    result = {"scenario": args.scenario}
    if not args.only_highway:
        print(f"world: {args.steps} steps of {args.scenario} without a camera ...", file=sys.stderr)
        result.update(measure_world(args.scenario, args.steps))
        print(f"camera: {args.camera_steps} steps with the 88x200 camera ...", file=sys.stderr)
        result.update(measure_camera(args.scenario, args.camera_steps))
    print(f"highway: {args.highway_steps} steps of {args.highway_scenario}, then highway-env bare ...", file=sys.stderr)
    result.update(measure_highway(args.highway_scenario, args.highway_steps))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
