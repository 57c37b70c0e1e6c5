"""Where pretrained encoders live in the run directory, and how ``aco``/``moco``/``autoencoder`` find them.

``aco-bench pretrain --method M`` writes ``<run_root>/pretrain/M-<hash>/encoder.pt`` (harness format)
and then, last, ``manifest.json``; a folder without a manifest is an unfinished run and is ignored.
The name ``M`` resolves to the newest finished run of that method whose arch matches.
"""

from __future__ import annotations

import json
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from aco_bench.errors import AcoBenchError
from aco_bench.paths import run_root
from aco_bench.utils.io import atomic_write_json

PRETRAINED_METHODS = ("aco", "moco", "autoencoder")
CHECKPOINT_NAME = "encoder.pt"
MANIFEST_NAME = "manifest.json"


def pretrain_root(run_dir: str | os.PathLike[str] | None = None) -> Path:
    """``<run_root>/pretrain``."""
    return run_root(run_dir) / "pretrain"


def write_manifest(out_dir: Path, method: str, arch: str, run_hash: str, extra: dict[str, Any] | None = None) -> Path:
    """Mark ``out_dir`` (holding ``encoder.pt``) as a finished pretraining run of ``method``."""
    if not (out_dir / CHECKPOINT_NAME).is_file():
        raise AcoBenchError(f"{out_dir / CHECKPOINT_NAME} is missing; write the checkpoint before the manifest")
    manifest = {
        "method": method,
        "arch": arch,
        "run_hash": run_hash,
        "checkpoint": CHECKPOINT_NAME,
        "created": datetime.now(timezone.utc).isoformat(timespec="microseconds"),
        **(extra or {}),
    }
    path = out_dir / MANIFEST_NAME
    atomic_write_json(path, manifest)
    return path


def list_pretrained(run_dir: str | os.PathLike[str] | None = None) -> list[dict[str, Any]]:
    """Every finished pretraining run under the run dir, newest first (each manifest plus its ``dir``)."""
    root = pretrain_root(run_dir)
    found = []
    for manifest_path in root.glob(f"*/{MANIFEST_NAME}") if root.is_dir() else []:
        try:
            manifest = json.loads(manifest_path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if manifest.get("method") not in PRETRAINED_METHODS:
            continue
        if not (manifest_path.parent / manifest.get("checkpoint", CHECKPOINT_NAME)).is_file():
            continue
        manifest["dir"] = str(manifest_path.parent)
        found.append(manifest)
    found.sort(key=lambda m: str(m.get("created", "")), reverse=True)
    return found


def find_pretrained(method: str, arch: str, run_dir: str | os.PathLike[str] | None = None) -> tuple[Path, dict[str, Any]]:
    """Checkpoint path and manifest of the newest finished ``method`` run with this ``arch``
    (``arch='auto'``: any arch). Raises with the command that creates one when there is none."""
    runs = [m for m in list_pretrained(run_dir) if m["method"] == method]
    matching = [m for m in runs if arch == "auto" or m.get("arch") == arch]
    if matching:
        best = matching[0]
        return Path(best["dir"]) / best.get("checkpoint", CHECKPOINT_NAME), best
    root = pretrain_root(run_dir)
    if runs:
        others = sorted({str(m.get("arch")) for m in runs})
        raise AcoBenchError(
            f"no pretrained {method!r} encoder for arch {arch!r} under {root} (found: {', '.join(others)}); "
            f"pass arch={others[0]!r} (--arch {others[0]}) or arch='auto', or create one with "
            f"`aco-bench pretrain --method {method} --arch {arch}`"
        )
    raise AcoBenchError(
        f"no pretrained {method!r} encoder under {root}; create one with "
        f"`aco-bench pretrain --method {method} --run-dir {run_root(run_dir)}`, "
        f"or load a file with --encoder checkpoint:PATH"
    )
