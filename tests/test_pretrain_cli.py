"""`aco-bench pretrain` and `aco-bench probe tsne` end to end through the CLI (smoke profile)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from aco_bench.cli import main
from aco_bench.encoders import load_encoder
from aco_bench.encoders.pretrained import list_pretrained
from aco_bench.pretrain.synthetic import SyntheticDrives


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("runs")


def _cli(args: list[str]) -> None:
    """Run the console entry point; a clean finish may leave through ``sys.exit(0)``."""
    try:
        main(args + ["--quiet"])
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise


def test_aco_smoke_end_to_end_then_found_by_name(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The issue's "done when": `pretrain --method aco --profile smoke`, then `--encoder aco` finds it."""
    _cli(["pretrain", "--method", "aco", "--profile", "smoke", "--run-dir", str(run_dir)])
    out = capsys.readouterr().out
    assert "wrote" in out and "IDM held-out L1" in out and "pseudo labels vs hidden ground truth" in out
    (run,) = [m for m in list_pretrained(run_dir) if m["method"] == "aco"]
    d = Path(run["dir"])
    assert d.name.startswith("aco-") and run["arch"] == "resnet34"
    for name in ("encoder.pt", "manifest.json", "report.json", "curves.json", "loss.png", "knn.png", "config.json"):
        assert (d / name).is_file(), name
    report = json.loads((d / "report.json").read_text())
    assert {"heldout_l1_flow", "heldout_l1_rgb", "heldout_l1_constant"} <= set(report["idm"])
    assert report["pseudo_labels"]["vs_hidden_ground_truth"]["n"] == report["corpus"]["frames"]
    assert len(json.loads((d / "curves.json").read_text())["loss"]) == 6
    raw = torch.load(d / "encoder.pt", weights_only=True)
    assert "conv1.weight" in raw["state_dict"] and "layer3.5.bn2.running_var" in raw["state_dict"]
    assert not any(k.startswith(("fc.", "encoder_", "module.")) for k in raw["state_dict"])
    assert list(Path(report["idm_dir"]).glob("idm.pt")) and list(Path(report["idm_dir"]).glob("idm_l1.png"))

    enc = load_encoder("aco", run_dir=run_dir)
    assert enc.metadata["path"] == str((d / "encoder.pt").resolve())
    assert enc.module(enc.transform(torch.zeros(1, 3, 88, 200, dtype=torch.uint8))).shape == (1, 512)
    assert load_encoder("aco-bn", run_dir=run_dir).metadata["bn"]

    _cli(["pretrain", "--method", "aco", "--profile", "smoke", "--run-dir", str(run_dir)])  # content-addressed reuse
    assert "reused" in capsys.readouterr().out
    assert len([m for m in list_pretrained(run_dir) if m["method"] == "aco"]) == 1


def test_moco_and_autoencoder_smoke(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for method in ("moco", "autoencoder"):
        _cli(["pretrain", "--method", method, "--profile", "smoke", "--arch", "resnet18", "--run-dir", str(run_dir), "--seed", "1"])
        assert "wrote" in capsys.readouterr().out
        enc = load_encoder(method, arch="resnet18", run_dir=run_dir)
        assert enc.feature_dim == 512 and enc.metadata["checkpoint_metadata"]["method"] == method
    moco = [m for m in list_pretrained(run_dir) if m["method"] == "moco"][0]
    report = json.loads((Path(moco["dir"]) / "report.json").read_text())
    assert "idm" not in report and report["lambda_act"] == 0.0  # moco needs no IDM or labels


def test_aco_on_a_folder_of_images_reuses_the_idm(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, pair in enumerate(SyntheticDrives("labelled", 1, 4.0, seed=9).pairs((60, 120))):
        cv2.imwrite(str(folder / f"{i:05d}.jpg"), cv2.cvtColor(pair.frame, cv2.COLOR_RGB2BGR))
    _cli(["pretrain", "--method", "aco", "--profile", "smoke", "--arch", "resnet18", "--corpus", str(folder), "--run-dir", str(run_dir)])
    capsys.readouterr()
    run = [m for m in list_pretrained(run_dir) if m["method"] == "aco" and m["arch"] == "resnet18"][0]
    report = json.loads((Path(run["dir"]) / "report.json").read_text())
    assert report["corpus"]["frames"] == 4  # 40 images at 10 fps sampled at 1 Hz
    assert report["pseudo_labels"]["vs_hidden_ground_truth"] is None  # real frames: no ground truth
    assert len(list((run_dir / "pretrain").glob("idm-*"))) == 1  # the IDM from the first test was reused


def test_probe_tsne_writes_a_small_png(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "tsne_random.png"
    _cli(["probe", "tsne", "--encoder", "random", "--arch", "resnet18", "--profile", "smoke", "--out", str(out),
          "--per-class", "40", "--run-dir", str(run_dir)])
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out.is_file() and out.stat().st_size < 300_000
    assert sum(rep["counts"].values()) >= 10 and 0 <= rep["knn5_accuracy"] <= 1


@pytest.mark.parametrize(
    "args, message",
    [
        (["--corpus", "/nowhere/videos"], "not 'synthetic', 'sim' or an existing folder"),
        (["--set", "bogus=1"], "unknown setting(s) bogus"),
        (["--set", "batch_size=7"], "divisible by bn_splits"),
        (["--method", "simclr"], "unknown pretraining method"),
        (["--profile", "huge"], "unknown profile"),
    ],
)
def test_pretrain_user_errors_are_one_line(args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["pretrain", "--method", "aco", "--profile", "smoke", "--run-dir", str(tmp_path)]
    with pytest.raises(SystemExit) as exc:
        _cli(base + args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the no-GPU error")
def test_cuda_without_gpu_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        _cli(["pretrain", "--method", "moco", "--profile", "smoke", "--device", "cuda", "--run-dir", str(tmp_path)])
    assert "CUDA is not available" in capsys.readouterr().err


def test_tsne_on_a_folder_needs_an_idm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "imgs"
    folder.mkdir()
    for i in range(12):
        cv2.imwrite(str(folder / f"{i:03d}.png"), (i * 20) * np.ones((32, 64, 3), np.uint8))
    with pytest.raises(SystemExit):
        _cli(["probe", "tsne", "--encoder", "random", "--arch", "resnet18", "--profile", "smoke", "--corpus", str(folder),
              "--out", str(tmp_path / "t.png"), "--run-dir", str(tmp_path / "empty-runs")])
    assert "needs an IDM" in capsys.readouterr().err
