"""Shared fixtures: a per-session network cache (so netgenerate runs once per test session)."""

from __future__ import annotations

import os

import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory: pytest.TempPathFactory):
    """Generated networks go to a temporary cache, never into the checkout's runs/."""
    old = os.environ.get("ACO_BENCH_CACHE")
    os.environ["ACO_BENCH_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    torch.set_num_threads(2)
    yield
    if old is None:
        os.environ.pop("ACO_BENCH_CACHE", None)
    else:
        os.environ["ACO_BENCH_CACHE"] = old
