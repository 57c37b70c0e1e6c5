"""CILRS (Codevilla et al. 2019), as in coiltraine and DI-drive's ``cilrs_model.py``.

backbone (from the encoder registry, ``feature_dim`` features) ─┬─ join: concat with the speed
speed → FC 128 → FC 128 ────────────────────────────────────────┘  module → FC 512
join → 4 command branches (follow-lane / left / right / straight), each FC 256 → FC 256 → 3
backbone features → speed head FC 256 → FC 256 → 1 (predicted speed)

Dropout 0.5 in the branches. Only the branch of each sample's command produces its action, so
only that branch gets gradient from it. Outputs: steer = tanh (−1..1), throttle and brake =
sigmoid (0..1); the speed head predicts speed / ``speed_scale``.

:meth:`CILRS.init_output_bias` starts each branch's output biases at its command's label means
(an initialisation, not a post-processing: nothing touches the outputs afterwards). Without it the
outputs start at sigmoid(0) = 0.5, and a CPU-sized run (hundreds of Adam steps at lr 1e-4) never
walks the brake, with its loss weight 0.05, down from there: measured, the `quick` policy braked
0.15–0.39 everywhere (labels: 0.04) and never set off (docs/BENCHMARKS.md, validity).
"""

from __future__ import annotations

import torch
from torch import nn

from aco_bench.encoders.registry import LoadedEncoder

N_COMMANDS = 4


def _mlp(sizes: list[int], dropout: float = 0.0) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU(inplace=True))
            if dropout:
                layers.append(nn.Dropout(dropout))
    return nn.Sequential(*layers)


class CILRS(nn.Module):
    """Conditional imitation with a speed input and a speed-prediction head."""

    def __init__(self, encoder: LoadedEncoder, dropout: float = 0.5, speed_scale: float = 10.0):
        super().__init__()
        self.backbone = encoder.module
        self.transform = encoder.transform
        self.speed_scale = speed_scale  # [m/s] speeds are divided by this
        d = encoder.feature_dim
        self.speed_in = nn.Sequential(_mlp([1, 128, 128]), nn.ReLU(inplace=True))
        self.join = nn.Sequential(nn.Linear(d + 128, 512), nn.ReLU(inplace=True))
        self.branches = nn.ModuleList([_mlp([512, 256, 256, 3], dropout) for _ in range(N_COMMANDS)])
        self.speed_head = _mlp([d, 256, 256, 1], dropout)
        self.frozen = False

    @torch.no_grad()
    def init_output_bias(self, label_means: dict[int, "np.ndarray"]) -> None:  # noqa: F821
        """Set branch ``c``'s output biases so that, at zero input, it outputs ``label_means[c]``
        (steer, throttle, brake; clipped to [0.02, 0.98] in the squashed range). Commands without
        labels keep PyTorch's default bias."""
        for c, mean in label_means.items():
            m = torch.as_tensor(mean, dtype=torch.float32)
            steer = torch.atanh(m[0].clamp(-0.96, 0.96))
            p = m[1:].clamp(0.02, 0.98)
            last = self.branches[int(c)][-1]
            last.bias.copy_(torch.cat([steer.view(1), torch.log(p / (1 - p))]))

    def freeze_backbone(self) -> None:
        """Keep the backbone fixed (no gradients) and in eval mode (batch-norm statistics frozen)."""
        self.frozen = True
        for p in self.backbone.parameters():
            p.requires_grad_(False)
        self.backbone.eval()

    def train(self, mode: bool = True) -> "CILRS":
        super().train(mode)
        if self.frozen:
            self.backbone.eval()
        return self

    def forward(self, image: torch.Tensor, speed: torch.Tensor, command: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """``image`` (B, 3, H, W) uint8/float in [0, 255], ``speed`` (B,) [m/s], ``command`` (B,) int.

        Returns the action (B, 3) = steer, throttle, brake and the predicted normalised speed (B,).
        """
        feats = self.backbone(self.transform(image))
        s = self.speed_in(speed.float().view(-1, 1) / self.speed_scale)
        j = self.join(torch.cat([feats, s], dim=1))
        outs = torch.stack([branch(j) for branch in self.branches], dim=1)  # (B, 4, 3)
        raw = outs[torch.arange(outs.shape[0], device=outs.device), command.long()]
        action = torch.cat([torch.tanh(raw[:, :1]), torch.sigmoid(raw[:, 1:])], dim=1)
        return action, self.speed_head(feats).squeeze(1)


class BrakeThreshold:
    """A named output rule around any ``predict(obs) -> action`` policy: brake below ``threshold`` is
    set to 0 (coiltraine's CoILAgent rule, brake < 0.05 → 0). A sigmoid brake never outputs exactly
    0, and with 8 m/s² at full brake even 0.02 costs 0.16 m/s², about the ego's whole rolling
    resistance: measured, a CILRS policy that had learned the cruise throttle (0.085) still slowed to
    a stop with its 0.024 residual brake — yet evaluated on the same checkpoint with and without
    it, route completion was 35.2 % vs 36.7 %, so no shipped profile turns it on. It is part of the
    IL profile (``brake_threshold``), so it is in every run's stored config; 0 disables it."""

    def __init__(self, policy, threshold: float):
        if not 0.0 <= threshold < 1.0:
            raise ValueError(f"brake threshold must be in [0, 1), got {threshold}")
        self.policy, self.threshold = policy, float(threshold)

    def predict(self, obs: dict) -> "np.ndarray":  # noqa: F821
        action = self.policy.predict(obs).copy()
        if action[2] < self.threshold:
            action[2] = 0.0
        return action


class CILRSPolicy:
    """``predict(obs) -> action`` for the episode runner: the model's output, unmodified."""

    def __init__(self, model: CILRS, device: torch.device | str = "cpu"):
        self.model = model.eval()
        self.device = torch.device(device)

    @torch.no_grad()
    def predict(self, obs: dict) -> "np.ndarray":  # noqa: F821
        import numpy as np

        image = torch.from_numpy(np.ascontiguousarray(obs["image"].transpose(2, 0, 1)))[None].to(self.device)
        speed = torch.tensor([float(np.asarray(obs["speed"]).reshape(-1)[0])], device=self.device)
        command = torch.tensor([int(obs["command"])], device=self.device)
        action, _ = self.model(image, speed, command)
        return action[0].cpu().numpy().astype(np.float32)
