"""torchvision ResNet backbones, the paper's "Random" initialisation, and the input transform.

A *backbone* here is a torchvision ResNet whose ``fc`` is ``nn.Identity``: it maps a float batch
``(B, 3, H, W)`` (ImageNet-normalised) to globally average-pooled features ``(B, D)`` for any
``H, W >= 32`` (D = 512 for resnet18/34, 2048 for resnet50). Nothing is re-implemented.
"""

from __future__ import annotations

import hashlib
from typing import Any, Callable, Mapping

import torch
import torchvision
from torch import nn

from aco_bench.errors import AcoBenchError, ConfigError

ARCHS: Mapping[str, Callable[..., torchvision.models.ResNet]] = {
    "resnet18": torchvision.models.resnet18,
    "resnet34": torchvision.models.resnet34,
    "resnet50": torchvision.models.resnet50,
}
"""The backbones the harness accepts, by torchvision name."""

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def check_arch(arch: str) -> str:
    """Return ``arch`` if it is a known backbone name, else raise a ConfigError listing them."""
    if arch not in ARCHS:
        raise ConfigError(f"unknown arch {arch!r}; known: {', '.join(ARCHS)}")
    return arch


def build_backbone(arch: str = "resnet34", norm_layer: Callable[[int], nn.Module] | None = None) -> nn.Module:
    """A torchvision ResNet with ``fc = Identity`` (weights as torchvision initialises them).

    ``norm_layer`` replaces ``nn.BatchNorm2d`` (used for split batch-norm in MoCo training); the
    state-dict key names stay torchvision's.
    """
    kwargs: dict[str, Any] = {"weights": None}
    if norm_layer is not None:
        kwargs["norm_layer"] = norm_layer
    model = ARCHS[check_arch(arch)](**kwargs)
    model.fc = nn.Identity()
    return model


def init_random_(module: nn.Module, seed: int) -> nn.Module:
    """The paper's "Random": Kaiming-normal convolutions (fan-out, ReLU), batch-norm weight 1, bias 0.

    Uses its own RNG stream seeded with ``seed``; the caller's global RNG state is left untouched.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        for m in module.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
            elif isinstance(m, (nn.BatchNorm2d, nn.BatchNorm1d, nn.GroupNorm)):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)
    return module


def infer_arch(state_dict: Mapping[str, torch.Tensor]) -> str | None:
    """Guess the torchvision ResNet depth from backbone key names (None if it is not a ResNet)."""
    keys = set(state_dict)
    if "conv1.weight" not in keys or "layer4.0.conv1.weight" not in keys:
        return None
    if "layer1.0.conv3.weight" in keys:
        return "resnet50"
    if "layer3.5.conv1.weight" in keys:
        return "resnet34"
    return "resnet18"


class EncoderWithBN(nn.Module):
    """A backbone followed by ``BatchNorm1d`` on its pooled output (the paper's "w/ bn" rows)."""

    def __init__(self, backbone: nn.Module, feature_dim: int) -> None:
        super().__init__()
        self.backbone = backbone
        self.bn = nn.BatchNorm1d(feature_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) float → (B, feature_dim)."""
        return self.bn(self.backbone(x))


class ImageNetNormalize:
    """Images in [0, 255] (uint8 or float), shape ``(B, 3, H, W)`` or ``(3, H, W)`` → float32
    normalised with the ImageNet mean/std, on the input's device. Picklable, stateless."""

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        if images.ndim not in (3, 4) or images.shape[-3] != 3:
            raise ValueError(f"expected (B, 3, H, W) or (3, H, W) images, got shape {tuple(images.shape)}")
        x = images.to(torch.float32) / 255.0
        mean = torch.tensor(IMAGENET_MEAN, dtype=x.dtype, device=x.device).view(3, 1, 1)
        std = torch.tensor(IMAGENET_STD, dtype=x.dtype, device=x.device).view(3, 1, 1)
        return (x - mean) / std

    def __repr__(self) -> str:
        return "ImageNetNormalize(uint8/float [0,255] -> (x/255 - mean) / std)"


@torch.no_grad()
def probe_feature_dim(module: nn.Module, device: torch.device | str = "cpu", size: tuple[int, int] = (64, 64)) -> int:
    """Feature size found by one forward pass of a zero image batch (module left in its mode)."""
    was_training = module.training
    module.eval()
    try:
        out = module(torch.zeros(1, 3, *size, device=device))
    finally:
        module.train(was_training)
    if out.ndim != 2:
        raise AcoBenchError(f"encoder output has shape {tuple(out.shape)}; expected (B, D)")
    return int(out.shape[1])


def state_dict_hash(state_dict: Mapping[str, torch.Tensor], length: int = 16) -> str:
    """sha256 of the tensors (sorted by key; names, dtypes, shapes and bytes): equal weights, equal hash,
    whatever file format they came from."""
    h = hashlib.sha256()
    for key in sorted(state_dict):
        t = state_dict[key].detach().to("cpu").contiguous()
        h.update(key.encode())
        h.update(str(t.dtype).encode())
        h.update(str(tuple(t.shape)).encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()[:length]


def resolve_device(device: str | torch.device = "auto") -> torch.device:
    """``auto`` → CUDA when present, else CPU; ``cuda`` without a GPU is an error (no silent fallback)."""
    if isinstance(device, torch.device):
        name = device.type
    else:
        name = str(device)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda"):
        if not torch.cuda.is_available():
            raise AcoBenchError(f"device {name!r} was asked for but CUDA is not available here; use --device cpu or auto")
        return torch.device(name)
    if name == "cpu":
        return torch.device("cpu")
    raise ConfigError(f"unknown device {name!r}; use auto, cpu or cuda")
