"""Aggregates over seeds: mean ± std and a 95 % bootstrap interval (rliable, not hand-written)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SeedSummary:
    """A metric over seeds: mean, sample std (ddof=1; 0 for one seed), 95 % percentile-bootstrap CI."""

    mean: float
    std: float
    ci_low: float
    ci_high: float
    n: int

    def fmt(self, scale: float = 1.0, digits: int = 1) -> str:
        return (f"{self.mean * scale:.{digits}f} ± {self.std * scale:.{digits}f} "
                f"[{self.ci_low * scale:.{digits}f}, {self.ci_high * scale:.{digits}f}]")


def summarize_seeds(values: list[float], reps: int = 5000, seed: int = 0) -> SeedSummary:
    """Summarise one value per seed (e.g. each seed's success rate)."""
    from rliable import library as rly, metrics

    arr = np.asarray(values, dtype=np.float64).reshape(-1, 1)  # (runs, tasks=1)
    if len(arr) == 0:
        raise ValueError("no values to summarise")
    with warnings.catch_warnings():  # arch (under rliable) warns that RandomState is deprecated
        warnings.simplefilter("ignore", FutureWarning)
        point, ci = rly.get_interval_estimates({"x": arr}, lambda x: np.array([metrics.aggregate_mean(x)]),
                                               reps=reps, random_state=np.random.RandomState(seed))
    std = float(arr.std(ddof=1)) if len(arr) > 1 else 0.0
    return SeedSummary(float(point["x"][0]), std, float(ci["x"][0, 0]), float(ci["x"][1, 0]), len(arr))
