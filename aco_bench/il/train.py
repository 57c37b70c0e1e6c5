"""The CILRS training loop: one loop to read top to bottom (CleanRL style).

Trains on the *clean* expert actions with L1 losses weighted steer 0.5, throttle 0.45, brake 0.05
and speed 0.05 (the paper's appendix), Adam. A checkpoint (model + optimizer + epoch) is written
atomically after every epoch and loaded with ``weights_only=True``, so an interrupted run resumes
from its last finished epoch.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from torch.utils.data import DataLoader, Dataset
from tqdm.auto import tqdm

from aco_bench.il.model import CILRS
from aco_bench.utils.io import atomic_path

LOSS_WEIGHTS = {"steer": 0.5, "throttle": 0.45, "brake": 0.05, "speed": 0.05}


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings of one CILRS training run."""

    train_samples: int  # images seen in total (epochs follow from the dataset size)
    batch_size: int = 128
    lr: float = 1e-4  # backbone (and heads unless head_lr is set)
    weight_decay: float = 1e-4
    seed: int = 0
    head_lr: float | None = None  # speed module, join, branches, speed head; None: lr

    def schedule(self, n: int) -> tuple[int, int]:
        """(epochs, steps in the last epoch) for a dataset of ``n`` samples."""
        per_epoch = math.ceil(n / self.batch_size)
        total = max(1, math.ceil(self.train_samples / self.batch_size))
        epochs = math.ceil(total / per_epoch)
        return epochs, total - (epochs - 1) * per_epoch


def cilrs_loss(model: CILRS, batch: dict[str, torch.Tensor], device: torch.device) -> tuple[torch.Tensor, dict[str, float]]:
    image = batch["image"].to(device, non_blocking=True)
    speed = batch["speed"].to(device)
    action = batch["action"].to(device)
    pred, pred_speed = model(image, speed, batch["command"].to(device))
    parts = {
        "steer": (pred[:, 0] - action[:, 0]).abs().mean(),
        "throttle": (pred[:, 1] - action[:, 1]).abs().mean(),
        "brake": (pred[:, 2] - action[:, 2]).abs().mean(),
        "speed": (pred_speed - speed / model.speed_scale).abs().mean(),
    }
    loss = sum(LOSS_WEIGHTS[k] * v for k, v in parts.items())
    return loss, {k: float(v.detach()) for k, v in parts.items()}


def train_cilrs(model: CILRS, dataset: Dataset, cfg: TrainConfig, ckpt: Path, device: torch.device,
                progress: bool = True) -> dict[str, float]:
    """Train ``model`` in place (resuming from ``ckpt`` if present); returns timing figures."""
    model.to(device)
    backbone = {id(p) for p in model.backbone.parameters()}
    groups = [{"params": [p for p in model.parameters() if p.requires_grad and id(p) in backbone], "lr": cfg.lr},
              {"params": [p for p in model.parameters() if p.requires_grad and id(p) not in backbone],
               "lr": cfg.head_lr if cfg.head_lr is not None else cfg.lr}]
    optim = torch.optim.Adam([g for g in groups if g["params"]], weight_decay=cfg.weight_decay)
    epochs, last_steps = cfg.schedule(len(dataset))
    start_epoch, history = 0, []
    if ckpt.is_file():
        state = torch.load(ckpt, map_location=device, weights_only=True)
        model.load_state_dict(state["model"])
        optim.load_state_dict(state["optim"])
        start_epoch, history = int(state["epoch"]) + 1, list(state["history"])
    t_train, seen = 0.0, 0
    bar = tqdm(total=epochs, initial=start_epoch, unit="epoch", desc="train", disable=not progress)
    for epoch in range(start_epoch, epochs):
        # Shuffling and dropout are seeded per epoch, so a resumed run continues bit for bit.
        gen = torch.Generator().manual_seed(cfg.seed * 10_007 + epoch)
        torch.manual_seed(cfg.seed * 10_007 + epoch)
        loader = DataLoader(dataset, batch_size=cfg.batch_size, shuffle=True, generator=gen, drop_last=False)
        model.train()
        total, count = 0.0, 0
        t0 = time.perf_counter()
        for step, batch in enumerate(loader):
            if epoch == epochs - 1 and step >= last_steps:
                break
            loss, _ = cilrs_loss(model, batch, device)
            optim.zero_grad(set_to_none=True)
            loss.backward()
            optim.step()
            total += float(loss.detach()) * len(batch["speed"])
            count += len(batch["speed"])
        t_train += time.perf_counter() - t0
        seen += count
        history.append(total / max(count, 1))
        with atomic_path(ckpt) as tmp:
            torch.save({"model": model.state_dict(), "optim": optim.state_dict(), "epoch": epoch,
                        "history": history}, tmp)
        bar.update(1)
        bar.set_postfix(loss=f"{history[-1]:.4f}")
    bar.close()
    model.eval()
    return {"train_s": t_train, "train_samples_per_s": seen / t_train if t_train else 0.0,
            "final_loss": history[-1] if history else float("nan"), "epochs": epochs}
