"""PPO from any encoder: reward signs, the features extractor (freeze, pretrained weights kept),
determinism, the `aco-bench run --task rl` main job, resuming after Ctrl-C, and bad input.

Real SUMO, real pybullet, real stable-baselines3, tiny sizes (the ``smoke`` profile)."""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from aco_bench.encoders.registry import load_encoder
from aco_bench.errors import ConfigError
from aco_bench.results.store import ResultsStore
from aco_bench.rl.actions import to_world_action
from aco_bench.rl.envs import cap_envs, cpu_count, make_vec_env
from aco_bench.rl.profiles import get_rl_profile
from aco_bench.rl.train import build_ppo, load_checkpoint
from tests.helpers import pursuit_action

SMOKE = get_rl_profile("smoke")
TINY = dataclasses.replace(SMOKE, rollout_steps=32, batch_size=16, n_epochs=1)


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aco_bench", *args], capture_output=True, text=True, **kw)


# --------------------------------------------------------------------------- reward
def test_each_reward_term_has_its_sign() -> None:
    """progress ≥ 0 (> 0 when moving along the route), speed ≥ 0 (the full 0.05 in 15-30 km/h),
    heading ≤ 0, lateral ≤ 0, goal +10 on success only, failure −10 when an infraction ends it."""
    from aco_bench.envs import make_env

    env = make_env("town01-straight", camera=None, density="empty")
    try:
        obs, _ = env.reset(seed=0, options={"route": 15})
        steps = []
        while True:
            obs, reward, term, trunc, info = env.step(pursuit_action(obs, target_speed=6.0))
            t = info["reward_terms"]
            assert reward == pytest.approx(sum(t.values()))
            steps.append((t, info))
            if term or trunc:
                break
        assert info["cause"] == "success"
        terms = [t for t, _ in steps]
        assert all(t["progress"] >= 0 and t["speed"] >= 0 and t["heading"] <= 0 and t["lateral"] <= 0 for t in terms)
        assert sum(t["progress"] for t in terms) > 100  # ~1 per metre of a 139 m route
        assert max(t["speed"] for t, i in steps if 15 < i["speed"] * 3.6 < 30) == pytest.approx(0.05)
        assert min(t["heading"] for t in terms) < 0 and min(t["lateral"] for t in terms) < 0
        assert [t["goal"] for t in terms] == [0.0] * (len(terms) - 1) + [10.0]
        assert all(t["failure"] == 0 for t in terms)

        env.reset(seed=0, options={"route": 15})
        while True:  # full right lock: off the route, which ends a straight-suite episode
            _, _, term, trunc, info = env.step([1.0, 0.6, 0.0])
            if term or trunc:
                break
        assert info["cause"] == "off_route"
        assert info["reward_terms"]["failure"] == -10.0 and info["reward_terms"]["goal"] == 0.0
    finally:
        env.close()


def test_accel_steer_actions() -> None:
    assert to_world_action("accel_steer", [0.3, 0.5]).tolist() == pytest.approx([0.3, 0.5, 0.0])
    assert to_world_action("accel_steer", [-0.3, -0.25]).tolist() == pytest.approx([-0.3, 0.0, 0.25])
    assert to_world_action("raw", [0.1, 0.2, 0.3]).tolist() == pytest.approx([0.1, 0.2, 0.3])


# --------------------------------------------------------------------------- extractor and PPO
def _backbone_state(model) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in model.policy.features_extractor.backbone.state_dict().items()}


def test_freeze_keeps_backbone_fixed_in_eval_mode_and_pretrained_weights_survive_ppo_init() -> None:
    encoder = load_encoder("random", arch="resnet18", seed=3)
    reference = {k: v.clone() for k, v in encoder.module.state_dict().items()}
    venv = make_vec_env(TINY.train_scenario, TINY.camera, TINY.train_density, TINY.action, 1)
    try:
        model = build_ppo(TINY, encoder, venv, seed=0, freeze=True)
        before = _backbone_state(model)
        # SB3's orthogonal init would have replaced every conv: the encoder's weights must be back.
        assert all(torch.equal(before[k], reference[k]) for k in reference)
        model.policy.set_training_mode(True)
        assert not model.policy.features_extractor.backbone.training
        assert model.policy.features_extractor.join.training
        heads = {k: v.clone() for k, v in model.policy.state_dict().items() if k.startswith("action_net")}
        model.learn(total_timesteps=64)
        after = _backbone_state(model)
        assert all(torch.equal(before[k], after[k]) for k in before)  # weights and BN running statistics
        assert not model.policy.features_extractor.backbone.training
        assert any(not torch.equal(v, model.policy.state_dict()[k]) for k, v in heads.items())  # heads learned
    finally:
        venv.close()


def test_same_seed_same_policy_and_fine_tuning_moves_the_backbone() -> None:
    finals = []
    for _ in range(2):
        encoder = load_encoder("random", arch="resnet18", seed=0)
        venv = make_vec_env(TINY.train_scenario, TINY.camera, TINY.train_density, TINY.action, 1)
        try:
            model = build_ppo(TINY, encoder, venv, seed=7, freeze=False)
            start = _backbone_state(model)
            model.learn(total_timesteps=32)
            finals.append({k: v.clone() for k, v in model.policy.state_dict().items()})
        finally:
            venv.close()
    a, b = finals
    assert all(torch.equal(a[k], b[k]) for k in a)
    moved = {k[len("features_extractor.backbone."):]: v for k, v in a.items()
             if k.startswith("features_extractor.backbone.")}
    assert any(not torch.equal(start[k], moved[k]) for k in start if k.endswith("weight"))


def test_envs_above_cpu_count_are_capped_with_a_warning() -> None:
    n = cpu_count()
    with pytest.warns(UserWarning, match=f"above the {n} CPUs"):
        assert cap_envs(n + 3) == n
    assert cap_envs(1) == 1
    with pytest.raises(ConfigError, match="--envs must be at least 1"):
        cap_envs(0)


# --------------------------------------------------------------------------- the main job
def test_main_job_rl_smoke(tmp_path: Path) -> None:
    """`aco-bench run --task rl --encoder random --profile smoke`: trains, evaluates, stores, plots."""
    run_dir = tmp_path / "runs"
    t0 = time.perf_counter()
    proc = _cli("run", "--task", "rl", "--encoder", "random", "--profile", "smoke", "--seeds", "0",
                "--run-dir", str(run_dir), timeout=600)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert wall < 120, f"the smoke profile took {wall:.0f} s"
    assert "| random | 256 | 1 |" in proc.stdout
    store = ResultsStore(run_dir / "results.sqlite")
    (run,) = store.runs(task="rl")
    assert run["status"] == "finished" and run["renderer"] == "pybullet-tiny"
    assert [c["env_steps"] for c in store.curves(run["run_key"])] == [0, 128, 256]
    (episode,) = store.episodes(run["run_key"])
    assert episode["scenario"] == "town01-straight" and episode["route_index"] == 15
    out = run_dir / "rl" / run["run_key"]
    assert (out / "checkpoint.pt").is_file() and sorted(p.name for p in out.glob("policy_*.pt")) == [
        "policy_000000000.pt", "policy_000000128.pt", "policy_000000256.pt"]
    assert list((out / "tb").rglob("events.out.tfevents.*"))
    png = run_dir / "reports" / "rl_curves_smoke.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The same command again reuses the finished run.
    again = _cli("run", "--task", "rl", "--encoder", "random", "--profile", "smoke", "--seeds", "0",
                 "--run-dir", str(run_dir), timeout=300)
    assert again.returncode == 0 and "reused from the results store" in again.stdout, again.stderr[-2000:]
    # A resumed policy must fit the encoder: a resnet50's 2048-d features do not fit a resnet18 policy.
    with pytest.raises(ConfigError, match="512-d features .* gives 2048-d"):
        load_checkpoint(out / "checkpoint.pt", load_encoder("random", arch="resnet50"))


@pytest.mark.slow  # minutes on 2 cores; run with `pytest -m slow`
def test_ctrl_c_marks_interrupted_and_the_same_command_resumes(tmp_path: Path) -> None:
    run_dir = tmp_path / "runs"
    cmd = [sys.executable, "-m", "aco_bench", "run", "--task", "rl", "--encoder", "random", "--profile", "smoke",
           "--seeds", "1", "--run-dir", str(run_dir)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not list(run_dir.glob("rl/*/policy_000000128.pt")):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    store = ResultsStore(run_dir / "results.sqlite")
    (run,) = store.runs(task="rl", status=None)
    assert run["status"] == "interrupted"
    saved = torch.load(run_dir / "rl" / run["run_key"] / "checkpoint.pt", weights_only=True)
    assert saved["num_timesteps"] == 128
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    (run,) = store.runs(task="rl", status=None)
    assert run["status"] == "finished"
    import json

    assert json.loads(run["timings"])["resumed_from"] == 128
    curve = store.curves(run["run_key"])
    assert [c["env_steps"] for c in curve] == [0, 128, 256]
    assert curve[1]["route_completion"] == pytest.approx(saved["curve"][1][1])  # kept, not re-measured


@pytest.mark.parametrize("args,message", [
    (["--steps", "0"], "--steps must be positive, got 0"),
    (["--encoder", "resnet-fancy"], "unknown encoder 'resnet-fancy'"),
    (["--resume", "/nowhere/checkpoint.pt"], "--resume: no checkpoint at /nowhere/checkpoint.pt"),
    (["--seeds", "0,1", "--resume", "/nowhere/checkpoint.pt"], "give one seed"),
    (["--profile", "huge"], "unknown profile 'huge'"),
])
def test_rl_bad_input(tmp_path: Path, args: list[str], message: str) -> None:
    base = {"--encoder": "random", "--profile": "smoke", "--seeds": "0"}
    for flag, value in zip(args[::2], args[1::2]):
        base[flag] = value
    proc = _cli("run", "--task", "rl", *[x for kv in base.items() for x in kv], "--run-dir", str(tmp_path))
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr


def test_envs_above_cpu_count_warn_on_the_command_line(tmp_path: Path) -> None:
    proc = _cli("run", "--task", "rl", "--encoder", "nope", "--profile", "smoke", "--envs", "999",
                "--run-dir", str(tmp_path))
    assert proc.returncode == 2 and f"--envs 999 is above the {cpu_count()} CPUs" in proc.stderr, proc.stderr


def test_rl_options_are_refused_for_il_and_unknown_tasks(tmp_path: Path) -> None:
    proc = _cli("run", "--encoder", "random", "--steps", "10", "--profile", "smoke", "--run-dir", str(tmp_path))
    assert proc.returncode == 2 and "--steps is an option of --task rl" in proc.stderr
    proc = _cli("run", "--task", "dance", "--encoder", "random", "--run-dir", str(tmp_path))
    assert proc.returncode == 2 and "available: il, rl" in proc.stderr
