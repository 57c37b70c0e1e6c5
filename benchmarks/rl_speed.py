"""PPO speed: env steps/s of SB3 PPO training vs the bare vectorised environment, same run.

Usage: python benchmarks/rl_speed.py [--profile smoke] [--envs 2] [--steps 512] [--freeze] [--encoder random]

Both sides use the profile's training scenario, camera and ``SubprocVecEnv`` with ``--envs``
workers. Prints progress lines, then as its last line one JSON object:
  env_steps_per_s   bare vectorised env: ``venv.step`` with random actions (resets included)
  ppo_steps_per_s   ``PPO.learn`` env steps per second (rollouts with the policy + updates; no evaluation)
  ratio             ppo_steps_per_s / env_steps_per_s
plus the settings (profile, envs, steps, arch, camera, freeze, rollout, epochs, torch threads).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="smoke")
    parser.add_argument("--envs", type=int, default=2)
    parser.add_argument("--steps", type=int, default=512, help="env steps for each side")
    parser.add_argument("--encoder", default="random")
    parser.add_argument("--freeze", action="store_true")
    args = parser.parse_args()

    import torch

    from aco_bench.encoders.registry import load_encoder
    from aco_bench.rl.envs import cap_envs, make_vec_env
    from aco_bench.rl.profiles import get_rl_profile
    from aco_bench.rl.train import build_ppo

    profile = get_rl_profile(args.profile)
    n_envs = cap_envs(args.envs)
    venv = make_vec_env(profile.train_scenario, profile.camera, profile.train_density, profile.action, n_envs)
    try:
        venv.seed(0)
        venv.reset()
        rng = np.random.default_rng(0)
        low, high = venv.action_space.low, venv.action_space.high
        print(f"bare env: {args.steps} steps with {n_envs} envs ...", file=sys.stderr)
        t0 = time.perf_counter()
        for _ in range(max(1, args.steps // n_envs)):
            venv.step(rng.uniform(low, high, size=(n_envs, *low.shape)).astype(np.float32))
        env_rate = (args.steps // n_envs) * n_envs / (time.perf_counter() - t0)

        encoder = load_encoder(args.encoder, arch=profile.arch, seed=0) if args.encoder == "random" else \
            load_encoder(args.encoder, arch=profile.arch)
        with tempfile.TemporaryDirectory() as tmp:
            model = build_ppo(profile, encoder, venv, seed=0, freeze=args.freeze, tensorboard_log=tmp)
            print(f"PPO: {args.steps} steps ({model.n_steps} per env per rollout, {profile.n_epochs} epochs) ...",
                  file=sys.stderr)
            t0 = time.perf_counter()
            model.learn(total_timesteps=args.steps)
            ppo_rate = model.num_timesteps / (time.perf_counter() - t0)
    finally:
        venv.close()
    print(json.dumps({"ppo_steps_per_s": round(ppo_rate, 2), "env_steps_per_s": round(env_rate, 2),
                      "ratio": round(ppo_rate / env_rate, 4), "profile": profile.name, "envs": n_envs,
                      "steps": args.steps, "arch": profile.arch, "encoder": args.encoder,
                      "camera": f"{profile.camera.height}x{profile.camera.width}", "freeze": args.freeze,
                      "rollout_steps": profile.rollout_steps, "n_epochs": profile.n_epochs,
                      "minibatch": profile.batch_size, "torch_threads": torch.get_num_threads()}))


if __name__ == "__main__":
    main()
