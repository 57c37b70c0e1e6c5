"""``aco-bench pretrain``: frame corpus → optical flow → IDM → pseudo labels → ACO / MoCo / autoencoder.

Every stage's output is content-addressed under the run directory, so a repeated command reuses it:

- ``<cache_root>/frames/{corpus,labelled,probe}-<hash>/``: decoded frame pairs (memory maps);
- ``<run_root>/pretrain/idm-<hash>/``: the IDM (``idm.pt``), its report (flow vs RGB held-out L1), curves;
- ``<run_root>/pretrain/labels-<hash>/``: pseudo labels for the corpus and their error vs hidden truth;
- ``<run_root>/pretrain/<method>-<hash>/``: ``encoder.pt`` (torchvision key names, harness format),
  ``curves.json``, ``loss.png``, ``knn.png``, ``report.json``, ``config.json``, and ``manifest.json``
  (written last: it is what makes ``--encoder <method>`` find the run).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from tqdm.auto import tqdm

from aco_bench import __version__
from aco_bench.encoders.backbones import check_arch, resolve_device
from aco_bench.encoders.checkpoints import save_encoder_checkpoint
from aco_bench.encoders.pretrained import CHECKPOINT_NAME, MANIFEST_NAME, pretrain_root, write_manifest
from aco_bench.errors import AcoBenchError, ConfigError, UnknownNameError
from aco_bench.paths import cache_root
from aco_bench.pretrain.augment import AugmentConfig, augment, normalize, uint8_batch_to_float
from aco_bench.pretrain.autoencoder import ResNetAutoencoder
from aco_bench.pretrain.contrastive import ContrastiveConfig, ContrastiveModel, StepLosses, cosine_lr
from aco_bench.pretrain.corpus import DirCorpus, PairArrays, PairSource, Role, materialise, sim_source
from aco_bench.pretrain.flow import FlowEstimator
from aco_bench.pretrain.idm import (
    IDMConfig,
    flow_inputs,
    label_report,
    load_idm,
    pseudo_label,
    rgb_pair_input,
    save_idm,
    split_by_sequence,
    steer_to_label,
    train_idm,
)
from aco_bench.pretrain.monitor import KnnMonitor, save_curves_png, smooth, summary
from aco_bench.pretrain.profiles import Profile, get_profile
from aco_bench.pretrain.synthetic import SyntheticDrives
from aco_bench.utils.io import atomic_path, atomic_write_json, content_hash

Method = Literal["aco", "moco", "autoencoder"]
METHODS: tuple[str, ...] = ("aco", "moco", "autoencoder")
_RUN_FORMAT = 1


@dataclass(frozen=True)
class PretrainResult:
    directory: Path
    checkpoint: Path
    reused: bool
    report: dict[str, Any]


# --------------------------------------------------------------------------------------------------
# sources
# --------------------------------------------------------------------------------------------------


def make_pair_source(spec: str, role: Role, profile: Profile, seed: int) -> PairSource:
    """``synthetic`` | ``sim`` | a folder (corpus role only) → a pair source for ``role``."""
    drives, seconds = {
        "corpus": (profile.corpus_drives, profile.corpus_seconds),
        "labelled": (profile.labelled_drives, profile.labelled_seconds),
        "probe": (profile.probe_drives, profile.probe_seconds),
    }[role]
    if spec == "synthetic":
        return SyntheticDrives(role, drives, seconds, seed, profile.sample_hz, profile.pair_dt)
    if spec == "sim":
        return sim_source(role, n_drives=drives, seconds=seconds, seed=seed, sample_hz=profile.sample_hz, pair_dt=profile.pair_dt)
    if role != "corpus":
        raise ConfigError(f"the {role} set needs ground-truth steering: use synthetic or sim, not a folder ({spec})")
    if not Path(spec).expanduser().is_dir():
        raise ConfigError(f"--corpus {spec!r}: not 'synthetic', 'sim' or an existing folder of driving videos/images")
    return DirCorpus(spec, profile.sample_hz, profile.pair_dt, profile.image_fps)


def frames_cache(run_dir: str | os.PathLike[str] | None) -> Path:
    return cache_root(run_dir) / "frames"


def _flow_estimator(profile: Profile, device: torch.device) -> FlowEstimator:
    return FlowEstimator(profile.flow, profile.dis_preset, profile.raft_weights, device)


# --------------------------------------------------------------------------------------------------
# IDM and pseudo labels
# --------------------------------------------------------------------------------------------------


def _idm_key(profile: Profile, labelled: PairArrays, seed: int) -> str:
    fields = ["flow", "dis_preset", "raft_weights", "idm_arch", "idm_steps", "idm_batch", "idm_lr", "idm_weight_decay",
              "idm_val_fraction", "idm_rgb_baseline"]
    return content_hash({"format": _RUN_FORMAT, "labelled": labelled.key, "seed": seed, **{f: getattr(profile, f) for f in fields}})


def train_or_load_idm(profile: Profile, labelled: PairArrays, seed: int, device: torch.device, run_dir: Any, progress: bool = True) -> tuple[Path, dict[str, Any]]:
    """Train the flow IDM (and the RGB baseline) on the labelled set, or reuse it. Returns its folder and report."""
    out = pretrain_root(run_dir) / f"idm-{_idm_key(profile, labelled, seed)}"
    if (out / "idm.pt").is_file() and (out / "report.json").is_file():
        return out, json.loads((out / "report.json").read_text())
    assert labelled.steer is not None
    labels = steer_to_label(labelled.steer)
    cfg = IDMConfig(profile.idm_arch, profile.idm_steps, profile.idm_batch, profile.idm_lr, profile.idm_weight_decay,
                    profile.idm_val_fraction, seed)
    t0 = time.perf_counter()
    estimator = _flow_estimator(profile, device)
    flows = flow_inputs(labelled, estimator, progress, desc=f"optical flow ({profile.flow})")
    flow_s = time.perf_counter() - t0
    eval_every = max(1, profile.idm_steps // 5)
    res = train_idm(flows, labels, labelled.sequence, cfg, device, progress, desc="IDM (flow)", eval_every=eval_every)
    train_idx, val_idx = split_by_sequence(labelled.sequence, cfg.val_fraction, seed)
    report: dict[str, Any] = {
        "labelled_pairs": len(labelled), "train_pairs": int(len(train_idx)), "heldout_pairs": int(len(val_idx)),
        "flow_method": profile.flow if profile.flow != "dis" else f"dis-{profile.dis_preset}",
        "flow_frames_per_s": len(labelled) / max(flow_s, 1e-9), "arch": cfg.arch, "steps": cfg.steps,
        "batch": cfg.batch_size, "lr": cfg.lr, "weight_decay": cfg.weight_decay,
        "heldout_l1_flow": res.val_l1, "heldout_l1_constant": res.val_l1_constant,
        "curve_flow": res.val_curve, "units": "L1 on steering normalised to [0, 1]",
    }
    series = {"flow: train L1 (smoothed)": smooth(res.train_l1, 20), "flow: held-out L1": res.val_curve}
    if profile.idm_rgb_baseline:
        rgb = rgb_pair_input(np.asarray(labelled.frames), np.asarray(labelled.next_frames))
        res_rgb = train_idm(rgb, labels, labelled.sequence, cfg, device, progress, desc="IDM (RGB baseline)", eval_every=eval_every)
        report.update(heldout_l1_rgb=res_rgb.val_l1, curve_rgb=res_rgb.val_curve)
        series.update({"RGB: train L1 (smoothed)": smooth(res_rgb.train_l1, 20), "RGB: held-out L1": res_rgb.val_curve})
        del rgb
    save_idm(out / "idm.pt", res.model, {"image_size": list(labelled.frames.shape[1:3]), "flow": profile.flow,
                                         "dis_preset": profile.dis_preset, "labelled": labelled.key, "report": {
                                             k: v for k, v in report.items() if not k.startswith("curve")}})
    save_curves_png(out / "idm_l1.png", series, "inverse dynamics: L1 of normalised steering", ylabel="L1", logy=True)
    atomic_write_json(out / "report.json", report)
    return out, report


def pseudo_labels_for(corpus: PairArrays, idm_dir: Path, profile: Profile, device: torch.device, run_dir: Any, progress: bool = True) -> tuple[np.ndarray, dict[str, Any]]:
    """Pseudo labels in [0, 1] for every corpus frame (reused when present) and their error report."""
    out = pretrain_root(run_dir) / f"labels-{content_hash({'idm': idm_dir.name, 'corpus': corpus.key})}"
    if (out / "labels.npy").is_file() and (out / "report.json").is_file():
        return np.load(out / "labels.npy"), json.loads((out / "report.json").read_text())
    model, _ = load_idm(idm_dir / "idm.pt", device)
    labels = pseudo_label(model, corpus, _flow_estimator(profile, device), device, progress=progress)
    report: dict[str, Any] = {"n": len(labels), "idm": idm_dir.name, "label_mean": float(labels.mean()), "label_std": float(labels.std())}
    hidden = corpus.hidden_steer()
    if hidden is not None:
        report["vs_hidden_ground_truth"] = label_report(labels, steer_to_label(hidden))
    else:
        report["vs_hidden_ground_truth"] = None  # real videos: no ground truth
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "labels.npy") as tmp:
        np.save(tmp, labels)
    atomic_write_json(out / "report.json", report)
    return labels, report


# --------------------------------------------------------------------------------------------------
# training loops
# --------------------------------------------------------------------------------------------------


def knn_monitor_from(labelled: PairArrays, profile: Profile, seed: int, max_bank: int = 1500, max_query: int = 600) -> KnnMonitor:
    """kNN monitor on the labelled set's frames: bank = IDM-train drives, queries = held-out drives."""
    assert labelled.steer is not None
    train_idx, val_idx = split_by_sequence(labelled.sequence, profile.idm_val_fraction, seed)
    take = lambda idx, n: idx[np.linspace(0, len(idx) - 1, min(n, len(idx))).astype(int)]
    b, q = take(train_idx, max_bank), take(val_idx, max_query)
    labels = steer_to_label(labelled.steer)
    return KnnMonitor(np.asarray(labelled.frames[b]), labels[b], np.asarray(labelled.frames[q]), labels[q], profile.knn_k, profile.knn_t)


class ContrastiveTrainer:
    """The MoCo/ACO loop, split in its three parts so the benchmark can time them apart:
    :meth:`sample` (corpus → uint8 batch), :meth:`views` (two augmented, normalised views) and
    :meth:`step` (forward, loss, backward, SGD, cosine lr)."""

    def __init__(self, arch: str, profile: Profile, frames: np.ndarray, labels: np.ndarray | None, device: torch.device, seed: int) -> None:
        self.profile, self.frames, self.device = profile, frames, device
        self.labels = None if labels is None else torch.as_tensor(np.asarray(labels, np.float32))
        lambda_act = profile.lambda_act if labels is not None else 0.0
        self.cfg = ContrastiveConfig(profile.queue_size, profile.tau, profile.eps, profile.lambda_ins, lambda_act,
                                     profile.alpha, profile.proj_hidden, profile.proj_dim, profile.bn_splits)
        self.model = ContrastiveModel(arch, self.cfg, seed).to(device).train()
        self.opt = torch.optim.SGD(self.model.query_parameters(), lr=profile.lr, momentum=profile.momentum, weight_decay=profile.weight_decay)
        self.aug = AugmentConfig(crop_flip=profile.crop_flip)
        self.rng = np.random.default_rng([seed, 11])
        self.gen = torch.Generator().manual_seed(seed + 12)
        self.step_index = 0

    def sample(self) -> tuple[np.ndarray, torch.Tensor | None]:
        n = len(self.frames)
        idx = np.sort(self.rng.choice(n, size=self.profile.batch_size, replace=n < self.profile.batch_size))
        labels = None if self.labels is None else self.labels[idx].to(self.device)
        return np.asarray(self.frames[idx]), labels

    def views(self, batch: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        x = uint8_batch_to_float(batch, self.device)
        return normalize(augment(x, self.aug, self.gen)), normalize(augment(x, self.aug, self.gen))

    def step(self, im_q: torch.Tensor, im_k: torch.Tensor, labels: torch.Tensor | None) -> StepLosses:
        for group in self.opt.param_groups:
            group["lr"] = cosine_lr(self.profile.lr, self.step_index, self.profile.steps)
        out = self.model(im_q, im_k, labels, self.gen)
        self.opt.zero_grad(set_to_none=True)
        out.loss.backward()
        self.opt.step()
        self.step_index += 1
        return out

    def backbone(self) -> torch.nn.Module:
        return self.model.encoder_q

    def backbone_state_dict(self) -> dict[str, torch.Tensor]:
        return self.model.backbone_state_dict()


class AutoencoderTrainer:
    """Autoencoder loop with the same sample/step split (no augmentation)."""

    def __init__(self, arch: str, profile: Profile, frames: np.ndarray, device: torch.device, seed: int) -> None:
        self.profile, self.frames, self.device = profile, frames, device
        self.model = ResNetAutoencoder(arch, seed).to(device).train()
        self.opt = torch.optim.Adam(self.model.parameters(), lr=profile.ae_lr)
        self.rng = np.random.default_rng([seed, 11])
        self.step_index = 0

    def sample(self) -> tuple[np.ndarray, None]:
        n = len(self.frames)
        idx = np.sort(self.rng.choice(n, size=self.profile.ae_batch, replace=n < self.profile.ae_batch))
        return np.asarray(self.frames[idx]), None

    def views(self, batch: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        x = normalize(uint8_batch_to_float(batch, self.device))
        return x, x

    def step(self, im_q: torch.Tensor, im_k: torch.Tensor, labels: None) -> StepLosses:
        for group in self.opt.param_groups:
            group["lr"] = cosine_lr(self.profile.ae_lr, self.step_index, self.profile.ae_steps)
        loss = self.model.loss(im_q)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.step_index += 1
        return StepLosses(loss, math.nan, math.nan)

    def backbone(self) -> torch.nn.Module:
        return self.model.encoder

    def backbone_state_dict(self) -> dict[str, torch.Tensor]:
        return self.model.backbone_state_dict()


def _train(trainer: ContrastiveTrainer | AutoencoderTrainer, steps: int, monitor: KnnMonitor, every: int, device: torch.device, progress: bool, desc: str) -> dict[str, Any]:
    hist: dict[str, Any] = {"loss": [], "ins": [], "act": [], "knn": []}
    t0 = time.perf_counter()
    hist["knn"].append({"step": 0, **monitor.evaluate(trainer.backbone(), device)})
    bar = tqdm(range(steps), desc=desc, unit="step", disable=not progress)
    train_s = 0.0
    for i in bar:
        ts = time.perf_counter()
        batch, labels = trainer.sample()
        im_q, im_k = trainer.views(batch)
        out = trainer.step(im_q, im_k, labels)
        train_s += time.perf_counter() - ts
        hist["loss"].append(out.loss.item())
        hist["ins"].append(out.ins)
        hist["act"].append(out.act)
        bar.set_postfix(loss=f"{hist['loss'][-1]:.3f}")
        if (i + 1) % every == 0 or i + 1 == steps:
            hist["knn"].append({"step": i + 1, **monitor.evaluate(trainer.backbone(), device)})
            bar.set_postfix(loss=f"{hist['loss'][-1]:.3f}", knn_l1=f"{hist['knn'][-1]['knn_l1']:.4f}")
    hist["train_seconds"] = train_s
    hist["wall_seconds"] = time.perf_counter() - t0
    batch_size = trainer.profile.ae_batch if isinstance(trainer, AutoencoderTrainer) else trainer.profile.batch_size
    hist["images_per_s"] = steps * batch_size / max(train_s, 1e-9)
    return hist


# --------------------------------------------------------------------------------------------------
# the command
# --------------------------------------------------------------------------------------------------


def run_key(method: str, arch: str, profile: Profile, corpus: PairSource, labelled: PairSource, seed: int) -> str:
    return content_hash({"format": _RUN_FORMAT, "method": method, "arch": arch, "profile": profile.model_dump(),
                         "corpus": corpus.identity(), "labelled": labelled.identity(), "seed": seed})


def pretrain(
    method: str,
    *,
    profile: str | Profile = "quick",
    corpus: str = "sim",
    labelled: str = "sim",
    arch: str = "resnet34",
    device: str = "auto",
    seed: int = 0,
    run_dir: str | os.PathLike[str] | None = None,
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    force: bool = False,
) -> PretrainResult:
    """Pretrain ``method`` (aco | moco | autoencoder) end to end, or reuse an identical earlier run.

    ``corpus``: synthetic | sim | a folder of videos/images; ``labelled``: synthetic | sim (the IDM's
    labelled pairs, also used by the kNN monitor). Raises :class:`AcoBenchError` on bad input.
    """
    if method not in METHODS:
        raise UnknownNameError(f"unknown pretraining method {method!r}; known: {', '.join(METHODS)}")
    prof = profile if isinstance(profile, Profile) else get_profile(profile, overrides)
    check_arch(arch)
    dev = resolve_device(device)
    corpus_src = make_pair_source(corpus, "corpus", prof, seed)
    labelled_src = make_pair_source(labelled, "labelled", prof, seed)
    key = run_key(method, arch, prof, corpus_src, labelled_src, seed)
    out = pretrain_root(run_dir) / f"{method}-{key}"
    if not force and (out / MANIFEST_NAME).is_file() and (out / CHECKPOINT_NAME).is_file():
        report = json.loads((out / "report.json").read_text()) if (out / "report.json").is_file() else {}
        return PretrainResult(out, out / CHECKPOINT_NAME, True, report)

    t_start = time.perf_counter()
    lab = materialise(labelled_src, prof.size, frames_cache(run_dir), "labelled", progress)
    corp = materialise(corpus_src, prof.size, frames_cache(run_dir), "corpus", progress)
    if corp.steer is not None:  # defensive: the corpus never carries visible labels
        raise AcoBenchError("internal error: corpus arrays carry steering labels")
    report: dict[str, Any] = {
        "method": method, "arch": arch, "profile": prof.name, "seed": seed, "device": str(dev),
        "corpus": {"spec": corpus, "frames": len(corp), "source": corpus_src.identity()},
        "labelled": {"spec": labelled, "pairs": len(lab)}, "threads": torch.get_num_threads(),
    }
    labels = None
    if method == "aco":
        idm_dir, report["idm"] = train_or_load_idm(prof, lab, seed, dev, run_dir, progress)
        labels, report["pseudo_labels"] = pseudo_labels_for(corp, idm_dir, prof, dev, run_dir, progress)
        report["idm_dir"] = str(idm_dir)
    monitor = knn_monitor_from(lab, prof, seed)
    if method == "autoencoder":
        trainer: ContrastiveTrainer | AutoencoderTrainer = AutoencoderTrainer(arch, prof, corp.frames, dev, seed)
        steps = prof.ae_steps
    else:
        trainer = ContrastiveTrainer(arch, prof, corp.frames, labels, dev, seed)
        steps = prof.steps
        report["lambda_act"] = trainer.cfg.lambda_act
    hist = _train(trainer, steps, monitor, prof.monitor_every, dev, progress, desc=f"{method} pretraining")
    report["train"] = {
        "steps": steps, "images_per_s": hist["images_per_s"], "train_seconds": hist["train_seconds"],
        "loss": summary(hist["loss"]), "loss_ins": summary(hist["ins"]), "loss_act": summary(hist["act"]),
        "knn_first": hist["knn"][0], "knn_last": hist["knn"][-1],
    }
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "config.json", {"method": method, "arch": arch, "seed": seed, "corpus": corpus, "labelled": labelled,
                                            "profile": prof.model_dump(), "aco_bench_version": __version__})
    atomic_write_json(out / "curves.json", hist)
    series = {"total (smoothed)": smooth(hist["loss"], 10)}
    if method != "autoencoder":
        series["L_ins (smoothed)"] = smooth(hist["ins"], 10)
        if labels is not None:
            series["L_act (smoothed)"] = smooth(hist["act"], 10)
    save_curves_png(out / "loss.png", series, f"{method} pretraining loss ({prof.name}, {arch})")
    save_curves_png(out / "knn.png", {"kNN steering L1": [(k["step"], k["knn_l1"]) for k in hist["knn"]]},
                    f"{method}: kNN monitor on held-out labelled drives", ylabel="L1 (normalised steering)")
    meta = {"method": method, "profile": prof.name, "run_hash": key, "seed": seed, "steps": steps, "corpus": corpus,
            "aco_bench_version": __version__, "knn_last": hist["knn"][-1]}
    save_encoder_checkpoint(out / CHECKPOINT_NAME, trainer.backbone_state_dict(), arch, meta)
    report["wall_seconds"] = time.perf_counter() - t_start
    atomic_write_json(out / "report.json", report)
    write_manifest(out, method, arch, key, {"profile": prof.name, "corpus": corpus, "seed": seed})
    return PretrainResult(out, out / CHECKPOINT_NAME, False, report)
