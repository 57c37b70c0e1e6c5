"""One PPO training run (stable-baselines3), evaluated on fixed routes, checkpointed and resumable.

Order of operations, top to bottom: build the ``SubprocVecEnv`` training environments and the
evaluation environment (main process) → build SB3 ``PPO`` with :class:`EncoderExtractor` → resume
from ``checkpoint.pt`` if there is one → ``model.learn`` with :class:`RouteEvalCallback`, which at
every ``eval_every`` env steps (at a rollout boundary, after an update) drives the evaluation
routes deterministically with :func:`~aco_bench.evaluate.runner.evaluate_suite`, logs
``eval/route_completion`` and ``eval/success_rate`` to TensorBoard, writes the resumable checkpoint
(policy, Adam state, step count, torch RNG, the curve so far) atomically and then the curve point to
the results store.

Resuming restores the weights, the optimizer, the step count and the curve; the environments start
new episodes (a SUMO state cannot be saved), so a resumed run is not bit-identical to an
uninterrupted one. An uninterrupted run is: same seed ⇒ same curve.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from aco_bench.encoders.registry import LoadedEncoder
from aco_bench.envs import make_env
from aco_bench.errors import ConfigError
from aco_bench.evaluate.runner import EpisodeRecord, evaluate_suite
from aco_bench.rl.actions import to_world_action
from aco_bench.rl.envs import make_vec_env
from aco_bench.rl.features import POLICY_KEYS, EncoderExtractor
from aco_bench.rl.profiles import RLProfile
from aco_bench.utils.io import atomic_path

CHECKPOINT = "checkpoint.pt"

CurvePoint = tuple[int, float, float]  # (env steps, route completion [0, 1], success rate [0, 1])


class SB3Policy:
    """``predict(obs) -> action`` for the shared episode runner: the deterministic PPO action on the
    policy's keys, mapped to the world's ``(steer, throttle, brake)``."""

    def __init__(self, model: PPO, action: str):
        self.model = model
        self.action = action

    def predict(self, obs: dict) -> np.ndarray:
        policy_obs = {k: obs[k] for k in POLICY_KEYS}
        action, _ = self.model.predict(policy_obs, deterministic=True)
        return to_world_action(self.action, action)


def build_ppo(profile: RLProfile, encoder: LoadedEncoder, env: VecEnv, *, seed: int, freeze: bool,
              device: torch.device | str = "cpu", tensorboard_log: str | None = None) -> PPO:
    """SB3 PPO with the profile's hyperparameters; ``profile.rollout_steps`` are split over the envs."""
    net = list(profile.net_arch)
    policy_kwargs: dict[str, Any] = dict(
        features_extractor_class=EncoderExtractor,
        features_extractor_kwargs=dict(encoder=encoder, freeze=freeze, features_dim=profile.features_dim),
        net_arch=dict(pi=net, vf=net),
        normalize_images=False,  # the encoder's transform scales [0, 255] itself
        log_std_init=profile.log_std_init,
        optimizer_class=torch.optim.Adam,
        # SB3 sets eps=1e-5 only when optimizer_kwargs is None; keep it explicitly.
        optimizer_kwargs=dict(eps=1e-5, weight_decay=profile.weight_decay),
    )
    model = PPO("MultiInputPolicy", env, learning_rate=profile.learning_rate,
                n_steps=math.ceil(profile.rollout_steps / env.num_envs), batch_size=profile.batch_size,
                n_epochs=profile.n_epochs, gamma=profile.gamma, gae_lambda=profile.gae_lambda,
                clip_range=profile.clip_range, ent_coef=profile.ent_coef, vf_coef=profile.vf_coef,
                max_grad_norm=profile.max_grad_norm, policy_kwargs=policy_kwargs, tensorboard_log=tensorboard_log,
                seed=seed, device=device, verbose=0)
    extractor = model.policy.features_extractor
    assert isinstance(extractor, EncoderExtractor)
    extractor.restore_backbone()  # undo SB3's orthogonal init of the pretrained convolutions
    return model


def curve_point(steps: int, records: list[EpisodeRecord]) -> CurvePoint:
    n = max(len(records), 1)
    return (int(steps), sum(r.route_completion for r in records) / n, sum(r.success for r in records) / n)


class RouteEvalCallback(BaseCallback):
    """Every ``every`` env steps (checked at each rollout start, i.e. after an update) and once at the
    end, call ``evaluate()`` and hand the step count and the records to ``on_point``."""

    def __init__(self, evaluate: Callable[[], list[EpisodeRecord]], every: int,
                 on_point: Callable[[int, list[EpisodeRecord]], None], last_eval: int | None = None):
        super().__init__()
        self.evaluate = evaluate
        self.every = every
        self.on_point = on_point
        self.last_eval = last_eval  # env steps of the latest evaluation (None: none yet)

    def _due(self) -> bool:
        if self.last_eval is None:
            return True
        return self.num_timesteps >= (self.last_eval // self.every + 1) * self.every

    def _run(self) -> None:
        records = self.evaluate()
        _, rc, sr = curve_point(self.num_timesteps, records)
        self.logger.record("eval/route_completion", rc)
        self.logger.record("eval/success_rate", sr)
        self.last_eval = self.num_timesteps
        self.on_point(self.num_timesteps, records)

    def _on_rollout_start(self) -> None:
        if self._due():
            self._run()

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        if self.last_eval != self.num_timesteps:
            self._run()


@dataclass(frozen=True)
class TrainResult:
    curve: tuple[CurvePoint, ...]
    final_records: tuple[EpisodeRecord, ...]
    num_timesteps: int
    train_s: float  # [s] wall time of model.learn, evaluations included
    eval_s: float  # [s] of it spent evaluating
    renderer: str
    resumed_from: int | None  # env steps of the checkpoint resumed from


def _records_to_dicts(records: list[EpisodeRecord]) -> list[dict[str, Any]]:
    return [r.as_dict() for r in records]


def load_checkpoint(path: Path, encoder: LoadedEncoder, device: torch.device | str = "cpu") -> dict[str, Any]:
    """Read a checkpoint (``weights_only=True``) and check that ``encoder`` fits its policy."""
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except Exception as exc:  # a corrupt or foreign file: say which
        raise ConfigError(f"cannot read the PPO checkpoint {path}: {type(exc).__name__}: {exc}") from None
    meta = state.get("meta", {}) if isinstance(state, dict) else {}
    if "policy" not in state or "encoder_dim" not in meta:
        raise ConfigError(f"{path} is not an aco-bench PPO checkpoint (no policy / encoder_dim)")
    if int(meta["encoder_dim"]) != encoder.feature_dim:
        raise ConfigError(
            f"cannot resume {path}: its policy was trained on {meta['encoder_dim']}-d features of encoder "
            f"{meta.get('encoder')!r} ({meta.get('arch')}), but encoder {encoder.metadata.get('name')!r} "
            f"({encoder.metadata.get('arch')}) gives {encoder.feature_dim}-d features")
    return state


def train_ppo(profile: RLProfile, encoder: LoadedEncoder, *, seed: int, freeze: bool, total_steps: int, n_envs: int,
              out_dir: Path, device: torch.device | str = "cpu", resume: Path | None = None,
              on_point: Callable[[CurvePoint], None] | None = None, progress: bool = True) -> TrainResult:
    """Train one PPO policy to ``total_steps`` env steps, checkpointing into ``out_dir``.

    ``resume``: a checkpoint to continue from (default: ``out_dir/checkpoint.pt`` if present).
    ``on_point``: called with each curve point (a resumed run's earlier ones first; each new one after
    its checkpoint is written) — the results-store writer.
    """
    if total_steps <= 0:
        raise ConfigError(f"--steps must be positive, got {total_steps}")
    out_dir = Path(out_dir)
    ckpt = out_dir / CHECKPOINT
    resume = resume if resume is not None else (ckpt if ckpt.is_file() else None)
    state = load_checkpoint(resume, encoder, device) if resume is not None else None
    meta = {"encoder": encoder.metadata.get("name"), "arch": encoder.metadata.get("arch"),
            "weights_hash": encoder.metadata.get("weights_hash"), "encoder_dim": int(encoder.feature_dim),
            "freeze": bool(freeze), "profile": profile.name, "action": profile.action, "seed": int(seed)}
    venv = make_vec_env(profile.train_scenario, profile.camera, profile.train_density, profile.action, n_envs)
    eval_env = None
    try:
        eval_env = make_env(profile.eval_scenario, camera=profile.camera, density=profile.eval_density)
        model = build_ppo(profile, encoder, venv, seed=seed, freeze=freeze, device=device,
                          tensorboard_log=str(out_dir / "tb"))
        curve: list[CurvePoint] = []
        final: list[EpisodeRecord] = []
        resumed_from = None
        if state is not None:
            try:
                model.policy.load_state_dict(state["policy"])
                model.policy.optimizer.load_state_dict(state["optimizer"])
            except (RuntimeError, ValueError, KeyError) as exc:
                raise ConfigError(f"cannot resume {resume}: the saved policy does not fit this one: {exc}") from None
            model.num_timesteps = resumed_from = int(state["num_timesteps"])
            curve = [(int(s), float(rc), float(sr)) for s, rc, sr in state["curve"]]
            final = [EpisodeRecord(**r) for r in state["last_records"]]
            torch.set_rng_state(state["torch_rng"])
            venv.seed(seed + resumed_from)  # fresh episodes, not a replay of the first ones
            if on_point is not None:
                for p in curve:  # the store's copy was cleared when the run restarted
                    on_point(p)
        policy = SB3Policy(model, profile.action)
        eval_time = [0.0]

        # Replays (RUN_DIR/replays/RUN_KEY, as for IL): every evaluation drives the same routes with
        # the same seeds, so each one overwrites the last and the files left match the final episodes.
        replays = out_dir.parent.parent / "replays" / out_dir.name

        def evaluate() -> list[EpisodeRecord]:
            t0 = time.perf_counter()
            records = evaluate_suite(eval_env, policy, profile.eval_seed, profile.eval_routes, record_to=replays)
            eval_time[0] += time.perf_counter() - t0
            return records

        def point(steps: int, records: list[EpisodeRecord]) -> None:
            curve.append(curve_point(steps, records))
            final[:] = records
            _save(model, ckpt, steps, curve, records, meta)
            _save_policy(model, out_dir, steps, profile.keep_checkpoints)
            if on_point is not None:
                on_point(curve[-1])

        callback = RouteEvalCallback(evaluate, profile.eval_every, point,
                                     last_eval=curve[-1][0] if curve else None)
        remaining = total_steps - model.num_timesteps
        t0 = time.perf_counter()
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=callback, reset_num_timesteps=state is None,
                        tb_log_name="ppo", progress_bar=progress)
        train_s = time.perf_counter() - t0
        return TrainResult(tuple(curve), tuple(final), int(model.num_timesteps), train_s, eval_time[0],
                           eval_env.renderer_name, resumed_from)
    finally:
        venv.close()
        if eval_env is not None:
            eval_env.close()


def _save(model: PPO, path: Path, steps: int, curve: list[CurvePoint], records: list[EpisodeRecord],
          meta: dict[str, Any]) -> None:
    with atomic_path(path) as tmp:
        torch.save({"policy": model.policy.state_dict(), "optimizer": model.policy.optimizer.state_dict(),
                    "num_timesteps": int(steps), "curve": [list(p) for p in curve],
                    "last_records": _records_to_dicts(records), "torch_rng": torch.get_rng_state(), "meta": meta},
                   tmp)


def _save_policy(model: PPO, out_dir: Path, steps: int, keep: int) -> None:
    """The policy weights of this evaluation (``policy_<steps>.pt``); only the newest ``keep`` stay."""
    with atomic_path(out_dir / f"policy_{steps:09d}.pt") as tmp:
        torch.save(model.policy.state_dict(), tmp)
    if keep > 0:
        for old in sorted(out_dir.glob("policy_*.pt"))[:-keep]:
            old.unlink(missing_ok=True)
