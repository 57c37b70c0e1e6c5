"""The paper's "AutoEncoder" baseline: the ResNet encoder with a deconvolution decoder, pixel loss.

The encoder is a torchvision ResNet used up to ``layer4`` (stride 32); the decoder is five
``ConvTranspose2d(k=4, s=2)`` + BN + ReLU stages back to full resolution (then resized to the
exact input size). Loss: mean squared error on ImageNet-normalised pixels. Only the encoder is
saved (torchvision key names), loadable as ``autoencoder``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from aco_bench.encoders.backbones import build_backbone


def _up(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.ConvTranspose2d(cin, cout, 4, 2, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class ResNetAutoencoder(nn.Module):
    """``(B, 3, H, W)`` normalised → reconstruction ``(B, 3, H, W)``."""

    def __init__(self, arch: str = "resnet34", seed: int = 0) -> None:
        super().__init__()
        self.arch = arch
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.encoder = build_backbone(arch)
            c = 2048 if arch == "resnet50" else 512
            self.decoder = nn.Sequential(_up(c, 256), _up(256, 128), _up(128, 64), _up(64, 32), nn.ConvTranspose2d(32, 3, 4, 2, 1))

    def feature_map(self, x: torch.Tensor) -> torch.Tensor:
        """The ResNet trunk (torchvision modules, in torchvision's order) up to layer4: ``(B, C, H/32, W/32)``."""
        e = self.encoder
        x = e.maxpool(e.relu(e.bn1(e.conv1(x))))
        return e.layer4(e.layer3(e.layer2(e.layer1(x))))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.decoder(self.feature_map(x))
        if out.shape[-2:] != x.shape[-2:]:
            out = F.interpolate(out, size=x.shape[-2:], mode="bilinear", align_corners=False)
        return out

    def loss(self, x: torch.Tensor) -> torch.Tensor:
        """Pixel MSE between the reconstruction and the (normalised) input."""
        return F.mse_loss(self(x), x)

    def backbone_state_dict(self) -> dict[str, torch.Tensor]:
        return {k: v.detach().cpu().clone() for k, v in self.encoder.state_dict().items()}
