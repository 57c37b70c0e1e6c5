"""Why a CILRS policy does (not) drive: its outputs against the expert's labels, per kind of frame.

``aco-bench probe cilrs RUN_KEY`` loads a finished (or interrupted) IL run's checkpoint and its
demonstration subset, splits the frames into

- ``standing start``: the first ``START_FRAMES`` frames of each episode (speed < ``STANDING_MPS``),
- ``standing, expert goes``: other standing frames where the expert gives throttle,
- ``standing, expert waits``: standing frames where it does not (red lights, leaders, yielding),
- ``moving``: everything else,

and reports, per group, the mean predicted and labelled (steer, throttle, brake), the policy's L1
error per component, and the L1 of the best constant (the group's label median) for scale. This is
how the validity runs in docs/BENCHMARKS.md found an untrained brake head (the inertia problem).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from aco_bench.demos.dataset import DemoDataset
from aco_bench.errors import ConfigError
from aco_bench.il.model import CILRS
from aco_bench.il.run import load_run_encoder
from aco_bench.results.store import ResultsStore

STANDING_MPS = 0.2  # [m/s]
START_FRAMES = 3
GROUPS = ("standing start", "standing, expert goes", "standing, expert waits", "moving")
COMPONENTS = ("steer", "throttle", "brake")


def frame_groups(dataset: DemoDataset) -> dict[str, np.ndarray]:
    """Flat dataset indices of each group in :data:`GROUPS`."""
    out: dict[str, list[np.ndarray]] = {g: [] for g in GROUPS}
    for k in range(len(dataset.episodes)):
        speed, action = dataset.episode_arrays(k, "speed", "action_clean")
        idx = np.arange(len(speed))
        standing = speed < STANDING_MPS
        start = standing & (idx < START_FRAMES)
        goes = standing & ~start & (action[:, 1] > 0.05)
        waits = standing & ~start & ~goes
        for g, sel in zip(GROUPS, (start, goes, waits, ~standing)):
            out[g].append(dataset.episode_start(k) + idx[sel])
    return {g: np.concatenate(v) if v else np.zeros(0, int) for g, v in out.items()}


@torch.no_grad()
def action_probe(model: CILRS, dataset: DemoDataset, per_group: int = 200, seed: int = 0,
                 batch_size: int = 64) -> dict[str, dict[str, Any]]:
    """Per group: ``frames`` (in the set), ``probed``, ``predicted`` / ``label`` means and ``l1`` /
    ``l1_constant`` per component, on up to ``per_group`` seeded random frames."""
    model.eval()
    rng = np.random.default_rng(seed)
    report: dict[str, dict[str, Any]] = {}
    for g, idx in frame_groups(dataset).items():
        chosen = np.sort(rng.permutation(idx)[:per_group]) if len(idx) else idx
        preds, labels = [], []
        for b in range(0, len(chosen), batch_size):
            items = [dataset[int(i)] for i in chosen[b:b + batch_size]]
            act, _ = model(torch.stack([it["image"] for it in items]), torch.stack([it["speed"] for it in items]),
                           torch.stack([it["command"] for it in items]))
            preds.append(act.numpy())
            labels.append(torch.stack([it["action"] for it in items]).numpy())
        entry: dict[str, Any] = {"frames": int(len(idx)), "probed": int(len(chosen))}
        if len(chosen):
            p, y = np.concatenate(preds), np.concatenate(labels)
            const = np.abs(y - np.median(y, axis=0)).mean(axis=0)
            for name, vals in (("predicted", p.mean(0)), ("label", y.mean(0)), ("l1", np.abs(p - y).mean(0)),
                               ("l1_constant", const)):
                entry[name] = {c: round(float(v), 4) for c, v in zip(COMPONENTS, vals)}
        report[g] = entry
    return report


def load_run_model(store: ResultsStore, run_key: str, run_dir: Path) -> tuple[CILRS, DemoDataset]:
    """The trained CILRS of an IL run (from ``run_dir/il/KEY/checkpoint.pt``) and its training set."""
    run = store.run(run_key)
    if run is None:
        raise ConfigError(f"no run {run_key!r} in {store.path}")
    if run["task"] != "il":
        raise ConfigError(f"run {run_key} is a {run['task']} run; the CILRS probe reads IL runs")
    cfg = json.loads(run["config"])
    ckpt = run_dir / "il" / run_key / "checkpoint.pt"
    if not ckpt.is_file():
        raise ConfigError(f"run {run_key} has no checkpoint at {ckpt}")
    encoder = load_run_encoder(cfg["encoder"], cfg["profile"]["arch"], int(cfg["seed"]), "cpu", run_dir)
    if encoder.metadata["weights_hash"] != cfg["encoder_hash"]:
        raise ConfigError(f"run {run_key} was trained from {cfg['encoder']} weights {cfg['encoder_hash']}, but "
                          f"{cfg['encoder']} now resolves to {encoder.metadata['weights_hash']} under {run_dir}")
    model = CILRS(encoder)
    model.load_state_dict(torch.load(ckpt, map_location="cpu", weights_only=True)["model"])
    dataset = DemoDataset(run_dir / "demos" / cfg["demos"], fraction=float(cfg["il_fraction"]), seed=0)
    return model, dataset


def format_probe(report: dict[str, dict[str, Any]]) -> str:
    """A markdown table of :func:`action_probe`'s report."""
    rows = ["| frames | in set | predicted steer / throttle / brake | label | L1 (constant) |",
            "| --- | --- | --- | --- | --- |"]
    for g, e in report.items():
        if not e["probed"]:
            rows.append(f"| {g} | 0 | — | — | — |")
            continue
        trip = lambda d: " / ".join(f"{d[c]:.3f}" for c in COMPONENTS)  # noqa: E731
        l1 = " / ".join(f"{e['l1'][c]:.3f} ({e['l1_constant'][c]:.3f})" for c in COMPONENTS)
        rows.append(f"| {g} | {e['frames']} | {trip(e['predicted'])} | {trip(e['label'])} | {l1} |")
    return "\n".join(rows)
