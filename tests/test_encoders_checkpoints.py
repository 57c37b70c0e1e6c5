"""Checkpoint adapters for each key format in the wild, strictness, and the pickle refusal."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from aco_bench.encoders import HARNESS_FORMAT, load_encoder, read_checkpoint, save_encoder_checkpoint
from aco_bench.encoders.backbones import build_backbone, init_random_, state_dict_hash
from aco_bench.errors import AcoBenchError

ARCH = "resnet18"


@pytest.fixture(scope="module")
def backbone_sd() -> dict[str, torch.Tensor]:
    return init_random_(build_backbone(ARCH), seed=7).state_dict()


@pytest.fixture(scope="module")
def expected_hash(backbone_sd: dict[str, torch.Tensor]) -> str:
    return state_dict_hash(backbone_sd)


def _with_head(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {**sd, "fc.weight": torch.randn(1000, 512), "fc.bias": torch.randn(1000)}


def _moco_style(sd: dict[str, torch.Tensor], prefix: str = "module.") -> dict:
    """As metadriverse/ACO's main_label_moco.py saves it: DDP prefixes, MLP head on both encoders, queue, labels."""
    state = {}
    for name in ("encoder_q", "encoder_k"):
        for k, v in sd.items():
            state[f"{prefix}{name}.{k}"] = v.clone()
        state[f"{prefix}{name}.fc.0.weight"] = torch.randn(512, 512)
        state[f"{prefix}{name}.fc.0.bias"] = torch.randn(512)
        state[f"{prefix}{name}.fc.2.weight"] = torch.randn(256, 512)
        state[f"{prefix}{name}.fc.2.bias"] = torch.randn(256)
    state[f"{prefix}queue"] = torch.randn(64, 256)
    state[f"{prefix}label"] = torch.rand(64)
    state[f"{prefix}queue_ptr"] = torch.zeros(1, dtype=torch.long)
    return {"epoch": 200, "arch": "resnet18", "state_dict": state, "optimizer": {"state": {}, "param_groups": [{"lr": 0.03, "params": [0, 1]}]}}


@pytest.mark.parametrize(
    "kind",
    ["torchvision-flat", "torchvision-with-head", "official-ACO-release", "dataparallel", "moco-ddp", "moco-single", "aco-bench"],
)
def test_each_key_format_loads_to_the_same_weights(kind: str, backbone_sd, expected_hash: str, tmp_path: Path) -> None:
    path = tmp_path / f"{kind}.ckpt"
    if kind == "torchvision-flat":
        torch.save(backbone_sd, path)
    elif kind == "torchvision-with-head":
        torch.save(_with_head(backbone_sd), path)
    elif kind == "official-ACO-release":  # ACO_resnet34.ckpt style: plain torchvision names under state_dict
        torch.save({"state_dict": _with_head(backbone_sd)}, path)
    elif kind == "dataparallel":
        torch.save({f"module.{k}": v for k, v in _with_head(backbone_sd).items()}, path)
    elif kind == "moco-ddp":
        torch.save(_moco_style(backbone_sd), path)
    elif kind == "moco-single":
        torch.save(_moco_style(backbone_sd, prefix=""), path)
    else:
        save_encoder_checkpoint(path, backbone_sd, ARCH, {"method": "test"})
    contents = read_checkpoint(path)
    assert contents.arch == ARCH
    assert not any(k.startswith("fc.") for k in contents.state_dict)
    if kind.startswith("moco"):
        assert contents.key_format == "moco"
        assert set(contents.dropped_head) == {"fc.0.weight", "fc.0.bias", "fc.2.weight", "fc.2.bias"}
        assert contents.ignored_training_state > 0  # encoder_k, queue, labels
    enc = load_encoder(f"checkpoint:{path}", arch=ARCH)
    assert enc.metadata["weights_hash"] == expected_hash
    assert enc.module(enc.transform(torch.zeros(1, 3, 40, 72))).shape == (1, 512)


def test_harness_format_round_trip_keeps_metadata(backbone_sd, tmp_path: Path) -> None:
    path = save_encoder_checkpoint(tmp_path / "enc.pt", backbone_sd, ARCH, {"method": "aco", "steps": 3})
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == HARNESS_FORMAT and raw["arch"] == ARCH
    assert set(raw["state_dict"]) == set(backbone_sd)
    enc = load_encoder(f"checkpoint:{path}", arch="auto")
    assert enc.metadata["checkpoint_metadata"] == {"method": "aco", "steps": 3}
    assert enc.metadata["key_format"] == "aco-bench"


def test_missing_backbone_keys_are_refused_with_the_list(backbone_sd, tmp_path: Path) -> None:
    broken = {k: v for k, v in backbone_sd.items() if not k.startswith("layer4.1.")}
    path = tmp_path / "missing.pth"
    torch.save(broken, path)
    with pytest.raises(AcoBenchError) as err:
        load_encoder(f"checkpoint:{path}", arch=ARCH)
    msg = str(err.value)
    assert "missing backbone keys" in msg
    assert "layer4.1.conv1.weight" in msg and "layer4.1.bn2.running_var" in msg


def test_unexpected_non_head_keys_and_shape_mismatch_are_refused(backbone_sd, tmp_path: Path) -> None:
    path = tmp_path / "extra.pth"
    torch.save({**backbone_sd, "decoder.0.weight": torch.zeros(3)}, path)
    with pytest.raises(AcoBenchError, match=r"unexpected keys \(1\): decoder.0.weight"):
        load_encoder(f"checkpoint:{path}", arch=ARCH)
    bad = dict(backbone_sd)
    bad["conv1.weight"] = torch.zeros(64, 2, 7, 7)
    torch.save(bad, path)
    with pytest.raises(AcoBenchError, match="shape mismatches"):
        load_encoder(f"checkpoint:{path}", arch=ARCH)


def test_arch_mismatch_is_an_error_not_a_silent_switch(backbone_sd, tmp_path: Path) -> None:
    path = tmp_path / "r18.pth"
    torch.save(backbone_sd, path)
    with pytest.raises(AcoBenchError, match="holds resnet18 weights but arch='resnet34'"):
        load_encoder(f"checkpoint:{path}")
    assert load_encoder(f"checkpoint:{path}", arch="auto").metadata["arch"] == ARCH


class _Payload:
    """An object whose unpickling would run code: create a marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):  # noqa: D105
        return (open, (str(self.marker), "w"))


def test_checkpoint_needing_pickled_code_is_refused(backbone_sd, tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    path = tmp_path / "malicious.pth"
    torch.save({"state_dict": dict(backbone_sd), "extra": _Payload(marker)}, path)
    assert not marker.exists()
    with pytest.raises(AcoBenchError, match="weights_only=True") as err:
        load_encoder(f"checkpoint:{path}", arch=ARCH)
    assert "refused" in str(err.value)
    assert not marker.exists(), "the pickle payload ran"


def test_missing_and_corrupt_files(tmp_path: Path) -> None:
    with pytest.raises(AcoBenchError, match="does not exist"):
        load_encoder(f"checkpoint:{tmp_path / 'nope.pt'}")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(AcoBenchError, match="cannot read checkpoint"):
        load_encoder(f"checkpoint:{junk}")


def test_a_backbone_under_an_unknown_prefix_gets_a_hint(backbone_sd, tmp_path: Path) -> None:
    path = tmp_path / "lightning-like.ckpt"
    torch.save({"state_dict": {f"model.encoder.{k}": v for k, v in backbone_sd.items()}, "epoch": 3}, path)
    with pytest.raises(AcoBenchError, match=r"sit under the prefix 'model.encoder.'"):
        load_encoder(f"checkpoint:{path}", arch=ARCH)
