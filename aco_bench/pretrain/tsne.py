"""The paper's Fig. 6: t-SNE of encoder features for left / straight / right frames.

Frames come from a held-out labelled set (``synthetic``/``sim``: drives no pretraining run saw) or
from a folder, labelled by the newest IDM in the run dir. Features go through the encoder's own
:class:`~aco_bench.encoders.LoadedEncoder` contract (``module(transform(x))``). Besides the PNG,
a 5-fold kNN (k = 5, cosine) accuracy of the three classes in feature space says how separable they are.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from aco_bench.encoders.registry import LoadedEncoder
from aco_bench.utils.io import atomic_path

CLASSES = ("left", "straight", "right")
COLOURS = ("tab:blue", "tab:gray", "tab:red")


def steer_classes(steer: np.ndarray, turn: float = 0.1, straight: float = 0.03) -> np.ndarray:
    """0 left (steer < −turn), 1 straight (|steer| < straight), 2 right (steer > turn), −1 in between.
    Steering in [-1, 1], right positive."""
    cls = np.full(len(steer), -1, np.int64)
    cls[steer < -turn] = 0
    cls[np.abs(steer) < straight] = 1
    cls[steer > turn] = 2
    return cls


def balanced_indices(cls: np.ndarray, per_class: int, seed: int) -> np.ndarray:
    """Up to ``per_class`` random indices of each class (sorted)."""
    rng = np.random.default_rng(seed)
    out = []
    for c in range(len(CLASSES)):
        idx = np.flatnonzero(cls == c)
        if len(idx):
            out.append(rng.choice(idx, size=min(per_class, len(idx)), replace=False))
    return np.sort(np.concatenate(out)) if out else np.zeros(0, np.int64)


@torch.no_grad()
def encoder_features(encoder: LoadedEncoder, frames: np.ndarray, batch: int = 64) -> np.ndarray:
    """``(N, H, W, 3)`` uint8 → ``(N, feature_dim)`` float32 via ``module(transform(x))``."""
    dev = next(encoder.module.parameters()).device
    out = []
    for i in range(0, len(frames), batch):
        x = torch.from_numpy(np.ascontiguousarray(frames[i : i + batch])).permute(0, 3, 1, 2).to(dev)
        out.append(encoder.module(encoder.transform(x)).float().cpu().numpy())
    return np.concatenate(out)


def tsne_probe(encoder: LoadedEncoder, frames: np.ndarray, steer: np.ndarray, out_png: Path, title: str, seed: int = 0, per_class: int = 200) -> dict[str, Any]:
    """Write the t-SNE scatter to ``out_png`` (atomically) and return counts and the kNN separability."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.manifold import TSNE
    from sklearn.model_selection import cross_val_score
    from sklearn.neighbors import KNeighborsClassifier

    cls = steer_classes(steer)
    idx = balanced_indices(cls, per_class, seed)
    if len(idx) < 10 or len(np.unique(cls[idx])) < 2:
        from aco_bench.errors import AcoBenchError

        raise AcoBenchError(f"too few left/straight/right frames for a t-SNE ({len(idx)}); use a larger probe set")
    feats = encoder_features(encoder, np.asarray(frames[idx]))
    feats = feats / np.maximum(np.linalg.norm(feats, axis=1, keepdims=True), 1e-12)
    y = cls[idx]
    emb = TSNE(n_components=2, perplexity=min(30.0, (len(idx) - 1) / 3), init="pca", random_state=seed).fit_transform(feats)
    folds = int(min(5, np.bincount(y, minlength=3)[np.bincount(y, minlength=3) > 0].min()))
    acc = float(cross_val_score(KNeighborsClassifier(5, metric="cosine"), feats, y, cv=folds).mean()) if folds >= 2 else float("nan")
    fig, ax = plt.subplots(figsize=(4.2, 4.0), dpi=100)
    for c, (name, colour) in enumerate(zip(CLASSES, COLOURS)):
        m = y == c
        ax.scatter(emb[m, 0], emb[m, 1], s=7, c=colour, label=f"{name} ({int(m.sum())})", alpha=0.75, linewidths=0)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"{title}\n3-class kNN acc {acc:.2f}", fontsize=8)
    ax.legend(fontsize=7, loc="best", markerscale=2)
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return {"png": str(out_png), "counts": {n: int((y == c).sum()) for c, n in enumerate(CLASSES)}, "knn5_accuracy": acc, "chance": float(np.bincount(y).max() / len(y))}
