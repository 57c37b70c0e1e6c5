"""Where aco-bench finds its data folders and writes its artefacts.

- ``data_root()``: the folder holding ``scenarios/`` and ``expert/`` (the source checkout; override
  with ``ACO_BENCH_DATA``).
- ``run_root()``: everything a run produces (default ``./runs``; override with ``ACO_BENCH_RUNS``
  or the ``--run-dir`` option of the commands).
- ``cache_root()``: derived artefacts keyed by content hash, e.g. generated networks
  (default ``<run_root>/cache``).
"""

from __future__ import annotations

import os
from pathlib import Path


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
