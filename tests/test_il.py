"""CILRS: the model's contract, the loss, freezing, resumable training, the main job and its bad input."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from aco_bench.demos.dataset import DemoDataset
from aco_bench.encoders.registry import load_encoder
from aco_bench.il.diagnose import GROUPS
from aco_bench.il.model import CILRS, BrakeThreshold
from aco_bench.il.profiles import get_il_profile
from aco_bench.il.train import LOSS_WEIGHTS, TrainConfig, cilrs_loss, train_cilrs
from aco_bench.results.store import ResultsStore


@pytest.fixture(scope="module")
def encoder():
    return load_encoder("random", arch="resnet18", seed=0)


def _batch(n: int = 4, command: int | None = None) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {"image": torch.randint(0, 255, (n, 3, 48, 96), generator=g, dtype=torch.uint8),
            "speed": torch.rand(n, generator=g) * 8,
            "command": torch.full((n,), command) if command is not None else torch.arange(n) % 4,
            "action": torch.rand(n, 3, generator=g)}


def test_outputs_and_only_the_active_branch_learns(encoder) -> None:
    model = CILRS(encoder)
    b = _batch(4, command=2)
    action, speed = model(b["image"], b["speed"], b["command"])
    assert action.shape == (4, 3) and speed.shape == (4,)
    assert (action[:, 0].abs() <= 1).all() and ((action[:, 1:] >= 0) & (action[:, 1:] <= 1)).all()
    loss, _ = cilrs_loss(model, b, torch.device("cpu"))
    loss.backward()
    for k, branch in enumerate(model.branches):
        grads = [p.grad for p in branch.parameters()]
        active = any(g is not None and g.abs().sum() > 0 for g in grads)
        assert active == (k == 2)


def test_output_bias_starts_each_branch_at_its_label_means(encoder) -> None:
    model = CILRS(encoder).eval()
    means = {1: np.array([-0.3, 0.2, 0.04], np.float32), 3: np.array([0.0, 0.6, 0.0], np.float32)}
    default = model.branches[0][-1].bias.clone()
    model.init_output_bias(means)
    last = model.branches[1][-1]
    with torch.no_grad():  # zero hidden input: the output is the bias alone
        out = last(torch.zeros(1, last.in_features))[0]
    assert float(torch.tanh(out[0])) == pytest.approx(-0.3, abs=1e-5)
    assert torch.sigmoid(out[1:]).tolist() == pytest.approx([0.2, 0.04], abs=1e-5)
    brake_3 = torch.sigmoid(model.branches[3][-1].bias[2].detach())
    assert float(brake_3) == pytest.approx(0.02, abs=1e-6)  # clipped away from sigmoid's asymptote
    assert torch.equal(model.branches[0][-1].bias, default)  # a command without labels is left alone


def test_brake_threshold_zeroes_only_small_brakes() -> None:
    class Fixed:
        def __init__(self, a):
            self.a = np.asarray(a, np.float32)

        def predict(self, obs):
            return self.a

    inner = Fixed([0.1, 0.3, 0.049])
    out = BrakeThreshold(inner, 0.05).predict({})
    assert out.tolist() == pytest.approx([0.1, 0.3, 0.0]) and inner.a[2] == pytest.approx(0.049)  # no aliasing
    assert BrakeThreshold(Fixed([0.0, 0.0, 0.05]), 0.05).predict({})[2] == pytest.approx(0.05)
    assert BrakeThreshold(Fixed([0.0, 0.0, 0.01]), 0.0).predict({})[2] == pytest.approx(0.01)
    with pytest.raises(ValueError, match="brake threshold"):
        BrakeThreshold(inner, 1.5)
    assert get_il_profile("quick").brake_threshold == 0.0  # off: measured, it did not help (BENCHMARKS.md)


def test_loss_weights_match_hand_computation(encoder) -> None:
    model = CILRS(encoder).eval()
    b = _batch(4)
    with torch.no_grad():
        pred, pred_speed = model(b["image"], b["speed"], b["command"])
        loss, parts = cilrs_loss(model, b, torch.device("cpu"))
    hand = (0.5 * (pred[:, 0] - b["action"][:, 0]).abs().mean() + 0.45 * (pred[:, 1] - b["action"][:, 1]).abs().mean()
            + 0.05 * (pred[:, 2] - b["action"][:, 2]).abs().mean() + 0.05 * (pred_speed - b["speed"] / 10.0).abs().mean())
    assert LOSS_WEIGHTS == {"steer": 0.5, "throttle": 0.45, "brake": 0.05, "speed": 0.05}
    assert float(loss) == pytest.approx(float(hand), rel=1e-6)


def test_freeze_keeps_backbone_fixed_and_in_eval_mode(encoder) -> None:
    model = CILRS(load_encoder("random", arch="resnet18", seed=1))
    model.freeze_backbone()
    model.train()
    assert not model.backbone.training and model.branches[0].training
    before = {k: v.clone() for k, v in model.backbone.state_dict().items()}
    ds = [{k: v[i] for k, v in _batch(8).items()} for i in range(8)]
    train_cilrs(model, ds, TrainConfig(train_samples=16, batch_size=4), Path(tempfile.mkdtemp()) / "ck.pt",
                torch.device("cpu"), progress=False)
    after = model.backbone.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)  # weights and BN running stats


def test_training_resumes_from_the_last_epoch(tmp_path: Path, encoder) -> None:
    ds = [{k: v[i] for k, v in _batch(8).items()} for i in range(8)]
    ckpt = tmp_path / "ck.pt"
    torch.manual_seed(0)
    full = CILRS(load_encoder("random", arch="resnet18", seed=0))
    train_cilrs(full, ds, TrainConfig(train_samples=24, batch_size=4, seed=3, head_lr=1e-3), tmp_path / "full.pt",
                torch.device("cpu"), progress=False)
    torch.manual_seed(0)
    part = CILRS(load_encoder("random", arch="resnet18", seed=0))
    train_cilrs(part, ds, TrainConfig(train_samples=8, batch_size=4, seed=3, head_lr=1e-3), ckpt, torch.device("cpu"),
                progress=False)  # "killed" after epoch 0
    state = torch.load(ckpt, weights_only=True)
    assert state["epoch"] == 0
    # Two Adam groups: the backbone at lr, the fresh heads at head_lr.
    groups = state["optim"]["param_groups"]
    assert [g["lr"] for g in groups] == [1e-4, 1e-3]
    assert len(groups[0]["params"]) == len(list(part.backbone.parameters()))
    torch.manual_seed(123)  # a resumed process starts from a different RNG state: the checkpoint decides
    resumed = CILRS(load_encoder("random", arch="resnet18", seed=0))
    stats = train_cilrs(resumed, ds, TrainConfig(train_samples=24, batch_size=4, seed=3, head_lr=1e-3), ckpt,
                        torch.device("cpu"), progress=False)
    assert stats["epochs"] == 3 and torch.load(ckpt, weights_only=True)["epoch"] == 2
    for (k, a), b in zip(full.state_dict().items(), resumed.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6), k


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aco_bench", *args], capture_output=True, text=True, **kw)


@pytest.mark.parametrize("args,message", [
    (["--encoder", "random", "--il-fraction", "0"], "--il-fraction must be in (0, 1], got 0.0"),
    (["--encoder", "random", "--il-fraction", "1.5"], "--il-fraction must be in (0, 1], got 1.5"),
    (["--encoder", "resnet-fancy", "--il-fraction", "0.1"], "aco"),
    (["--encoder", "checkpoint:/nowhere/x.pt", "--il-fraction", "0.1"], "/nowhere/x.pt"),
    (["--encoder", "random", "--device", "cuda"], "CUDA is not available"),
    (["--encoder", "random", "--seeds", "a,b"], "--seeds must be comma-separated integers"),
    (["--encoder", "random", "--profile", "huge"], "unknown profile 'huge'"),
])
def test_run_bad_input(tmp_path: Path, args: list[str], message: str) -> None:
    if "cuda" in args and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    proc = _cli("run", *args, "--run-dir", str(tmp_path), *([] if "--profile" in args else ["--profile", "smoke"]))
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr


def test_checkpoint_of_the_wrong_architecture_is_refused(tmp_path: Path) -> None:
    import torchvision

    path = tmp_path / "r50.pt"
    torch.save(torchvision.models.resnet50().state_dict(), path)
    proc = _cli("run", "--encoder", f"checkpoint:{path}", "--profile", "smoke", "--seeds", "0",
                "--run-dir", str(tmp_path))
    assert proc.returncode == 2 and "resnet50" in proc.stderr, proc.stderr


def test_read_only_run_dir_without_demonstrations(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = _cli("run", "--encoder", "random", "--profile", "smoke", "--seeds", "0", "--run-dir", str(blocker / "runs"))
    assert proc.returncode == 2 and "not writable" in proc.stderr, proc.stderr


def test_main_job_smoke_aco_from_a_clean_run_dir(tmp_path: Path) -> None:
    """`aco-bench run --encoder aco --il-fraction 0.1 --profile smoke`: pretrains, records, trains, evaluates."""
    run_dir = tmp_path / "runs"
    proc = _cli("run", "--encoder", "aco", "--il-fraction", "0.1", "--profile", "smoke", "--seeds", "0,1",
                "--run-dir", str(run_dir), timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "| aco | 0.1 | 2 |" in proc.stdout
    store = ResultsStore(run_dir / "results.sqlite")
    runs = store.runs(task="il")
    assert [r["status"] for r in runs] == ["finished", "finished"] and {r["seed"] for r in runs} == {0, 1}
    for r in runs:
        eps = store.episodes(r["run_key"])
        assert len(eps) == 2 and all(e["scenario"] == "town02-straight" for e in eps)
        timings = json.loads(r["timings"])
        assert r["renderer"] == "pybullet-tiny" and timings["train_samples"] > 0 and timings["data_fraction"] < 1
    # The same command again reuses every seed from the store.
    again = _cli("run", "--encoder", "aco", "--il-fraction", "0.1", "--profile", "smoke", "--seeds", "0,1",
                 "--run-dir", str(run_dir), timeout=600)
    assert again.returncode == 0 and again.stdout.count("reused from the results store") == 2
    table = _cli("results", "--run-dir", str(run_dir), "--format", "json")
    rows = json.loads(table.stdout)
    assert len(rows) == 2 and all(r["encoder"] == "aco" and r["episodes"] == 2 for r in rows)
    # The CILRS probe reads a run back: every training frame falls in exactly one group.
    probe = _cli("probe", "cilrs", runs[0]["run_key"], "--run-dir", str(run_dir), "--format", "json",
                 "--per-group", "8", timeout=300)
    assert probe.returncode == 0, probe.stderr[-2000:]
    report = json.loads(probe.stdout)
    cfg = json.loads(runs[0]["config"])
    subset = DemoDataset(run_dir / "demos" / cfg["demos"], fraction=0.1, seed=0)
    assert list(report) == list(GROUPS) and sum(e["frames"] for e in report.values()) == len(subset)
    moving = report["moving"]
    assert moving["probed"] == 8 and set(moving["l1"]) == {"steer", "throttle", "brake"}


@pytest.mark.slow  # minutes on 2 cores; run with `pytest -m slow`
def test_ctrl_c_marks_interrupted_and_the_same_command_resumes(tmp_path: Path) -> None:
    run_dir = tmp_path / "runs"
    cmd = [sys.executable, "-m", "aco_bench", "run", "--encoder", "random", "--il-fraction", "1.0",
           "--profile", "smoke", "--seeds", "0", "--run-dir", str(run_dir)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ckpts = run_dir / "il"
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None and not list(ckpts.glob("*/checkpoint.pt")):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    runs = ResultsStore(run_dir / "results.sqlite").runs(task="il", status=None)
    assert [r["status"] for r in runs] == ["interrupted"]
    first = torch.load(next(ckpts.glob("*/checkpoint.pt")), weights_only=True)
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    final = torch.load(next(ckpts.glob("*/checkpoint.pt")), weights_only=True)
    assert final["epoch"] == 1 and len(final["history"]) == 2  # the smoke profile's 2 epochs
    assert final["history"][: len(first["history"])] == first["history"]  # resumed, not restarted
    assert [r["status"] for r in ResultsStore(run_dir / "results.sqlite").runs(task="il", status=None)] == ["finished"]
