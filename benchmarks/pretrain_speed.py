"""Pretraining throughput: is augmentation + data loading the bottleneck?

Times the real ACO (or MoCo) training loop of a profile in two ways, in alternating rounds so that a
noisy neighbour on the machine hurts both alike:

- ``pretrain_images_per_s``: the full step — sample a batch from the materialised corpus (memory
  map), two augmented views, forward/backward/SGD;
- ``backbone_images_per_s``: the same training step on views already in memory;

and ``ratio`` = pretrain / backbone (target ≥ 0.8), plus ``flow_frames_per_s`` of the profile's optical
flow at its frame size. The last line printed is one JSON object.

    python benchmarks/pretrain_speed.py --profile quick --threads 2
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from aco_bench.encoders.backbones import resolve_device
from aco_bench.pretrain.corpus import materialise
from aco_bench.pretrain.flow import FlowEstimator
from aco_bench.pretrain.profiles import get_profile
from aco_bench.pretrain.run import ContrastiveTrainer
from aco_bench.pretrain.synthetic import SyntheticDrives


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--arch", default="resnet34")
    ap.add_argument("--method", default="aco", choices=["aco", "moco"])
    ap.add_argument("--rounds", type=int, default=4, help="alternating rounds of (full, backbone-only) blocks")
    ap.add_argument("--steps", type=int, default=2, help="steps per block")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--frames", type=int, default=256, help="corpus frames to materialise")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: default)")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    prof = get_profile(args.profile)

    with tempfile.TemporaryDirectory() as tmp:
        seconds = 32.0
        drives = max(1, int(np.ceil(args.frames / (seconds * prof.sample_hz))))
        corpus = materialise(SyntheticDrives("corpus", drives, seconds, args.seed), prof.size, Path(tmp), "corpus", progress=False)

        est = FlowEstimator(prof.flow, prof.dis_preset, prof.raft_weights, device)
        frames, nxt = np.asarray(corpus.frames), np.asarray(corpus.next_frames)
        est.flow(frames[0], nxt[0])
        t0 = time.perf_counter()
        for a, b in zip(frames, nxt):
            est.flow(a, b)
        flow_fps = len(frames) / (time.perf_counter() - t0)

        labels = np.random.default_rng(args.seed).random(len(corpus)).astype(np.float32) if args.method == "aco" else None
        trainer = ContrastiveTrainer(args.arch, prof, corpus.frames, labels, device, args.seed)
        for _ in range(args.warmup):
            batch, lab = trainer.sample()
            trainer.step(*trainer.views(batch), lab)
        batch, fixed_labels = trainer.sample()
        fixed_q, fixed_k = trainer.views(batch)
        full_s = bare_s = 0.0
        data_s = 0.0
        for _ in range(args.rounds):
            _sync(device)
            t0 = time.perf_counter()
            for _ in range(args.steps):
                td = time.perf_counter()
                batch, lab = trainer.sample()
                views = trainer.views(batch)
                _sync(device)
                data_s += time.perf_counter() - td
                trainer.step(*views, lab)
            _sync(device)
            full_s += time.perf_counter() - t0
            t0 = time.perf_counter()
            for _ in range(args.steps):
                trainer.step(fixed_q, fixed_k, fixed_labels)
            _sync(device)
            bare_s += time.perf_counter() - t0

    n_img = args.rounds * args.steps * prof.batch_size
    result = {
        "pretrain_images_per_s": round(n_img / full_s, 2),
        "backbone_images_per_s": round(n_img / bare_s, 2),
        "ratio": round(bare_s / full_s, 3),
        "flow_frames_per_s": round(flow_fps, 1),
        "data_and_augment_share": round(data_s / full_s, 3),
        "profile": prof.name, "method": args.method, "arch": args.arch, "batch": prof.batch_size,
        "image_size": list(prof.size), "flow": f"{prof.flow}-{prof.dis_preset}" if prof.flow == "dis" else prof.flow,
        "threads": torch.get_num_threads(), "device": str(device), "images_timed": n_img,
    }
    print(f"full step {result['pretrain_images_per_s']} img/s, training step alone {result['backbone_images_per_s']} img/s, "
          f"ratio {result['ratio']} (target >= 0.8); sampling+augmentation {100 * result['data_and_augment_share']:.1f}% of the step; "
          f"flow {result['flow_frames_per_s']} frames/s")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
