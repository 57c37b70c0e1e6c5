"""Pretraining profiles: validated settings with units, and ``--set KEY=VALUE`` overrides.

- ``smoke``: tiny, for tests (seconds).
- ``quick``: what a 2-core CPU finishes in well under an hour (ResNet-34 at 64×128).
- ``paper``: the paper's hyperparameters (batch 256, queue 40,960, α 0.999, 180×320 frames), for a GPU.
"""

from __future__ import annotations

from typing import Any, Literal, Mapping

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from aco_bench.errors import ConfigError, UnknownNameError


class Profile(BaseModel):
    """Every pretraining setting (units in the descriptions)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = Field(description="profile name (recorded in the run)")
    # frames
    image_height: int = Field(ge=32, description="frame height [px]")
    image_width: int = Field(ge=32, description="frame width [px]")
    sample_hz: float = Field(1.0, gt=0, description="corpus sampling rate [Hz] (paper: 1 fps)")
    pair_dt: float = Field(0.1, gt=0, description="time from a frame to its flow partner [s] (10 Hz)")
    image_fps: float = Field(10.0, gt=0, description="frame rate assumed for image-folder corpora [Hz]")
    corpus_drives: int = Field(ge=1, description="synthetic/sim corpus: number of drives (towns × weathers)")
    corpus_seconds: float = Field(gt=0, description="synthetic/sim corpus: length of each drive [s]")
    labelled_drives: int = Field(ge=2, description="IDM labelled set: number of drives")
    labelled_seconds: float = Field(gt=0, description="IDM labelled set: length of each drive [s] (10 Hz pairs)")
    # optical flow + inverse dynamics
    flow: Literal["dis", "farneback", "raft"] = Field("dis", description="optical-flow method")
    dis_preset: Literal["ultrafast", "fast", "medium"] = Field("medium", description="DIS preset")
    raft_weights: str | None = Field(None, description="torchvision RAFT weights file (flow=raft only)")
    idm_arch: Literal["resnet18", "resnet34", "resnet50"] = Field("resnet34", description="IDM backbone")
    idm_steps: int = Field(ge=1, description="IDM optimiser steps")
    idm_batch: int = Field(ge=2, description="IDM batch size")
    idm_lr: float = Field(3e-4, gt=0, description="IDM Adam learning rate")
    idm_weight_decay: float = Field(1e-4, ge=0, description="IDM Adam weight decay")
    idm_val_fraction: float = Field(0.2, gt=0, lt=1, description="share of labelled drives held out")
    idm_rgb_baseline: bool = Field(True, description="also train the two-stacked-RGB-frames IDM, for the report")
    # contrastive (ACO / MoCo)
    steps: int = Field(ge=1, description="contrastive optimiser steps")
    batch_size: int = Field(ge=2, description="contrastive batch size")
    lr: float = Field(0.03, gt=0, description="SGD learning rate (cosine schedule to 0)")
    momentum: float = Field(0.9, ge=0, lt=1, description="SGD momentum")
    weight_decay: float = Field(1e-4, ge=0, description="SGD weight decay")
    queue_size: int = Field(ge=2, description="key queue length K")
    tau: float = Field(0.07, gt=0, description="softmax temperature τ")
    eps: float = Field(0.05, gt=0, description="ACP positive threshold ε on labels in [0, 1]")
    lambda_ins: float = Field(1.0, ge=0, description="weight of the instance loss")
    lambda_act: float = Field(1.0, ge=0, description="weight of the action loss (moco: forced to 0)")
    alpha: float = Field(0.999, ge=0, lt=1, description="key-encoder momentum α")
    proj_hidden: int = Field(128, ge=1, description="projector hidden width")
    proj_dim: int = Field(128, ge=1, description="projector output width")
    bn_splits: int = Field(1, ge=1, description="split batch-norm groups (single-device shuffle-BN)")
    crop_flip: bool = Field(False, description="add random-resized crop + horizontal flip (ablation)")
    # autoencoder
    ae_steps: int = Field(ge=1, description="autoencoder optimiser steps")
    ae_batch: int = Field(ge=2, description="autoencoder batch size")
    ae_lr: float = Field(1e-3, gt=0, description="autoencoder Adam learning rate")
    # monitoring
    monitor_every: int = Field(ge=1, description="kNN monitor period [steps]")
    knn_k: int = Field(200, ge=1, description="kNN monitor neighbours")
    knn_t: float = Field(0.1, gt=0, description="kNN monitor temperature")
    probe_drives: int = Field(4, ge=1, description="held-out drives for the t-SNE probe")
    probe_seconds: float = Field(30.0, gt=0, description="length of each probe drive [s]")

    @model_validator(mode="after")
    def _consistent(self) -> "Profile":
        if self.batch_size > self.queue_size:
            raise ValueError(f"batch_size {self.batch_size} must not exceed queue_size {self.queue_size}")
        if self.batch_size % self.bn_splits:
            raise ValueError(f"batch_size {self.batch_size} must be divisible by bn_splits {self.bn_splits}")
        if self.flow == "raft" and not self.raft_weights:
            raise ValueError("flow=raft needs raft_weights=PATH (torchvision RAFT state dict)")
        return self

    @property
    def size(self) -> tuple[int, int]:
        """(height, width) [px]."""
        return (self.image_height, self.image_width)


PROFILES: Mapping[str, dict[str, Any]] = {
    "smoke": dict(
        name="smoke", image_height=32, image_width=64, corpus_drives=3, corpus_seconds=12, labelled_drives=3,
        labelled_seconds=6, idm_arch="resnet18", idm_steps=15, idm_batch=16, steps=6, batch_size=8, queue_size=32,
        alpha=0.99, bn_splits=2, ae_steps=6, ae_batch=8, monitor_every=3, knn_k=20, probe_drives=2, probe_seconds=6,
    ),
    "quick": dict(
        name="quick", image_height=64, image_width=128, corpus_drives=40, corpus_seconds=60, labelled_drives=10,
        labelled_seconds=30, idm_arch="resnet34", idm_steps=150, idm_batch=32, steps=200, batch_size=64,
        queue_size=4096, alpha=0.99, bn_splits=4, ae_steps=200, ae_batch=64, monitor_every=50, knn_k=50,
        probe_drives=6, probe_seconds=30,
    ),
    "paper": dict(
        name="paper", image_height=180, image_width=320, corpus_drives=200, corpus_seconds=600, labelled_drives=200,
        labelled_seconds=60, idm_arch="resnet34", idm_steps=20000, idm_batch=128, steps=100000, batch_size=256,
        queue_size=40960, alpha=0.999, bn_splits=8, ae_steps=100000, ae_batch=256, monitor_every=5000, knn_k=200,
        probe_drives=20, probe_seconds=60,
    ),
}


def parse_overrides(items: list[str] | None) -> dict[str, str]:
    """``['steps=10', 'crop_flip=true']`` → ``{'steps': '10', 'crop_flip': 'true'}`` (validated later)."""
    out: dict[str, str] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def get_profile(name: str, overrides: Mapping[str, Any] | None = None) -> Profile:
    """The named profile with ``overrides`` applied and validated (unknown keys are an error)."""
    if name not in PROFILES:
        raise UnknownNameError(f"unknown profile {name!r}; known: {', '.join(PROFILES)}")
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(Profile.model_fields))
    if unknown:
        raise ConfigError(f"unknown setting(s) {', '.join(unknown)}; known: {', '.join(Profile.model_fields)}")
    values = {**PROFILES[name], **{k: (None if v in ("None", "none", "null") else v) for k, v in overrides.items()}}
    try:
        return Profile.model_validate(values)
    except ValidationError as exc:
        msgs = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'profile'}: {e['msg']}" for e in exc.errors())
        raise ConfigError(f"profile {name!r}: {msgs}") from None
