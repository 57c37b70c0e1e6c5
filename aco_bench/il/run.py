"""The main job: ``aco-bench run --encoder NAME --il-fraction F`` (the paper's Table 1, one cell).

Everything upstream that is missing is built and everything that exists is reused by content hash:
demonstrations, pretrained encoder weights (``aco``/``moco``/``autoencoder`` are pretrained with the
same profile), then one CILRS policy per seed is trained (resuming from its last epoch checkpoint),
evaluated on the test town under the test weathers, and stored in the results store.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import torch

from aco_bench import __version__
from aco_bench.demos.collect import DemoRequest, collect_demos
from aco_bench.demos.dataset import DemoDataset
from aco_bench.encoders.backbones import resolve_device
from aco_bench.encoders.registry import LoadedEncoder, load_encoder, parse_encoder_name
from aco_bench.errors import AcoBenchError, ConfigError
from aco_bench.evaluate.runner import EpisodeRecord, evaluate_suite
from aco_bench.evaluate.stats import SeedSummary, summarize_seeds
from aco_bench.il.model import CILRS, BrakeThreshold, CILRSPolicy
from aco_bench.il.profiles import ILProfile, eval_sets_for, get_il_profile
from aco_bench.il.train import TrainConfig, train_cilrs
from aco_bench.paths import run_root
from aco_bench.results.store import ResultsStore, default_store_path
from aco_bench.utils.io import content_hash
from aco_bench.envs import make_env

RECIPE = 3  # bump when training or evaluation changes what a run means
PRETRAINED_METHODS = ("aco", "moco", "autoencoder")


@dataclass(frozen=True)
class ILRunRequest:
    encoder: str
    il_fraction: float
    seeds: tuple[int, ...] = (0, 1, 2)
    profile: str = "quick"
    scenario: str | None = None  # demonstration scenario (default: the profile's)
    device: str = "auto"
    freeze: bool = False
    run_dir: str | os.PathLike[str] | None = None
    store: str | os.PathLike[str] | None = None
    progress: bool = True


@dataclass(frozen=True)
class ILRunResult:
    run_keys: tuple[str, ...]
    success: SeedSummary
    route_completion: SeedSummary
    per_seed: tuple[dict[str, Any], ...]
    reused: tuple[bool, ...]


def _validate(req: ILRunRequest) -> ILProfile:
    if not 0.0 < req.il_fraction <= 1.0:
        raise ConfigError(f"--il-fraction must be in (0, 1], got {req.il_fraction}")
    if not req.seeds:
        raise ConfigError("--seeds must name at least one seed")
    parse_encoder_name(req.encoder)  # unknown names fail here, listing the known ones
    return get_il_profile(req.profile)


class PretrainNeeds(Protocol):
    """What :func:`ensure_encoder_weights` reads of a downstream profile (IL or RL)."""

    arch: str
    pretrain_profile: str


def ensure_encoder_weights(encoder: str, profile: PretrainNeeds, device: str, run_dir, progress: bool) -> None:
    """Pretrain ``aco``/``moco``/``autoencoder`` with the profile's pretraining profile if missing."""
    entry, _, _ = parse_encoder_name(encoder)
    if entry.name not in PRETRAINED_METHODS:
        return
    from aco_bench.encoders.pretrained import find_pretrained

    try:
        find_pretrained(entry.name, profile.arch, run_dir)
        return
    except AcoBenchError:
        pass
    from aco_bench.pretrain.run import pretrain

    pretrain(entry.name, profile=profile.pretrain_profile, arch=profile.arch, device=device, run_dir=run_dir,
             progress=progress)


def run_il(req: ILRunRequest) -> ILRunResult:
    profile = _validate(req)
    device = resolve_device(req.device)
    run_dir = run_root(req.run_dir)
    scenario = req.scenario or profile.demo_scenario
    # Cheap checks first: the encoder must load (a missing or mismatched checkpoint fails here,
    # before minutes of demonstrations); pretrained methods are built first if missing.
    ensure_encoder_weights(req.encoder, profile, req.device, run_dir, req.progress)
    load_encoder(req.encoder, arch=profile.arch, device="cpu", run_dir=run_dir)
    t0 = time.perf_counter()
    demos = collect_demos(DemoRequest(scenario, episodes=profile.demo_episodes, camera=profile.camera),
                          run_dir=run_dir, progress=req.progress)
    t_demos = time.perf_counter() - t0
    store = ResultsStore(req.store or default_store_path(run_dir))
    keys, per_seed, reused = [], [], []
    for seed in req.seeds:
        key, rec, was_reused = _run_seed(req, profile, seed, device, run_dir, demos, store, t_demos)
        keys.append(key)
        per_seed.append(rec)
        reused.append(was_reused)
    return ILRunResult(tuple(keys), summarize_seeds([r["success_rate"] for r in per_seed]),
                       summarize_seeds([r["route_completion"] for r in per_seed]), tuple(per_seed), tuple(reused))


def _seed_metrics(episodes: list[dict[str, Any]] | list[EpisodeRecord]) -> dict[str, Any]:
    rows = [e if isinstance(e, dict) else e.as_dict() for e in episodes]
    n = max(len(rows), 1)
    return {"success_rate": sum(bool(r["success"]) for r in rows) / n,
            "route_completion": sum(float(r["route_completion"]) for r in rows) / n, "episodes": len(rows)}


def load_run_encoder(name: str, arch: str, seed: int, device: torch.device | str, run_dir: Path) -> LoadedEncoder:
    """The encoder one IL seed trains from; encoders with a ``seed`` option (``random``) get the run's seed."""
    entry, _, _ = parse_encoder_name(name)
    options = {"seed": seed} if "seed" in entry.options else {}
    return load_encoder(name, arch=arch, device=device, run_dir=run_dir, **options)


def _run_seed(req: ILRunRequest, profile: ILProfile, seed: int, device: torch.device, run_dir: Path,
              demos: Path, store: ResultsStore, t_demos: float) -> tuple[str, dict[str, Any], bool]:
    encoder = load_run_encoder(req.encoder, profile.arch, seed, device, run_dir)
    config = {"recipe": RECIPE, "task": "il", "encoder": req.encoder, "encoder_hash": encoder.metadata["weights_hash"],
              "il_fraction": req.il_fraction, "seed": seed, "profile": asdict(profile), "freeze": req.freeze,
              "demos": demos.name, "device_type": device.type}
    key = content_hash(config)
    old = store.run(key)
    if old is not None and old["status"] == "finished":
        return key, _seed_metrics(store.episodes(key)), True
    store.start_run(key, task="il", encoder=req.encoder, seed=seed, profile=profile.name, freeze=req.freeze,
                    config=config, il_fraction=req.il_fraction, scenario=req.scenario or profile.demo_scenario,
                    encoder_hash=encoder.metadata["weights_hash"], code_version=__version__, device=str(device))
    try:
        torch.manual_seed(seed)
        model = CILRS(encoder)
        if req.freeze:
            model.freeze_backbone()
        dataset = DemoDataset(demos, fraction=req.il_fraction, seed=0)
        model.init_output_bias(dataset.label_means())  # before any resume: a checkpoint overrides it
        cfg = TrainConfig(train_samples=profile.samples(len(dataset)), batch_size=profile.batch_size,
                          lr=profile.lr, weight_decay=profile.weight_decay, seed=seed, head_lr=profile.head_lr)
        ckpt = run_dir / "il" / key / "checkpoint.pt"
        train_stats = train_cilrs(model, dataset, cfg, ckpt, device, progress=req.progress)
        dataset.close()
        t1 = time.perf_counter()
        records: list[EpisodeRecord] = []
        policy: CILRSPolicy | BrakeThreshold = CILRSPolicy(model, device)
        if profile.brake_threshold > 0:  # a named output rule, stored with the profile in the run's config
            policy = BrakeThreshold(policy, profile.brake_threshold)
        renderer = None
        for es in eval_sets_for(profile, req.scenario or profile.demo_scenario):
            env = make_env(es.scenario, camera=profile.camera, density=es.density)
            try:
                renderer = env.renderer_name
                records += evaluate_suite(env, policy, seed, es.routes, record_to=run_dir / "replays" / key)
            finally:
                env.close()
        timings = {"demos_s": t_demos, "train_s": train_stats["train_s"], "eval_s": time.perf_counter() - t1,
                   "train_samples_per_s": train_stats["train_samples_per_s"],
                   "data_fraction": dataset.transition_fraction, "train_samples": cfg.train_samples}
        store.finish_run(key, records, renderer=renderer, timings=timings)
    except KeyboardInterrupt:
        store.mark(key, "interrupted", "stopped by the user (Ctrl-C); the same command resumes from the last epoch")
        raise
    except Exception as exc:
        store.mark(key, "failed", f"{type(exc).__name__}: {exc}")
        raise
    return key, _seed_metrics(records), False


def format_row(req: ILRunRequest, result: ILRunResult) -> str:
    """The paper's Table 1 row for this cell (success and route completion in %)."""
    threshold = get_il_profile(req.profile).brake_threshold
    return ("| encoder | IL fraction | seeds | success rate % (mean ± std [95% CI]) | route completion % |\n"
            "| --- | --- | --- | --- | --- |\n"
            f"| {req.encoder}{' (frozen)' if req.freeze else ''} | {req.il_fraction:g} | {len(req.seeds)} | "
            f"{result.success.fmt(100)} | {result.route_completion.fmt(100)} |"
            + (f"\n(policy output rule: brake < {threshold:g} → 0)" if threshold > 0 else ""))
