"""Dense optical flow between consecutive frames: opencv DIS (default), Farneback, or torchvision RAFT.

``FlowEstimator(method).flow(prev, nxt)`` takes two ``(H, W, 3)`` uint8 RGB frames and returns the
flow ``(H, W, 2)`` float32 in pixels (x right, y down) from ``prev`` to ``nxt``. RAFT needs its
weights file (``raft_weights``; torchvision's ``raft_small``/``raft_large`` state dict): nothing
is downloaded.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import torch

from aco_bench.errors import AcoBenchError, ConfigError

FlowMethod = Literal["dis", "farneback", "raft"]
DIS_PRESETS = {
    "ultrafast": cv2.DISOpticalFlow_PRESET_ULTRAFAST,
    "fast": cv2.DISOpticalFlow_PRESET_FAST,
    "medium": cv2.DISOpticalFlow_PRESET_MEDIUM,
}


class FlowEstimator:
    """One flow method with its state (DIS object, RAFT network); not thread-safe, make one per worker."""

    def __init__(
        self,
        method: FlowMethod = "dis",
        dis_preset: str = "medium",
        raft_weights: str | os.PathLike[str] | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.method = method
        if method == "dis":
            if dis_preset not in DIS_PRESETS:
                raise ConfigError(f"unknown DIS preset {dis_preset!r}; known: {', '.join(DIS_PRESETS)}")
            self._dis = cv2.DISOpticalFlow_create(DIS_PRESETS[dis_preset])
        elif method == "farneback":
            pass
        elif method == "raft":
            self._raft, self._device = _load_raft(raft_weights, device)
        else:
            raise ConfigError(f"unknown flow method {method!r}; known: dis, farneback, raft")

    def flow(self, prev: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        """``(H, W, 3)`` uint8 RGB × 2 → ``(H, W, 2)`` float32 flow [px]."""
        if self.method == "raft":
            return self._flow_raft(prev[None], nxt[None])[0]
        a = cv2.cvtColor(prev, cv2.COLOR_RGB2GRAY)
        b = cv2.cvtColor(nxt, cv2.COLOR_RGB2GRAY)
        if self.method == "dis":
            return self._dis.calc(a, b, None)
        return cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 3, 9, 3, 5, 1.1, 0)

    def flow_batch(self, prev: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        """``(N, H, W, 3)`` × 2 → ``(N, H, W, 2)``."""
        if self.method == "raft":
            return self._flow_raft(prev, nxt)
        return np.stack([self.flow(a, b) for a, b in zip(prev, nxt)])

    @torch.no_grad()
    def _flow_raft(self, prev: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        """RAFT needs sides divisible by 8 and at least 128 px: frames are upscaled (and the flow scaled back)."""
        n, h, w, _ = prev.shape
        scale = max(1.0, 128.0 / h, 128.0 / w)
        th, tw = (int(np.ceil(d * scale / 8.0)) * 8 for d in (h, w))

        def prep(x: np.ndarray) -> torch.Tensor:
            t = torch.from_numpy(np.ascontiguousarray(x)).permute(0, 3, 1, 2).float().to(self._device)
            t = torch.nn.functional.interpolate(t, size=(th, tw), mode="bilinear", align_corners=False)
            return t / 127.5 - 1.0

        flow = self._raft(prep(prev), prep(nxt), num_flow_updates=12)[-1]
        flow = torch.nn.functional.interpolate(flow, size=(h, w), mode="bilinear", align_corners=False)
        flow[:, 0] *= w / tw
        flow[:, 1] *= h / th
        return flow.permute(0, 2, 3, 1).cpu().numpy().astype(np.float32)


def _load_raft(weights: str | os.PathLike[str] | None, device: torch.device | str) -> tuple[torch.nn.Module, torch.device]:
    from torchvision.models.optical_flow import raft_large, raft_small

    if weights is None:
        raise ConfigError(
            "flow method 'raft' needs its weights file (torchvision raft_small or raft_large state dict, e.g. "
            "raft_large_C_T_SKHT_V2-ff5fadd5.pth from the torch hub); pass raft_weights=PATH "
            "(CLI: --set raft_weights=PATH), or use flow dis/farneback"
        )
    from aco_bench.encoders.checkpoints import torch_load_safe

    obj = torch_load_safe(Path(weights))
    sd = obj.get("state_dict", obj) if isinstance(obj, dict) else obj
    if not isinstance(sd, dict):
        raise AcoBenchError(f"{weights}: not a RAFT state dict")
    errors = []
    for build in (raft_small, raft_large):
        model = build(weights=None)
        try:
            model.load_state_dict(sd, strict=True)
        except RuntimeError as exc:
            errors.append(f"{build.__name__}: {str(exc).splitlines()[0]}")
            continue
        dev = torch.device(device)
        return model.eval().to(dev), dev
    raise AcoBenchError(f"{weights} fits neither raft_small nor raft_large ({'; '.join(errors)})")


def flow_to_input(flow: np.ndarray) -> np.ndarray:
    """Flow ``(..., H, W, 2)`` [px] → IDM input ``(..., 2, H, W)`` float32 in percent of the image width
    per frame (resolution-independent scale)."""
    w = flow.shape[-2]
    return np.moveaxis(flow, -1, -3).astype(np.float32) * (100.0 / w)
