"""Locating torchvision's ImageNet weights offline.

Search order: the ``weights_path=`` option, then the ``ACO_BENCH_IMAGENET_WEIGHTS`` environment
variable (a file, or a folder holding torchvision's file names), then the torch hub cache
``torch.hub.get_dir()/checkpoints/<torchvision file name>`` (what ``torchvision`` downloads to).
"""

from __future__ import annotations

import os
from pathlib import Path

import torch
import torchvision

from aco_bench.errors import AcoBenchError

ENV_VAR = "ACO_BENCH_IMAGENET_WEIGHTS"

_WEIGHTS = {
    "resnet18": [torchvision.models.ResNet18_Weights.IMAGENET1K_V1],
    "resnet34": [torchvision.models.ResNet34_Weights.IMAGENET1K_V1],
    "resnet50": [torchvision.models.ResNet50_Weights.IMAGENET1K_V1, torchvision.models.ResNet50_Weights.IMAGENET1K_V2],
}


def torchvision_filenames(arch: str) -> list[tuple[str, str]]:
    """``[(file name, download url), ...]`` of torchvision's ImageNet weights for ``arch``."""
    return [(w.url.rsplit("/", 1)[-1], w.url) for w in _WEIGHTS[arch]]


def find_imagenet_weights(arch: str, weights_path: str | os.PathLike[str] | None = None) -> Path:
    """Path of the ImageNet weights file for ``arch``; a clear error says how to provide it."""
    names = torchvision_filenames(arch)
    if weights_path is not None:
        p = Path(weights_path)
        if not p.is_file():
            raise AcoBenchError(f"imagenet weights_path {p} does not exist")
        return p
    env = os.environ.get(ENV_VAR)
    if env:
        p = Path(env)
        if p.is_file():
            return p
        if p.is_dir():
            for name, _ in names:
                if (p / name).is_file():
                    return p / name
        raise AcoBenchError(f"{ENV_VAR}={env} is neither a file nor a folder holding {names[0][0]}")
    hub = Path(torch.hub.get_dir()) / "checkpoints"
    for name, _ in names:
        if (hub / name).is_file():
            return hub / name
    name, url = names[0]
    raise AcoBenchError(
        f"ImageNet weights for {arch} are not available offline: {hub / name} does not exist. "
        f"Download {url} on a machine with internet and copy it there, or point {ENV_VAR} at the file "
        f"(or pass weights_path=... to load_encoder)"
    )
