"""CILRS speed: is data loading the bottleneck of training, and what does the policy cost in evaluation?

Usage: python benchmarks/il_speed.py [--profile smoke|quick] [--batches 6] [--eval-steps 300] [--threads 0]

Builds (or reuses) the profile's demonstrations under a temporary run directory, then measures, in
alternating rounds so that a noisy neighbour hurts both alike:

  train_samples_per_s     full training steps reading batches from the HDF5 DemoDataset (decode,
                          collate, forward, backward, Adam)
  backbone_samples_per_s  the same training step on one batch already in memory
  ratio                   train_samples_per_s / backbone_samples_per_s (target >= 0.8)
  eval_steps_per_s        steps per second of the test town with the CILRS policy deciding
                          (its inference included)
  env_steps_per_s         the same env, routes and seeds, with a constant action instead
  eval_ratio              eval_steps_per_s / env_steps_per_s

The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import itertools
import json
import tempfile
import time

import numpy as np
import torch
from torch.utils.data import DataLoader

from aco_bench.demos.collect import DemoRequest, collect_demos
from aco_bench.demos.dataset import DemoDataset
from aco_bench.encoders.registry import load_encoder
from aco_bench.envs import make_env
from aco_bench.il.model import CILRS, CILRSPolicy
from aco_bench.il.profiles import get_il_profile
from aco_bench.il.train import cilrs_loss


def _train_rate(model: CILRS, optim: torch.optim.Optimizer, batches, n: int) -> float:
    model.train()
    seen, t0 = 0, time.perf_counter()
    for batch in itertools.islice(batches, n):
        loss, _ = cilrs_loss(model, batch, torch.device("cpu"))
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()
        seen += len(batch["speed"])
    return seen / (time.perf_counter() - t0)


def _drive_rate(env, act, steps: int) -> float:
    """Decisions + env.step() per second over ``steps`` steps of the first routes (resets excluded)."""
    done, t, route = 0, 0.0, 0
    while done < steps:
        obs, _ = env.reset(seed=route, options={"route": route})
        route += 1
        while done < steps:
            t0 = time.perf_counter()
            obs, _, term, trunc, _ = env.step(act(obs))
            t += time.perf_counter() - t0
            done += 1
            if term or trunc:
                break
    return done / t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--profile", default="quick")
    parser.add_argument("--batches", type=int, default=6, help="training batches per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--eval-steps", type=int, default=300)
    parser.add_argument("--demo-episodes", type=int, default=2, help="demonstration episodes to read from")
    parser.add_argument("--threads", type=int, default=0)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    profile = get_il_profile(args.profile)
    with tempfile.TemporaryDirectory() as run_dir:
        print(f"recording {args.demo_episodes} demonstration episodes of {profile.demo_scenario} ...", flush=True)
        demos = collect_demos(DemoRequest(profile.demo_scenario, episodes=args.demo_episodes, camera=profile.camera),
                              run_dir=run_dir, progress=False)
        dataset = DemoDataset(demos, fraction=1.0, seed=0)
        torch.manual_seed(0)
        model = CILRS(load_encoder("random", arch=profile.arch, seed=0))
        optim = torch.optim.Adam(model.parameters(), lr=profile.lr, weight_decay=profile.weight_decay)
        loader = DataLoader(dataset, batch_size=profile.batch_size, shuffle=True,
                            generator=torch.Generator().manual_seed(0))
        stream = itertools.cycle(loader)
        fixed = next(iter(loader))
        _train_rate(model, optim, itertools.repeat(fixed), 1)  # warm-up
        full, mem = [], []
        for r in range(args.rounds):
            full.append(_train_rate(model, optim, stream, args.batches))
            mem.append(_train_rate(model, optim, itertools.repeat(fixed), args.batches))
            print(f"round {r}: dataset {full[-1]:.1f} samples/s, in memory {mem[-1]:.1f} samples/s", flush=True)
        dataset.close()

        es = profile.eval_sets[0]
        env = make_env(es.scenario, camera=profile.camera, density=es.density)
        try:
            policy = CILRSPolicy(model)
            constant = np.array([0.0, 0.5, 0.0], np.float32)
            ev, bare = [], []
            for r in range(args.rounds):
                ev.append(_drive_rate(env, policy.predict, args.eval_steps // args.rounds))
                bare.append(_drive_rate(env, lambda _obs: constant, args.eval_steps // args.rounds))
                print(f"round {r}: with policy {ev[-1]:.1f} steps/s, without {bare[-1]:.1f} steps/s", flush=True)
        finally:
            env.close()
    train, backbone = float(np.median(full)), float(np.median(mem))
    evr, envr = float(np.median(ev)), float(np.median(bare))
    print(json.dumps({"profile": profile.name, "arch": profile.arch, "image": [profile.camera.height, profile.camera.width],
                      "batch_size": profile.batch_size, "threads": torch.get_num_threads(),
                      "train_samples_per_s": round(train, 2), "backbone_samples_per_s": round(backbone, 2),
                      "ratio": round(train / backbone, 3), "eval_steps_per_s": round(evr, 2),
                      "env_steps_per_s": round(envr, 2), "eval_ratio": round(evr / envr, 3)}))


if __name__ == "__main__":
    main()
