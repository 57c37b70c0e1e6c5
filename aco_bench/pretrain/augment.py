"""Batched, per-sample MoCo-v2 augmentations on tensors (no per-image Python loop; runs on the GPU too).

Default (ACO): colour jitter (p 0.8; brightness/contrast/saturation 0.4, hue 0.1), grayscale (p 0.2),
Gaussian blur (p 0.5, σ ∈ [0.1, 2.0] px at 224 px image height, scaled to the actual height), and
*no* crop or flip. ``crop_flip=True`` adds random-resized crop (scale 0.6–1, as the official
``--aug-cf``) and horizontal flip, for the ablation. Differences from torchvision's ``ColorJitter``:
the four jitter ops run in a fixed order, and hue is rotated in YIQ space (a linear approximation of
the HSV hue shift).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from aco_bench.encoders.backbones import IMAGENET_MEAN, IMAGENET_STD

_GRAY = (0.299, 0.587, 0.114)
_RGB2YIQ = torch.tensor([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]])
_YIQ2RGB = torch.linalg.inv(_RGB2YIQ)


@dataclass(frozen=True)
class AugmentConfig:
    jitter_p: float = 0.8
    brightness: float = 0.4
    contrast: float = 0.4
    saturation: float = 0.4
    hue: float = 0.1  # fraction of a full turn
    gray_p: float = 0.2
    blur_p: float = 0.5
    blur_sigma_min: float = 0.1  # [px at 224 px height]
    blur_sigma_max: float = 2.0
    crop_flip: bool = False
    crop_scale_min: float = 0.6  # share of the image area kept by the random-resized crop
    flip_p: float = 0.5


def _u(g: torch.Generator, n: int, lo: float, hi: float) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(n, generator=g)


def _gray(x: torch.Tensor) -> torch.Tensor:
    w = torch.tensor(_GRAY, dtype=x.dtype, device=x.device).view(1, 3, 1, 1)
    return (x * w).sum(1, keepdim=True)


def _blend(a: torch.Tensor, b: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    return (f * a + (1 - f) * b).clamp(0, 1)


def _jitter(x: torch.Tensor, cfg: AugmentConfig, g: torch.Generator) -> torch.Tensor:
    b = x.shape[0]
    col = lambda t: t.to(x.device, x.dtype).view(b, 1, 1, 1)
    x = (x * col(_u(g, b, 1 - cfg.brightness, 1 + cfg.brightness))).clamp(0, 1)
    mean = _gray(x).mean(dim=(1, 2, 3), keepdim=True)
    x = _blend(x, mean, col(_u(g, b, 1 - cfg.contrast, 1 + cfg.contrast)))
    x = _blend(x, _gray(x), col(_u(g, b, 1 - cfg.saturation, 1 + cfg.saturation)))
    theta = _u(g, b, -cfg.hue, cfg.hue) * 2 * math.pi
    cos, sin = torch.cos(theta), torch.sin(theta)
    rot = torch.zeros(b, 3, 3)
    rot[:, 0, 0] = 1
    rot[:, 1, 1], rot[:, 1, 2], rot[:, 2, 1], rot[:, 2, 2] = cos, -sin, sin, cos
    m = (_YIQ2RGB @ rot @ _RGB2YIQ).to(x.device, x.dtype)  # (B, 3, 3)
    return torch.einsum("bij,bjhw->bihw", m, x).clamp(0, 1)


def _blur(x: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    b, c, h, w = x.shape
    radius = max(1, int(math.ceil(3 * float(sigma.max()))))
    t = torch.arange(-radius, radius + 1, dtype=x.dtype, device=x.device)
    k = torch.exp(-(t[None] ** 2) / (2 * sigma.to(x.device, x.dtype)[:, None] ** 2))
    k = (k / k.sum(1, keepdim=True)).repeat_interleave(c, 0)  # (B*C, 2r+1)
    y = x.reshape(1, b * c, h, w)
    y = F.pad(y, (radius, radius, 0, 0), mode="replicate")
    y = F.conv2d(y, k.view(b * c, 1, 1, -1), groups=b * c)
    y = F.pad(y, (0, 0, radius, radius), mode="replicate")
    y = F.conv2d(y, k.view(b * c, 1, -1, 1), groups=b * c)
    return y.view(b, c, h, w)


def _crop_flip(x: torch.Tensor, cfg: AugmentConfig, g: torch.Generator) -> torch.Tensor:
    b = x.shape[0]
    area = _u(g, b, cfg.crop_scale_min, 1.0)
    log_r = _u(g, b, math.log(3 / 4), math.log(4 / 3))
    sx = torch.sqrt(area * torch.exp(log_r)).clamp(max=1.0)  # crop width as a share of the image width
    sy = torch.sqrt(area / torch.exp(log_r)).clamp(max=1.0)
    tx = (torch.rand(b, generator=g) * 2 - 1) * (1 - sx)
    ty = (torch.rand(b, generator=g) * 2 - 1) * (1 - sy)
    flip = torch.where(torch.rand(b, generator=g) < cfg.flip_p, -1.0, 1.0)
    theta = torch.zeros(b, 2, 3)
    theta[:, 0, 0], theta[:, 0, 2], theta[:, 1, 1], theta[:, 1, 2] = sx * flip, tx, sy, ty
    grid = F.affine_grid(theta.to(x.device, x.dtype), list(x.shape), align_corners=False)
    return F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)


def augment(x: torch.Tensor, cfg: AugmentConfig, g: torch.Generator) -> torch.Tensor:
    """``(B, 3, H, W)`` float in [0, 1] → an independently augmented view, same shape and range.

    Random parameters come from ``g`` (a CPU generator), so a seed reproduces the views."""
    b, _, h, _ = x.shape
    if cfg.crop_flip:
        x = _crop_flip(x, cfg, g)
    sel = (torch.rand(b, generator=g) < cfg.jitter_p).to(x.device).view(b, 1, 1, 1)
    x = torch.where(sel, _jitter(x, cfg, g), x)
    sel = (torch.rand(b, generator=g) < cfg.gray_p).to(x.device).view(b, 1, 1, 1)
    x = torch.where(sel, _gray(x).expand_as(x), x)
    scale = h / 224.0
    sigma = _u(g, b, cfg.blur_sigma_min * scale, cfg.blur_sigma_max * scale).clamp(min=1e-3)
    sel = (torch.rand(b, generator=g) < cfg.blur_p).to(x.device).view(b, 1, 1, 1)
    return torch.where(sel, _blur(x, sigma), x)


def uint8_batch_to_float(frames: np.ndarray | torch.Tensor, device: torch.device) -> torch.Tensor:
    """``(B, H, W, 3)`` uint8 → ``(B, 3, H, W)`` float32 in [0, 1] on ``device``."""
    t = torch.as_tensor(np.asarray(frames)) if not isinstance(frames, torch.Tensor) else frames
    return t.to(device, non_blocking=True).permute(0, 3, 1, 2).float().div_(255.0)


def normalize(x01: torch.Tensor) -> torch.Tensor:
    """[0, 1] images → ImageNet-normalised (the encoders' input)."""
    mean = torch.tensor(IMAGENET_MEAN, dtype=x01.dtype, device=x01.device).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, dtype=x01.dtype, device=x01.device).view(1, 3, 1, 1)
    return (x01 - mean) / std
