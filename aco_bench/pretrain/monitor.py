"""Training monitors: a kNN steering probe on backbone features (as the official ACO code's
``knn_predict``), and small matplotlib figures of the curves."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from aco_bench.pretrain.augment import normalize, uint8_batch_to_float
from aco_bench.utils.io import atomic_path


@torch.no_grad()
def extract_features(backbone: nn.Module, frames: np.ndarray, device: torch.device, batch: int = 128) -> torch.Tensor:
    """``(N, H, W, 3)`` uint8 → L2-normalised pooled features ``(N, D)`` on the CPU (eval mode; restored)."""
    was = backbone.training
    backbone.eval()
    out = []
    for i in range(0, len(frames), batch):
        x = normalize(uint8_batch_to_float(np.asarray(frames[i : i + batch]), device))
        out.append(F.normalize(backbone(x).float(), dim=1).cpu())
    backbone.train(was)
    return torch.cat(out)


def knn_predict(feat: torch.Tensor, bank: torch.Tensor, bank_labels: torch.Tensor, k: int = 200, t: float = 0.1) -> torch.Tensor:
    """Similarity-weighted mean label of the ``k`` nearest bank features (weights ``exp(sim / t)``)."""
    sim = feat @ bank.T
    w, idx = sim.topk(k=min(k, bank.shape[0]), dim=1)
    w = (w / t).exp()
    return (w * bank_labels[idx]).sum(1) / w.sum(1)


class KnnMonitor:
    """Steering (label in [0, 1]) regressed by kNN from features: a bank of labelled frames and a
    held-out query set (other drives). Reports L1 and the share within 0.08 (the official accuracy)."""

    def __init__(self, bank_frames: np.ndarray, bank_labels: np.ndarray, query_frames: np.ndarray, query_labels: np.ndarray, k: int = 200, t: float = 0.1) -> None:
        self.bank_frames, self.query_frames = bank_frames, query_frames
        self.bank_labels = torch.as_tensor(np.asarray(bank_labels, np.float32))
        self.query_labels = torch.as_tensor(np.asarray(query_labels, np.float32))
        self.k, self.t = k, t

    def evaluate(self, backbone: nn.Module, device: torch.device) -> dict[str, float]:
        bank = extract_features(backbone, self.bank_frames, device)
        query = extract_features(backbone, self.query_frames, device)
        pred = knn_predict(query, bank, self.bank_labels, self.k, self.t)
        err = (pred - self.query_labels).abs()
        return {"knn_l1": float(err.mean()), "knn_acc_0.08": float((err < 0.08).float().mean())}


def save_curves_png(path: Path, series: dict[str, Sequence[tuple[float, float]]], title: str, xlabel: str = "step", ylabel: str = "loss", logy: bool = False) -> None:
    """One line per series ``name → [(x, y), ...]``, written atomically as a small PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.0, 3.2), dpi=100)
    for name, pts in series.items():
        pts = [(x, y) for x, y in pts if y is not None and not (isinstance(y, float) and math.isnan(y))]
        if pts:
            xs, ys = zip(*pts)
            ax.plot(xs, ys, label=name, marker="o" if len(pts) < 30 else None, ms=3)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if logy:
        ax.set_yscale("log")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def smooth(values: Sequence[float], window: int = 10) -> list[tuple[int, float]]:
    """Running mean, as ``[(step, value), ...]`` (steps 1-based)."""
    out, acc = [], []
    for i, v in enumerate(values):
        acc.append(v)
        if len(acc) > window:
            acc.pop(0)
        finite = [a for a in acc if not math.isnan(a)]
        out.append((i + 1, sum(finite) / len(finite) if finite else math.nan))
    return out


def summary(values: Sequence[float]) -> dict[str, Any]:
    finite = [v for v in values if not math.isnan(v)]
    if not finite:
        return {"first": None, "last": None}
    tail = finite[-max(1, len(finite) // 10) :]
    return {"first": finite[0], "last_10pct_mean": sum(tail) / len(tail), "n": len(finite)}
