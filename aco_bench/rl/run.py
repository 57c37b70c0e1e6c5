"""The RL job: ``aco-bench run --task rl --encoder NAME [--freeze]`` (the paper's Fig. 5, one curve).

For each seed: load the encoder (``aco``/``moco``/``autoencoder`` are pretrained first if missing),
train PPO (resuming from the run's checkpoint), write each evaluation's curve point to the results
store as it comes and, at the end, the final evaluation's episodes with the ``finished`` status.
Runs are keyed by a content hash of everything that produced them, so an identical command reuses
finished seeds. Then route completion vs env steps is plotted for every encoder in the store.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch

from aco_bench import __version__
from aco_bench.encoders.backbones import resolve_device
from aco_bench.encoders.registry import load_encoder, parse_encoder_name
from aco_bench.errors import ConfigError
from aco_bench.evaluate.stats import SeedSummary, summarize_seeds
from aco_bench.il.run import ensure_encoder_weights
from aco_bench.paths import run_root
from aco_bench.results.store import ResultsStore, default_store_path
from aco_bench.rl.envs import cap_envs
from aco_bench.rl.profiles import RLProfile, get_rl_profile
from aco_bench.rl.train import train_ppo
from aco_bench.utils.io import atomic_path, content_hash

RECIPE = 1  # bump when training or evaluation changes what a run means


@dataclass(frozen=True)
class RLRunRequest:
    encoder: str
    seeds: tuple[int, ...] = (0, 1, 2)
    profile: str = "quick"
    steps: int | None = None  # [env steps] default: the profile's
    n_envs: int | None = None  # default: the profile's (capped at the CPU count)
    freeze: bool = False
    device: str = "auto"
    run_dir: str | os.PathLike[str] | None = None
    store: str | os.PathLike[str] | None = None
    resume: str | os.PathLike[str] | None = None  # a checkpoint to continue from (one seed only)
    progress: bool = True


@dataclass(frozen=True)
class RLRunResult:
    run_keys: tuple[str, ...]
    route_completion: SeedSummary  # of the final evaluation, over seeds
    success: SeedSummary
    per_seed: tuple[dict[str, Any], ...]
    reused: tuple[bool, ...]
    n_envs: int
    steps: int
    plot: Path | None


def validate(req: RLRunRequest) -> tuple[RLProfile, int, int]:
    """(profile, total steps, environments) for ``req``; raises ConfigError on bad input."""
    profile = get_rl_profile(req.profile)
    steps = profile.total_steps if req.steps is None else int(req.steps)
    if steps <= 0:
        raise ConfigError(f"--steps must be positive, got {steps}")
    if not req.seeds:
        raise ConfigError("--seeds must name at least one seed")
    if req.resume is not None:
        if len(req.seeds) != 1:
            raise ConfigError("--resume continues one run: give one seed with --seeds")
        if not Path(req.resume).is_file():
            raise ConfigError(f"--resume: no checkpoint at {req.resume}")
    n_envs = cap_envs(profile.n_envs if req.n_envs is None else int(req.n_envs))
    parse_encoder_name(req.encoder)  # unknown names fail here, listing the known ones
    return profile, steps, n_envs


def run_rl(req: RLRunRequest) -> RLRunResult:
    profile, steps, n_envs = validate(req)
    device = resolve_device(req.device)
    run_dir = run_root(req.run_dir)
    ensure_encoder_weights(req.encoder, profile, req.device, run_dir, req.progress)
    store = ResultsStore(req.store or default_store_path(run_dir))
    keys, per_seed, reused = [], [], []
    for seed in req.seeds:
        key, rec, was_reused = _run_seed(req, profile, seed, steps, n_envs, device, run_dir, store)
        keys.append(key)
        per_seed.append(rec)
        reused.append(was_reused)
    plot = plot_curves(store, profile.name, run_dir / "reports" / f"rl_curves_{profile.name}.png")
    return RLRunResult(tuple(keys), summarize_seeds([r["route_completion"] for r in per_seed]),
                       summarize_seeds([r["success_rate"] for r in per_seed]), tuple(per_seed), tuple(reused),
                       n_envs, steps, plot)


def _metrics(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    n = max(len(episodes), 1)
    return {"route_completion": sum(float(e["route_completion"]) for e in episodes) / n,
            "success_rate": sum(bool(e["success"]) for e in episodes) / n, "episodes": len(episodes)}


def _run_seed(req: RLRunRequest, profile: RLProfile, seed: int, steps: int, n_envs: int, device: torch.device,
              run_dir: Path, store: ResultsStore) -> tuple[str, dict[str, Any], bool]:
    entry, _, _ = parse_encoder_name(req.encoder)
    options = {"seed": seed} if "seed" in entry.options else {}
    encoder = load_encoder(req.encoder, arch=profile.arch, device=device, run_dir=run_dir, **options)
    config = {"recipe": RECIPE, "task": "rl", "encoder": req.encoder, "encoder_hash": encoder.metadata["weights_hash"],
              "seed": seed, "profile": asdict(profile), "freeze": req.freeze, "steps": steps, "n_envs": n_envs,
              "device_type": device.type}
    key = content_hash(config)
    old = store.run(key)
    if old is not None and old["status"] == "finished" and req.resume is None:
        return key, {**_metrics(store.episodes(key)), "curve": store.curves(key)}, True
    store.start_run(key, task="rl", encoder=req.encoder, seed=seed, profile=profile.name, freeze=req.freeze,
                    config=config, scenario=profile.train_scenario, encoder_hash=encoder.metadata["weights_hash"],
                    code_version=__version__, device=str(device))
    out_dir = run_dir / "rl" / key
    try:
        torch.manual_seed(seed)
        result = train_ppo(profile, encoder, seed=seed, freeze=req.freeze, total_steps=steps, n_envs=n_envs,
                           out_dir=out_dir, device=device, resume=Path(req.resume) if req.resume else None,
                           on_point=lambda p: store.add_curve_points(key, [p]), progress=req.progress)
        timings = {"train_s": result.train_s, "eval_s": result.eval_s,
                   "ppo_steps_per_s": (result.num_timesteps - (result.resumed_from or 0))
                   / max(result.train_s - result.eval_s, 1e-9), "env_steps": result.num_timesteps,
                   "resumed_from": result.resumed_from}
        store.finish_run(key, result.final_records, renderer=result.renderer, timings=timings, curves=result.curve)
    except KeyboardInterrupt:
        store.mark(key, "interrupted", "stopped by the user (Ctrl-C); the same command resumes from the last "
                                       "evaluation checkpoint")
        raise
    except Exception as exc:
        store.mark(key, "failed", f"{type(exc).__name__}: {exc}")
        raise
    episodes = [r.as_dict() for r in result.final_records]
    return key, {**_metrics(episodes), "curve": store.curves(key)}, False


def plot_curves(store: ResultsStore, profile: str, path: Path) -> Path | None:
    """PNG of route completion vs env steps for every finished RL run of ``profile`` in the store:
    one line per encoder (``(frozen)`` marked), the mean over seeds with a ±1 std band (drawn by
    the report's :func:`~aco_bench.report.plots.curves_png`, so both figures look the same)."""
    from aco_bench.report.plots import curves_png

    groups: dict[str, list[dict[int, float]]] = {}
    for r in store.runs(task="rl", status="finished", profile=profile):
        label = r["encoder"] + (" (frozen)" if r["freeze"] else "")
        points = {int(c["env_steps"]): float(c["route_completion"]) for c in store.curves(r["run_key"])}
        if points:
            groups.setdefault(label, []).append(points)
    if not groups:
        return None
    png = curves_png(groups, f"PPO, profile {profile}: mean ± std over seeds")
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(png)
    return path


def format_row(req: RLRunRequest, result: RLRunResult) -> str:
    """Final route completion and success over seeds (in %), as one table row."""
    return ("| encoder | steps | seeds | final route completion % (mean ± std [95% CI]) | success rate % |\n"
            "| --- | --- | --- | --- | --- |\n"
            f"| {req.encoder}{' (frozen)' if req.freeze else ''} | {result.steps} | {len(req.seeds)} | "
            f"{result.route_completion.fmt(100)} | {result.success.fmt(100)} |")
