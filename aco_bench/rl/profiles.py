"""RL profiles: what ``aco-bench run --task rl --profile NAME`` runs.

The ``paper`` profile carries the ACO paper's PPO hyperparameters (lr 3e-4, weight decay 1e-5,
6 epochs per update, GAE λ 0.95, batch 1024 = one rollout of ``rollout_steps`` env steps summed
over the environments, minibatch 256, clip 0.2); SB3's optimizer is Adam, so "weight decay" is
Adam's L2 term (``torch.optim.Adam(weight_decay=1e-5)``), not AdamW. Values the paper does not
give (γ, entropy and value coefficients, the initial action std, total steps, network widths) are
SB3's defaults or our choice, named here.

- ``smoke`` (tests, well under 2 min on 2 cores): resnet18 at 48×96, the training town's straight
  suite without traffic, 256 env steps in rollouts of 128, 2 epochs, 1 environment, one short
  evaluation route every 128 steps.
- ``quick`` (CPU): resnet18 at 48×96 in the training town with regular traffic (NoCrash), the
  paper's update (6 epochs, minibatch 256) on rollouts of 512 steps, 20,480 steps, 2 evaluation
  routes every 4,096 steps.
- ``paper`` (GPU): resnet34 at 88×200, the paper's hyperparameters, 1M steps, 5 evaluation routes
  every 20,480 steps.

Actions: the policy outputs ``(steer, accel)`` in [-1, 1]²; :mod:`aco_bench.rl.actions` maps accel
> 0 to throttle and < 0 to brake (named, configured and recorded in every run's config).
"""

from __future__ import annotations

from dataclasses import dataclass

from aco_bench.errors import UnknownNameError
from aco_bench.world.camera import CameraConfig


@dataclass(frozen=True)
class RLProfile:
    """Everything one PPO run depends on besides the encoder, the seed and ``--freeze``."""

    name: str
    arch: str  # backbone: resnet18 | resnet34 | resnet50
    camera: CameraConfig
    train_scenario: str
    train_density: str | None  # None: the scenario's own
    total_steps: int  # [env steps] summed over environments (``--steps`` overrides)
    n_envs: int  # default ``--envs``
    rollout_steps: int  # [env steps] per update, over all environments (the paper's "batch")
    batch_size: int  # minibatch
    n_epochs: int
    eval_every: int  # [env steps] between evaluations (rounded up to a rollout boundary)
    eval_scenario: str
    eval_routes: tuple[int, ...]
    eval_density: str | None = None
    eval_seed: int = 0  # fixed: every training seed and every curve point drives the same episodes
    learning_rate: float = 3e-4
    weight_decay: float = 1e-5
    gamma: float = 0.99  # SB3 default (not given by the paper)
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0  # SB3 default
    vf_coef: float = 0.5  # SB3 default
    max_grad_norm: float = 0.5  # SB3 default
    log_std_init: float = -0.5  # initial action std ≈ 0.61 (SB3's 1.0 swerves off the route at once)
    features_dim: int = 256  # width of the join layer after [encoder features, speed, command]
    net_arch: tuple[int, ...] = (256,)  # hidden layers of each of the policy and value heads
    action: str = "accel_steer"  # see aco_bench.rl.actions
    pretrain_profile: str = "smoke"  # the encoder pretraining profile used when weights are missing
    keep_checkpoints: int = 3  # per-evaluation policy files kept (the resumable checkpoint always is)


PROFILES: dict[str, RLProfile] = {
    "smoke": RLProfile(
        name="smoke", arch="resnet18", camera=CameraConfig(width=96, height=48),
        train_scenario="town01-straight", train_density="empty", total_steps=256, n_envs=1, rollout_steps=128,
        batch_size=64, n_epochs=2, eval_every=128, eval_scenario="town01-straight", eval_routes=(15,),
        eval_density="empty", features_dim=128, net_arch=(64,), pretrain_profile="smoke"),
    "quick": RLProfile(
        name="quick", arch="resnet18", camera=CameraConfig(width=96, height=48),
        train_scenario="town01-nocrash-regular", train_density=None, total_steps=20_480, n_envs=2,
        rollout_steps=512, batch_size=256, n_epochs=6, eval_every=4096, eval_scenario="town01-nocrash-regular",
        eval_routes=(2, 1), pretrain_profile="quick"),
    "paper": RLProfile(
        name="paper", arch="resnet34", camera=CameraConfig(),
        train_scenario="town01-nocrash-regular", train_density=None, total_steps=1_000_000, n_envs=8,
        rollout_steps=1024, batch_size=256, n_epochs=6, eval_every=20_480, eval_scenario="town01-nocrash-regular",
        eval_routes=(0, 1, 2, 3, 4), pretrain_profile="paper"),
}


def get_rl_profile(name: str) -> RLProfile:
    if name not in PROFILES:
        raise UnknownNameError(f"unknown profile '{name}'; known profiles: {', '.join(PROFILES)}")
    return PROFILES[name]
