"""Optical flow (DIS, Farneback, RAFT plumbing) and the inverse dynamics model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from aco_bench.errors import AcoBenchError, ConfigError
from aco_bench.pretrain.corpus import materialise
from aco_bench.pretrain.flow import FlowEstimator, flow_to_input
from aco_bench.pretrain.idm import (
    IDMConfig,
    InverseDynamicsModel,
    label_report,
    label_to_steer,
    load_idm,
    pseudo_label,
    save_idm,
    split_by_sequence,
    steer_to_label,
    train_idm,
)
from aco_bench.pretrain.synthetic import SyntheticDrives


def _synthetic_flow(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flow fields (N, 2, 16, 32) = yaw rotation ∝ −steer·speed + forward expansion ∝ speed + noise."""
    rng = np.random.default_rng(seed)
    steer = rng.uniform(-0.6, 0.6, n).astype(np.float32)
    speed = rng.uniform(0.5, 1.5, n).astype(np.float32)
    yy, xx = np.meshgrid(np.linspace(-1, 1, 16), np.linspace(-1, 1, 32), indexing="ij")
    u = -4.0 * (steer * speed)[:, None, None] + 2.0 * speed[:, None, None] * xx[None] * np.abs(yy[None])
    v = 2.0 * speed[:, None, None] * yy[None] * np.abs(yy[None])
    flow = np.stack([u, v], 1) + rng.normal(0, 0.3, (n, 2, 16, 32))
    return flow.astype(np.float32), steer_to_label(steer), np.arange(n) % 8


def test_idm_learns_a_synthetic_flow_to_steer_mapping() -> None:
    x, y, seq = _synthetic_flow(256)
    cfg = IDMConfig(arch="resnet18", steps=60, batch_size=32, lr=3e-4, val_fraction=0.25, seed=0)
    res = train_idm(x, y, seq, cfg, torch.device("cpu"), progress=False)
    assert res.val_l1 < 0.5 * res.val_l1_constant, (res.val_l1, res.val_l1_constant)
    assert np.mean(res.train_l1[-5:]) < np.mean(res.train_l1[:5])


def test_split_holds_out_whole_sequences() -> None:
    seq = np.repeat(np.arange(10), 5)
    train, val = split_by_sequence(seq, 0.2, seed=0)
    assert len(set(seq[train]) & set(seq[val])) == 0 and len(set(seq[val])) == 2
    assert len(train) + len(val) == len(seq)


@pytest.fixture(scope="module")
def drive_pairs(tmp_path_factory: pytest.TempPathFactory):
    return materialise(SyntheticDrives("labelled", 2, 5.0, seed=3), (32, 64), tmp_path_factory.mktemp("frames"), "labelled", progress=False)


@pytest.mark.parametrize("method", ["dis", "farneback"])
def test_opencv_flow_carries_the_steering_of_synthetic_drives(method: str, drive_pairs) -> None:
    est = FlowEstimator(method)
    flows = est.flow_batch(np.asarray(drive_pairs.frames), np.asarray(drive_pairs.next_frames))
    assert flows.shape == (len(drive_pairs), 32, 64, 2) and flows.dtype == np.float32
    sky_u = flows[:, :10, :, 0].mean(axis=(1, 2))  # distant scenery: pure yaw rotation
    corr = np.corrcoef(sky_u, drive_pairs.steer)[0, 1]
    assert corr < -0.8, corr  # steering right (positive) turns the camera right: the scene moves left
    inp = flow_to_input(flows)
    assert inp.shape == (len(drive_pairs), 2, 32, 64)
    assert np.allclose(inp[:, 0], flows[..., 0] * 100 / 64)


def test_raft_needs_its_weights_and_runs_with_a_torchvision_state_dict(tmp_path: Path) -> None:
    from torchvision.models.optical_flow import raft_small

    with pytest.raises(ConfigError, match="raft_weights"):
        FlowEstimator("raft")
    path = tmp_path / "raft_small.pth"
    torch.manual_seed(0)
    torch.save(raft_small(weights=None).state_dict(), path)
    frames = np.random.default_rng(0).integers(0, 256, (1, 32, 64, 3), dtype=np.uint8)
    flow = FlowEstimator("raft", raft_weights=path).flow_batch(frames, frames)
    assert flow.shape == (1, 32, 64, 2) and np.isfinite(flow).all()
    torch.save({"conv.weight": torch.zeros(1)}, tmp_path / "bad.pth")
    with pytest.raises(AcoBenchError, match="fits neither raft_small nor raft_large"):
        FlowEstimator("raft", raft_weights=tmp_path / "bad.pth")
    with pytest.raises(ConfigError, match="unknown flow method"):
        FlowEstimator("lucas-kanade")  # type: ignore[arg-type]


def test_idm_round_trip_and_pseudo_labels(drive_pairs, tmp_path: Path) -> None:
    model = InverseDynamicsModel("resnet18", in_channels=2)
    save_idm(tmp_path / "idm.pt", model, {"image_size": [32, 64]})
    loaded, meta = load_idm(tmp_path / "idm.pt")
    assert meta == {"image_size": [32, 64]}
    for a, b in zip(model.state_dict().values(), loaded.state_dict().values()):
        assert torch.equal(a, b)
    labels = pseudo_label(loaded, drive_pairs, FlowEstimator("dis"), torch.device("cpu"), batch=16, progress=False)
    assert labels.shape == (len(drive_pairs),) and labels.min() >= 0 and labels.max() <= 1
    assert np.allclose(labels, 0.5)  # the untrained head is initialised to "straight"
    rep = label_report(labels, steer_to_label(drive_pairs.steer))
    assert rep["n"] == len(drive_pairs) and rep["l1"] >= 0
    assert np.allclose(label_to_steer(steer_to_label(np.array([-1.0, 0.0, 0.5]))), [-1.0, 0.0, 0.5])
