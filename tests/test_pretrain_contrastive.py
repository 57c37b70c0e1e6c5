"""MoCo/ACO pieces against hand-made examples: ACP masks, L_ins and L_act, the labelled queue,
the momentum update, split batch-norm, augmentations, and moco ≡ aco with λact = 0."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from aco_bench.pretrain.augment import AugmentConfig, augment
from aco_bench.pretrain.contrastive import (
    UNKNOWN_LABEL,
    ContrastiveConfig,
    ContrastiveModel,
    LabelledQueue,
    SplitBatchNorm2d,
    acp_mask,
    action_loss,
    instance_loss,
)
from aco_bench.pretrain.profiles import get_profile
from aco_bench.pretrain.run import ContrastiveTrainer


def _unit(angles: list[float]) -> torch.Tensor:
    return torch.tensor([[math.cos(a), math.sin(a)] for a in angles], dtype=torch.float64)


# 4 queries, their own keys, and a queue of 3 — unit vectors in 2-D so the dot products are cosines
Q = _unit([0.0, 0.5, 1.0, 2.0])
K = _unit([0.1, 0.4, 1.3, 2.5])
QUEUE = _unit([0.2, 1.1, -1.0])
LABELS = torch.tensor([0.50, 0.52, 0.86, 0.10], dtype=torch.float64)
QUEUE_LABELS = torch.tensor([0.53, 0.90, UNKNOWN_LABEL], dtype=torch.float64)
TAU, EPS = 0.5, 0.05


def test_acp_mask_matches_hand_made_example() -> None:
    mask = acp_mask(LABELS, QUEUE_LABELS, EPS)
    expected = torch.tensor(
        [
            [1, 1, 0, 0],  # 0.50: own key; queue 0.53 (|Δ| 0.03 < ε); 0.90 no; empty slot (-1) never
            [1, 1, 0, 0],  # 0.52: 0.53 yes
            [1, 0, 1, 0],  # 0.86: 0.90 yes (0.04)
            [1, 0, 0, 0],  # 0.10: only its own key
        ],
        dtype=torch.bool,
    )
    assert torch.equal(mask, expected)
    negatives = ~mask
    assert negatives[:, 3].all() and not negatives[:, 0].any()


def _cos(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a * b).sum())


def test_instance_loss_equals_hand_computed_value() -> None:
    total = 0.0
    for i in range(4):
        pos = math.exp(_cos(Q[i], K[i]) / TAU)
        neg = sum(math.exp(_cos(Q[i], QUEUE[j]) / TAU) for j in range(3))
        total += -math.log(pos / (pos + neg))
    assert float(instance_loss(Q, K, QUEUE, TAU)) == pytest.approx(total / 4, rel=1e-12)


def test_action_loss_equals_hand_computed_value() -> None:
    total = 0.0
    for i in range(4):
        logits = [_cos(Q[i], K[i]) / TAU] + [_cos(Q[i], QUEUE[j]) / TAU for j in range(3)]
        log_z = math.log(sum(math.exp(v) for v in logits))
        positives = [0] + [j + 1 for j in range(3) if abs(float(LABELS[i] - QUEUE_LABELS[j])) < EPS]
        total += -sum(logits[p] - log_z for p in positives) / len(positives)
    got = float(action_loss(Q, K, QUEUE, LABELS, QUEUE_LABELS, EPS, TAU))
    assert got == pytest.approx(total / 4, rel=1e-12)
    # with no queued positives at all, L_act reduces to L_ins
    far = torch.full((3,), 5.0, dtype=torch.float64)
    assert float(action_loss(Q, K, QUEUE, LABELS, far, EPS, TAU)) == pytest.approx(float(instance_loss(Q, K, QUEUE, TAU)), rel=1e-12)


def test_queue_wraps_and_stores_labels() -> None:
    q = LabelledQueue(size=5, dim=2, generator=torch.Generator().manual_seed(0))
    assert torch.all(q.labels == UNKNOWN_LABEL) and torch.allclose(q.ins.norm(dim=1), torch.ones(5))
    for b, (l1, l2) in enumerate([(0.1, 0.2), (0.3, 0.4), (0.5, 0.6)]):
        keys = torch.full((2, 2), float(b))
        q.enqueue(keys, -keys, torch.tensor([l1, l2]))
    assert torch.allclose(q.labels, torch.tensor([0.6, 0.2, 0.3, 0.4, 0.5]))
    assert int(q.ptr) == 1
    assert torch.equal(q.ins[:, 0], torch.tensor([2.0, 0.0, 1.0, 1.0, 2.0]))
    assert torch.equal(q.act[:, 0], -torch.tensor([2.0, 0.0, 1.0, 1.0, 2.0]))
    with pytest.raises(ValueError):
        q.enqueue(torch.zeros(6, 2), torch.zeros(6, 2), torch.zeros(6))


def test_momentum_update_moves_keys_towards_queries() -> None:
    model = ContrastiveModel("resnet18", ContrastiveConfig(queue_size=8, alpha=0.9))
    assert all(not p.requires_grad for p in model.key_parameters())
    assert all(p.requires_grad for p in model.query_parameters())
    for pq, pk in zip(model.query_parameters(), model.key_parameters()):
        assert torch.equal(pq, pk)  # key encoder starts as a copy
    with torch.no_grad():
        for p in model.query_parameters():
            p.fill_(1.0)
        for p in model.key_parameters():
            p.fill_(0.0)
    model.momentum_update()
    for p in model.key_parameters():
        assert torch.allclose(p, torch.full_like(p, 0.1))
    model.momentum_update()
    for p in model.key_parameters():
        assert torch.allclose(p, torch.full_like(p, 0.9 * 0.1 + 0.1))


def test_split_batchnorm_normalises_interleaved_groups_separately() -> None:
    torch.manual_seed(0)
    x = torch.randn(6, 4, 3, 3) * 3 + 1
    split = SplitBatchNorm2d(4, num_splits=2).train()
    plain = torch.nn.BatchNorm2d(4).train()
    out = split(x)
    for g in range(2):
        assert torch.allclose(out[g::2], torch.nn.BatchNorm2d(4).train()(x[g::2]), atol=1e-5)
    plain(x)
    assert torch.allclose(split.running_mean, plain.running_mean, atol=1e-5)  # mean of group means = mean
    # eval: plain batch-norm with the (group-averaged) running statistics; same keys as BatchNorm2d
    assert set(split.state_dict()) == set(plain.state_dict())
    plain.load_state_dict(split.state_dict())
    split.eval(), plain.eval()
    assert torch.allclose(split(x), plain(x), atol=1e-6)


def test_augmentations_are_per_sample_seeded_and_in_range() -> None:
    x = torch.rand(6, 3, 32, 64)
    cfg = AugmentConfig()
    a = augment(x, cfg, torch.Generator().manual_seed(1))
    b = augment(x, cfg, torch.Generator().manual_seed(1))
    c = augment(x, cfg, torch.Generator().manual_seed(2))
    assert a.shape == x.shape and torch.equal(a, b) and not torch.equal(a, c)
    assert float(a.min()) >= 0 and float(a.max()) <= 1
    gray = augment(x, AugmentConfig(jitter_p=0, gray_p=1, blur_p=0), torch.Generator().manual_seed(0))
    assert torch.allclose(gray[:, 0], gray[:, 1]) and torch.allclose(gray[:, 1], gray[:, 2])
    flat = torch.full((2, 3, 16, 16), 0.4)
    blurred = augment(flat, AugmentConfig(jitter_p=0, gray_p=0, blur_p=1, blur_sigma_min=20, blur_sigma_max=40), torch.Generator())
    assert torch.allclose(blurred, flat, atol=1e-5)  # blurring a constant image leaves it constant
    noise = augment(x, AugmentConfig(jitter_p=0, gray_p=0, blur_p=1, blur_sigma_min=150, blur_sigma_max=200), torch.Generator())
    assert float(noise.std()) < 0.5 * float(x.std())
    # crop+flip (ablation) changes geometry; with every augmentation off the input comes back unchanged
    cf = augment(x, AugmentConfig(crop_flip=True, jitter_p=0, gray_p=0, blur_p=0), torch.Generator().manual_seed(0))
    assert cf.shape == x.shape and not torch.allclose(cf, x)
    ident = augment(x, AugmentConfig(jitter_p=0, gray_p=0, blur_p=0), torch.Generator())
    assert torch.equal(ident, x)


def _trainer(labels: np.ndarray | None, lambda_act: float, frames: np.ndarray) -> ContrastiveTrainer:
    prof = get_profile("smoke", {"lambda_act": lambda_act, "batch_size": 4, "queue_size": 8, "bn_splits": 2})
    return ContrastiveTrainer("resnet18", prof, frames, labels, torch.device("cpu"), seed=5)


def test_moco_is_aco_with_lambda_act_zero() -> None:
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (12, 32, 64, 3), dtype=np.uint8)
    labels = rng.random(12).astype(np.float32)
    aco0, moco, aco1 = _trainer(labels, 0.0, frames), _trainer(None, 1.0, frames), _trainer(labels, 1.0, frames)
    for _ in range(3):
        outs = []
        for t in (aco0, moco, aco1):
            batch, lab = t.sample()
            outs.append(t.step(*t.views(batch), lab))
        assert outs[0].ins == outs[1].ins  # identical instance loss, step by step
        assert math.isnan(outs[1].act) and not math.isnan(outs[0].act)  # aco still computes (and logs) L_act
    for a, m, a1 in zip(aco0.model.encoder_q.parameters(), moco.model.encoder_q.parameters(), aco1.model.encoder_q.parameters()):
        assert torch.equal(a, m)
    assert any(not torch.equal(a, a1) for a, a1 in zip(aco0.model.encoder_q.parameters(), aco1.model.encoder_q.parameters()))
    for a, m in zip(aco0.model.icp_q.parameters(), moco.model.icp_q.parameters()):
        assert torch.equal(a, m)
    assert torch.all(moco.model.queue.labels == UNKNOWN_LABEL)  # moco has no labels to store
    stored = aco0.model.queue.labels
    assert torch.all((stored == UNKNOWN_LABEL) | torch.isin(stored, torch.from_numpy(labels)))


def test_trainer_keys_are_l2_normalised_and_queue_fills() -> None:
    rng = np.random.default_rng(1)
    frames = rng.integers(0, 256, (12, 32, 64, 3), dtype=np.uint8)
    t = _trainer(rng.random(12).astype(np.float32), 1.0, frames)
    for _ in range(2):
        batch, lab = t.sample()
        t.step(*t.views(batch), lab)
    q = t.model.queue
    assert int(q.ptr) == 0  # 2 × 4 keys into a queue of 8
    assert torch.allclose(q.ins.norm(dim=1), torch.ones(8), atol=1e-5)
    assert torch.all((q.labels >= 0) & (q.labels <= 1))
    assert torch.allclose(F.normalize(q.act, dim=1), q.act, atol=1e-5)
