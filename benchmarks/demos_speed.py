"""Demonstration recording speed against the bare environment with the same camera, same run.

Usage: python benchmarks/demos_speed.py [--episodes 2] [--scenario town01-navigation-dynamic]

Last line, one JSON object:
  demo_transitions_per_s  transitions recorded per second by `collect_demos` (noisy expert,
                          HDF5 writing with gzip, index updates, one env construction)
  env_steps_per_s         env.step() per second of the same env and camera driven by a trivial
                          lane follower over the same routes and seeds
  ratio                   demo_transitions_per_s / env_steps_per_s (target >= 0.8)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from world_speed import _policy  # noqa: E402  (the same trivial lane follower)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--scenario", default="town01-navigation-dynamic")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    from aco_bench.demos.collect import DemoRequest, collect_demos
    from aco_bench.demos.store import read_index
    from aco_bench.world.env import STATE_INDEX, TownEnv

    with tempfile.TemporaryDirectory() as tmp:
        # Build (and cache) the scene once, so neither side pays for it.
        TownEnv(args.scenario).close()
        t0 = time.perf_counter()
        folder = collect_demos(DemoRequest(args.scenario, episodes=args.episodes), run_dir=tmp, progress=False)
        demo_wall = time.perf_counter() - t0  # includes one env construction (~0.3 s with a cached scene)
        _, entries = read_index(folder)
        transitions = sum(e.transitions for e in entries)

        env = TownEnv(args.scenario)
        steps, wall = 0, 0.0
        try:
            for e in entries:
                t0 = time.perf_counter()
                obs, _ = env.reset(seed=e.seed, options={"route": e.route_index, "weather": e.weather})
                for _ in range(e.transitions):
                    obs, _, term, trunc, _ = env.step(_policy(obs["state"], STATE_INDEX))
                    steps += 1
                    if term or trunc:
                        obs, _ = env.reset(seed=e.seed + 1000, options={"route": e.route_index})
                wall += time.perf_counter() - t0
        finally:
            env.close()
    demo_rate, env_rate = transitions / demo_wall, steps / wall
    print(json.dumps({"demo_transitions_per_s": round(demo_rate, 1), "env_steps_per_s": round(env_rate, 1),
                      "ratio": round(demo_rate / env_rate, 3), "transitions": transitions,
                      "episodes": len(entries), "scenario": args.scenario}))


if __name__ == "__main__":
    main()
