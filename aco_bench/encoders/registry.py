"""The encoder registry: every initialisation the benchmark compares, loadable by one name.

Names: ``random``, ``imagenet``, ``autoencoder``, ``moco``, ``aco``, ``checkpoint:PATH``, and the
``-bn`` variant of each (``aco-bn``, ``checkpoint-bn:PATH``, ...) that puts a ``BatchNorm1d`` on the
backbone output. :func:`load_encoder` returns a :class:`LoadedEncoder`, the one loading contract
that CILRS and the PPO features extractor build on.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping

import torch
from torch import nn

from aco_bench.encoders.backbones import (
    ARCHS,
    EncoderWithBN,
    ImageNetNormalize,
    build_backbone,
    init_random_,
    probe_feature_dim,
    resolve_device,
    state_dict_hash,
)
from aco_bench.encoders.checkpoints import CheckpointContents, load_backbone_weights, read_checkpoint
from aco_bench.encoders.imagenet import find_imagenet_weights
from aco_bench.encoders.pretrained import find_pretrained
from aco_bench.errors import AcoBenchError, ConfigError, UnknownNameError
from aco_bench.utils.io import file_hash


@dataclass(frozen=True)
class LoadedEncoder:
    """What every encoder name loads to.

    - ``module``: ``(B, 3, H, W)`` float (after ``transform``) → ``(B, feature_dim)``; a torchvision
      ResNet with ``fc = Identity`` (global-average-pooled), optionally followed by ``BatchNorm1d``.
      Returned in eval mode on the requested device; its parameters require grad (freeze if you want).
    - ``feature_dim``: found by a forward pass.
    - ``transform``: ``(B, 3, H, W)`` uint8 or float in [0, 255] → ImageNet-normalised float32.
    - ``metadata``: at least ``name``, ``arch``, ``source``, ``weights_hash``, ``bn``.
    """

    module: nn.Module
    feature_dim: int
    transform: Callable[[torch.Tensor], torch.Tensor]
    metadata: dict[str, Any]


@dataclass(frozen=True)
class BuildRequest:
    """What a registry factory gets: the backbone arch, the checkpoint path (``checkpoint:PATH``
    only), the run dir (pretrained names), and the factory's own options."""

    arch: str
    path: str | None
    run_dir: str | os.PathLike[str] | None
    options: Mapping[str, Any]


@dataclass(frozen=True)
class Built:
    """A factory's result: the backbone (``fc = Identity``) with weights, where they came from."""

    backbone: nn.Module
    arch: str
    source: str
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class EncoderEntry:
    name: str
    summary: str
    build: Callable[[BuildRequest], Built]
    options: tuple[str, ...] = ()
    takes_path: bool = False


_DEFAULT_ARCH = "resnet34"


def _plain_arch(req: BuildRequest) -> str:
    return _DEFAULT_ARCH if req.arch == "auto" else req.arch


def _build_random(req: BuildRequest) -> Built:
    arch = _plain_arch(req)
    seed = int(req.options.get("seed", 0))
    backbone = init_random_(build_backbone(arch), seed)
    return Built(backbone, arch, f"random init (Kaiming-normal convs, BN 1/0, seed {seed})", {"seed": seed})


def _from_contents(contents: CheckpointContents, req: BuildRequest, where: str) -> tuple[nn.Module, str]:
    file_arch = contents.arch
    if req.arch == "auto":
        if file_arch is None:
            raise AcoBenchError(f"{where}: cannot tell the ResNet depth from its keys; pass arch='resnet34' or similar")
        arch = file_arch
    else:
        arch = req.arch
        if file_arch is not None and file_arch != arch:
            raise AcoBenchError(
                f"{where} holds {file_arch} weights but arch={arch!r} was asked for; "
                f"pass arch={file_arch!r} (CLI: --arch {file_arch}) or arch='auto'"
            )
    backbone = build_backbone(arch)
    load_backbone_weights(backbone, contents.state_dict, where)
    return backbone, arch


def _file_extra(path: Path, contents: CheckpointContents) -> dict[str, Any]:
    extra: dict[str, Any] = {
        "path": str(path.resolve()),
        "file_hash": file_hash(path),
        "key_format": contents.key_format,
        "dropped_head_keys": list(contents.dropped_head),
    }
    if contents.metadata:
        extra["checkpoint_metadata"] = contents.metadata
    return extra


def _build_imagenet(req: BuildRequest) -> Built:
    arch = _plain_arch(req)
    path = find_imagenet_weights(arch, req.options.get("weights_path"))
    contents = read_checkpoint(path)
    backbone, arch = _from_contents(contents, BuildRequest(arch, None, None, {}), f"ImageNet weights {path}")
    return Built(backbone, arch, f"torchvision ImageNet weights {path}", _file_extra(path, contents))


def _build_checkpoint(req: BuildRequest) -> Built:
    assert req.path is not None
    path = Path(req.path).expanduser()
    contents = read_checkpoint(path)
    backbone, arch = _from_contents(contents, req, str(path))
    return Built(backbone, arch, f"checkpoint {path} ({contents.key_format} keys)", _file_extra(path, contents))


def _pretrained_factory(method: str) -> Callable[[BuildRequest], Built]:
    def build(req: BuildRequest) -> Built:
        path, manifest = find_pretrained(method, req.arch, req.run_dir)
        contents = read_checkpoint(path)
        backbone, arch = _from_contents(contents, req, str(path))
        extra = _file_extra(path, contents)
        extra["pretrain_run"] = {k: manifest.get(k) for k in ("run_hash", "created", "profile", "corpus")}
        return Built(backbone, arch, f"pretrained by `aco-bench pretrain --method {method}`: {path}", extra)

    build.__name__ = f"_build_{method}"
    return build


REGISTRY: Mapping[str, EncoderEntry] = MappingProxyType(
    {
        "random": EncoderEntry("random", "Kaiming-normal init (the paper's Random)", _build_random, ("seed",)),
        "imagenet": EncoderEntry(
            "imagenet", "torchvision ImageNet weights (hub cache, $ACO_BENCH_IMAGENET_WEIGHTS or weights_path=)",
            _build_imagenet, ("weights_path",),
        ),
        "autoencoder": EncoderEntry(
            "autoencoder", "newest `aco-bench pretrain --method autoencoder` run", _pretrained_factory("autoencoder")
        ),
        "moco": EncoderEntry("moco", "newest `aco-bench pretrain --method moco` run", _pretrained_factory("moco")),
        "aco": EncoderEntry("aco", "newest `aco-bench pretrain --method aco` run", _pretrained_factory("aco")),
        "checkpoint": EncoderEntry(
            "checkpoint", "a file: official ACO release, MoCo/ACO training checkpoint, torchvision or aco-bench format",
            _build_checkpoint, (), takes_path=True,
        ),
    }
)
"""Factories by base name; each also loads as ``NAME-bn``."""

_COMMON_OPTIONS = ("bn",)


def known_encoder_names() -> list[str]:
    """Every accepted name pattern, as shown in error messages and ``aco-bench encoders list``."""
    names = []
    for entry in REGISTRY.values():
        base = f"{entry.name}:PATH" if entry.takes_path else entry.name
        names.append(base)
    return names + [n.replace(":PATH", "-bn:PATH") if ":PATH" in n else f"{n}-bn" for n in names]


def parse_encoder_name(name: str) -> tuple[EncoderEntry, bool, str | None]:
    """``'aco-bn'`` → (aco entry, bn=True, None); ``'checkpoint:x.pt'`` → (checkpoint entry, False, 'x.pt')."""
    base, path = name, None
    if ":" in name:
        base, path = name.split(":", 1)
        if not path:
            raise ConfigError(f"encoder {name!r}: give the file after the colon, e.g. checkpoint:/path/encoder.pt")
    bn = base.endswith("-bn")
    if bn:
        base = base[: -len("-bn")]
    entry = REGISTRY.get(base)
    if entry is None or entry.takes_path != (path is not None):
        if entry is not None and entry.takes_path:
            raise ConfigError(f"encoder {name!r} needs a file: {base}:PATH")
        raise UnknownNameError(f"unknown encoder {name!r}; known: {', '.join(known_encoder_names())}")
    return entry, bn, path


def load_encoder(
    name: str,
    arch: str = "resnet34",
    device: str | torch.device = "cpu",
    run_dir: str | os.PathLike[str] | None = None,
    **options: Any,
) -> LoadedEncoder:
    """Load the encoder called ``name`` (see :data:`REGISTRY`) as a :class:`LoadedEncoder`.

    ``arch``: resnet18 | resnet34 | resnet50, or ``'auto'`` to take a checkpoint's own arch. For files
    whose arch differs from ``arch`` this raises (no silent switch). ``device``: cpu | cuda | auto.
    ``run_dir``: where ``aco``/``moco``/``autoencoder`` look for pretraining runs (default run_root()).
    ``options``: ``bn=True`` (same as the ``-bn`` suffix), ``seed=`` (random), ``weights_path=`` (imagenet).
    Raises :class:`AcoBenchError` for any name, option or file it cannot load.
    """
    entry, bn, path = parse_encoder_name(name)
    allowed = set(entry.options) | set(_COMMON_OPTIONS)
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ConfigError(
            f"encoder {entry.name!r} does not take option(s) {', '.join(unknown)}; it takes: {', '.join(sorted(allowed))}"
        )
    if arch != "auto" and arch not in ARCHS:
        raise ConfigError(f"unknown arch {arch!r}; known: {', '.join(ARCHS)} or auto")
    bn = bn or bool(options.pop("bn", False))
    dev = resolve_device(device)
    built = entry.build(BuildRequest(arch, path, run_dir, options))
    weights_hash = state_dict_hash(built.backbone.state_dict())
    module: nn.Module = built.backbone
    dim = probe_feature_dim(module)
    if bn:
        module = EncoderWithBN(module, dim)
    module = module.to(dev).eval()
    feature_dim = probe_feature_dim(module, dev)
    metadata: dict[str, Any] = {
        "name": name,
        "arch": built.arch,
        "source": built.source,
        "weights_hash": weights_hash,
        "bn": bn,
        "feature_dim": feature_dim,
        "device": str(dev),
        **built.extra,
    }
    return LoadedEncoder(module, feature_dim, ImageNetNormalize(), metadata)
