"""Where aco-bench finds its data folders and writes its artefacts.

- ``data_root()``: the folder holding ``scenarios/`` and ``expert/`` (the source checkout; override
  with ``ACO_BENCH_DATA``).
- ``run_root()``: everything a run produces (default ``./runs``; override with ``ACO_BENCH_RUNS``
  or the ``--run-dir`` option of the commands).
- ``cache_root()``: derived artefacts keyed by content hash, e.g. generated networks
  (default ``<run_root>/cache``).
- ``code_fingerprint()``: a hash of the code and data that make the numbers (``aco_bench/**.py``,
  ``scenarios/``, ``expert/``, ``benchmarks/``), so that what was measured with other code is known.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

FINGERPRINTED = (("aco_bench", "*.py"), ("scenarios", "*.yaml"), ("expert", "*.yaml"), ("benchmarks", "*.py"))


def data_root() -> Path:
    env = os.environ.get("ACO_BENCH_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1]


def scenarios_dir() -> Path:
    return data_root() / "scenarios"


def expert_dir() -> Path:
    return data_root() / "expert"


def run_root(run_dir: str | os.PathLike[str] | None = None) -> Path:
    if run_dir is not None:
        return Path(run_dir)
    return Path(os.environ.get("ACO_BENCH_RUNS", "runs"))


def cache_root(run_dir: str | os.PathLike[str] | None = None) -> Path:
    env = os.environ.get("ACO_BENCH_CACHE")
    return Path(env) if env else run_root(run_dir) / "cache"


def code_fingerprint(root: str | os.PathLike[str] | None = None, length: int = 12) -> str:
    """Hex digest of the files in :data:`FINGERPRINTED` under ``root`` (default the data root): their
    relative paths and bytes. Git-independent, so an installed copy or a dirty checkout has one too."""
    base = Path(root) if root is not None else data_root()
    h = hashlib.sha256()
    for folder, pattern in FINGERPRINTED:
        for path in sorted((base / folder).rglob(pattern)):
            if "__pycache__" in path.parts:
                continue
            h.update(path.relative_to(base).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:length]
