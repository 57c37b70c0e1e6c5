"""MoCo-v2 and ACO contrastive pretraining (the paper's §3), for one process on one device.

- Query encoder (trained) and momentum key encoder ``θk ← α θk + (1 − α) θq`` (α = 0.999).
- Two projectors on the pooled backbone features, each a two-layer MLP (128 hidden, 128 out):
  ICP (instance contrast) and ACP (action-conditioned contrast); their outputs are L2-normalised.
- A key queue of K entries storing the ICP key, the ACP key and the key's pseudo action label.
- ``L_ins``: InfoNCE with the query's own key as the positive, the queue as negatives (τ = 0.07).
- ``L_act``: positives are the own key and every queued key whose label is within ε (0.05) of the
  query's; ``L_act = mean_q −(1/|P|) Σ_{p∈P} log softmax(q·k/τ)_p`` over own key + queue (as
  metadriverse/ACO ``LabelMoCoLoss``). Empty queue slots hold random keys with label −1 (never
  positive), as in the official code.
- ``L = λins·L_ins + λact·L_act``; ``moco`` is this with λact = 0 (and no labels needed).
- MoCo's shuffle-BN needs several GPUs; on one device the batch-norm layers are *split* into
  ``bn_splits`` groups (MoCo's single-GPU recipe) and the key batch is shuffled across groups.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from aco_bench.encoders.backbones import build_backbone, probe_feature_dim

UNKNOWN_LABEL = -1.0
"""Queue label for empty slots and label-free methods; never within ε of a label in [0, 1]."""


class SplitBatchNorm2d(nn.BatchNorm2d):
    """BatchNorm2d that, in training, normalises ``num_splits`` interleaved sub-batches separately
    (simulates per-GPU BN statistics; same parameters, buffers and key names as BatchNorm2d)."""

    def __init__(self, num_features: int, num_splits: int = 1, **kwargs: object) -> None:
        super().__init__(num_features, **kwargs)  # type: ignore[arg-type]
        self.num_splits = num_splits

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, c, h, w = x.shape
        s = self.num_splits
        if not self.training or s <= 1:
            return super().forward(x)
        if n % s:
            raise ValueError(f"batch {n} is not divisible by bn_splits {s}")
        mean = self.running_mean.repeat(s)
        var = self.running_var.repeat(s)
        out = F.batch_norm(
            x.view(-1, c * s, h, w), mean, var, self.weight.repeat(s), self.bias.repeat(s), True, self.momentum, self.eps
        ).view(n, c, h, w)
        with torch.no_grad():
            self.running_mean.copy_(mean.view(s, c).mean(0))
            self.running_var.copy_(var.view(s, c).mean(0))
        return out


def projector(in_dim: int, hidden: int = 128, out: int = 128) -> nn.Sequential:
    """Two-layer MLP head: Linear → ReLU → Linear."""
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, out))


class LabelledQueue(nn.Module):
    """FIFO of ``size`` keys (ICP and ACP, ``dim`` each) with their action labels; wraps around."""

    def __init__(self, size: int, dim: int, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.size = size
        self.register_buffer("ins", F.normalize(torch.randn(size, dim, generator=generator), dim=1))
        self.register_buffer("act", F.normalize(torch.randn(size, dim, generator=generator), dim=1))
        self.register_buffer("labels", torch.full((size,), UNKNOWN_LABEL))
        self.register_buffer("ptr", torch.zeros((), dtype=torch.long))

    @torch.no_grad()
    def enqueue(self, k_ins: torch.Tensor, k_act: torch.Tensor, labels: torch.Tensor) -> None:
        """Write a batch ``(B, dim)``, ``(B, dim)``, ``(B,)`` at the pointer (wrapping), oldest first out."""
        b = k_ins.shape[0]
        if b > self.size:
            raise ValueError(f"batch {b} is larger than the queue ({self.size})")
        idx = (self.ptr + torch.arange(b, device=self.ptr.device)) % self.size
        self.ins[idx] = k_ins.detach().to(self.ins.dtype)
        self.act[idx] = k_act.detach().to(self.act.dtype)
        self.labels[idx] = labels.detach().to(self.labels.dtype)
        self.ptr.copy_((self.ptr + b) % self.size)


def instance_logits(q: torch.Tensor, k: torch.Tensor, queue: torch.Tensor) -> torch.Tensor:
    """Cosine logits ``(B, 1 + K)``: column 0 the own key, then the queue (inputs L2-normalised)."""
    return torch.cat([(q * k).sum(1, keepdim=True), q @ queue.T], dim=1)


def instance_loss(q: torch.Tensor, k: torch.Tensor, queue: torch.Tensor, tau: float) -> torch.Tensor:
    """MoCo InfoNCE: cross-entropy of ``logits / τ`` with the own key (column 0) as the target."""
    logits = instance_logits(q, k, queue) / tau
    return F.cross_entropy(logits, torch.zeros(q.shape[0], dtype=torch.long, device=q.device))


def acp_mask(labels: torch.Tensor, queue_labels: torch.Tensor, eps: float) -> torch.Tensor:
    """Positive mask ``(B, 1 + K)`` bool: the own key, and queued keys with ``|â_k − â_q| < ε``."""
    own = torch.ones(labels.shape[0], 1, dtype=torch.bool, device=labels.device)
    return torch.cat([own, (labels[:, None] - queue_labels[None, :]).abs() < eps], dim=1)


def action_loss(
    q: torch.Tensor, k: torch.Tensor, queue: torch.Tensor, labels: torch.Tensor, queue_labels: torch.Tensor, eps: float, tau: float
) -> torch.Tensor:
    """ACO's L_act: mean over queries of the negative mean log-likelihood of its positives."""
    log_prob = F.log_softmax(instance_logits(q, k, queue) / tau, dim=1)
    mask = acp_mask(labels, queue_labels, eps).to(log_prob.dtype)
    return (-(mask * log_prob).sum(1) / mask.sum(1)).mean()


@dataclass(frozen=True)
class ContrastiveConfig:
    queue_size: int = 40960
    tau: float = 0.07
    eps: float = 0.05  # ACP positive threshold on labels in [0, 1]
    lambda_ins: float = 1.0
    lambda_act: float = 1.0
    alpha: float = 0.999  # key-encoder momentum
    proj_hidden: int = 128
    proj_dim: int = 128
    bn_splits: int = 1


@dataclass(frozen=True)
class StepLosses:
    loss: torch.Tensor
    ins: float
    act: float  # NaN when not computed (no labels)


class ContrastiveModel(nn.Module):
    """Query/key encoders with ICP and ACP projectors and the labelled key queue."""

    def __init__(self, arch: str, cfg: ContrastiveConfig, seed: int = 0) -> None:
        super().__init__()
        self.arch, self.cfg = arch, cfg
        norm = functools.partial(SplitBatchNorm2d, num_splits=cfg.bn_splits) if cfg.bn_splits > 1 else None
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.encoder_q = build_backbone(arch, norm_layer=norm)
            dim = probe_feature_dim(self.encoder_q)
            self.icp_q = projector(dim, cfg.proj_hidden, cfg.proj_dim)
            self.acp_q = projector(dim, cfg.proj_hidden, cfg.proj_dim)
            g = torch.Generator().manual_seed(seed + 1)
            self.queue = LabelledQueue(cfg.queue_size, cfg.proj_dim, g)
        self.encoder_k = copy.deepcopy(self.encoder_q)
        self.icp_k = copy.deepcopy(self.icp_q)
        self.acp_k = copy.deepcopy(self.acp_q)
        for p in self.key_parameters():
            p.requires_grad_(False)

    def query_modules(self) -> tuple[nn.Module, ...]:
        return self.encoder_q, self.icp_q, self.acp_q

    def key_modules(self) -> tuple[nn.Module, ...]:
        return self.encoder_k, self.icp_k, self.acp_k

    def key_parameters(self) -> list[nn.Parameter]:
        return [p for m in self.key_modules() for p in m.parameters()]

    def query_parameters(self) -> list[nn.Parameter]:
        return [p for m in self.query_modules() for p in m.parameters()]

    @torch.no_grad()
    def momentum_update(self) -> None:
        """θk ← α θk + (1 − α) θq for the key encoder and both key projectors."""
        a = self.cfg.alpha
        for pq, pk in zip(self.query_parameters(), self.key_parameters()):
            pk.mul_(a).add_(pq.detach(), alpha=1 - a)

    def forward(self, im_q: torch.Tensor, im_k: torch.Tensor, labels: torch.Tensor | None, g: torch.Generator) -> StepLosses:
        """One step's losses (the caller runs backward + optimiser). Images are normalised ``(B, 3, H, W)``;
        ``labels`` ``(B,)`` in [0, 1] or None (MoCo); ``g`` draws the key shuffle. Enqueues the keys."""
        cfg = self.cfg
        feat_q = self.encoder_q(im_q)
        q_ins = F.normalize(self.icp_q(feat_q), dim=1)
        with torch.no_grad():
            self.momentum_update()
            perm = torch.randperm(im_k.shape[0], generator=g).to(im_k.device)
            feat_k = self.encoder_k(im_k[perm])[torch.argsort(perm)]
            k_ins = F.normalize(self.icp_k(feat_k), dim=1)
            k_act = F.normalize(self.acp_k(feat_k), dim=1)
        queue_ins, queue_act, queue_labels = self.queue.ins.clone(), self.queue.act.clone(), self.queue.labels.clone()
        l_ins = instance_loss(q_ins, k_ins, queue_ins, cfg.tau)
        loss = cfg.lambda_ins * l_ins
        act = math.nan
        if labels is not None:
            q_act = F.normalize(self.acp_q(feat_q), dim=1)
            l_act = action_loss(q_act, k_act, queue_act, labels, queue_labels, cfg.eps, cfg.tau)
            loss = loss + cfg.lambda_act * l_act
            act = l_act.item()
        fill = labels if labels is not None else torch.full((im_k.shape[0],), UNKNOWN_LABEL, device=im_k.device)
        self.queue.enqueue(k_ins, k_act, fill)
        return StepLosses(loss, l_ins.item(), act)

    def backbone_state_dict(self) -> dict[str, torch.Tensor]:
        """The query encoder's weights under torchvision key names (what downstream loads)."""
        return {k: v.detach().cpu().clone() for k, v in self.encoder_q.state_dict().items()}


def cosine_lr(base_lr: float, step: int, total: int) -> float:
    """Cosine schedule from ``base_lr`` at step 0 towards 0 at ``total``."""
    return base_lr * 0.5 * (1.0 + math.cos(math.pi * min(step, total) / max(1, total)))
