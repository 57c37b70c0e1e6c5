"""Encoder pretraining: frame corpus → optical flow → inverse dynamics → pseudo labels → ACO / MoCo / autoencoder.

Modules: ``corpus`` (the frame-source seam, DIR corpora, materialisation), ``synthetic`` (procedural
drives), ``flow``, ``idm``, ``augment``, ``contrastive``, ``autoencoder``, ``monitor``, ``tsne``,
``profiles`` and ``run`` (the ``aco-bench pretrain`` pipeline). ``from aco_bench.pretrain import pretrain``
works; the heavy modules load on first use.
"""

from __future__ import annotations

from typing import Any

_LAZY = {
    "pretrain": "aco_bench.pretrain.run",
    "PretrainResult": "aco_bench.pretrain.run",
    "get_profile": "aco_bench.pretrain.profiles",
    "Profile": "aco_bench.pretrain.profiles",
    "PROFILES": "aco_bench.pretrain.profiles",
    "FramePair": "aco_bench.pretrain.corpus",
    "PairSource": "aco_bench.pretrain.corpus",
    "DirCorpus": "aco_bench.pretrain.corpus",
    "SyntheticDrives": "aco_bench.pretrain.synthetic",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'aco_bench.pretrain' has no attribute {name!r}")
