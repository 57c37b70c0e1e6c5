"""Reading and writing encoder checkpoints, with the key adapters for the formats in the wild.

Accepted files (all read with ``torch.load(..., weights_only=True)``; anything that needs pickled
code is refused):

- **torchvision**: a flat ``{key: tensor}`` dict with torchvision ResNet names (``conv1.weight``,
  ``layer1.0.bn1.running_mean``, ...), optionally under a ``state_dict`` key or with a
  ``module.`` (DataParallel) prefix. The official ACO release ``ACO_resnet34.ckpt`` and
  torchvision's ImageNet files are of this kind.
- **moco**: MoCo/ACO training checkpoints as metadriverse/ACO and facebookresearch/moco save them,
  ``{'epoch', 'arch', 'state_dict': {'module.encoder_q.conv1.weight', ..., 'module.encoder_k.*',
  'module.queue', ...}, 'optimizer'}``: the query encoder (``encoder_q``) is the backbone; the key
  encoder, queue and labels are training state and are not loaded.
- **aco-bench**: this harness's own, ``{'format': 'aco-bench-encoder/1', 'arch': 'resnet34',
  'state_dict': {torchvision names, no head}, 'metadata': {...JSON-like...}}``.

After mapping, only the classifier head (``fc.*``) may be unexpected, and only batch-norm
``num_batches_tracked`` counters may be missing; anything else is an error that lists the keys.
"""

from __future__ import annotations

import json
import os
import pickle
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import torch
from torch import nn

from aco_bench.encoders.backbones import ARCHS, infer_arch
from aco_bench.errors import AcoBenchError, ConfigError
from aco_bench.utils.io import atomic_path

HARNESS_FORMAT = "aco-bench-encoder/1"
HEAD_PREFIX = "fc."
_MAX_LISTED = 25


@dataclass(frozen=True)
class CheckpointContents:
    """A checkpoint after key mapping: backbone tensors under torchvision names, head removed."""

    state_dict: dict[str, torch.Tensor]
    key_format: str  # "aco-bench" | "moco" | "torchvision"
    arch: str | None  # recorded in the file (aco-bench) or inferred from the keys
    metadata: dict[str, Any] = field(default_factory=dict)
    dropped_head: tuple[str, ...] = ()  # classifier/projection-head keys that were removed
    ignored_training_state: int = 0  # moco: number of non-encoder_q entries (key encoder, queue) skipped


def torch_load_safe(path: str | os.PathLike[str]) -> Any:
    """``torch.load(path, map_location='cpu', weights_only=True)`` with user-facing errors."""
    p = Path(path)
    if not p.is_file():
        raise AcoBenchError(f"checkpoint {p} does not exist (or is not a file)")
    try:
        return torch.load(p, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        text = str(exc)
        match = re.search(r"Unsupported global: GLOBAL ([\w.]+)", text)
        if match is None and "global" not in text.lower():
            raise AcoBenchError(f"cannot read checkpoint {p}: not a valid torch checkpoint (corrupt or another format)") from None
        what = match.group(1) if match else "a Python object"
        raise AcoBenchError(
            f"refused to load {p}: it needs pickled code to unpickle ({what}), and checkpoints are only read with "
            f"weights_only=True. Re-save the weights as plain tensors, e.g. torch.save(model.state_dict(), 'encoder.pt')"
        ) from None
    except Exception as exc:  # corrupt zip, truncated file, not a torch file at all
        raise AcoBenchError(f"cannot read checkpoint {p}: {type(exc).__name__}: {exc}") from None


def _tensor_dict(obj: Any, where: str) -> dict[str, torch.Tensor]:
    if not isinstance(obj, Mapping) or not obj:
        raise AcoBenchError(f"{where}: expected a non-empty dict of tensors")
    bad = [k for k, v in obj.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)]
    if bad:
        raise AcoBenchError(f"{where}: entries that are not tensors: {_list(bad)}")
    return dict(obj)


def _list(keys: list[str]) -> str:
    shown = ", ".join(keys[:_MAX_LISTED])
    return shown + (f", ... ({len(keys) - _MAX_LISTED} more)" if len(keys) > _MAX_LISTED else "")


def adapt_keys(obj: Any, where: str = "checkpoint") -> CheckpointContents:
    """Map a loaded checkpoint object (any accepted format) to backbone keys with torchvision names."""
    if not isinstance(obj, Mapping):
        raise AcoBenchError(f"{where}: expected a dict, got {type(obj).__name__}")
    fmt = obj.get("format")
    if isinstance(fmt, str) and fmt.startswith("aco-bench-encoder/"):
        if fmt != HARNESS_FORMAT:
            raise AcoBenchError(f"{where}: format {fmt!r} is not supported by this version (expects {HARNESS_FORMAT})")
        sd = _tensor_dict(obj.get("state_dict"), f"{where} state_dict")
        arch = obj.get("arch")
        if arch not in ARCHS:
            raise AcoBenchError(f"{where}: unknown arch {arch!r} recorded in the file")
        meta = obj.get("metadata") or {}
        head = tuple(k for k in sd if k.startswith(HEAD_PREFIX))
        return CheckpointContents(
            {k: v for k, v in sd.items() if k not in head}, "aco-bench", arch, dict(meta), head
        )

    inner = obj["state_dict"] if isinstance(obj.get("state_dict"), Mapping) else obj
    tensors = {k: v for k, v in inner.items() if isinstance(v, torch.Tensor)}
    if not tensors:
        raise AcoBenchError(f"{where}: no tensors found (neither at the top level nor under 'state_dict')")
    key_format, ignored = "torchvision", 0
    for prefix in ("module.encoder_q.", "encoder_q."):
        if any(k.startswith(prefix) for k in tensors):
            ignored = sum(1 for k in tensors if not k.startswith(prefix))
            tensors = {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}
            key_format = "moco"
            break
    else:
        tensors = _tensor_dict(inner, f"{where} state_dict")  # a plain state dict holds tensors only
        if all(k.startswith("module.") for k in tensors):
            tensors = {k[len("module."):]: v for k, v in tensors.items()}
    head = tuple(sorted(k for k in tensors if k.startswith(HEAD_PREFIX)))
    sd = {k: v for k, v in tensors.items() if not k.startswith(HEAD_PREFIX)}
    arch = obj.get("arch") if obj.get("arch") in ARCHS else infer_arch(sd)
    return CheckpointContents(sd, key_format, arch, {}, head, ignored)


def read_checkpoint(path: str | os.PathLike[str]) -> CheckpointContents:
    """Load ``path`` safely and map its keys (see the module docstring for the formats)."""
    return adapt_keys(torch_load_safe(path), where=str(path))


def load_backbone_weights(module: nn.Module, state_dict: Mapping[str, torch.Tensor], where: str) -> None:
    """Copy ``state_dict`` into ``module`` strictly: missing, unexpected or mis-shaped keys are an error
    that lists them (batch-norm ``num_batches_tracked`` counters may be missing; they are not weights)."""
    expected = module.state_dict()
    missing = [k for k in expected if k not in state_dict and not k.endswith("num_batches_tracked")]
    unexpected = [k for k in state_dict if k not in expected]
    mismatched = [
        f"{k} {tuple(state_dict[k].shape)} vs {tuple(expected[k].shape)}"
        for k in state_dict
        if k in expected and tuple(state_dict[k].shape) != tuple(expected[k].shape)
    ]
    problems = []
    if missing:
        problems.append(f"missing backbone keys ({len(missing)}): {_list(missing)}")
    if unexpected:
        problems.append(f"unexpected keys ({len(unexpected)}): {_list(unexpected)}")
    if mismatched:
        problems.append(f"shape mismatches ({len(mismatched)}): {_list(mismatched)}")
    if problems:
        nested = [k[: -len("conv1.weight")] for k in unexpected if k.endswith(".conv1.weight") and "layer" not in k]
        if "conv1.weight" in missing and nested:
            problems.append(
                f"the backbone seems to sit under the prefix {nested[0]!r}; re-save it without it, e.g. "
                f"{{k[{len(nested[0])}:]: v for k, v in sd.items() if k.startswith({nested[0]!r})}}"
            )
        raise AcoBenchError(f"{where} does not fit the backbone: " + "; ".join(problems))
    full = {k: v for k, v in expected.items() if k.endswith("num_batches_tracked")}
    full.update(state_dict)
    module.load_state_dict(full, strict=True)


def save_encoder_checkpoint(
    path: str | os.PathLike[str],
    state_dict: Mapping[str, torch.Tensor],
    arch: str,
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Write a backbone in the harness format (atomically). ``state_dict`` uses torchvision names;
    head keys (``fc.*``) are dropped. ``metadata`` must be JSON-like (it is loaded with weights_only)."""
    if arch not in ARCHS:
        raise ConfigError(f"unknown arch {arch!r}; known: {', '.join(ARCHS)}")
    meta = dict(metadata or {})
    try:
        meta = json.loads(json.dumps(meta))
    except TypeError as exc:
        raise ConfigError(f"checkpoint metadata must be JSON-like: {exc}") from None
    sd = {k: v.detach().to("cpu").clone() for k, v in state_dict.items() if not k.startswith(HEAD_PREFIX)}
    blob = {"format": HARNESS_FORMAT, "arch": arch, "state_dict": sd, "metadata": meta}
    with atomic_path(path) as tmp:
        torch.save(blob, tmp)
    return Path(path)
