"""Inverse dynamics model (IDM): steering from the optical flow between two consecutive frames.

A torchvision ResNet whose first convolution takes ``in_channels`` (2 for flow, 6 for two stacked
RGB frames, the paper's baseline) and whose head is one linear output: the steering normalised to
[0, 1] (``(steer + 1) / 2``). Trained with L1 loss, Adam (lr 3e-4, weight decay 1e-4), held-out
split by sequence. Its predictions on the corpus are the pseudo action labels of ACO.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from aco_bench.encoders.backbones import IMAGENET_MEAN, IMAGENET_STD, build_backbone
from aco_bench.encoders.checkpoints import torch_load_safe
from aco_bench.errors import AcoBenchError
from aco_bench.pretrain.corpus import PairArrays
from aco_bench.pretrain.flow import FlowEstimator, flow_to_input
from aco_bench.utils.io import atomic_path

IDM_FORMAT = "aco-bench-idm/1"


def steer_to_label(steer: np.ndarray | float) -> np.ndarray:
    """Steering in [-1, 1] → label in [0, 1]."""
    return np.clip((np.asarray(steer, np.float32) + 1.0) / 2.0, 0.0, 1.0)


def label_to_steer(label: np.ndarray | float) -> np.ndarray:
    return np.asarray(label, np.float32) * 2.0 - 1.0


class InverseDynamicsModel(nn.Module):
    """``(B, in_channels, H, W)`` → ``(B,)`` normalised steering (unbounded while training; clamp to [0, 1])."""

    def __init__(self, arch: str = "resnet34", in_channels: int = 2) -> None:
        super().__init__()
        self.arch, self.in_channels = arch, in_channels
        self.net = build_backbone(arch)
        self.net.conv1 = nn.Conv2d(in_channels, 64, kernel_size=7, stride=2, padding=3, bias=False)
        nn.init.kaiming_normal_(self.net.conv1.weight, mode="fan_out", nonlinearity="relu")
        feat = 2048 if arch == "resnet50" else 512
        self.net.fc = nn.Linear(feat, 1)
        nn.init.zeros_(self.net.fc.weight)
        nn.init.constant_(self.net.fc.bias, 0.5)  # start at "straight"

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(1)


def rgb_pair_input(frames: np.ndarray, next_frames: np.ndarray) -> np.ndarray:
    """``(N, H, W, 3)`` uint8 × 2 → ``(N, 6, H, W)`` float16, each ImageNet-normalised (chunked, low memory)."""
    mean = np.asarray(IMAGENET_MEAN * 2, np.float32)[:, None, None]
    std = np.asarray(IMAGENET_STD * 2, np.float32)[:, None, None]
    n, h, w, _ = frames.shape
    out = np.empty((n, 6, h, w), np.float16)
    for i in range(0, n, 256):
        a, b = np.asarray(frames[i : i + 256]), np.asarray(next_frames[i : i + 256])
        x = np.concatenate([np.moveaxis(a, -1, 1), np.moveaxis(b, -1, 1)], axis=1).astype(np.float32) / 255.0
        out[i : i + 256] = (x - mean) / std
    return out


def flow_inputs(pairs: PairArrays, estimator: FlowEstimator, progress: bool = True, desc: str = "optical flow") -> np.ndarray:
    """Flow for every pair as IDM input ``(N, 2, H, W)`` float16 (percent of image width per frame)."""
    n = len(pairs)
    out = np.empty((n, 2) + pairs.frames.shape[1:3], np.float16)
    for i in tqdm(range(n), desc=desc, unit="pair", disable=not progress):
        out[i] = flow_to_input(estimator.flow(pairs.frames[i], pairs.next_frames[i]))
    return out


@dataclass(frozen=True)
class IDMConfig:
    arch: str = "resnet34"
    steps: int = 1000  # optimiser steps
    batch_size: int = 64
    lr: float = 3e-4  # Adam
    weight_decay: float = 1e-4
    val_fraction: float = 0.2  # share of sequences held out
    seed: int = 0


@dataclass
class IDMResult:
    model: InverseDynamicsModel
    train_l1: list[float] = field(default_factory=list)  # per step
    val_l1: float = math.nan  # held-out L1 in [0, 1] label units
    val_l1_constant: float = math.nan  # predicting the training mean label, for scale
    val_curve: list[tuple[int, float]] = field(default_factory=list)


def split_by_sequence(sequence: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Train / held-out indices, whole sequences held out (at least one each when possible)."""
    seqs = np.unique(sequence)
    rng = np.random.default_rng(seed)
    rng.shuffle(seqs)
    n_val = min(len(seqs) - 1, max(1, round(len(seqs) * val_fraction))) if len(seqs) > 1 else 0
    val = set(seqs[:n_val].tolist())
    is_val = np.array([s in val for s in sequence])
    if n_val == 0:  # one sequence: hold out its last part
        is_val = np.arange(len(sequence)) >= int(len(sequence) * (1 - val_fraction))
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def _batches(x: np.ndarray, idx: np.ndarray, batch: int) -> Iterator[tuple[np.ndarray, torch.Tensor]]:
    for i in range(0, len(idx), batch):
        j = idx[i : i + batch]
        yield j, torch.from_numpy(np.asarray(x[j], np.float32))


@torch.no_grad()
def predict(model: nn.Module, inputs: np.ndarray, device: torch.device, batch: int = 128, idx: np.ndarray | None = None) -> np.ndarray:
    """Predicted labels in [0, 1] for ``inputs[idx]`` (all when None)."""
    model.eval()
    idx = np.arange(len(inputs)) if idx is None else idx
    out = [model(x.to(device)).clamp(0, 1).cpu().numpy() for _, x in _batches(inputs, idx, batch)]
    return np.concatenate(out) if out else np.zeros(0, np.float32)


def train_idm(
    inputs: np.ndarray,
    labels: np.ndarray,
    sequence: np.ndarray,
    cfg: IDMConfig,
    device: torch.device,
    progress: bool = True,
    desc: str = "IDM",
    eval_every: int = 0,
) -> IDMResult:
    """Train an IDM on ``inputs`` ``(N, C, H, W)`` → ``labels`` ``(N,)`` in [0, 1]; L1 on held-out sequences."""
    train_idx, val_idx = split_by_sequence(sequence, cfg.val_fraction, cfg.seed)
    if len(train_idx) == 0:
        raise AcoBenchError("the labelled set is too small to train the IDM")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        model = InverseDynamicsModel(cfg.arch, inputs.shape[1]).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    rng = np.random.default_rng(cfg.seed)
    y_all = torch.from_numpy(np.asarray(labels, np.float32))
    result = IDMResult(model)
    bar = tqdm(range(cfg.steps), desc=desc, unit="step", disable=not progress)
    for step in bar:
        model.train()
        j = np.sort(rng.choice(train_idx, size=min(cfg.batch_size, len(train_idx)), replace=False))
        x = torch.from_numpy(np.asarray(inputs[j], np.float32)).to(device)
        y = y_all[j].to(device)
        loss = (model(x) - y).abs().mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        result.train_l1.append(loss.item())
        if eval_every and len(val_idx) and (step + 1) % eval_every == 0 and step + 1 < cfg.steps:
            l1 = float(np.abs(predict(model, inputs, device, idx=val_idx) - labels[val_idx]).mean())
            result.val_curve.append((step + 1, l1))
            bar.set_postfix(val_l1=f"{l1:.4f}")
    if len(val_idx):
        result.val_l1 = float(np.abs(predict(model, inputs, device, idx=val_idx) - labels[val_idx]).mean())
        result.val_l1_constant = float(np.abs(labels[train_idx].mean() - labels[val_idx]).mean())
        result.val_curve.append((cfg.steps, result.val_l1))
    return result


def save_idm(path: str | os.PathLike[str], model: InverseDynamicsModel, metadata: dict[str, Any]) -> None:
    blob = {
        "format": IDM_FORMAT,
        "arch": model.arch,
        "in_channels": model.in_channels,
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "metadata": metadata,
    }
    with atomic_path(path) as tmp:
        torch.save(blob, tmp)


def load_idm(path: str | os.PathLike[str], device: torch.device | str = "cpu") -> tuple[InverseDynamicsModel, dict[str, Any]]:
    obj = torch_load_safe(Path(path))
    if not isinstance(obj, dict) or obj.get("format") != IDM_FORMAT:
        raise AcoBenchError(f"{path} is not an aco-bench IDM checkpoint ({IDM_FORMAT})")
    model = InverseDynamicsModel(obj["arch"], int(obj["in_channels"]))
    model.load_state_dict(obj["state_dict"], strict=True)
    return model.to(device).eval(), dict(obj.get("metadata", {}))


def pseudo_label(
    model: nn.Module,
    pairs: PairArrays,
    estimator: FlowEstimator,
    device: torch.device,
    batch: int = 128,
    progress: bool = True,
) -> np.ndarray:
    """Pseudo action labels in [0, 1] for every corpus pair (flow → IDM), streamed in batches."""
    n = len(pairs)
    out = np.empty(n, np.float32)
    model.eval()
    bar = tqdm(total=n, desc="pseudo labels", unit="frame", disable=not progress)
    for i in range(0, n, batch):
        j = slice(i, min(n, i + batch))
        flows = estimator.flow_batch(np.asarray(pairs.frames[j]), np.asarray(pairs.next_frames[j]))
        x = torch.from_numpy(flow_to_input(flows)).to(device)
        with torch.no_grad():
            out[j] = model(x).clamp(0, 1).cpu().numpy()
        bar.update(j.stop - j.start)
    bar.close()
    return out


def label_report(pred: np.ndarray, truth: np.ndarray, straight: float = 0.05) -> dict[str, float]:
    """L1 (label units) and left/straight/right agreement; ``straight``: |label - 0.5| below it."""

    def cls(a: np.ndarray) -> np.ndarray:
        return np.where(a < 0.5 - straight, 0, np.where(a > 0.5 + straight, 2, 1))

    return {
        "l1": float(np.abs(pred - truth).mean()),
        "l1_constant": float(np.abs(truth.mean() - truth).mean()),
        "direction_agreement": float((cls(pred) == cls(truth)).mean()),
        "n": int(len(pred)),
    }

