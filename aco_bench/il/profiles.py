"""IL profiles: what ``aco-bench run --task il --profile NAME`` runs.

Designed for the machine they target, not just shrunk (measured: ResNet-34 trains at ~25 img/s at
88×200 on 2 CPU cores, a camera episode drives at ~100 env steps/s):

- ``smoke`` (tests, < 5 min on 2 cores): resnet18 at 48×96, 2 demonstration episodes of the
  straight suite, 2 epochs, 2 evaluation routes of the test town's straight suite.
- ``quick`` (default on a CPU, one encoder × one fraction × 3 seeds < 60 min on 2 cores, pretraining
  excluded): resnet34 at 64×128 (the quick pretraining's frame size; 2.1× fewer pixels than
  88×200, so 2.1× more images in the same time), 12 episodes (~10K transitions) of town01 with
  regular traffic under the 4 training weathers, a fixed budget of 24,000 training images per run
  whatever the fraction (so 10 % trains more epochs on less data, as in the paper), in batches of
  32 (750 Adam steps; batch 64 was 8 % faster per image but 375 steps left the heads untrained:
  docs/BENCHMARKS.md, validity), the paper's lr 1e-4 throughout, evaluation on
  10 routes of the test town (5 one-turn, 5 navigation with regular traffic) under the 2 test
  weathers.
- ``paper`` (GPU): the paper's 50 episodes ≈ 40K transitions, 100 epochs, batch 128, all 25 routes
  of the four CoRL2017 suites in the test town.

The evaluation sets above are for town demonstrations. When ``--scenario`` names a scenario of
another family (e.g. ``highway:intersection``), :func:`eval_sets_for` evaluates on that scenario's
held-out twin (``spec.test_scenario``, e.g. ``highway:intersection-test``) on as many routes as the
profile's town evaluation has episodes (capped at the twin's suite size): a policy is never driven
in a world it was not trained for.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from aco_bench.errors import UnknownNameError
from aco_bench.world.camera import CameraConfig


@dataclass(frozen=True)
class EvalSet:
    """Routes ``routes`` (indices) of ``scenario`` with traffic ``density`` (None: the scenario's)."""

    scenario: str
    routes: tuple[int, ...]
    density: str | None = None


@dataclass(frozen=True)
class ILProfile:
    name: str
    arch: str
    camera: CameraConfig
    demo_scenario: str
    demo_episodes: int
    train_samples: int | None  # fixed image budget per run; None: ``epochs`` over the data
    epochs: int | None
    batch_size: int
    eval_sets: tuple[EvalSet, ...]
    pretrain_profile: str  # the encoder pretraining profile used when weights are missing
    lr: float = 1e-4
    weight_decay: float = 1e-4
    head_lr: float | None = None  # the fresh heads' Adam lr (None: lr, as in the paper)
    brake_threshold: float = 0.0  # evaluation: brake below this → 0 (il.model.BrakeThreshold); 0 = off
    extra: dict = field(default_factory=dict)

    def samples(self, dataset_len: int) -> int:
        return self.train_samples if self.train_samples is not None else int(self.epochs or 1) * dataset_len


_ALL = tuple(range(25))

PROFILES: dict[str, ILProfile] = {
    "smoke": ILProfile(
        name="smoke", arch="resnet18", camera=CameraConfig(width=96, height=48),
        demo_scenario="town01-straight", demo_episodes=2, train_samples=None, epochs=2, batch_size=32,
        eval_sets=(EvalSet("town02-straight", (0, 1)),), pretrain_profile="smoke"),
    "quick": ILProfile(
        name="quick", arch="resnet34", camera=CameraConfig(width=128, height=64),
        demo_scenario="town01-navigation-dynamic", demo_episodes=12, train_samples=24000, epochs=None,
        batch_size=32,
        eval_sets=(EvalSet("town02-one-turn", (0, 1, 2, 3, 4), "regular"),
                   EvalSet("town02-navigation-dynamic", (0, 1, 2, 3, 4))),
        pretrain_profile="quick"),
    "paper": ILProfile(
        name="paper", arch="resnet34", camera=CameraConfig(),
        demo_scenario="town01-navigation-dynamic", demo_episodes=50, train_samples=None, epochs=100,
        batch_size=128,
        eval_sets=(EvalSet("town02-straight", _ALL), EvalSet("town02-one-turn", _ALL),
                   EvalSet("town02-navigation", _ALL), EvalSet("town02-navigation-dynamic", _ALL)),
        pretrain_profile="paper"),
}


def eval_sets_for(profile: ILProfile, demo_scenario: str) -> tuple[EvalSet, ...]:
    """The evaluation sets of ``profile`` for demonstrations from ``demo_scenario`` (see the module
    docstring): the profile's own for town scenarios, the family's held-out twin otherwise."""
    from aco_bench.world.scenario import load_scenario

    scen = load_scenario(demo_scenario)
    if scen.spec.family == "town":
        return profile.eval_sets
    test = load_scenario(scen.spec.test_scenario)
    episodes = min(sum(len(es.routes) for es in profile.eval_sets), len(test.routes()))
    return (EvalSet(test.name, tuple(range(episodes))),)


def get_il_profile(name: str) -> ILProfile:
    if name not in PROFILES:
        raise UnknownNameError(f"unknown profile '{name}'; known profiles: {', '.join(PROFILES)}")
    return PROFILES[name]
