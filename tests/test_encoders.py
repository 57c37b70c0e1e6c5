"""The encoder registry: every registered name loads and produces features (one loop), plus the
ImageNet lookup, the -bn variants, and the errors a user can hit."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import torchvision

from aco_bench.encoders import REGISTRY, LoadedEncoder, load_encoder, save_encoder_checkpoint
from aco_bench.encoders.backbones import build_backbone, init_random_, state_dict_hash
from aco_bench.encoders.imagenet import ENV_VAR, find_imagenet_weights, torchvision_filenames
from aco_bench.encoders.pretrained import PRETRAINED_METHODS, find_pretrained, pretrain_root, write_manifest
from aco_bench.errors import AcoBenchError, ConfigError, UnknownNameError

ARCH = "resnet18"  # small and fast; resnet34 is the default and is exercised by the CLI smoke test


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run dir holding one finished pretraining run per method (written with the real writers)."""
    root = tmp_path_factory.mktemp("runs")
    for i, method in enumerate(PRETRAINED_METHODS):
        out = pretrain_root(root) / f"{method}-test{i}"
        backbone = init_random_(build_backbone(ARCH), seed=100 + i)
        save_encoder_checkpoint(out / "encoder.pt", backbone.state_dict(), ARCH, {"method": method})
        write_manifest(out, method, ARCH, f"test{i}")
    return root


@pytest.fixture(scope="module")
def imagenet_like_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A torchvision-format file (with the fc head), as torchvision's ImageNet download is."""
    path = tmp_path_factory.mktemp("weights") / "resnet18-imagenet-format.pth"
    torch.manual_seed(0)
    torch.save(torchvision.models.resnet18(weights=None).state_dict(), path)
    return path


def _imagenet_available(arch: str) -> bool:
    try:
        find_imagenet_weights(arch)
        return True
    except AcoBenchError:
        return False


@pytest.mark.parametrize("suffix", ["", "-bn"])
@pytest.mark.parametrize("base", list(REGISTRY))
def test_every_registered_encoder_loads_and_produces_features(base: str, suffix: str, run_dir: Path, imagenet_like_file: Path) -> None:
    entry = REGISTRY[base]
    if base == "imagenet" and not _imagenet_available(ARCH):
        pytest.skip("torchvision ImageNet weights are not in the hub cache / $ACO_BENCH_IMAGENET_WEIGHTS (the loading "
                    "path is tested with a self-saved file below)")
    checkpoint, _ = find_pretrained("aco", ARCH, run_dir)
    name = f"{base}{suffix}:{checkpoint}" if entry.takes_path else f"{base}{suffix}"
    enc = load_encoder(name, arch=ARCH, run_dir=run_dir)
    assert isinstance(enc, LoadedEncoder)
    assert enc.feature_dim == 512
    for key in ("name", "arch", "source", "weights_hash", "bn"):
        assert key in enc.metadata, key
    assert enc.metadata["bn"] is (suffix == "-bn")
    assert enc.metadata["arch"] == ARCH
    assert not enc.module.training
    for h, w in [(88, 200), (32, 64)]:  # any resolution
        images = torch.randint(0, 256, (2, 3, h, w), dtype=torch.uint8)
        with torch.no_grad():
            feats = enc.module(enc.transform(images))
        assert feats.shape == (2, enc.feature_dim)
        assert torch.isfinite(feats).all()


def test_transform_normalises_uint8_and_float_alike() -> None:
    enc = load_encoder("random", arch=ARCH)
    x = torch.randint(0, 256, (2, 3, 8, 8), dtype=torch.uint8)
    a, b = enc.transform(x), enc.transform(x.float())
    assert a.dtype == torch.float32 and torch.allclose(a, b)
    white = enc.transform(torch.full((1, 3, 1, 1), 255, dtype=torch.uint8)).flatten()
    assert torch.allclose(white, torch.tensor([(1 - 0.485) / 0.229, (1 - 0.456) / 0.224, (1 - 0.406) / 0.225]))


def test_random_is_kaiming_normal_with_unit_batchnorm_and_seeded() -> None:
    a = load_encoder("random", arch=ARCH, seed=3)
    b = load_encoder("random", arch=ARCH, seed=3)
    c = load_encoder("random", arch=ARCH, seed=4)
    assert a.metadata["weights_hash"] == b.metadata["weights_hash"] != c.metadata["weights_hash"]
    m = a.module
    assert torch.all(m.bn1.weight == 1) and torch.all(m.bn1.bias == 0)
    w = m.layer1[0].conv1.weight  # fan_out = 64 * 3 * 3
    assert abs(float(w.detach().std()) - (2.0 / (64 * 9)) ** 0.5) < 0.01


def test_default_arch_is_resnet34() -> None:
    enc = load_encoder("random")
    assert enc.metadata["arch"] == "resnet34" and enc.feature_dim == 512
    assert len(enc.module.layer3) == 6


def test_unknown_name_lists_known_ones() -> None:
    with pytest.raises(UnknownNameError) as err:
        load_encoder("resnet-from-mars")
    msg = str(err.value)
    for name in ("random", "imagenet", "autoencoder", "moco", "aco", "checkpoint:PATH", "aco-bn"):
        assert name in msg


def test_option_and_name_errors() -> None:
    with pytest.raises(ConfigError, match="weights_path"):
        load_encoder("random", weights_path="x.pth")
    with pytest.raises(ConfigError, match="needs a file"):
        load_encoder("checkpoint")
    with pytest.raises(ConfigError, match="unknown arch"):
        load_encoder("random", arch="vgg16")


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the no-GPU error")
def test_cuda_asked_but_absent_is_an_error() -> None:
    with pytest.raises(AcoBenchError, match="CUDA is not available"):
        load_encoder("random", arch=ARCH, device="cuda")


def test_pretrained_name_without_runs_says_how_to_create_one(tmp_path: Path) -> None:
    with pytest.raises(AcoBenchError, match=r"aco-bench pretrain --method aco"):
        load_encoder("aco", run_dir=tmp_path)


def test_pretrained_name_picks_newest_run_with_matching_arch(run_dir: Path, tmp_path: Path) -> None:
    path, manifest = find_pretrained("moco", ARCH, run_dir)
    assert manifest["method"] == "moco" and path.is_file()
    with pytest.raises(AcoBenchError, match=r"arch='resnet18'"):
        load_encoder("moco", arch="resnet34", run_dir=run_dir)
    assert load_encoder("moco", arch="auto", run_dir=run_dir).metadata["arch"] == ARCH
    # a newer run of the same method wins; an unfinished one (no manifest) is ignored
    out = pretrain_root(tmp_path) / "aco-old"
    save_encoder_checkpoint(out / "encoder.pt", init_random_(build_backbone(ARCH), 1).state_dict(), ARCH)
    write_manifest(out, "aco", ARCH, "old")
    new = pretrain_root(tmp_path) / "aco-new"
    new_sd = init_random_(build_backbone(ARCH), 2).state_dict()
    save_encoder_checkpoint(new / "encoder.pt", new_sd, ARCH)
    write_manifest(new, "aco", ARCH, "new")
    unfinished = pretrain_root(tmp_path) / "aco-unfinished"
    save_encoder_checkpoint(unfinished / "encoder.pt", init_random_(build_backbone(ARCH), 3).state_dict(), ARCH)
    assert load_encoder("aco", arch=ARCH, run_dir=tmp_path).metadata["weights_hash"] == state_dict_hash(new_sd)


def test_imagenet_offline_without_file_says_how_to_provide_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty-torch-home"))
    monkeypatch.delenv(ENV_VAR, raising=False)
    with pytest.raises(AcoBenchError) as err:
        load_encoder("imagenet", arch=ARCH)
    msg = str(err.value)
    assert "resnet18-f37072fd.pth" in msg and ENV_VAR in msg and "weights_path" in msg and "download.pytorch.org" in msg


def test_imagenet_loads_from_weights_path_env_and_hub_cache(imagenet_like_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    expected = state_dict_hash({k: v for k, v in torch.load(imagenet_like_file, weights_only=True).items() if not k.startswith("fc.")})
    monkeypatch.delenv(ENV_VAR, raising=False)
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch-home"))
    enc = load_encoder("imagenet", arch=ARCH, weights_path=imagenet_like_file)
    assert enc.metadata["weights_hash"] == expected
    assert enc.metadata["dropped_head_keys"] == ["fc.bias", "fc.weight"]
    monkeypatch.setenv(ENV_VAR, str(imagenet_like_file))
    assert load_encoder("imagenet", arch=ARCH).metadata["weights_hash"] == expected
    monkeypatch.delenv(ENV_VAR)
    hub = Path(torch.hub.get_dir()) / "checkpoints"
    hub.mkdir(parents=True)
    (hub / torchvision_filenames(ARCH)[0][0]).write_bytes(imagenet_like_file.read_bytes())
    enc = load_encoder("imagenet-bn", arch=ARCH)
    assert enc.metadata["weights_hash"] == expected and enc.metadata["bn"]
    # an ImageNet file for the wrong depth is refused, not silently mis-loaded
    with pytest.raises(AcoBenchError, match="resnet18 weights but arch='resnet34'"):
        load_encoder("imagenet", arch="resnet34", weights_path=imagenet_like_file)
