"""An SB3 features extractor around any registry encoder, for the image + speed + command inputs.

``image`` (B, 3, H, W) float in [0, 255] (SB3's ``VecTransposeImage`` makes it channels-first and
``normalize_images=False`` leaves the scale to the encoder's own transform) → encoder →
``encoder_dim`` features; ``speed`` (B, 1) [m/s] / ``speed_scale`` → FC 128 → FC 128; ``command``
(B, 4) one-hot (SB3's preprocessing of the Discrete space); concat → FC ``features_dim`` + ReLU.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from aco_bench.encoders.registry import LoadedEncoder

POLICY_KEYS = ("image", "speed", "command")  # what PPO sees; the privileged ``state`` vector is not one


class EncoderExtractor(BaseFeaturesExtractor):
    """Features for PPO's ``MultiInputPolicy`` from a :class:`LoadedEncoder`.

    ``freeze=True`` keeps the backbone fixed: no gradients and always in eval mode (batch-norm
    statistics included), even though SB3 calls ``policy.set_training_mode(True)`` before each update.
    """

    def __init__(self, observation_space: gym.spaces.Dict, encoder: LoadedEncoder, freeze: bool = False,
                 features_dim: int = 256, speed_scale: float = 10.0):
        super().__init__(observation_space, features_dim)
        missing = [k for k in POLICY_KEYS if k not in observation_space.spaces]
        if missing:
            raise ValueError(f"the observation space lacks {missing}; PPO needs {list(POLICY_KEYS)}")
        self.backbone = encoder.module
        self.transform = encoder.transform
        self.encoder_dim = int(encoder.feature_dim)
        self.speed_scale = speed_scale  # [m/s]
        n_commands = int(observation_space["command"].n)
        self.speed_in = nn.Sequential(nn.Linear(1, 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU())
        self.join = nn.Sequential(nn.Linear(self.encoder_dim + 128 + n_commands, features_dim), nn.ReLU())
        # SB3's orthogonal init would overwrite the pretrained convolutions: keep a copy to restore.
        self._initial_backbone = copy.deepcopy(self.backbone.state_dict())
        self.frozen = False
        if freeze:
            self.freeze_backbone()

    def freeze_backbone(self) -> None:
        self.frozen = True
        for p in self.backbone.parameters():
            p.requires_grad_(False)
        self.backbone.eval()

    def restore_backbone(self) -> None:
        """Put the encoder's own weights back (after SB3's ``ortho_init`` re-initialised every conv)."""
        self.backbone.load_state_dict(self._initial_backbone)
        del self._initial_backbone

    def train(self, mode: bool = True) -> "EncoderExtractor":
        super().train(mode)
        if self.frozen:
            self.backbone.eval()
        return self

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        image = self.transform(observations["image"])
        if self.frozen:
            with torch.no_grad():
                feats = self.backbone(image)
        else:
            feats = self.backbone(image)
        speed = self.speed_in(observations["speed"].float().view(-1, 1) / self.speed_scale)
        command = observations["command"].float().view(feats.shape[0], -1)
        return self.join(torch.cat([feats, speed, command], dim=1))
