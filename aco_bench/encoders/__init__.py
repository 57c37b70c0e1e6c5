"""Pretrained visual encoders by name: ``load_encoder('aco')`` → (module, feature_dim, transform, metadata).

See :mod:`aco_bench.encoders.registry` for the names and docs/ENCODERS.md for the checkpoint formats.
"""

from aco_bench.encoders.backbones import ARCHS, ImageNetNormalize, build_backbone, resolve_device, state_dict_hash
from aco_bench.encoders.checkpoints import HARNESS_FORMAT, read_checkpoint, save_encoder_checkpoint
from aco_bench.encoders.pretrained import PRETRAINED_METHODS, find_pretrained, list_pretrained
from aco_bench.encoders.registry import REGISTRY, LoadedEncoder, known_encoder_names, load_encoder

__all__ = [
    "ARCHS",
    "HARNESS_FORMAT",
    "PRETRAINED_METHODS",
    "REGISTRY",
    "ImageNetNormalize",
    "LoadedEncoder",
    "build_backbone",
    "find_pretrained",
    "known_encoder_names",
    "list_pretrained",
    "load_encoder",
    "read_checkpoint",
    "resolve_device",
    "save_encoder_checkpoint",
    "state_dict_hash",
]
